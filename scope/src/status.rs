//! The daemon's status as one JSON object: what `tactus status --json` prints, what the
//! Python client's `Status` mirrors key by key, and what `tactus-bridge` answers a remote
//! status query with.

use tactus_core::wire::messages::{Fault, Mode, Phase, RobotLinkStatus, TaskKind, Telemetry, TickStatus};

/// ns → µs.
fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

/// `status --json` object.
pub fn status_json(t: &Telemetry) -> serde_json::Value {
    let mode = Mode::from_code(t.mode).map_or("unknown", |m| m.name());
    let fault = Fault::from_code(t.fault).and_then(Fault::label);
    serde_json::json!({
        "mode": mode,
        "fault": fault,
        "seq": t.seq,
        "state_seq": t.state_seq,
        "time_s": t.time,
        "pos_err_m": t.pos_err_m,
        "force_n": t.force_n,
        "force_err_n": t.force_err_n,
        "ori_err_rad": t.ori_err_rad,
        "tau_norm": t.tau_norm,
        "tcp": t.tcp,
        "target": { "position": t.target_pos, "force_n": t.target_force_n, "normal": t.normal },
        "true_force_n": t.true_force_n,
        "solver": {
            "status": TickStatus::name_of(t.solver_status),
            "iterations": t.iterations,
            "residual": t.residual,
            "residuals": {
                "linear_m_s": t.residual_linear,
                "angular_rad_s": t.residual_angular,
                "joint_rate_rad_s": t.violation_joint_rate,
                "torque_rate_nm_s": t.violation_torque_rate,
            },
        },
        "ticks": {
            "controlled": t.controlled_ticks,
            "tracking": t.tracking_ticks,
            "unconverged": t.unconverged_ticks,
            "infeasible": t.infeasible_ticks,
            "saturated": t.saturated_ticks,
            "tracking_share": share(t.tracking_ticks, t.controlled_ticks),
            "unconverged_share": share(t.unconverged_ticks, t.controlled_ticks),
            "infeasible_share": share(t.infeasible_ticks, t.controlled_ticks),
            "saturated_share": share(t.saturated_ticks, t.controlled_ticks),
        },
        "reflexes": t.reflexes,
        "phase": Phase::from_code(t.phase as u32).map_or("free", Phase::name),
        "stiffness_n_m": t.stiffness_n_m,
        "tare": { "bias_n": t.tare_bias, "done": t.tares, "refused": t.tares_refused },
        "contact_losses": t.contact_losses,
        "rtt_us": { "p50": us(t.rtt_p50_ns), "p99": us(t.rtt_p99_ns), "max": us(t.rtt_max_ns) },
        "misses": t.late + t.missing,
        "late": t.late,
        "missing": t.missing,
        "host_stalls": t.host_stalls,
        "rt_wake_stalls": t.rt_wake_stalls,
        "skipped_states": t.skipped_states,
        "unconverged_ticks": t.unconverged_ticks,
        "compute_us": {
            "last": us(t.compute_last_ns),
            "p50": us(t.compute_p50_ns),
            "p99": us(t.compute_p99_ns),
            "max": us(t.compute_max_ns)
        },
        "wake_us": { "p50": us(t.wake_p50_ns), "p99": us(t.wake_p99_ns), "max": us(t.wake_max_ns) },
        "rt_allocations": t.rt_allocations,
        "rt_waits": t.rt_waits,
        "rt_voluntary_switches": t.rt_voluntary_switches,
        "plant_restarts": t.plant_restarts,
        "plant_reconnects": t.plant_reconnects,
        "guard_interventions": t.guard_interventions,
        "config_generation": t.config_generation,
        "reloads_rejected": t.reloads_rejected,
        "rt_reconnect_allocations": t.rt_reconnect_allocations,
        "refused_states": t.refused_states,
        "non_finite_ticks": t.non_finite_ticks,
        "trace_dropped": t.trace_dropped,
        "trace_published": t.trace_published,
        "rt_rehearsals": t.rt_rehearsals,
        "robot": t.robot_name(),
        "task": TaskKind::from_code(t.task_space).map_or("unknown", TaskKind::name),
        "reach_m": t.reach_m,
        "approach": { "active": t.approach_remaining_m > 0.0, "remaining_m": t.approach_remaining_m },
        "fault_injection": t.fault_injection != 0,
        "accepted": t.accepted,
        "rejected": t.rejected,
        "generation": t.generation,
        "q": &t.q[..t.dof as usize],
        "omega": &t.omega[..t.dof as usize],
        "link": link_json(&t.link),
    })
}

/// The plant driver's link to a robot: `kind` "simulator" with nulls for a simulator, else
/// the session and quality as the robot reports them and the datagrams dropped, by reason.
pub fn link_json(l: &RobotLinkStatus) -> serde_json::Value {
    let Some((kind, session, quality)) = l.names() else {
        return serde_json::json!({ "kind": "simulator", "session": null, "quality": null });
    };
    serde_json::json!({
        "kind": kind,
        "session": session,
        "quality": quality,
        "sessions": l.sessions,
        "dropped": l.dropped(),
        "foreign": l.foreign,
        "malformed": l.malformed,
        "stale": l.stale,
        "period_mismatches": l.period_mismatches,
        "force_missing": l.force_missing,
    })
}

/// `part` of `whole` as a fraction; `None` (null) before any.
pub fn share(part: u64, whole: u64) -> Option<f64> {
    (whole > 0).then(|| part as f64 / whole as f64)
}
