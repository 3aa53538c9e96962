//! Faults on purpose: the `[faults]` section of a robot config.
//!
//! Failures injected into the real processes so that tests can reach what no healthy run
//! does: a real-time thread that hangs or runs slow, commands dropped or delayed, a network
//! that returns NaN, corrupt plant states, a plant clock that stops. The section is read
//! only by builds of `tactusd` and `tactus-sim` with their `fault-injection` cargo feature
//! (test builds); every other build refuses a file that has it, so a production daemon
//! never injects a fault, and nothing on the wire can turn one on: the plan is fixed when
//! the process starts (a reload that adds, changes or removes it is rejected).
//!
//! Counts are 1-based: `drop_every = 10` drops the 10th, 20th, ... command.

use crate::config::file::ConfigFile;
use crate::config::{invalid, ConfigError};
use serde::Deserialize;

/// The section's name.
pub const SECTION: &str = "faults";

/// What to inject and when. Every field defaults to 0: nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultPlan {
    // --- tactusd's real-time thread, counted in plant states it answered since it started.
    /// At this tick `tactus-rt` stops dead for `hang_ms` (a hung thread; 0: never).
    pub hang_at_tick: u64,
    /// How long the hang lasts, ms.
    pub hang_ms: u64,
    /// Every tick takes this much longer (a busy wait before the command goes out), µs.
    pub slow_tick_us: u64,
    /// Every Nth command is not sent (0: none).
    pub drop_every: u64,
    /// Every Nth command goes out `delay_us` late (0: none).
    pub delay_every: u64,
    /// The delay of those commands, µs.
    pub delay_us: u64,
    /// From this controller tick on the network's result is NaN for `nan_ticks` ticks
    /// (counted in ticks that run the controller; 0: never).
    pub nan_at_tick: u64,
    /// How many ticks return NaN.
    pub nan_ticks: u64,
    // --- tactusd's supervisor, in seconds since it began serving.
    /// At this many seconds the supervisor stops for `supervisor_stall_ms` (the host
    /// keeping the daemon's non-real-time side off the CPU; 0: never). `tactus-rt` runs on
    /// and fills its trace ring.
    pub supervisor_stall_at_s: u64,
    /// How long the supervisor's stall lasts, ms.
    pub supervisor_stall_ms: u64,
    // --- tactus-sim, counted in states it published.
    /// Every Nth state sample goes out corrupt (0: none), cycling through a NaN joint
    /// angle, an infinite force, a wrong joint count and a wrong schema.
    pub corrupt_every: u64,
    /// At this state the plant's clock stops for `freeze_states` states: they repeat the
    /// simulated time of the one before (0: never).
    pub freeze_at_state: u64,
    /// How many states carry the frozen time.
    pub freeze_states: u64,
}

/// The ways [`FaultPlan::corrupt_every`] spoils a state sample, in turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corruption {
    /// A joint angle is NaN.
    NanAngle,
    /// The force reading is infinite.
    InfiniteForce,
    /// The joint count is one too many.
    WrongJointCount,
    /// The schema is not this build's.
    WrongSchema,
}

impl Corruption {
    /// The `k`th corruption (k = 1, 2, ...), cycling.
    pub fn nth(k: u64) -> Self {
        match k % 4 {
            1 => Corruption::NanAngle,
            2 => Corruption::InfiniteForce,
            3 => Corruption::WrongJointCount,
            _ => Corruption::WrongSchema,
        }
    }

    /// Spoils `state` this way.
    pub fn apply(self, state: &mut crate::wire::messages::PlantState) {
        match self {
            Corruption::NanAngle => state.q[0] = f64::NAN,
            Corruption::InfiniteForce => state.wrench[2] = f64::INFINITY,
            Corruption::WrongJointCount => state.dof += 1,
            Corruption::WrongSchema => state.schema = state.schema.wrapping_add(1000),
        }
    }
}

impl FaultPlan {
    /// The `[faults]` section of `file`, validated; `None` when the file has none.
    /// `built_in` is whether the reading program was built with fault injection: without
    /// it, a file with the section is refused, naming the reason.
    pub fn from_file(file: &ConfigFile, program: &str, built_in: bool) -> Result<Option<Self>, ConfigError> {
        let path = file.path.as_path();
        let Some(plan) = file.section::<FaultPlan>(SECTION)? else { return Ok(None) };
        if !built_in {
            return Err(invalid(
                path,
                SECTION,
                "[faults]",
                format!(
                    "this {program} was built without fault injection, which only test builds have \
                     (cargo build --features fault-injection); remove the section to run"
                ),
            ));
        }
        let paired = [
            ("hang_at_tick", plan.hang_at_tick, "hang_ms", plan.hang_ms),
            ("delay_every", plan.delay_every, "delay_us", plan.delay_us),
            ("nan_at_tick", plan.nan_at_tick, "nan_ticks", plan.nan_ticks),
            ("supervisor_stall_at_s", plan.supervisor_stall_at_s, "supervisor_stall_ms", plan.supervisor_stall_ms),
            ("freeze_at_state", plan.freeze_at_state, "freeze_states", plan.freeze_states),
        ];
        for (when, w, what, v) in paired {
            if (w == 0) != (v == 0) {
                let (set, unset) = if w == 0 { (what, when) } else { (when, what) };
                return Err(invalid(
                    path,
                    format!("faults.{set}"),
                    if w == 0 { v } else { w },
                    format!("needs `{unset}` too (both set, or neither)"),
                ));
            }
        }
        let bounded = [
            ("hang_ms", plan.hang_ms, 600_000, "ms"),
            ("supervisor_stall_ms", plan.supervisor_stall_ms, 60_000, "ms"),
            ("slow_tick_us", plan.slow_tick_us, 1_000_000, "µs"),
            ("delay_us", plan.delay_us, 1_000_000, "µs"),
        ];
        for (name, v, max, unit) in bounded {
            if v > max {
                return Err(invalid(path, format!("faults.{name}"), v, format!("at most {max} {unit}")));
            }
        }
        Ok(Some(plan))
    }

