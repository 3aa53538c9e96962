//! Where a real-time thread runs: the `cpus` setting of `[daemon]` and `[sim]`.
//!
//! Measured on a 2-core VM (`tactus soak --rate 1000`, planar4): the plant's thread and
//! `tactus-rt` on one CPU answer a state in ~20 µs (p50) against ~110 µs when the scheduler
//! spreads them, because a wake-up on the CPU that is already running is a context switch,
//! while one on the other CPU is an inter-processor interrupt into a halted (virtual) CPU.
//! So the default puts both on the same CPU: the last one each process may run on, which
//! two processes started with the same mask resolve alike, on any machine.

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

/// SCHED_FIFO priority of `tactus-rt` when `[daemon]` sets none.
pub const DEFAULT_DAEMON_PRIORITY: i32 = 80;
/// SCHED_FIFO priority of the plant's loop when `[sim]` sets none: above `tactus-rt`'s.
/// On a shared CPU the clock's source then preempts the controller and never waits for
/// it (a late tick cannot delay the next state), the command's notification hands the CPU
/// to the plant at once (the arrival is stamped before the daemon's book-keeping), and the
/// daemon may poll for a state (`[daemon] spin_us`) without starving the plant.
pub const DEFAULT_SIM_PRIORITY: i32 = 90;

/// Where one file configures both processes (`[sim]` and `[daemon]`), the plant's
/// priority must be above the daemon's (see [`DEFAULT_SIM_PRIORITY`]); the defaults stand
/// for a key that is absent. A file without `[sim]` (a real robot) is not checked.
pub fn check_priority_order(file: &crate::config::file::ConfigFile) -> Result<(), crate::config::ConfigError> {
    let priority = |section: &str, default: i32| {
        file.table
            .get(section)
            .and_then(|t| t.get("priority"))
            .and_then(toml::Value::as_integer)
            .unwrap_or(i64::from(default))
    };
    if !file.table.contains_key("sim") {
        return Ok(());
    }
    let (sim, daemon) = (priority("sim", DEFAULT_SIM_PRIORITY), priority("daemon", DEFAULT_DAEMON_PRIORITY));
    if sim <= daemon {
        return Err(crate::config::invalid(
            &file.path,
            "sim.priority",
            sim,
            format!(
                "must be above [daemon] priority ({daemon}): sharing a CPU, the plant's clock must preempt the controller, never wait for it"
            ),
        ));
    }
    Ok(())
}

/// Largest CPU number a `cpu_set_t` holds, plus one (glibc's `CPU_SETSIZE`).
pub const CPU_SETSIZE: usize = 1024;

/// A `cpus` setting, as written in a config (`"last"`, `"any"`, or a list of CPU numbers)
/// or on a command line (`last`, `any`, `1` or `0,2`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum CpuPlacement {
    /// Wherever the scheduler puts the thread (`"any"`, or `[]`).
    Any,
    /// The highest-numbered CPU the process may run on when the thread starts (`"last"`):
    /// the plant and the daemon meet there without naming a CPU the host may lack.
    #[default]
    Last,
    /// These CPUs (sorted, no repeats, each below [`CPU_SETSIZE`]).
    Cpus(Vec<usize>),
}

/// A `cpus` value that names no placement.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`: cpus is \"last\", \"any\", or CPU numbers below 1024 (e.g. [1] or 0,2)")]
pub struct PlacementError(pub String);

impl CpuPlacement {
    /// A placement from CPU numbers; an empty list is [`CpuPlacement::Any`].
    pub fn from_list(mut cpus: Vec<usize>) -> Result<Self, PlacementError> {
        if let Some(c) = cpus.iter().find(|&&c| c >= CPU_SETSIZE) {
            return Err(PlacementError(c.to_string()));
        }
        cpus.sort_unstable();
        cpus.dedup();
        Ok(if cpus.is_empty() { CpuPlacement::Any } else { CpuPlacement::Cpus(cpus) })
    }

    /// The CPUs this placement names among `allowed` (the process's mask, ascending):
    /// `None` for [`CpuPlacement::Any`]; an empty list when none of them is allowed.
    pub fn resolve(&self, allowed: &[usize]) -> Option<Vec<usize>> {
        match self {
            CpuPlacement::Any => None,
            CpuPlacement::Last => Some(allowed.iter().max().copied().into_iter().collect()),
            CpuPlacement::Cpus(c) => Some(c.iter().copied().filter(|x| allowed.contains(x)).collect()),
        }
    }
}

