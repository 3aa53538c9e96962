//! The projection recurrent neural network (paper eq. 23, signs corrected as in
//! controller.md section 6) and the per-tick quadratic program it solves.
//!
//! Each tick poses
//!
//! ```text
//! min  cᵀω + ½μ‖ω‖² + ½‖J̃ω − v‖²
//! s.t. J̃ω = v                      (task rows, multiplier λ1)
//!      −Ĥω ≤ h_lower,  Ĥω ≤ h_upper  (torque-rate rows, multipliers λ_lower, λ_upper ≥ 0)
//!      ω_min ≤ ω ≤ ω_max            (joint angle and rate box Ω)
//! ```
//!
//! and the network `ε ξ̇ = −ξ + P(ξ − F(ξ))`, `ξ = (ω, λ1, λ2)`, has exactly its KKT
//! points as equilibria. The torque-rate rows are stored normalised (each row of `Ĥ` is
//! `H`'s row divided by its length): the constraint set is the same, the multipliers are
//! rescaled, and the network's step can be a hundred times larger than with raw rows.
//!
//! Everything here is fixed-size; [`solve`] is real-time safe (no allocation, no panic).

use crate::robot::kinematics::{JointMatrix, JointVector};
use crate::robot::model::MAX_JOINTS;
use nalgebra::{SMatrix, SVector};

/// Largest number of task (equality) rows: 3 position + 3 orientation.
pub const MAX_TASK_ROWS: usize = 6;
/// Task Jacobian `J̃`, rows padded with zeros to [`MAX_TASK_ROWS`].
pub type TaskMatrix = SMatrix<f64, MAX_TASK_ROWS, { crate::robot::model::MAX_JOINTS }>;
/// Task-space vector (m/s for position rows, rad/s for orientation rows).
pub type TaskVector = SVector<f64, MAX_TASK_ROWS>;

/// One tick's QP (see the module doc). Entries for padded joints and rows are zero, and
/// padded joints have the box `[0, 0]`, so they never move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickProblem {
    /// `J̃`: task Jacobian, rows = task rows, columns = joints.
    pub task_jacobian: TaskMatrix,
    /// `v`: commanded task rate.
    pub task_rate: TaskVector,
    /// `c`: linear cost (the torque-descent direction `Hᵀ J_pᵀ Fd`, or 0).
    pub cost: JointVector,
    /// `μ`: weight of `½‖ω‖²`.
    pub mu: f64,
    /// `ω_min`, rad/s.
    pub omega_min: JointVector,
    /// `ω_max`, rad/s.
    pub omega_max: JointVector,
    /// `Ĥ`: torque-rate rows, each normalised to unit length (or zero).
    pub torque_rows: JointMatrix,
    /// Right-hand side of `−Ĥω ≤ h_lower`.
    pub torque_lower: JointVector,
    /// Right-hand side of `Ĥω ≤ h_upper`.
    pub torque_upper: JointVector,
    /// Length of each raw torque-rate row `H_i` (N·m per rad), which turns a violation of a
    /// normalised row back into N·m/s.
    pub torque_row_norm: JointVector,
    /// How many of the task rows are position rows (m/s); the rest are orientation (rad/s).
    pub position_rows: usize,
    /// Number of real joints `n`; columns beyond it are padding.
    pub joints: usize,
    /// Number of real task rows; rows beyond it are padding.
    pub task_rows: usize,
    /// True when the box came out empty (θ beyond a limit by more than the rate allows);
    /// `omega_min = omega_max` then holds the rule's answer.
    pub box_empty: bool,
}

impl TickProblem {
    /// A problem with every entry zero.
    pub fn zeros() -> Self {
        TickProblem {
            task_jacobian: TaskMatrix::zeros(),
            task_rate: TaskVector::zeros(),
            cost: JointVector::zeros(),
            mu: 0.0,
            omega_min: JointVector::zeros(),
            omega_max: JointVector::zeros(),
            torque_rows: JointMatrix::zeros(),
            torque_lower: JointVector::zeros(),
            torque_upper: JointVector::zeros(),
            torque_row_norm: JointVector::zeros(),
            position_rows: 0,
            joints: 0,
            task_rows: 0,
            box_empty: false,
        }
    }

    /// Moves the torque-rate bounds by a torque rate `rate` (N·m/s per joint) that the rows
    /// do not carry (a feed-forward: `H·ω + rate` must stay within the limits' rates), in
    /// each row's normalised scale. Real-time safe.
    pub fn offset_torque_rate(&mut self, rate: &JointVector) {
        for i in 0..self.joints {
            let scale = 1.0 / self.torque_row_norm[i];
            self.torque_upper[i] -= rate[i] * scale;
            self.torque_lower[i] += rate[i] * scale;
        }
    }

