//! Allocation-free forward kinematics, geometric Jacobian and the contact-torque Hessian.
//!
//! Everything is expressed in the model's base frame. Joint vectors are fixed-size
//! [`JointVector`]s of length [`MAX_JOINTS`]; entries beyond the model's `dof()` are
//! ignored on input and left at zero on output, so the same buffers serve every robot.

use crate::robot::model::{JointKind, RobotModel, MAX_JOINTS};
use nalgebra::{IsometryMatrix3, Rotation3, SMatrix, SVector, Translation3, Vector3};

/// Joint-space vector (rad or m per joint), padded to [`MAX_JOINTS`].
pub type JointVector = SVector<f64, MAX_JOINTS>;
/// Geometric Jacobian in the base frame: rows 0..3 linear (m/rad), rows 3..6 angular (rad/rad).
pub type Jacobian = SMatrix<f64, 6, MAX_JOINTS>;
/// Joint-by-joint matrix, padded to [`MAX_JOINTS`]².
pub type JointMatrix = SMatrix<f64, MAX_JOINTS, MAX_JOINTS>;

/// Every per-call buffer of the kinematics, allocated once by [`KinematicsWorkspace::new`].
///
/// `compute_*` methods fill it; the public fields are the results of the last call.
#[derive(Debug, Clone)]
pub struct KinematicsWorkspace {
    /// Joint angles of the last [`compute_pose_and_jacobian`](Self::compute_pose_and_jacobian).
    pub q: JointVector,
    /// TCP pose in the base frame.
    pub tcp: IsometryMatrix3<f64>,
    /// Geometric Jacobian of the TCP in the base frame, linear rows first.
    pub jacobian: Jacobian,
    /// Joint axes in the base frame (unit vectors).
    pub axes: [Vector3<f64>; MAX_JOINTS],
    /// Points on the joint axes (the joint frame origins) in the base frame, m.
    pub origins: [Vector3<f64>; MAX_JOINTS],
    /// Each joint's moved frame (its child link's) in the base frame: where the body it
    /// moves ([`crate::robot::model::Joint::body`]) is.
    pub body_frames: [IsometryMatrix3<f64>; MAX_JOINTS],
    /// Force of the last [`compute_force_hessian`](Self::compute_force_hessian), N, base frame.
    pub force: Vector3<f64>,
    /// Contact torque `τ = J_pᵀ F`, N·m (N for prismatic joints).
    pub tau: JointVector,
    /// `H = ∂(J_pᵀ F)/∂θ`, the Hessian of `Fᵀ p(θ)`; symmetric.
    pub force_hessian: JointMatrix,
    /// `Hᵀ J_pᵀ F`, the gradient of `½‖J_pᵀF‖²` with `F` held constant.
    pub torque_norm_gradient: JointVector,
}

impl Default for KinematicsWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

impl KinematicsWorkspace {
    /// A workspace with every buffer zeroed. The only allocation-free constructor needed:
    /// all buffers are fixed-size.
    pub fn new() -> Self {
        KinematicsWorkspace {
            q: JointVector::zeros(),
            tcp: IsometryMatrix3::identity(),
            jacobian: Jacobian::zeros(),
            axes: [Vector3::zeros(); MAX_JOINTS],
            origins: [Vector3::zeros(); MAX_JOINTS],
            body_frames: [IsometryMatrix3::identity(); MAX_JOINTS],
            force: Vector3::zeros(),
            tau: JointVector::zeros(),
            force_hessian: JointMatrix::zeros(),
            torque_norm_gradient: JointVector::zeros(),
        }
    }

    /// TCP position `p(θ)` in the base frame, m.
    pub fn tcp_position(&self) -> Vector3<f64> {
        self.tcp.translation.vector
    }

    /// Computes the TCP pose and the geometric Jacobian at `q` (rad / m).
    ///
    /// Real-time safe: no allocation, no panic for finite or non-finite input
    /// (non-finite input gives non-finite output).
    pub fn compute_pose_and_jacobian(&mut self, model: &RobotModel, q: &JointVector) {
        self.q = *q;
        let mut frame = IsometryMatrix3::<f64>::identity();
        for (i, joint) in model.joints().iter().enumerate() {
            frame *= joint.origin;
            let axis = frame.rotation * joint.axis.into_inner();
            self.axes[i] = axis;
            self.origins[i] = frame.translation.vector;
            let motion = match joint.kind {
                JointKind::Prismatic => IsometryMatrix3::from_parts(
                    Translation3::from(joint.axis.into_inner() * q[i]),
                    Rotation3::identity(),
                ),
                _ => {
                    IsometryMatrix3::from_parts(Translation3::identity(), Rotation3::from_axis_angle(&joint.axis, q[i]))
                }
            };
            frame *= motion;
            self.body_frames[i] = frame;
        }
        self.tcp = frame * model.tip;
        let p = self.tcp.translation.vector;
        self.jacobian.fill(0.0);
        for (i, joint) in model.joints().iter().enumerate() {
            let z = self.axes[i];
            let (lin, ang) = match joint.kind {
                JointKind::Prismatic => (z, Vector3::zeros()),
                _ => (z.cross(&(p - self.origins[i])), z),
            };
            self.jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            self.jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
        }
    }

