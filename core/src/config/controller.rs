//! `[controller]` of a robot config or a scenario: its rules and its reading. The settings
//! are described once, in [`crate::control::settings::ControllerSettings`] (each with its
//! unit and default); here they are checked (every refusal names the key, the value and the
//! rule) and read from a file. The controller takes only what passed.

use super::error::{invalid, ConfigError};
use crate::control::settings::{ControllerSettings, IntegratorKind};
use std::path::Path;

/// `Ok` where the rule holds, else the refusal of `controller.{field}`: its value and the
/// rule it breaks.
fn require(
    path: &Path,
    holds: bool,
    field: &str,
    value: impl std::fmt::Display,
    rule: impl Into<String>,
) -> Result<(), ConfigError> {
    if holds {
        Ok(())
    } else {
        Err(invalid(path, format!("controller.{field}"), value, rule))
    }
}

impl ControllerSettings {
    /// Checks every rule (written so NaN fails) and returns the settings the controller
    /// takes: the same, with `cold_start_iterations` raised to at least `max_iterations` and
    /// `catch_up_iterations` capped at 1000000. `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<ControllerSettings, ConfigError> {
        let positive = |field: &str, x: f64| {
            require(path, x.is_finite() && x > 0.0, field, x, "must be finite and greater than zero")
        };
        positive("alpha", self.alpha)?;
        positive("beta", self.beta)?;
        positive("k", self.k)?;
        positive("k_orientation", self.k_orientation)?;
        positive("epsilon", self.epsilon)?;
        positive("stiffness", self.stiffness)?;
        positive("max_normal_speed", self.max_normal_speed)?;
        positive("tolerance", self.tolerance)?;
        positive("dual_bound", self.dual_bound)?;
        positive("period", self.period)?;
        positive("tracking_tolerance", self.tracking_tolerance)?;
        positive("tracking_tolerance_angular", self.tracking_tolerance_angular)?;
        positive("constraint_tolerance", self.constraint_tolerance)?;
        positive("torque_rate_tolerance", self.torque_rate_tolerance)?;
        positive("retreat_speed", self.retreat_speed)?;
        positive("retreat_distance", self.retreat_distance)?;
        positive("release_force", self.release_force)?;
        positive("stiffness_min", self.stiffness_min)?;
        positive("approach_speed", self.approach_speed)?;
        positive("contact_speed", self.contact_speed)?;
        positive("contact_force", self.contact_force)?;
        positive("max_search_depth", self.max_search_depth)?;
        positive("max_free_force", self.max_free_force)?;
        require(
            path,
            self.force_integral_gain.is_finite()
                && self.force_integral_gain >= 0.0
                && self.force_integral_gain <= 0.25 * self.k * self.k,
            "force_integral_gain",
            self.force_integral_gain,
            format!("must lie in [0, k²/4 = {}] 1/s² (more overshoots the force)", 0.25 * self.k * self.k),
        )?;
        require(
            path,
            self.torque_margin.is_finite() && (0.0..0.5).contains(&self.torque_margin),
            "torque_margin",
            self.torque_margin,
            "must lie in [0, 0.5)",
        )?;
        require(
            path,
            self.limit_margin.is_finite() && (0.0..=0.1).contains(&self.limit_margin),
            "limit_margin",
            self.limit_margin,
            "must lie in [0, 0.1] rad",
        )?;
        require(
            path,
            self.limit_avoidance_gain.is_finite() && self.limit_avoidance_gain >= 0.0,
            "limit_avoidance_gain",
            self.limit_avoidance_gain,
            "must be finite and ≥ 0 (0: none)",
        )?;
        require(
            path,
            self.limit_avoidance_band.is_finite()
                && self.limit_avoidance_band > 0.0
                && self.limit_avoidance_band <= 1.0,
            "limit_avoidance_band",
            self.limit_avoidance_band,
            "must lie in (0, 1] rad",
        )?;
        require(
            path,
            self.max_self_motion_rate.is_finite() && self.max_self_motion_rate >= 0.0,
            "max_self_motion_rate",
            self.max_self_motion_rate,
            "must be finite and ≥ 0 (0: unbounded)",
        )?;
        require(
            path,
            self.stiffness_max.is_finite() && self.stiffness_max >= self.stiffness_min,
            "stiffness_max",
            self.stiffness_max,
            "must be finite and ≥ stiffness_min",
        )?;
        require(
            path,
            self.stiffness >= self.stiffness_min && self.stiffness <= self.stiffness_max,
            "stiffness",
            self.stiffness,
            "must lie within stiffness_min..stiffness_max (it is the learned stiffness's prior)",
        )?;
        require(
            path,
            self.stiffness_forgetting > 0.0 && self.stiffness_forgetting <= 1.0,
            "stiffness_forgetting",
            self.stiffness_forgetting,
            "must lie in (0, 1]",
        )?;
        // A far hold point is approached along a line at this speed: a set-point may ask
        // no more (`Setpoint::validate`).
        require(
            path,
            self.approach_speed <= crate::control::setpoint::MAX_TCP_SPEED,
            "approach_speed",
            self.approach_speed,
            "must be at most MAX_TCP_SPEED (1 m/s), the fastest a set-point may ask",
        )?;
        require(
            path,
            self.contact_speed <= self.approach_speed,
            "contact_speed",
            self.contact_speed,
            "must be at most approach_speed",
        )?;
        require(
            path,
            self.servo_stiffness.is_finite() && self.servo_stiffness >= 0.0,
            "servo_stiffness",
            self.servo_stiffness,
            "must be finite and ≥ 0 N·m/rad (0: unknown)",
        )?;
        require(
            path,
            self.tool_mass.is_finite() && self.tool_mass >= 0.0,
            "tool_mass",
            self.tool_mass,
            "must be finite and ≥ 0 kg (0: unknown)",
        )?;
        require(
            path,
            self.tool_stiffness >= 0.0,
            "tool_stiffness",
            self.tool_stiffness,
            "must be ≥ 0 N/m (0: unknown, inf: rigid)",
        )?;
        require(
            path,
            self.joint_armature.is_finite() && self.joint_armature >= 0.0,
            "joint_armature",
            self.joint_armature,
            "must be finite and ≥ 0 kg·m² (0: the links' inertia alone)",
        )?;
        require(
            path,
            self.contact_dwell.is_finite() && (0.0..=1.0).contains(&self.contact_dwell),
            "contact_dwell",
            self.contact_dwell,
            "must lie in [0, 1] s",
        )?;
        require(
            path,
            self.force_filter.is_finite() && self.force_filter >= 0.0,
            "force_filter",
            self.force_filter,
            "must be finite and ≥ 0",
        )?;
        require(path, self.tare_samples != 0, "tare_samples", 0, "must be at least 1")?;
        require(path, self.infeasible_fault_after != 0, "infeasible_fault_after", 0, "must be at least 1")?;
        require(path, self.mu.is_finite() && self.mu >= 0.0, "mu", self.mu, "must be finite and ≥ 0")?;
        require(
            path,
            self.jmpi_gain.is_finite() && self.jmpi_gain >= 0.0,
            "jmpi_gain",
            self.jmpi_gain,
            "must be finite and ≥ 0",
        )?;
        require(path, self.period <= 1.0, "period", self.period, "must be at most 1 s")?;
        require(
            path,
            (1..=1_000_000).contains(&self.max_iterations),
            "max_iterations",
            self.max_iterations,
            "must be between 1 and 1000000",
        )?;
        require(
            path,
            self.cold_start_iterations <= 1_000_000,
            "cold_start_iterations",
            self.cold_start_iterations,
            "must be at most 1000000",
        )?;
        if self.integrator == IntegratorKind::Euler {
            let rate = self.period / (self.max_iterations as f64 * self.epsilon);
            if rate > 1.0 {
                return Err(invalid(
                    path,
                    "controller.epsilon",
                    self.epsilon,
                    format!("Euler steps of r = period/(max_iterations·ε) = {rate:.3} > 1 overshoot the network; raise ε or max_iterations"),
                ));
            }
        }
        Ok(ControllerSettings {
            cold_start_iterations: self.cold_start_iterations.max(self.max_iterations),
            catch_up_iterations: self.catch_up_iterations.min(1_000_000),
            ..*self
        })
    }
}

impl ControllerSettings {
    /// Reads and checks the `[controller]` section of a config file (defaults when absent).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::from_file(&crate::config::file::ConfigFile::read(path)?)
    }

    /// Reads and checks the `[controller]` section of a file already read (defaults when
    /// absent).
    pub fn from_file(file: &crate::config::file::ConfigFile) -> Result<Self, ConfigError> {
        let written: Self = file.section("controller")?.unwrap_or_default();
        written.validate(&file.path)
    }
}