    /// The QP objective `cᵀω + ½μ‖ω‖² + ½‖J̃ω − v‖²` at `omega`.
    pub fn objective(&self, omega: &JointVector) -> f64 {
        let r = self.task_jacobian * omega - self.task_rate;
        self.cost.dot(omega) + 0.5 * self.mu * omega.norm_squared() + 0.5 * r.norm_squared()
    }

    /// Largest violation of any constraint at `omega` (0 when feasible).
    pub fn max_violation(&self, omega: &JointVector) -> f64 {
        let eq = (self.task_jacobian * omega - self.task_rate).amax();
        eq.max(self.inequality_violation(omega))
    }

    /// Largest violation of the box or a (normalised) torque-rate row at `omega` (0 when
    /// they hold).
    pub fn inequality_violation(&self, omega: &JointVector) -> f64 {
        let hw = self.torque_rows * omega;
        let mut worst: f64 = 0.0;
        for i in 0..omega.len() {
            worst = worst
                .max(-hw[i] - self.torque_lower[i])
                .max(hw[i] - self.torque_upper[i])
                .max(self.omega_min[i] - omega[i])
                .max(omega[i] - self.omega_max[i]);
        }
        worst.max(0.0)
    }
}

/// How far a command is from what the tick asked, in physical units: what "good enough"
/// means to an operator, where the natural (KKT) residual mixes in multipliers and the
/// optimality of the torque objective.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Residuals {
    /// Worst position-row error `|J̃ω − v|`, m/s.
    pub linear: f64,
    /// Worst orientation-row error, rad/s (0 without orientation rows).
    pub angular: f64,
    /// Worst joint-rate box violation, rad/s.
    pub joint_rate: f64,
    /// Worst torque-rate row violation, N·m/s.
    pub torque_rate: f64,
}

impl Residuals {
    /// Every figure at most its tolerance (NaN is never within).
    pub fn within(&self, tol: &Residuals) -> bool {
        self.linear <= tol.linear
            && self.angular <= tol.angular
            && self.joint_rate <= tol.joint_rate
            && self.torque_rate <= tol.torque_rate
    }
}

impl TickProblem {
    /// The [`Residuals`] of `omega` for this problem.
    pub fn residuals(&self, omega: &JointVector) -> Residuals {
        let r = self.task_jacobian * omega - self.task_rate;
        let mut out = Residuals::default();
        for i in 0..self.task_rows {
            if i < self.position_rows {
                out.linear = out.linear.max(r[i].abs());
            } else {
                out.angular = out.angular.max(r[i].abs());
            }
        }
        let hw = self.torque_rows * omega;
        for i in 0..self.joints {
            out.joint_rate = out.joint_rate.max(self.omega_min[i] - omega[i]).max(omega[i] - self.omega_max[i]);
            let row = (-hw[i] - self.torque_lower[i]).max(hw[i] - self.torque_upper[i]);
            out.torque_rate = out.torque_rate.max(row * self.torque_row_norm[i]);
        }
        if !omega.iter().all(|x| x.is_finite()) {
            out.linear = f64::NAN;
        }
        out
    }
}

/// The network's state `ξ`, kept across ticks for warm starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetworkState {
    /// `ω`, the joint-velocity command, rad/s.
    pub omega: JointVector,
    /// `λ1`, multipliers of the task rows.
    pub lambda_task: TaskVector,
    /// Multipliers of `−Ĥω ≤ h_lower`.
    pub lambda_lower: JointVector,
    /// Multipliers of `Ĥω ≤ h_upper`.
    pub lambda_upper: JointVector,
    /// Current step length of the adaptive extragradient integrator (network time / ε).
    pub step: f64,
}

impl Default for NetworkState {
    fn default() -> Self {
        Self::new()
    }
}

impl NetworkState {
    /// Zero state with the initial step length.
    pub fn new() -> Self {
        NetworkState {
            omega: JointVector::zeros(),
            lambda_task: TaskVector::zeros(),
            lambda_lower: JointVector::zeros(),
            lambda_upper: JointVector::zeros(),
            step: 0.5,
        }
    }
}

/// How the network's ODE is integrated within a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integrator {
    /// The paper's reading: explicit Euler `ξ ← ξ + r(P(ξ − F(ξ)) − ξ)` with fixed `r = h/ε`.
    Euler {
        /// `r = h/ε`, in (0, 1].
        rate: f64,
    },
    /// Extragradient steps `ξ̄ = P(ξ − ρF(ξ))`, `ξ ← P(ξ − ρF(ξ̄))`, with `ρ` adapted so
    /// that `ρ‖F(ξ̄) − F(ξ)‖ ≤ 0.9‖ξ̄ − ξ‖` (Lipschitz-safe, converges with active torque rows).
    Extragradient,
}

