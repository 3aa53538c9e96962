//! The controller's settings as one struct ([`ControllerSettings`]), with the choices among
//! its laws ([`Variant`], [`IntegratorKind`], [`JointReference`], [`TouchDown`],
//! [`StiffnessMode`]) and what the network takes of them ([`ControllerSettings::solve`],
//! [`ControllerSettings::tolerances`]). Below the controller and the contact machine, which
//! both read it; the rules and the files are the config layer's
//! ([`crate::config::controller`]).

use crate::control::network::{Integrator, Residuals, SolveSettings};
use serde::Deserialize;

/// Which command law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// The paper's method: the network with torque optimisation (`c = Hᵀ J_pᵀ Fd`).
    Rnn,
    /// The network without optimisation (`c = 0`), the paper's "without optimization".
    Noopt,
    /// Jacobian pseudo-inverse with null-space torque descent, no inequalities (section 7).
    Jmpi,
}

impl Variant {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Rnn => "rnn",
            Variant::Noopt => "noopt",
            Variant::Jmpi => "jmpi",
        }
    }
}

/// Network integrator as written in a config file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    /// Adaptive extragradient (default).
    Extragradient,
    /// Explicit Euler with `r = period / (max_iterations · ε)`, the paper's reading.
    Euler,
}

/// Which joint angles a tick linearises about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointReference {
    /// The position servos' set-point when the plant reports it
    /// ([`crate::wire::messages::PLANT_COMMANDED_Q`]), else the measured angles: the command
    /// moves the set-point, and the measured angles follow it with the servos' lag, which
    /// on a moving arm drifts the tool along the normal.
    Commanded,
    /// The measured angles, always (the paper's).
    Measured,
}

/// How the tool meets the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TouchDown {
    /// The paper's: the force law's normal speed from the first tick (bounded by
    /// `max_normal_speed`), fixed kf. For the reproduction.
    ForceLaw,
    /// Fast to the margin, slow to the touch, contact detected, then the force law.
    Guarded,
}

/// Where the force row's stiffness comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StiffnessMode {
    /// The configured `stiffness`, as the paper.
    Fixed,
    /// Learned online along the normal, within `stiffness_min`..`stiffness_max`.
    Learned,
}