    /// The TCP position `p(q)` in the base frame, m, without touching the workspace: the
    /// forward kinematics alone (no Jacobian), for a look-ahead pose.
    ///
    /// Real-time safe: no allocation.
    pub fn tcp_position_at(model: &RobotModel, q: &JointVector) -> Vector3<f64> {
        let mut frame = IsometryMatrix3::<f64>::identity();
        for (i, joint) in model.joints().iter().enumerate() {
            frame *= joint.origin;
            frame *= match joint.kind {
                JointKind::Prismatic => IsometryMatrix3::from_parts(
                    Translation3::from(joint.axis.into_inner() * q[i]),
                    Rotation3::identity(),
                ),
                _ => {
                    IsometryMatrix3::from_parts(Translation3::identity(), Rotation3::from_axis_angle(&joint.axis, q[i]))
                }
            };
        }
        (frame * model.tip).translation.vector
    }

    /// The TCP position at `θ + step` (m, base frame), where `θ` is the last
    /// [`compute_pose_and_jacobian`](Self::compute_pose_and_jacobian)'s: the product of
    /// exponentials with that pose as its reference, each joint's motion about (or along)
    /// its axis as the workspace holds it, applied from the tip joint to the base one. Exact
    /// (not a linearisation), without a new chain of transforms: one vector rotation per
    /// joint where [`tcp_position_at`](Self::tcp_position_at) multiplies two isometries
    /// and calls `sin_cos`.
    ///
    /// Real-time safe: no allocation.
    pub fn tcp_position_moved(&self, model: &RobotModel, step: &JointVector) -> Vector3<f64> {
        let mut p = self.tcp.translation.vector;
        for (i, joint) in model.joints().iter().enumerate().rev() {
            let (axis, d) = (self.axes[i], step[i]);
            if joint.kind == JointKind::Prismatic {
                p += axis * d;
                continue;
            }
            let (s, c) = small_sin_cos(d);
            let v = p - self.origins[i];
            // Rodrigues: v·cos d + (k × v)·sin d + k(k·v)(1 − cos d).
            p = self.origins[i] + v * c + axis.cross(&v) * s + axis * (axis.dot(&v) * (1.0 - c));
        }
        p
    }

    /// The tool's mean angular velocity over `period` s of the joint rates `omega` beyond
    /// the Jacobian's `J_o·ω`, rad/s in the base frame, at the last
    /// [`compute_pose_and_jacobian`](Self::compute_pose_and_jacobian)'s pose: each joint's
    /// axis turns with the joints before it, ż_j = (Σ_{i<j} ω_i z_i) × z_j, so the angular
    /// velocity Σ ω_j z_j grows by Σ_{i<j} ω_i ω_j (z_i × z_j) per second and its mean over
    /// the period by half that times T (second order in T·ω, as the position's curvature;
    /// prismatic joints turn nothing). One cross product per joint.
    ///
    /// Real-time safe: no allocation.
    pub fn angular_drift(&self, model: &RobotModel, omega: &JointVector, period: f64) -> Vector3<f64> {
        let mut before = Vector3::zeros();
        let mut growth = Vector3::zeros();
        for (i, joint) in model.joints().iter().enumerate() {
            if joint.kind == JointKind::Prismatic {
                continue;
            }
            let turning = self.axes[i] * omega[i];
            growth += before.cross(&turning);
            before += turning;
        }
        growth * (0.5 * period)
    }

    /// For a constant force `force` (N, base frame) at the TCP computes `τ = J_pᵀF`, the
    /// closed-form `H = ∂(J_pᵀF)/∂θ` and the gradient `Hᵀτ`. Uses the pose and Jacobian
    /// of the last [`compute_pose_and_jacobian`](Self::compute_pose_and_jacobian).
    ///
    /// Closed form: with `a = min(i, j)`, `b = max(i, j)`, `H_ij = F·(z_a × J_p,b)` when
    /// joint `a` rotates and `0` when it slides: rotating joint `a` turns every later
    /// column about `z_a`, and the column of `a` itself depends on later joints only through `p`.
    ///
    /// Real-time safe: no allocation.
    pub fn compute_force_hessian(&mut self, model: &RobotModel, force: &Vector3<f64>) {
        self.force = *force;
        self.force_hessian = self.force_hessian_at(model, force);
        self.tau.fill(0.0);
        let columns = &self.jacobian.data.0;
        for (b, c) in columns.iter().enumerate().take(model.dof()) {
            self.tau[b] = c[0] * force.x + c[1] * force.y + c[2] * force.z;
        }
        // H is symmetric, so Hᵀτ = Hτ.
        self.torque_norm_gradient = self.force_hessian * self.tau;
    }