/// Budget and stopping rule of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveSettings {
    /// Integrator.
    pub integrator: Integrator,
    /// Most steps per solve.
    pub max_iterations: u32,
    /// Converged when the natural residual `‖ξ − P(ξ − F(ξ))‖∞` is at most this.
    pub tolerance: f64,
    /// Every multiplier is kept within `±dual_bound` (`[0, dual_bound]` for λ2), so an
    /// infeasible problem cannot drive them to infinity.
    pub dual_bound: f64,
}

/// Numerical outcome of a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveStatus {
    /// The natural residual met the tolerance.
    Converged,
    /// The step budget ran out first; the command is the last iterate (inside the box).
    IterationLimit,
    /// No command meets every inequality (a torque-rate multiplier reached its bound, or
    /// the box was empty); the command is the network's bounded compromise, inside the box.
    Infeasible,
    /// Every inequality holds but the task rows cannot be met inside the box (a task
    /// multiplier reached its bound: the task asks for more speed than the joints have);
    /// the command is the closest inside every constraint.
    Saturated,
    /// The input held NaN or infinity; the command is zero.
    NonFinite,
}

impl SolveStatus {
    /// Kebab-case name for logs, telemetry and JSON.
    pub fn name(self) -> &'static str {
        match self {
            SolveStatus::Converged => "converged",
            SolveStatus::IterationLimit => "iteration-limit",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::Saturated => "saturated",
            SolveStatus::NonFinite => "non-finite",
        }
    }
}

/// Result of one solve: status, natural residual and steps taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Outcome.
    pub status: SolveStatus,
    /// Natural (KKT) residual at the returned state.
    pub residual: f64,
    /// Steps taken.
    pub iterations: u32,
}

/// Offsets of `ξ = (ω, λ1, λ_lower, λ_upper)` in the solver's flat layout.
const AT_TASK: usize = MAX_JOINTS;
const AT_LOWER: usize = AT_TASK + MAX_TASK_ROWS;
const AT_UPPER: usize = AT_LOWER + MAX_JOINTS;
/// Length of the flat `ξ`, padded to a multiple of four (the padding is fixed at zero).
const XI_LEN: usize = (AT_UPPER + MAX_JOINTS).div_ceil(4) * 4;
/// Rows of the stacked product with `ω`: `μI + J̃ᵀJ̃` (n), `J̃` (task rows, padded to n),
/// `Ĥ` (n).
const OMEGA_ROWS: usize = 3 * MAX_JOINTS;
const _: () = assert!(MAX_TASK_ROWS <= MAX_JOINTS);

/// `ξ` as one flat array, so that every step (products, projection, distances) is a loop
/// over fixed-length arrays the compiler keeps in vector registers. The tick spent a quarter
/// of its time in nalgebra's general product and in copying [`NetworkState`]s before
/// (`perf record` on `cargo bench -p tactus-core --bench controller`).
type Xi = [f64; XI_LEN];

fn flatten(x: &NetworkState) -> Xi {
    let mut out = [0.0; XI_LEN];
    out[..AT_TASK].copy_from_slice(x.omega.as_slice());
    out[AT_TASK..AT_LOWER].copy_from_slice(x.lambda_task.as_slice());
    out[AT_LOWER..AT_UPPER].copy_from_slice(x.lambda_lower.as_slice());
    out[AT_UPPER..AT_UPPER + MAX_JOINTS].copy_from_slice(x.lambda_upper.as_slice());
    out
}

fn unflatten(x: &Xi, step: f64) -> NetworkState {
    NetworkState {
        omega: JointVector::from_column_slice(&x[..AT_TASK]),
        lambda_task: TaskVector::from_column_slice(&x[AT_TASK..AT_LOWER]),
        lambda_lower: JointVector::from_column_slice(&x[AT_LOWER..AT_UPPER]),
        lambda_upper: JointVector::from_column_slice(&x[AT_UPPER..AT_UPPER + MAX_JOINTS]),
        step,
    }
}

/// `F(ξ) = Mξ + q` (paper eq. 25 with the corrected signs of controller.md section 6) and
/// the projection onto `Ω̄`, with the problem's constant parts laid out for the products.
struct Operator {
    /// Column `j` of the stacked `[μI + J̃ᵀJ̃; J̃ (padded); Ĥ]`, which multiplies `ω_j`.
    omega_columns: [[f64; OMEGA_ROWS]; MAX_JOINTS],
    /// Column `k` of `−J̃ᵀ` (row `k` of `J̃`, negated), which multiplies `λ1_k`.
    task_columns: [[f64; MAX_JOINTS]; MAX_TASK_ROWS],
    /// Column `i` of `Ĥᵀ` (row `i` of `Ĥ`), which multiplies `λ_upper,i − λ_lower,i`.
    torque_columns: [[f64; MAX_JOINTS]; MAX_JOINTS],
    /// `q = (c − J̃ᵀv, −v, h_lower, h_upper)`.
    constant: Xi,
    /// `Ω̄`: `[ω_min, ω_max]`, `[−bound, bound]` for λ1, `[0, bound]` for λ2; padding `[0, 0]`.
    lower: Xi,
    upper: Xi,
}

