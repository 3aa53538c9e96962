//! The per-tick QP handed to Clarabel, an interior-point solver: the oracle the network
//! is checked against.
#![allow(dead_code)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use tactus_core::control::network::TickProblem;
use tactus_core::JointVector;

/// Clarabel's answer.
pub struct OracleSolution {
    /// Optimal ω (padded).
    pub omega: JointVector,
    /// Solver status.
    pub status: SolverStatus,
    /// Slacks of the torque-rate rows, upper then lower, per joint.
    pub torque_slack_upper: Vec<f64>,
    /// Slacks of the lower torque-rate rows.
    pub torque_slack_lower: Vec<f64>,
}

/// A Clarabel solver for `p` at its default tolerances (1e-8), ready to `solve()`.
/// Tighter tolerances make it stall (`InsufficientProgress`) on most iiwa7 states.
pub fn build(p: &TickProblem) -> DefaultSolver<f64> {
    let n = p.joints;
    let m = p.task_rows;
    let jt = p.task_jacobian;
    // P = μI + J̃ᵀJ̃ (upper triangle), q = c − J̃ᵀv.
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for i in 0..n {
        for j in i..n {
            let mut x: f64 = (0..m).map(|r| jt[(r, i)] * jt[(r, j)]).sum();
            if i == j {
                x += p.mu;
            }
            if x != 0.0 {
                pi.push(i);
                pj.push(j);
                pv.push(x);
            }
        }
    }
    let pmat = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    let q: Vec<f64> = (0..n).map(|i| p.cost[i] - (0..m).map(|r| jt[(r, i)] * p.task_rate[r]).sum::<f64>()).collect();
    // Rows: J̃ω = v (zero cone); ω ≤ hi; −ω ≤ −lo; Ĥω ≤ h_up; −Ĥω ≤ h_low (nonnegative cone).
    let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
    let mut b = vec![];
    let mut row = 0;
    for r in 0..m {
        for j in 0..n {
            if jt[(r, j)] != 0.0 {
                ai.push(row);
                aj.push(j);
                av.push(jt[(r, j)]);
            }
        }
        b.push(p.task_rate[r]);
        row += 1;
    }
    for (sign, bound) in [(1.0, &p.omega_max), (-1.0, &p.omega_min)] {
        for i in 0..n {
            ai.push(row);
            aj.push(i);
            av.push(sign);
            b.push(sign * bound[i]);
            row += 1;
        }
    }
    for (sign, rhs) in [(1.0, &p.torque_upper), (-1.0, &p.torque_lower)] {
        for i in 0..n {
            for j in 0..n {
                let h = p.torque_rows[(i, j)];
                if h != 0.0 {
                    ai.push(row);
                    aj.push(j);
                    av.push(sign * h);
                }
            }
            b.push(rhs[i]);
            row += 1;
        }
    }
    let amat = CscMatrix::new_from_triplets(row, n, ai, aj, av);
    let cones = [SupportedConeT::ZeroConeT(m), SupportedConeT::NonnegativeConeT(4 * n)];
    let settings = DefaultSettings::<f64> { verbose: false, ..DefaultSettings::default() };
    DefaultSolver::new(&pmat, &q, &amat, &b, &cones, settings)
}

/// Solves `p` with Clarabel.
pub fn solve(p: &TickProblem) -> OracleSolution {
    let n = p.joints;
    let m = p.task_rows;
    let mut solver = build(p);
    solver.solve();
    let mut omega = JointVector::zeros();
    for i in 0..n {
        omega[i] = solver.solution.x[i];
    }
    let s = &solver.solution.s;
    OracleSolution {
        omega,
        status: solver.solution.status,
        torque_slack_upper: s[m + 2 * n..m + 3 * n].to_vec(),
        torque_slack_lower: s[m + 3 * n..m + 4 * n].to_vec(),
    }
}
