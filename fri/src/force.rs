//! The tool's wrench from the robot's external torque estimate.
//!
//! KUKA's controller reports `monitorData.externalTorque`: measured joint torques minus
//! its model's (gravity, dynamics). A wrench `F` at the tool shows there as `τ_ext = Jᵀ·F`,
//! with `J` the tool's 6×7 geometric Jacobian in the base frame. Seven torques overdetermine
//! the six components; the wrench is the damped least-squares solution
//! `F = (J·Jᵀ + λ·I)⁻¹·J·τ_ext` (lbr_fri_ros2_stack's `FTEstimator` uses a damped
//! pseudo-inverse the same way), which stays bounded near a singular pose. λ shrinks the
//! wrench by about λ/σ² (σ: the smallest singular value of `J`): keep it far below σ². Model
//! error of the robot's (a payload not configured, a cable) shows as a bias: tactusd's tare
//! takes it off in free space, as for a sensor's.

use crate::config::ExternalTorqueSign;
use crate::LBR_JOINTS;
use nalgebra::{Matrix6, Vector6};
use tactus_core::{JointVector, KinematicsWorkspace, RobotModel};

/// Turns external torques into the wrench the tool applies. Preallocated; allocation-free.
#[derive(Debug, Clone)]
pub struct WrenchEstimator {
    ws: KinematicsWorkspace,
    sign: ExternalTorqueSign,
    damping: f64,
}

impl WrenchEstimator {
    /// `damping` λ, added to `J·Jᵀ`.
    pub fn new(sign: ExternalTorqueSign, damping: f64) -> Self {
        WrenchEstimator { ws: KinematicsWorkspace::new(), sign, damping }
    }

    /// The tool's pose and Jacobian at `q` (rad), into the workspace.
    fn pose_at(&mut self, model: &RobotModel, q: &[f64; LBR_JOINTS]) {
        let mut qv = JointVector::zeros();
        qv.as_mut_slice()[..LBR_JOINTS].copy_from_slice(q);
        self.ws.compute_pose_and_jacobian(model, &qv);
    }

    /// The wrench the tool applies (force N, then torque N·m, base frame, at the TCP) at
    /// joint angles `q` (rad) from external torques `tau_ext` (N·m). None when it is not
    /// finite (a singular pose with no damping).
    pub fn wrench(
        &mut self,
        model: &RobotModel,
        q: &[f64; LBR_JOINTS],
        tau_ext: &[f64; LBR_JOINTS],
    ) -> Option<[f64; 6]> {
        let mut qv = JointVector::zeros();
        qv.as_mut_slice()[..LBR_JOINTS].copy_from_slice(q);
        self.ws.compute_pose_and_jacobian(model, &qv);
        let j = self.ws.jacobian.fixed_columns::<LBR_JOINTS>(0);
        let tau = nalgebra::SVector::<f64, LBR_JOINTS>::from_column_slice(tau_ext);
        let a: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * self.damping;
        let b: Vector6<f64> = j * tau;
        let f = a.cholesky()?.solve(&b);
        let f = match self.sign {
            // τ_ext is the image of the wrench on the tool; the tool applies its opposite.
            ExternalTorqueSign::OnTool => -f,
            ExternalTorqueSign::ByTool => f,
        };
        f.iter().all(|x| x.is_finite()).then(|| std::array::from_fn(|i| f[i]))
    }

    /// The wrench the tool applies (base frame) from a sensor's reading `sensor` (N, N·m,
    /// in the tool frame at `q`: its axes the URDF tip link's), rotated into the base frame
    /// and signed as [`ExternalTorqueSign`] says (`on-tool`: the sensor reads what the
    /// surface does to the tool).
    pub fn from_sensor(&mut self, model: &RobotModel, q: &[f64; LBR_JOINTS], sensor: &[f64; 6]) -> [f64; 6] {
        self.pose_at(model, q);
        let r = self.ws.tcp.rotation;
        let f = r * nalgebra::Vector3::new(sensor[0], sensor[1], sensor[2]);
        let t = r * nalgebra::Vector3::new(sensor[3], sensor[4], sensor[5]);
        let s = match self.sign {
            ExternalTorqueSign::OnTool => -1.0,
            ExternalTorqueSign::ByTool => 1.0,
        };
        [s * f.x, s * f.y, s * f.z, s * t.x, s * t.y, s * t.z]
    }
}