impl Operator {
    fn new(p: &TickProblem, bound: f64) -> Self {
        // Column-major arrays: `jacobian[j][r]` is J̃(r, j), `torque[j][i]` is Ĥ(i, j).
        let jacobian: &[[f64; MAX_TASK_ROWS]; MAX_JOINTS] = &p.task_jacobian.data.0;
        let torque: &[[f64; MAX_JOINTS]; MAX_JOINTS] = &p.torque_rows.data.0;
        let mut lin = [0.0; MAX_JOINTS];
        let mut omega_columns = [[0.0; OMEGA_ROWS]; MAX_JOINTS];
        let mut task_columns = [[0.0; MAX_JOINTS]; MAX_TASK_ROWS];
        let mut torque_columns = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for j in 0..MAX_JOINTS {
            let cj = &jacobian[j];
            // μI + J̃ᵀJ̃, entry (i, j) = column i of J̃ · column j of J̃.
            for i in 0..MAX_JOINTS {
                let ci = &jacobian[i];
                let mut dot = 0.0;
                for r in 0..MAX_TASK_ROWS {
                    dot += ci[r] * cj[r];
                }
                omega_columns[j][i] = dot + if i == j { p.mu } else { 0.0 };
                omega_columns[j][2 * MAX_JOINTS + i] = torque[j][i];
                torque_columns[i][j] = torque[j][i];
            }
            let mut dot = 0.0;
            for r in 0..MAX_TASK_ROWS {
                omega_columns[j][MAX_JOINTS + r] = cj[r];
                task_columns[r][j] = -cj[r];
                dot += cj[r] * p.task_rate[r];
            }
            lin[j] = p.cost[j] - dot;
        }
        let mut constant = [0.0; XI_LEN];
        let (mut lower, mut upper) = ([0.0; XI_LEN], [0.0; XI_LEN]);
        for i in 0..MAX_JOINTS {
            constant[i] = lin[i];
            constant[AT_LOWER + i] = p.torque_lower[i];
            constant[AT_UPPER + i] = p.torque_upper[i];
            lower[i] = p.omega_min[i];
            upper[i] = p.omega_max[i];
            upper[AT_LOWER + i] = bound;
            upper[AT_UPPER + i] = bound;
        }
        for r in 0..MAX_TASK_ROWS {
            constant[AT_TASK + r] = -p.task_rate[r];
            lower[AT_TASK + r] = -bound;
            upper[AT_TASK + r] = bound;
        }
        Operator { omega_columns, task_columns, torque_columns, constant, lower, upper }
    }

    /// `F(x)` into `out`.
    #[inline(always)]
    fn eval<const FUSED: bool>(&self, x: &Xi, out: &mut Xi) {
        const N: usize = MAX_JOINTS;
        // Blocks of four rows, each summed over the columns in a register: written as one
        // sweep over the rows per column, the fused build kept the sums in memory.
        let mut stacked = [0.0; OMEGA_ROWS];
        for block in (0..OMEGA_ROWS).step_by(4) {
            let mut sum = [0.0; 4];
            for (column, &w) in self.omega_columns.iter().zip(&x[..AT_TASK]) {
                for k in 0..4 {
                    sum[k] = multiply_add::<FUSED>(column[block + k], w, sum[k]);
                }
            }
            stacked[block..block + 4].copy_from_slice(&sum);
        }
        let mut gradient = [0.0; N];
        for block in (0..N).step_by(4) {
            let mut sum = [0.0; 4];
            for (column, &l) in self.task_columns.iter().zip(&x[AT_TASK..AT_LOWER]) {
                for k in 0..4 {
                    sum[k] = multiply_add::<FUSED>(column[block + k], l, sum[k]);
                }
            }
            for (j, column) in self.torque_columns.iter().enumerate() {
                let d = x[AT_UPPER + j] - x[AT_LOWER + j];
                for k in 0..4 {
                    sum[k] = multiply_add::<FUSED>(column[block + k], d, sum[k]);
                }
            }
            gradient[block..block + 4].copy_from_slice(&sum);
        }
        let q = &self.constant;
        for i in 0..N {
            out[i] = q[i] + stacked[i] + gradient[i];
            let hw = stacked[2 * N + i];
            out[AT_LOWER + i] = q[AT_LOWER + i] + hw;
            out[AT_UPPER + i] = q[AT_UPPER + i] - hw;
        }
        for r in 0..MAX_TASK_ROWS {
            out[AT_TASK + r] = q[AT_TASK + r] + stacked[N + r];
        }
        for v in out.iter_mut().skip(AT_UPPER + N) {
            *v = 0.0;
        }
    }