impl std::str::FromStr for CpuPlacement {
    type Err = PlacementError;

    /// `last`, `any`, or comma-separated CPU numbers.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "last" => Ok(CpuPlacement::Last),
            "any" | "" => Ok(CpuPlacement::Any),
            list => {
                let cpus = list
                    .split(',')
                    .map(|c| c.trim().parse::<usize>().map_err(|_| PlacementError(s.to_owned())))
                    .collect::<Result<Vec<_>, _>>()?;
                Self::from_list(cpus)
            }
        }
    }
}

impl std::fmt::Display for CpuPlacement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CpuPlacement::Any => f.write_str("any"),
            CpuPlacement::Last => f.write_str("last"),
            CpuPlacement::Cpus(c) => {
                let list: Vec<String> = c.iter().map(ToString::to_string).collect();
                f.write_str(&list.join(","))
            }
        }
    }
}

impl<'de> Deserialize<'de> for CpuPlacement {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = CpuPlacement;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("\"last\", \"any\", or a list of CPU numbers below 1024")
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<CpuPlacement, E> {
                match s {
                    "last" => Ok(CpuPlacement::Last),
                    "any" => Ok(CpuPlacement::Any),
                    _ => Err(E::custom(PlacementError(s.to_owned()))),
                }
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<CpuPlacement, A::Error> {
                let mut cpus = Vec::new();
                while let Some(c) = seq.next_element::<i64>()? {
                    let c = usize::try_from(c).map_err(|_| de::Error::custom(PlacementError(c.to_string())))?;
                    cpus.push(c);
                }
                CpuPlacement::from_list(cpus).map_err(de::Error::custom)
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Deserialize)]
    struct T {
        cpus: CpuPlacement,
    }

    fn parse(v: &str) -> Result<CpuPlacement, String> {
        toml::from_str::<T>(&format!("cpus = {v}")).map(|t| t.cpus).map_err(|e| e.to_string())
    }

    #[test]
    fn config_values_name_a_placement_or_are_refused_with_the_value() {
        assert_eq!(parse("\"last\""), Ok(CpuPlacement::Last));
        assert_eq!(parse("\"any\""), Ok(CpuPlacement::Any));
        assert_eq!(parse("[]"), Ok(CpuPlacement::Any));
        assert_eq!(parse("[3, 1, 3]"), Ok(CpuPlacement::Cpus(vec![1, 3])));
        for bad in ["\"first\"", "[5000]", "[-1]", "1.5"] {
            let e = parse(bad).expect_err(bad);
            assert!(e.contains("cpus is") || e.contains("expected"), "{bad}: {e}");
        }
        assert!(parse("[5000]").expect_err("too big").contains("`5000`"));
    }

    #[test]
    fn command_line_values_round_trip_through_display() {
        for (s, p) in [
            ("last", CpuPlacement::Last),
            ("any", CpuPlacement::Any),
            ("1", CpuPlacement::Cpus(vec![1])),
            ("2, 0", CpuPlacement::Cpus(vec![0, 2])),
        ] {
            let parsed: CpuPlacement = s.parse().expect(s);
            assert_eq!(parsed, p);
            assert_eq!(parsed.to_string().parse::<CpuPlacement>(), Ok(p));
        }
        assert!("1,x".parse::<CpuPlacement>().is_err());
        assert!("4096".parse::<CpuPlacement>().is_err());
    }

    #[test]
    fn last_resolves_to_the_highest_allowed_cpu_and_lists_keep_only_allowed_ones() {
        assert_eq!(CpuPlacement::Last.resolve(&[0, 1]), Some(vec![1]));
        assert_eq!(CpuPlacement::Last.resolve(&[2, 5, 3]), Some(vec![5]));
        assert_eq!(CpuPlacement::Any.resolve(&[0, 1]), None);
        assert_eq!(CpuPlacement::Cpus(vec![1, 7]).resolve(&[0, 1]), Some(vec![1]));
        assert_eq!(CpuPlacement::Cpus(vec![7]).resolve(&[0, 1]), Some(vec![]));
    }
}