    /// True when `n` (1-based) is a multiple of `every` (never for `every` = 0).
    pub fn nth(every: u64, n: u64) -> bool {
        every > 0 && n > 0 && n.is_multiple_of(every)
    }

    /// What the real-time thread injects (the daemon's part), as one line for the log.
    pub fn daemon_summary(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.hang_at_tick > 0 {
            parts.push(format!("hang {} ms at tick {}", self.hang_ms, self.hang_at_tick));
        }
        if self.slow_tick_us > 0 {
            parts.push(format!("every tick {} µs slower", self.slow_tick_us));
        }
        if self.drop_every > 0 {
            parts.push(format!("drop every {}th command", self.drop_every));
        }
        if self.delay_every > 0 {
            parts.push(format!("delay every {}th command by {} µs", self.delay_every, self.delay_us));
        }
        if self.nan_at_tick > 0 {
            parts.push(format!("NaN from the network for {} ticks from tick {}", self.nan_ticks, self.nan_at_tick));
        }
        if self.supervisor_stall_at_s > 0 {
            parts.push(format!(
                "the supervisor stalls {} ms at {} s",
                self.supervisor_stall_ms, self.supervisor_stall_at_s
            ));
        }
        (!parts.is_empty()).then(|| parts.join(", "))
    }

    /// What the plant injects (tactus-sim's part), as one line for the log.
    pub fn plant_summary(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.corrupt_every > 0 {
            parts.push(format!("corrupt every {}th state", self.corrupt_every));
        }
        if self.freeze_at_state > 0 {
            parts.push(format!("clock frozen for {} states from state {}", self.freeze_states, self.freeze_at_state));
        }
        (!parts.is_empty()).then(|| parts.join(", "))
    }

    /// True when state `seq` (1-based) carries the frozen clock.
    pub fn frozen(&self, seq: u64) -> bool {
        self.freeze_at_state > 0 && seq >= self.freeze_at_state && seq < self.freeze_at_state + self.freeze_states
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(tag: &str, body: &str) -> ConfigFile {
        let path = std::env::temp_dir().join(format!("tactus-faults-{tag}-{}.toml", std::process::id()));
        std::fs::write(&path, body).expect("write");
        ConfigFile::read(&path).expect("TOML")
    }

    #[test]
    fn a_plan_is_read_only_where_built_in_and_its_pairs_and_bounds_are_checked() {
        assert_eq!(FaultPlan::from_file(&file("none", "[robot]\n"), "tactusd", false).expect("no section"), None);
        let f = file("drop", "[faults]\ndrop_every = 10\n");
        let e = FaultPlan::from_file(&f, "tactusd", false).expect_err("refused");
        assert!(e.to_string().contains("this tactusd was built without fault injection"), "{e}");
        let plan = FaultPlan::from_file(&f, "tactusd", true).expect("read").expect("present");
        assert_eq!(plan, FaultPlan { drop_every: 10, ..FaultPlan::default() });
        for (body, field) in [
            ("hang_at_tick = 5", "faults.hang_at_tick"),
            ("hang_ms = 5", "faults.hang_ms"),
            ("delay_every = 3", "faults.delay_every"),
            ("nan_ticks = 3", "faults.nan_ticks"),
            ("supervisor_stall_ms = 3", "faults.supervisor_stall_ms"),
            ("freeze_at_state = 3", "faults.freeze_at_state"),
            ("slow_tick_us = 2000000", "faults.slow_tick_us"),
            ("hang_at_tick = 1\nhang_ms = 700000", "faults.hang_ms"),
        ] {
            match FaultPlan::from_file(&file("bad", &format!("[faults]\n{body}\n")), "tactus-sim", true) {
                Err(ConfigError::Invalid { field: got, .. }) => assert_eq!(got, field, "{body}"),
                other => panic!("{body}: {other:?}"),
            }
        }
        assert!(FaultPlan::from_file(&file("typo", "[faults]\ndrop_evry = 1\n"), "tactusd", true).is_err());
    }

    #[test]
    fn counts_are_one_based_and_the_frozen_window_and_corruptions_are_exact() {
        assert!(!FaultPlan::nth(0, 10) && !FaultPlan::nth(10, 0) && !FaultPlan::nth(10, 9));
        assert!(FaultPlan::nth(10, 10) && FaultPlan::nth(10, 20));
        let plan = FaultPlan { freeze_at_state: 5, freeze_states: 3, ..FaultPlan::default() };
        let frozen: Vec<u64> = (1..12).filter(|s| plan.frozen(*s)).collect();
        assert_eq!(frozen, vec![5, 6, 7]);
        let kinds: Vec<Corruption> = (1..=5).map(Corruption::nth).collect();
        assert_eq!(kinds[0], Corruption::NanAngle);
        assert_eq!(kinds[3], Corruption::WrongSchema);
        assert_eq!(kinds[4], Corruption::NanAngle);
        let mut s = crate::wire::messages::PlantState::empty();
        s.dof = 7;
        Corruption::WrongJointCount.apply(&mut s);
        assert_eq!(s.dof, 8);
    }
}