    /// `P(x − s·f)` into `out`. The box clamps a NaN rate to `ω_min` (a finite command);
    /// a NaN multiplier stays NaN. Written as selects, which the compiler vectorises
    /// (`f64::clamp`'s check of its bounds kept it to one element at a time).
    #[inline(always)]
    fn project_step(&self, x: &Xi, f: &Xi, s: f64, out: &mut Xi) {
        for i in 0..AT_TASK {
            let v = x[i] - s * f[i];
            let v = if v >= self.lower[i] { v } else { self.lower[i] };
            out[i] = if v > self.upper[i] { self.upper[i] } else { v };
        }
        for i in AT_TASK..XI_LEN {
            let v = x[i] - s * f[i];
            let v = if v < self.lower[i] { self.lower[i] } else { v };
            out[i] = if v > self.upper[i] { self.upper[i] } else { v };
        }
    }
}

impl Operator {
    /// The natural residual `‖x − P(x − f)‖∞` for `f = F(x)`.
    #[inline(always)]
    fn natural_residual(&self, x: &Xi, f: &Xi) -> f64 {
        let mut projected = [0.0; XI_LEN];
        self.project_step(x, f, 1.0, &mut projected);
        // Four lanes: one running maximum would be a chain of 32 dependent steps.
        let mut worst = [0.0f64; 4];
        for (a, b) in x.chunks_exact(4).zip(projected.chunks_exact(4)) {
            for k in 0..4 {
                let d = (a[k] - b[k]).abs();
                worst[k] = if d > worst[k] { d } else { worst[k] };
            }
        }
        worst[0].max(worst[1]).max(worst[2].max(worst[3]))
    }
}

/// `‖a − b‖²`, summed in four lanes (one sum would be a chain of 32 dependent additions).
#[inline(always)]
fn squared_distance(a: &Xi, b: &Xi) -> f64 {
    let mut sum = [0.0; 4];
    for (a, b) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        for k in 0..4 {
            sum[k] += (a[k] - b[k]) * (a[k] - b[k]);
        }
    }
    (sum[0] + sum[1]) + (sum[2] + sum[3])
}

const STEP_MIN: f64 = 1e-4;
const STEP_MAX: f64 = 4.0;
const LIPSCHITZ_SAFETY: f64 = 0.9;

/// `a·b + c`: rounded once where `FUSED` (a fused multiply-add, one instruction on a CPU
/// with FMA, and a correctly rounded library call elsewhere, so the two agree to the last
/// bit), twice otherwise.
#[inline(always)]
fn multiply_add<const FUSED: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FUSED {
        a.mul_add(b, c)
    } else {
        c + a * b
    }
}

/// Runs the network on `problem` from `state` (warm start) until the natural residual
/// meets the tolerance or the budget is spent. `state.omega` always ends inside the box.
///
/// Real-time safe: fixed-size arithmetic only, no allocation, no panic.
pub fn solve(problem: &TickProblem, state: &mut NetworkState, settings: &SolveSettings) -> SolveReport {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA, the features `solve_avx2_fma` is compiled for.
        return unsafe { solve_avx2_fma(problem, state, settings) };
    }
    solve_steps::<false>(problem, state, settings)
}

/// [`solve_steps`] with fused multiply-adds, compiled for AVX2 and FMA: four rates or
/// multipliers per instruction where the baseline x86-64 has two, and one instruction per
/// product-and-sum in the operator's products where it has two (the network's steps were
/// half the tick). Rust never fuses on its own: the result is the same to the last bit as
/// `solve_steps::<true>` compiled for any CPU (a few ulp from the unfused baseline's).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn solve_avx2_fma(problem: &TickProblem, state: &mut NetworkState, settings: &SolveSettings) -> SolveReport {
    solve_steps::<true>(problem, state, settings)
}

