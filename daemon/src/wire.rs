//! The edge: what `tactus-rt` hands over ([`RtStatus`]) becomes the wire [`Telemetry`]
//! here and nowhere else.

use crate::rt::RtStatus;
use tactus_core::robot::TaskSpace;
use tactus_core::wire::messages::{TaskKind, Telemetry, SCHEMA_VERSION};

/// The supervisor's own counters that go on the wire.
#[derive(Debug, Default, Clone, Copy)]
pub struct SupervisorCounters {
    /// Requests accepted.
    pub accepted: u64,
    /// Requests rejected.
    pub rejected: u64,
    /// Reloads rejected.
    pub reloads_rejected: u64,
    /// tactus-rt's voluntary switches in its loops and the waits it began, read together
    /// by the supervisor ([`crate::rt::RtLive::read`]).
    pub rt_voluntary_switches: u64,
    /// See `rt_voluntary_switches`.
    pub rt_waits: u64,
    /// A `[faults]` plan is in force.
    pub fault_injection: bool,
    /// Per-tick records published on the trace service.
    pub trace_published: u64,
}

/// The telemetry of `status` with the supervisor's `counters`, for `dof` joints.
pub fn telemetry(status: &RtStatus, counters: &SupervisorCounters, dof: usize, task: TaskSpace) -> Telemetry {
    let (t, rt, plant) = (&status.task, &status.rt, &status.task.plant);
    Telemetry {
        schema: SCHEMA_VERSION,
        mode: t.mode.code(),
        fault: t.fault.code(),
        solver_status: t.tick_status.code(),
        iterations: t.solve.map_or(0, |r| r.iterations),
        dof: dof as u32,
        seq: t.commands,
        state_seq: t.state_seq,
        time: t.time,
        pos_err_m: t.pos_err_m,
        force_n: t.force_n,
        force_err_n: t.force_err_n,
        ori_err_rad: t.ori_err_rad,
        tau_norm: t.tau_norm,
        residual: t.solve.map_or(0.0, |r| r.residual),
        tcp: t.arm.tcp.into(),
        target_pos: t.target_pos,
        target_force_n: t.target_force_n,
        normal: t.arm.normal.into(),
        q: plant.q,
        omega: t.omega,
        rtt_p50_ns: plant.rtt_p50_ns,
        rtt_p99_ns: plant.rtt_p99_ns,
        rtt_max_ns: plant.rtt_max_ns,
        late: plant.late,
        missing: plant.missing,
        host_stalls: plant.host_stalls,
        rt_wake_stalls: t.wake_stalls + rt.compute_stalls,
        skipped_states: t.skipped_states,
        controlled_ticks: t.controlled_ticks,
        tracking_ticks: t.tracking_ticks,
        unconverged_ticks: t.unconverged_ticks,
        infeasible_ticks: t.infeasible_ticks,
        saturated_ticks: t.saturated_ticks,
        reflexes: t.reflexes,
        residual_linear: t.residuals.linear,
        residual_angular: t.residuals.angular,
        violation_joint_rate: t.residuals.joint_rate,
        violation_torque_rate: t.residuals.torque_rate,
        true_force_n: t.true_force_n,
        phase: t.arm.phase.code() as u64,
        stiffness_n_m: t.stiffness,
        tare_bias: t.tare_bias,
        tares: t.tares,
        tares_refused: t.tares_refused,
        contact_losses: t.contact_losses,
        compute_last_ns: rt.compute_ns[0],
        compute_p50_ns: rt.compute_ns[1],
        compute_p99_ns: rt.compute_ns[2],
        compute_max_ns: rt.compute_ns[3],
        wake_p50_ns: rt.wake_ns[0],
        wake_p99_ns: rt.wake_ns[1],
        wake_max_ns: rt.wake_ns[2],
        accepted: counters.accepted,
        rejected: counters.rejected,
        rt_allocations: rt.allocations,
        rt_refused: t.refused,
        generation: t.generation,
        rt_waits: counters.rt_waits,
        rt_voluntary_switches: counters.rt_voluntary_switches,
        plant_restarts: t.plant_restarts,
        plant_reconnects: rt.plant_reconnects,
        rt_reconnect_allocations: rt.reconnect_allocations,
        guard_interventions: t.guard_interventions,
        config_generation: t.config_generation,
        reloads_rejected: counters.reloads_rejected,
        refused_states: t.refused_states,
        non_finite_ticks: t.non_finite_ticks,
        trace_dropped: rt.trace_dropped,
        trace_published: counters.trace_published,
        rt_rehearsals: rt.rehearsals,
        plant_flags: plant.flags,
        fault_injection: u32::from(counters.fault_injection),
        task_space: TaskKind::from(task).code(),
        reserved: 0,
        approach_remaining_m: t.approach_remaining_m,
        reach_m: t.arm.workspace.reach,
        robot: t.arm.workspace.robot_bytes(),
        link: plant.link,
    }
}
