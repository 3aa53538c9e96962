//! The command guard: whatever comes in, what goes out keeps every joint inside its rate
//! limits and, over one period, inside (or, from outside, no further out of) its range.

use proptest::prelude::*;
use std::path::PathBuf;
use tactus_core::control::guard::guard_command;
use tactus_core::control::robot::RobotConfig;
use tactus_core::JointVector;

fn iiwa() -> RobotConfig {
    RobotConfig::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml")).expect("loads")
}

fn rate() -> impl Strategy<Value = f64> {
    prop_oneof![8 => -5.0f64..5.0, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY), 1 => Just(-1e300)]
}

fn vector(v: Vec<f64>) -> JointVector {
    let mut x = JointVector::zeros();
    x.rows_mut(0, v.len()).copy_from_slice(&v);
    x
}

proptest! {
    #[test]
    fn the_guarded_command_respects_rate_and_range_limits(
        q in proptest::collection::vec(-2.3f64..2.3, 7),
        w in proptest::collection::vec(rate(), 7),
        period in prop_oneof![Just(0.01), Just(0.001), 1e-4f64..0.05],
    ) {
        let robot = iiwa();
        let l = robot.limits;
        let (q, mut omega) = (vector(q), vector(w.clone()));
        let changed = guard_command(&mut omega, &q, &l, 7, period);
        let mut differing = 0;
        for i in 0..7 {
            let x = omega[i];
            prop_assert!(x.is_finite());
            prop_assert!(l.velocity_min[i] <= x && x <= l.velocity_max[i], "joint {i}: {x}");
            let next = q[i] + x * period;
            if q[i] >= l.position_min[i] {
                prop_assert!(next >= l.position_min[i] - 1e-12, "joint {i} would pass θmin: {next}");
            } else {
                prop_assert!(x >= 0.0, "joint {i} below θmin moves further out: {x}");
            }
            if q[i] <= l.position_max[i] {
                prop_assert!(next <= l.position_max[i] + 1e-12, "joint {i} would pass θmax: {next}");
            } else {
                prop_assert!(x <= 0.0, "joint {i} above θmax moves further out: {x}");
            }
            if x.to_bits() != w[i].to_bits() {
                differing += 1;
            }
        }
        prop_assert_eq!(changed, differing);
    }
}

#[test]
fn a_safe_command_passes_untouched_and_only_the_offending_joint_is_cut() {
    let l = iiwa().limits;
    let q = vector(vec![0.0, 0.5, -0.5, 1.0, 0.0, 1.95, -1.0]);
    let mut omega = vector(vec![0.3, -0.2, 1.0, -1.9, 0.0, 0.4, 0.1]);
    let original = omega;
    // Joint 6 sits 0.05 rad below its 2 rad limit: 0.4 rad/s for 0.01 s is fine.
    assert_eq!(guard_command(&mut omega, &q, &l, 7, 0.01), 0);
    assert_eq!(omega, original);
    // At 0.2 s per step the same 0.4 rad/s would carry it 0.03 rad past: cut to 0.25.
    assert_eq!(guard_command(&mut omega, &q, &l, 7, 0.2), 1, "only joint 6");
    assert!((omega[5] - 0.25).abs() < 1e-12, "{}", omega[5]);
    // Entries past the robot's joints are not looked at.
    let mut padded = original;
    padded[7] = f64::NAN;
    assert_eq!(guard_command(&mut padded, &q, &l, 7, 0.01), 0);
}