#[inline(always)]
fn solve_steps<const FUSED: bool>(
    problem: &TickProblem,
    state: &mut NetworkState,
    settings: &SolveSettings,
) -> SolveReport {
    let op = Operator::new(problem, settings.dual_bound);
    let mut f = [0.0; XI_LEN];
    let mut trial = [0.0; XI_LEN];
    let mut f_trial = [0.0; XI_LEN];
    // Start from a point of Ω̄: the box may have moved since the last tick.
    let mut x = [0.0; XI_LEN];
    op.project_step(&flatten(state), &f, 0.0, &mut x);
    let mut step = state.step;
    let mut iterations = 0;
    let mut residual;
    loop {
        op.eval::<FUSED>(&x, &mut f);
        residual = op.natural_residual(&x, &f);
        if !(residual > settings.tolerance) || iterations >= settings.max_iterations {
            break;
        }
        iterations += 1;
        match settings.integrator {
            Integrator::Euler { rate } => {
                // ξ ← ξ + r(P(ξ − F(ξ)) − ξ).
                op.project_step(&x, &f, 1.0, &mut trial);
                for i in 0..XI_LEN {
                    x[i] += (trial[i] - x[i]) * rate;
                }
            }
            Integrator::Extragradient => {
                let mut rho = step.clamp(STEP_MIN, STEP_MAX);
                loop {
                    op.project_step(&x, &f, rho, &mut trial);
                    op.eval::<FUSED>(&trial, &mut f_trial);
                    // Squared: ρ‖ΔF‖ ≤ s‖Δξ‖ without two square roots on the loop's path.
                    let moved = squared_distance(&trial, &x);
                    let df = squared_distance(&f_trial, &f);
                    let (rho2, safety2) = (rho * rho, LIPSCHITZ_SAFETY * LIPSCHITZ_SAFETY);
                    if rho2 * df <= safety2 * moved || rho <= STEP_MIN {
                        let from = x;
                        op.project_step(&from, &f_trial, rho, &mut x);
                        step = rho;
                        // Grow the step again when the local Lipschitz bound allows.
                        if rho2 * df < 0.25 * safety2 * moved {
                            step = (rho * 1.25).min(STEP_MAX);
                        }
                        break;
                    }
                    rho = (rho * 0.5).max(STEP_MIN);
                }
            }
        }
    }
    *state = unflatten(&x, step);
    let at_bound = |x: f64| x.abs() >= settings.dual_bound * (1.0 - 1e-9);
    let inequality_at_bound =
        state.lambda_lower.iter().any(|&x| at_bound(x)) || state.lambda_upper.iter().any(|&x| at_bound(x));
    let status = if problem.box_empty || inequality_at_bound {
        SolveStatus::Infeasible
    } else if state.lambda_task.iter().any(|&x| at_bound(x)) {
        SolveStatus::Saturated
    } else if residual <= settings.tolerance {
        SolveStatus::Converged
    } else {
        SolveStatus::IterationLimit
    };
    SolveReport { status, residual, iterations }
}

/// How much more [`polish`] weighs an error along the contact normal than one along the
/// surface: when the box leaves too few joints for every row, the tool leaves its path
/// before it presses harder (on a stiff surface a row error along the normal is force).
pub const NORMAL_ROW_WEIGHT: f64 = 30.0;

/// What [`polish`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Polish {
    /// The task rows were already within `tolerance`.
    NotNeeded,
    /// The command moved to the polished one.
    Applied,
    /// No correction helped within the box and the torque rows: the command is unchanged.
    Refused,
}