/// The controller's settings, `[controller]` of a robot config or a scenario: each setting
/// described once, here, with its unit and its default. As deserialized, nothing is checked;
/// [`ControllerSettings::validate`] (in [`crate::config::controller`]) checks every rule and
/// returns the settings the controller, the contact machine and the task take.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSettings {
    /// Command law.
    pub variant: Variant,
    /// α, 1/s: joint-angle limits enter the box as `α(θlim − θ)`.
    pub alpha: f64,
    /// β, 1/s: torque limits enter as `β(τlim − τ)` on the torque rate.
    pub beta: f64,
    /// k, 1/s: position and force error feedback gain.
    pub k: f64,
    /// k_o, 1/s: orientation error feedback gain.
    pub k_orientation: f64,
    /// ε, s: network time constant (used by the Euler integrator).
    pub epsilon: f64,
    /// μ: weight of `½‖ω‖²` (0 is the paper's network).
    pub mu: f64,
    /// kf, N/m: the controller's model of the contact stiffness.
    pub stiffness: f64,
    /// m/s: the fastest the force loop may move the tool along the surface normal (the
    /// approach before touch-down, and the retreat). Bounds the impact speed.
    pub max_normal_speed: f64,
    /// Network integrator.
    pub integrator: IntegratorKind,
    /// Most extra network steps a tick may take when its command misses the tracking
    /// tolerances after `max_iterations` (0: none, the paper's fixed budget).
    pub catch_up_iterations: u32,
    /// Most network steps per tick.
    pub max_iterations: u32,
    /// Most network steps on the first tick after activation or a reset, when there is no
    /// warm start (at least `max_iterations`): the first command is then the converged one,
    /// not a transient of the network started from zero.
    pub cold_start_iterations: u32,
    /// Natural-residual tolerance that ends a tick's iteration early.
    pub tolerance: f64,
    /// Bound on every multiplier.
    pub dual_bound: f64,
    /// κ of the JMPI baseline's null-space descent `−κc`.
    pub jmpi_gain: f64,
    /// Nominal tick period, s.
    pub period: f64,
    /// m/s: a tick is `tracking` when every position row's error `|J̃ω − v|` is at most this.
    pub tracking_tolerance: f64,
    /// rad/s: the same for the orientation rows.
    pub tracking_tolerance_angular: f64,
    /// rad/s: the largest joint-rate box violation a `tracking` tick may have.
    pub constraint_tolerance: f64,
    /// N·m/s: the largest torque-rate row violation a `tracking` tick may have.
    pub torque_rate_tolerance: f64,
    /// m/s: speed of the reflex's retreat along the normal (force or torque limit crossed,
    /// a run of infeasible ticks).
    pub retreat_speed: f64,
    /// m: how far the reflex retreats (commanded) before it holds, once the force is down.
    pub retreat_distance: f64,
    /// N: the force below which the retreat counts the contact as released (it retreats
    /// at most ten times `retreat_distance`, whatever the force: a biased sensor may never
    /// read below it).
    pub release_force: f64,
    /// Infeasible ticks in a row that make the `infeasible` fault (each one alone is
    /// answered with the safe fallback).
    pub infeasible_fault_after: u32,
    /// Take the period's second-order motion off the task rows: a joint rate held for a
    /// period T moves the tool by J·ω·T plus the arm's curvature term (½T²·ωᵀ∇²p·ω and
    /// higher) and turns it beyond J_o·ω·T, which the paper's velocity-level rows ignore.
    /// Predicted from the last command (forward kinematics for the position,
    /// [`crate::robot::kinematics::KinematicsWorkspace::angular_drift`] for the turn), then, with the polish, redone
    /// for the command the tick found; on a stiff surface its normal part (µm per tick on the circle) is
    /// force the loop would otherwise have to remove (false: the paper's).
    pub step_feedforward: bool,
    /// After the network's steps, make the task rows exact where the box and the torque
    /// rows at their bounds allow ([`crate::control::network::polish`]): what the network leaves of the
    /// row error while the optimum moves fast (mm/s in a posture swing) a stiff surface
    /// turns into force (false: the paper's network alone).
    pub polish: bool,
    /// rad/s: the fastest the arm may move in the task's null space (the torque
    /// optimisation's self-motion; [`crate::control::network::bound_self_motion`]); 0: unbounded, the
    /// paper's and the default. A limit an operator may want near people; it once held
    /// back transients the step feed-forward now removes (the feed-forward of the last
    /// command instead of the new one, and no orientation feed-forward).
    pub max_self_motion_rate: f64,
    /// rad: the joint box aims this far inside each angle limit (eq. 17's α(θlim − θ) with
    /// θlim moved in), so the servos' deflection under the contact force, which the
    /// set-point does not see, does not carry a joint held at its limit past it (0: the
    /// paper's).
    pub limit_margin: f64,
    /// Weight of a push away from a joint's angle limit once the joint is within
    /// `limit_avoidance_band` of it, added to the objective's linear term c (eq. 12) and so
    /// acting in the task's null space only: c_i ± w·(depth into the band / band)², in c's
    /// units. The torque optimisation left alone drives the iiwa's joint 6 into its 2 rad
    /// limit after 15 s of the circle, where the six other joints could not hold the task:
    /// the tool left its path by up to 5.6 mm and a quarter of the ticks went unconverged
    /// (0: none, the paper's). Squared, the push begins with no slope: at the self-motion's
    /// gain 1/μ a push linear in the depth stopped a 0.9 rad/s posture swing in 0.1 s
    /// once past the band's edge, and on an arm under position servos that stop is a lag which
    /// pressed the tool 1.7 N into the surface (the iiwa circle under MuJoCo; 0.55 N
    /// squared).
    pub limit_avoidance_gain: f64,
    /// rad: how far from each angle limit the push begins.
    pub limit_avoidance_band: f64,
    /// Fraction of each contact-torque limit the torque-rate rows keep in reserve: they aim
    /// at (1 − margin)·τlim, so a press the limit forbids stops there instead of crossing
    /// it by a rounding and tripping the torque reflex, which stays at τlim (0: the paper's).
    pub torque_margin: f64,
    /// `commanded` (the servos' set-point when the plant reports it) or `measured`: the
    /// joint angles each tick's rows are linearised about.
    pub joint_reference: JointReference,
    /// `guarded` (fast to the set-point's surface margin, slow to the touch, contact
    /// detected) or `force-law` (the paper's: the force row from the first tick).
    pub touch_down: TouchDown,
    /// `learned` (the force row's stiffness estimated online) or `fixed` (`stiffness`).
    pub stiffness_mode: StiffnessMode,
    /// N/m: bounds of the learned stiffness.
    pub stiffness_min: f64,
    /// N/m.
    pub stiffness_max: f64,
    /// Forgetting factor of the stiffness estimate per informative tick, (0, 1].
    pub stiffness_forgetting: f64,
    /// m/s: guarded approach speed in free space, down to the margin.
    pub approach_speed: f64,
    /// m/s: approach speed inside the margin, and the search speed after a lost contact
    /// (up to 8× faster once a slowly rising force shows a soft surface).
    pub contact_speed: f64,
    /// N: pressing force that means contact (released below half of it); a press of less
    /// than twice it is touched at half the commanded force.
    pub contact_force: f64,
    /// m: deepest the tool looks for a surface past the margin or where it lost contact.
    pub max_search_depth: f64,
    /// s: low-pass time constant of the measured force (0: none).
    pub force_filter: f64,
    /// Free-space readings a tare averages.
    pub tare_samples: u32,
    /// N: a free-space reading beyond this refuses to press.
    pub max_free_force: f64,
    /// s: the tool holds still this long at the touch before pressing (the servo catches
    /// up; the touch-down secant sees the settled force).
    pub contact_dwell: f64,
    /// 1/s²: integral gain of the force loop in contact. The paper's law is proportional
    /// only, so a steady uncommanded drift along the normal d (m/s: position servos lagging
    /// a moving arm, a tilted surface, friction) leaves an error K·d/k; the integral removes
    /// it. At most k²/4, which keeps the loop free of overshoot (0: none, the paper's).
    pub force_integral_gain: f64,
    /// N·m/rad: the stiffness the robot's joint servos hold their set-point with (the joint
    /// impedance FRI's `JOINT_IMPEDANCE` mode is given, or the drives' own in position
    /// mode); 0: unknown. Known, it bounds how stiff a surface can push back at the TCP
    /// (a rigid table meets the servos' compliance, any tool spring only softens it), and
    /// the touch inside the margin goes as fast as that bound lets it halt within the
    /// commanded force ([`crate::control::contact::ContactState::set_arm_stiffness`]) instead of at
    /// `contact_speed`.
    pub servo_stiffness: f64,
    /// kg: the tool's mass beyond the force sensor (the load data a KUKA controller is
    /// given); 0: unknown. Known, the guarded approach changes its speed along the normal no
    /// faster than keeps the tool's inertia on the sensor under a tenth of `contact_force`
    /// (a speed step is otherwise read as a touch: a 50 g tool started at 5 cm/s in one
    /// 1 kHz tick reads 2.5 N).
    pub tool_mass: f64,
    /// N/m: the stiffness of the tool between the force sensor and its tip along the tool's
    /// axis (a compliant tool's datasheet; `inf`: mounted rigid); 0: unknown. Known with
    /// `servo_stiffness`, the touch inside the margin goes as fast as what meets the
    /// surface allows: the period's impact of the tip's mass (the arm's with a rigid tool)
    /// and the arm's run-on into the tool's spring after the halt, from the arm's inertia
    /// at the TCP (the URDF's link inertias and `joint_armature`), instead of at most
    /// 16 × `contact_speed` (8 × at 1 kHz)
    /// ([`crate::control::contact::ContactState::set_touch_dynamics`]).
    pub tool_stiffness: f64,
    /// kg·m² (kg for a sliding joint): every drive's rotor inertia reflected through its
    /// gear, added to the URDF's link inertias for the arm's inertia at the TCP; 0: the
    /// links' alone.
    pub joint_armature: f64,
    /// With the guarded touch-down: the path along the surface waits for the contact (its
    /// clock stands still while the tool approaches, dwells at the touch or searches for a
    /// lost surface), so the tool meets the surface where the path starts (or where it
    /// lost it) and never slides over a surface it does not press; false: the path runs
    /// from the set-point's start whatever the contact does.
    pub path_waits_for_contact: bool,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        ControllerSettings {
            variant: Variant::Rnn,
            alpha: 10.0,
            beta: 10.0,
            k: 8.0,
            k_orientation: 8.0,
            epsilon: 0.02,
            mu: 0.05,
            stiffness: 1000.0,
            max_normal_speed: 0.1,
            integrator: IntegratorKind::Extragradient,
            catch_up_iterations: 0,
            max_iterations: 20,
            cold_start_iterations: 2000,
            tolerance: 1e-8,
            dual_bound: 1e3,
            jmpi_gain: 1.0,
            period: 0.01,
            // A steady row error r leaves a tracking error r/k: 5 mm/s is at most 0.6 mm at
            // k = 8 and 10 mrad/s at most 1.3 mrad at k_o = 8, inside the paper's reported
            // 1 mm and 2 mrad. The box is kept by projection, so only rounding may remain.
            tracking_tolerance: 5e-3,
            tracking_tolerance_angular: 1e-2,
            constraint_tolerance: 1e-6,
            torque_rate_tolerance: 1e-2,
            retreat_speed: 0.05,
            retreat_distance: 0.005,
            release_force: 1.0,
            infeasible_fault_after: 10,
            step_feedforward: true,
            polish: true,
            max_self_motion_rate: 0.0,
            limit_margin: 1e-4,
            limit_avoidance_gain: 2.0,
            limit_avoidance_band: 0.6,
            torque_margin: 0.02,
            joint_reference: JointReference::Commanded,
            touch_down: TouchDown::Guarded,
            stiffness_mode: StiffnessMode::Learned,
            stiffness_min: 100.0,
            stiffness_max: 1e7,
            stiffness_forgetting: 0.95,
            approach_speed: 0.05,
            contact_speed: 4e-4,
            contact_force: 1.0,
            max_search_depth: 0.02,
            force_filter: 0.01,
            tare_samples: 20,
            max_free_force: 5.0,
            contact_dwell: 0.05,
            force_integral_gain: 16.0,
            servo_stiffness: 0.0,
            tool_mass: 0.0,
            tool_stiffness: 0.0,
            joint_armature: 0.0,
            path_waits_for_contact: true,
        }
    }
}

impl ControllerSettings {
    /// How the network runs within a tick: the integrator (Euler's step
    /// `r = period / (max_iterations · ε)`, at most 1 in validated settings), the budget and
    /// the stopping rule.
    pub fn solve(&self) -> SolveSettings {
        let integrator = match self.integrator {
            IntegratorKind::Extragradient => Integrator::Extragradient,
            IntegratorKind::Euler => {
                Integrator::Euler { rate: self.period / (f64::from(self.max_iterations) * self.epsilon) }
            }
        };
        SolveSettings {
            integrator,
            max_iterations: self.max_iterations,
            tolerance: self.tolerance,
            dual_bound: self.dual_bound,
        }
    }

    /// The residuals a `tracking` tick may have (m/s, rad/s, rad/s, N·m/s).
    pub fn tolerances(&self) -> Residuals {
        Residuals {
            linear: self.tracking_tolerance,
            angular: self.tracking_tolerance_angular,
            joint_rate: self.constraint_tolerance,
            torque_rate: self.torque_rate_tolerance,
        }
    }
}
