//! The command guard: the last check on a joint-velocity command before it leaves the
//! daemon, independent of how the command was computed.
//!
//! The network keeps its command inside the joint box of controller.md section 5 by
//! construction; the guard makes that a property of the daemon rather than of one
//! controller (the JMPI baseline ignores the box, and a future controller may have bugs).
//! Per joint, within the first `dof` entries:
//! - a non-finite rate becomes 0;
//! - the rate is saturated to the velocity limits;
//! - a rate that would carry the joint past a position limit within one period is cut to
//!   reach the limit exactly; a joint already outside may only move back towards it.
//!
//! Real-time safe: fixed-size arithmetic, no allocation.

use crate::control::robot::JointLimits;
use crate::robot::kinematics::JointVector;

/// Applies the guard to `omega` (rad/s) for joint angles `q` (rad) over one `period` (s);
/// returns how many joints it changed (0: the command passed untouched).
pub fn guard_command(omega: &mut JointVector, q: &JointVector, limits: &JointLimits, dof: usize, period: f64) -> u32 {
    let mut changed = 0;
    for i in 0..dof {
        let w = omega[i];
        // Rates that keep θ + ω·period inside [θmin, θmax] and within the velocity limits;
        // from outside a position limit, only back towards it (never further out). With a
        // NaN angle both bounds come out 0: the joint stands.
        let period = period.max(f64::MIN_POSITIVE);
        let lowest = ((limits.position_min[i] - q[i]) / period).min(0.0).max(limits.velocity_min[i]);
        let highest = ((limits.position_max[i] - q[i]) / period).max(0.0).min(limits.velocity_max[i]);
        let safe = if w.is_finite() { w.clamp(lowest, highest.max(lowest)) } else { 0.0 };
        // Bit-identical when nothing was wrong, so a clean command is not counted.
        if safe.to_bits() != w.to_bits() {
            omega[i] = safe;
            changed += 1;
        }
    }
    changed
}