/// Makes the task rows exact where the constraints allow, after the network's steps (the
/// idea of OSQP's solution polishing). A step of the network removes a fraction of the row
/// error; while the optimum moves fast (a posture swing) a few mm/s remain, which on a stiff
/// surface is force (1e4 N/m × 2 mm/s = 20 N/s).
///
/// The correction is the least-squares Δω of the task rows, the row along `normal` (unit,
/// base frame; the position rows' contact normal, zero for none) weighted
/// [`NORMAL_ROW_WEIGHT`]; a joint the correction pushes out of its box is held at the bound
/// and a torque-rate row it pushes past its bound is held there, and the correction is
/// computed again with those (an active set, at most a few rounds). It is kept if it lowers
/// the inequalities' violation, or lowers the weighted row error and breaks no inequality
/// the network's command kept.
/// `tolerance`: m/s (or rad/s) of row error below which nothing is done.
///
/// Real-time safe: fixed-size, no allocation, no panic.
pub fn polish(
    problem: &TickProblem,
    omega: &mut JointVector,
    normal: &nalgebra::Vector3<f64>,
    tolerance: f64,
) -> Polish {
    let p = problem;
    let n = p.joints;
    let mut normal_row = JointVector::zeros();
    for r in 0..p.position_rows.min(3) {
        normal_row += p.task_jacobian.row(r).transpose() * normal[r];
    }
    let weighted_error = |w: &JointVector| -> f64 {
        let r = p.task_rate - p.task_jacobian * w;
        let mut along = 0.0;
        for k in 0..p.position_rows.min(3) {
            along += normal[k] * r[k];
        }
        r.rows(0, p.task_rows).norm_squared() + (NORMAL_ROW_WEIGHT * along).powi(2)
    };
    let worst = (p.task_rate - p.task_jacobian * *omega).rows(0, p.task_rows).amax();
    if !(worst > tolerance) {
        return if worst.is_nan() { Polish::Refused } else { Polish::NotNeeded };
    }
    let before = weighted_error(omega);
    let allowed = p.inequality_violation(omega) + 1e-12;
    let mut fixed = [false; MAX_JOINTS];
    let mut held = [false; MAX_JOINTS];
    for f in fixed.iter_mut().skip(n) {
        *f = true;
    }
    let mut w = *omega;
    let mut done = false;
    for _ in 0..2 * MAX_JOINTS {
        let rate_error = p.task_rate - p.task_jacobian * w;
        let hw = p.torque_rows * w;
        // The normal equations AᵀA·step = Aᵀb, summed row by row over the rows in use (the
        // task's, the normal's, the held torque rows; a fixed joint's column is zero): the
        // full 14-row A was half zeros.
        let mut m = SMatrix::<f64, MAX_JOINTS, MAX_JOINTS>::zeros();
        let mut atb = JointVector::zeros();
        let mut add_row = |row: JointVector, rhs: f64| {
            let mut r = row;
            for (j, &f) in fixed.iter().enumerate() {
                if f {
                    r[j] = 0.0;
                }
            }
            m.ger(1.0, &r, &r, 1.0);
            atb += r * rhs;
        };
        for r in 0..p.task_rows {
            add_row(p.task_jacobian.row(r).transpose(), rate_error[r]);
        }
        let along: f64 = (0..p.position_rows.min(3)).map(|k| normal[k] * rate_error[k]).sum();
        add_row(normal_row * NORMAL_ROW_WEIGHT, NORMAL_ROW_WEIGHT * along);
        // Held torque rows weigh more than any task row: they are constraints.
        for i in 0..n {
            if held[i] {
                let to_bound = if hw[i] > p.torque_upper[i] {
                    p.torque_upper[i] - hw[i]
                } else if -hw[i] > p.torque_lower[i] {
                    -p.torque_lower[i] - hw[i]
                } else {
                    0.0
                };
                add_row(p.torque_rows.row(i).transpose() * 1e3, 1e3 * to_bound);
            }
        }
        // Regularised relative to the rows' scale (held torque rows weigh 1e3): a fixed
        // 1e-9 vanished in rounding and rank-deficient sets failed the factorisation.
        let ridge = 1e-12 * m.trace() + 1e-12;
        for j in 0..MAX_JOINTS {
            m[(j, j)] += if fixed[j] { 1.0 } else { ridge };
        }
        let Some(ch) = m.cholesky() else {
            return Polish::Refused;
        };
        let step = ch.solve(&atb);
        if !step.iter().all(|x| x.is_finite()) {
            return Polish::Refused;
        }
        let candidate = w + step;
        let mut changed = false;
        for i in 0..n {
            if fixed[i] {
                continue;
            }
            if candidate[i] > p.omega_max[i] || candidate[i] < p.omega_min[i] {
                fixed[i] = true;
                changed = true;
            }
        }
        let hc = p.torque_rows * candidate;
        for i in 0..n {
            if !held[i] && (hc[i] > p.torque_upper[i] + 1e-12 || -hc[i] > p.torque_lower[i] + 1e-12) {
                held[i] = true;
                changed = true;
            }
        }
        // Joints newly held keep their value clamped into the box; the others take the step.
        for i in 0..n {
            w[i] = candidate[i].max(p.omega_min[i]).min(p.omega_max[i]);
        }
        if !changed {
            done = true;
            break;
        }
    }
    // Constraints first: a correction that lowers their violation is kept even when the
    // rows give for it (a press the torque limit forbids gives way along the normal);
    // otherwise it must lower the rows' error without breaking a constraint further.
    let violation = p.inequality_violation(&w);
    let better = violation < allowed - 2e-12 || (violation <= allowed && weighted_error(&w) < before);
    if done && better {
        *omega = w;
        Polish::Applied
    } else {
        Polish::Refused
    }
}