    /// `H = ∂(J_pᵀF)/∂θ` for a constant force `force` (N, base frame) at the TCP, as
    /// [`compute_force_hessian`](Self::compute_force_hessian) computes it, without `τ`
    /// and the gradient and without storing it (the controller's torque-rate rows take it
    /// of the measured force, its objective of the commanded one).
    ///
    /// Real-time safe: no allocation.
    pub fn force_hessian_at(&self, model: &RobotModel, force: &Vector3<f64>) -> JointMatrix {
        let n = model.dof();
        // f·(z_a × J_p,b) = J_p,b·(f × z_a): one cross product per joint, not per pair.
        let mut lever = [[0.0; 3]; MAX_JOINTS];
        for (a, joint_a) in model.joints().iter().enumerate().take(n) {
            if joint_a.kind.is_rotational() {
                let g = force.cross(&self.axes[a]);
                lever[a] = [g.x, g.y, g.z];
            }
        }
        let mut out = JointMatrix::zeros();
        // Column-major storage: `data.0[column][row]`.
        let columns = &self.jacobian.data.0;
        let hessian = &mut out.data.0;
        for b in 0..n {
            let c = &columns[b];
            for a in 0..=b {
                let g = &lever[a];
                let h = g[0] * c[0] + g[1] * c[1] + g[2] * c[2];
                hessian[b][a] = h;
                hessian[a][b] = h;
            }
        }
        out
    }

    /// The joint-space inertia `M(θ)` at the last
    /// [`compute_pose_and_jacobian`](Self::compute_pose_and_jacobian)'s pose (kg·m² between
    /// rotating joints, kg between sliding ones), with `armature` (the drives' rotors'
    /// inertia reflected through the gears, kg·m² or kg) added to every joint's diagonal:
    /// `Σ_b m_b J_v,bᵀ J_v,b + J_ω,bᵀ I_b J_ω,b` over the bodies the joints move, each at its
    /// centre of mass. Beyond `dof()` the diagonal is 1, so the matrix factors as it is.
    ///
    /// Real-time safe: no allocation.
    pub fn mass_matrix(&self, model: &RobotModel, armature: f64) -> JointMatrix {
        let n = model.dof();
        let mut m = JointMatrix::zeros();
        for i in 0..MAX_JOINTS {
            m[(i, i)] = if i < n { armature } else { 1.0 };
        }
        let mut linear = [Vector3::zeros(); MAX_JOINTS];
        let mut angular = [Vector3::zeros(); MAX_JOINTS];
        for (b, joint) in model.joints().iter().enumerate() {
            let body = &joint.body;
            if body.mass <= 0.0 && body.rotational.amax() <= 0.0 {
                continue;
            }
            let frame = &self.body_frames[b];
            let centre = frame.rotation * body.com + frame.translation.vector;
            let r = frame.rotation.matrix();
            let rotational = r * body.rotational * r.transpose();
            for (j, moved_by) in model.joints().iter().enumerate().take(b + 1) {
                let z = self.axes[j];
                (linear[j], angular[j]) = match moved_by.kind {
                    JointKind::Prismatic => (z, Vector3::zeros()),
                    _ => (z.cross(&(centre - self.origins[j])), z),
                };
            }
            for j in 0..=b {
                let turned = rotational * angular[j];
                for k in 0..=j {
                    let e = body.mass * linear[j].dot(&linear[k]) + angular[k].dot(&turned);
                    m[(j, k)] += e;
                    if j != k {
                        m[(k, j)] += e;
                    }
                }
            }
        }
        m
    }

    /// The arm's inertia at the TCP along the unit direction `direction` (base frame), kg:
    /// the mass a force there along it meets with every joint free,
    /// `1/(nᵀ J_p M⁻¹ J_pᵀ n)` (the operational-space inertia, one direction) of
    /// `mass_matrix` ([`Self::mass_matrix`]) and the last Jacobian. Infinite where no joint
    /// moves the TCP along it; NaN where the matrix is not positive definite.
    ///
    /// Real-time safe: no allocation.
    pub fn tcp_inertia_along(&self, mass_matrix: &JointMatrix, direction: &Vector3<f64>) -> f64 {
        // J_pᵀn; the Jacobian's columns beyond dof() are zero, and so is this there.
        let lever: JointVector = self.jacobian.fixed_rows::<3>(0).transpose() * direction;
        let Some(factor) = mass_matrix.cholesky() else { return f64::NAN };
        let mobility = lever.dot(&factor.solve(&lever));
        if mobility > 0.0 {
            1.0 / mobility
        } else {
            f64::INFINITY
        }
    }
}

/// `(sin x, cos x)`, by Taylor series where `|x| ≤ 0.05` (one period's joint motion): their
/// first omitted terms are below 1e-17 there, so the series are as exact as `sin_cos`, at
/// a few multiplications instead of a libm call.
fn small_sin_cos(x: f64) -> (f64, f64) {
    if x.abs() > 0.05 {
        return x.sin_cos();
    }
    let x2 = x * x;
    let s = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0)));
    let c = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0)));
    (s, c)
}