/// Slows the command's motion in the task's null space to at most `max_rate` (rad/s, the
/// norm of that part), keeping the task rows as they are: `ω = ω_task + s·ω_null` with
/// `ω_task = J̃ᵀ(J̃J̃ᵀ)⁻¹J̃ω`, the smallest `s ≥ max_rate/‖ω_null‖` that breaks no box or
/// torque-rate bound further than `omega` does (each is linear in `s` and holds at `s = 1`
/// as well as it holds for `omega`). Returns the `s` used (1: unchanged).
///
/// Real-time safe: fixed-size, no allocation, no panic.
pub fn bound_self_motion(problem: &TickProblem, omega: &mut JointVector, max_rate: f64) -> f64 {
    let p = problem;
    let jt = p.task_jacobian;
    let mut jj: SMatrix<f64, MAX_TASK_ROWS, MAX_TASK_ROWS> = jt * jt.transpose();
    for r in 0..MAX_TASK_ROWS {
        jj[(r, r)] += if r < p.task_rows { 1e-12 } else { 1.0 };
    }
    let Some(ch) = jj.cholesky() else {
        return 1.0;
    };
    let task_part: JointVector = jt.transpose() * ch.solve(&(jt * *omega));
    let null = *omega - task_part;
    let norm = null.norm();
    if !(norm > max_rate) || !task_part.iter().all(|x| x.is_finite()) {
        return 1.0;
    }
    let mut s = max_rate / norm;
    // value(s) = a + b·s ≤ bound, with the bound relaxed to what s = 1 already has.
    let mut keep = |a: f64, b: f64, bound: f64| {
        let bound = bound.max(a + b);
        if b < 0.0 {
            s = s.max((bound - a) / b);
        }
    };
    let (ht, hn) = (p.torque_rows * task_part, p.torque_rows * null);
    for i in 0..p.joints {
        keep(task_part[i], null[i], p.omega_max[i]);
        keep(-task_part[i], -null[i], -p.omega_min[i]);
        keep(ht[i], hn[i], p.torque_upper[i]);
        keep(-ht[i], -hn[i], p.torque_lower[i]);
    }
    let s = s.min(1.0);
    *omega = task_part + null * s;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A problem with every entry drawn from a fixed pseudo-random sequence (7 joints,
    /// 6 task rows, torque rows normalised), so both builds see the same numbers.
    fn problem(seed: u64) -> TickProblem {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut p = TickProblem::zeros();
        p.joints = 7;
        p.task_rows = 6;
        p.position_rows = 3;
        p.mu = 1e-3;
        for j in 0..7 {
            for r in 0..6 {
                p.task_jacobian[(r, j)] = next();
            }
            p.task_rate[j.min(5)] = 0.3 * next();
            p.cost[j] = 0.1 * next();
            p.omega_min[j] = -1.0 - next().abs();
            p.omega_max[j] = 1.0 + next().abs();
            for i in 0..7 {
                p.torque_rows[(i, j)] = next();
            }
            p.torque_lower[j] = 0.2 * next().abs();
            p.torque_upper[j] = 0.2 * next().abs();
        }
        for i in 0..7 {
            let norm = p.torque_rows.row(i).norm();
            p.torque_row_norm[i] = norm;
            let row = p.torque_rows.row(i) / norm;
            p.torque_rows.set_row(i, &row);
        }
        p
    }

    #[test]
    fn the_fused_and_the_unfused_steps_reach_the_same_command() {
        // A CPU without FMA runs the unfused steps: rounding differs, the solution may not.
        let settings = SolveSettings {
            integrator: Integrator::Extragradient,
            max_iterations: 5000,
            tolerance: 1e-11,
            dual_bound: 1e3,
        };
        let mut converged = 0;
        for seed in 0..50 {
            // Torque rows that leave room (the random ones are mostly infeasible together).
            let mut p = problem(seed);
            p.torque_lower.fill(5.0);
            p.torque_upper.fill(5.0);
            let (mut unfused, mut fused) = (NetworkState::new(), NetworkState::new());
            let a = solve_steps::<false>(&p, &mut unfused, &settings);
            let b = solve_steps::<true>(&p, &mut fused, &settings);
            assert_eq!(a.status, b.status, "seed {seed}");
            if a.status == SolveStatus::Converged {
                converged += 1;
                let gap = (unfused.omega - fused.omega).amax();
                assert!(gap < 1e-9, "seed {seed}: the commands differ by {gap:e} rad/s");
            }
        }
        assert!(converged >= 25, "only {converged} of 50 problems converged: the comparison says little");
    }

    #[test]
    fn the_avx2_fma_build_of_the_steps_gives_the_portable_fused_steps_to_the_last_bit() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            let settings = SolveSettings {
                integrator: Integrator::Extragradient,
                max_iterations: 40,
                tolerance: 1e-12,
                dual_bound: 1e3,
            };
            for seed in 0..50 {
                let p = problem(seed);
                let (mut baseline, mut wide) = (NetworkState::new(), NetworkState::new());
                let a = solve_steps::<true>(&p, &mut baseline, &settings);
                // SAFETY: checked above that the CPU has AVX2 and FMA.
                let b = unsafe { solve_avx2_fma(&p, &mut wide, &settings) };
                assert_eq!(a, b, "seed {seed}");
                assert_eq!(baseline, wide, "seed {seed}");
                assert!(a.iterations > 0 && baseline.omega.iter().any(|&w| w != 0.0), "seed {seed}: the network moved");
            }
        }
    }
}
