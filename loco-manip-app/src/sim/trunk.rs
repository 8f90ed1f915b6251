//! A quadruped's trunk as a 3-D rigid body on massless legs (SPEC 5, `full` fidelity).
//!
//! State: centre-of-mass position and velocity, orientation (rotation matrix) and angular
//! velocity, all in the world frame. Forces: gravity, the ground reaction forces of the stance
//! feet at their world positions (clipped to the true ground friction cone, and zero for a foot
//! out of the leg's reach), and any external forces at points (the object's push-back, an
//! obstacle's). Integrated by semi-implicit Euler with the exact rotation update
//! `R <- exp([omega] dt) R`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::controller::robot::TrunkState;
use crate::controller::srb::FEET;

/// A force at a world point (N, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointForce {
    /// Where it acts.
    pub point: [f64; 3],
    /// The force.
    pub force: [f64; 3],
}

/// A trunk on massless legs.
#[derive(Debug, Clone)]
pub struct TrunkBody {
    mass: f64,
    inertia_body: Matrix3<f64>,
    gravity: f64,
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    omega: Vector3<f64>,
    last_grf: [[f64; 3]; FEET],
}

/// Clips a ground reaction force to the friction cone `|f_t| <= mu f_z`, `f_z >= 0`.
pub fn clip_to_friction_cone(f: [f64; 3], mu: f64) -> [f64; 3] {
    let fz = f[2].max(0.0);
    let ft = f[0].hypot(f[1]);
    let limit = mu * fz;
    if ft <= limit || ft == 0.0 {
        [f[0], f[1], fz]
    } else {
        let s = limit / ft;
        [f[0] * s, f[1] * s, fz]
    }
}

impl TrunkBody {
    /// A trunk of `mass` and principal inertia `inertia_body` at `position` with yaw `yaw`, at
    /// rest, level.
    pub fn new(mass: f64, inertia_body: [f64; 3], position: [f64; 3], yaw: f64) -> Self {
        Self {
            mass,
            inertia_body: Matrix3::from_diagonal(&Vector3::from(inertia_body)),
            gravity: 9.81,
            position: Vector3::from(position),
            velocity: Vector3::zeros(),
            rotation: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            omega: Vector3::zeros(),
            last_grf: [[0.0; 3]; FEET],
        }
    }

    /// The state (roll, pitch, yaw from the rotation, ZYX).
    pub fn state(&self) -> TrunkState {
        let (r, p, y) = self.rotation.euler_angles();
        TrunkState {
            position: self.position.into(),
            rpy: [r, p, y],
            velocity: self.velocity.into(),
            omega: self.omega.into(),
        }
    }

    /// Mass (kg).
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// The ground reaction forces applied by the last step (after clipping).
    pub fn last_ground_forces(&self) -> &[[f64; 3]; FEET] {
        &self.last_grf
    }

    /// Kinetic energy (J).
    pub fn kinetic_energy(&self) -> f64 {
        let r = self.rotation.to_rotation_matrix();
        let i_w = r.matrix() * self.inertia_body * r.matrix().transpose();
        0.5 * self.mass * self.velocity.norm_squared() + 0.5 * self.omega.dot(&(i_w * self.omega))
    }

    /// One step of `dt`: the stance feet (`stance[i]`) at `feet[i]` push with `grf[i]` clipped
    /// to the cone of `foot_friction`; a foot farther than `reach` from its hip (`hips[i]`,
    /// world) or above the ground pushes nothing; `external` forces act at their points.
    pub fn step(
        &mut self,
        dt: f64,
        feet: &[[f64; 3]; FEET],
        stance: [bool; FEET],
        grf: &[[f64; 3]; FEET],
        hips: &[[f64; 3]; FEET],
        reach: f64,
        foot_friction: f64,
        external: &[PointForce],
    ) {
        let mut force = Vector3::new(0.0, 0.0, -self.mass * self.gravity);
        let mut torque = Vector3::zeros();
        for i in 0..FEET {
            let foot = Vector3::from(feet[i]);
            let leg = foot - Vector3::from(hips[i]);
            let f = if stance[i] && foot[2] <= 1e-9 && leg.norm() <= reach {
                clip_to_friction_cone(grf[i], foot_friction)
            } else {
                [0.0; 3]
            };
            self.last_grf[i] = f;
            let f = Vector3::from(f);
            force += f;
            torque += (foot - self.position).cross(&f);
        }
        for e in external {
            let f = Vector3::from(e.force);
            force += f;
            torque += (Vector3::from(e.point) - self.position).cross(&f);
        }
        let r = *self.rotation.to_rotation_matrix().matrix();
        let i_w = r * self.inertia_body * r.transpose();
        let i_inv = i_w.try_inverse().unwrap_or_else(Matrix3::zeros);
        let alpha = i_inv * (torque - self.omega.cross(&(i_w * self.omega)));
        self.velocity += force / self.mass * dt;
        self.position += self.velocity * dt;
        self.omega += alpha * dt;
        let turn = UnitQuaternion::from_scaled_axis(self.omega * dt);
        self.rotation = turn * self.rotation;
        self.rotation.renormalize_fast();
    }

    /// Adds `dv` to the velocity and `domega` to the angular velocity (an impulse).
    pub fn kick(&mut self, dv: [f64; 3], domega: [f64; 3]) {
        self.velocity += Vector3::from(dv);
        self.omega += Vector3::from(domega);
    }

    /// Whether every state entry is finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|v| v.is_finite())
            && self.velocity.iter().all(|v| v.is_finite())
            && self.omega.iter().all(|v| v.is_finite())
            && self.rotation.coords.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_clipping_keeps_direction_and_limit() {
        let f = clip_to_friction_cone([30.0, 40.0, 100.0], 0.25);
        assert!((f[0].hypot(f[1]) - 25.0).abs() < 1e-12);
        assert!((f[1] / f[0] - 4.0 / 3.0).abs() < 1e-12);
        assert_eq!(
            clip_to_friction_cone([1.0, 0.0, -5.0], 0.5),
            [0.0, 0.0, 0.0]
        );
        assert_eq!(
            clip_to_friction_cone([1.0, 2.0, 10.0], 0.5),
            [1.0, 2.0, 10.0]
        );
    }

    /// One step of free flight: every foot in the air, no external force.
    fn free_step(b: &mut TrunkBody, dt: f64) {
        b.step(
            dt,
            &[[0.0, 0.0, 1.0]; FEET],
            [false; FEET],
            &[[0.0; 3]; FEET],
            &[[0.0; 3]; FEET],
            0.5,
            1.0,
            &[],
        );
    }

    /// The world angular momentum `I_w omega` and the rotational energy.
    fn momentum_and_energy(b: &TrunkBody) -> (Vector3<f64>, f64) {
        let r = b.rotation.to_rotation_matrix();
        let i_w = r.matrix() * b.inertia_body * r.matrix().transpose();
        (i_w * b.omega, 0.5 * b.omega.dot(&(i_w * b.omega)))
    }

    /// Free flight: the centre of mass falls as a parabola and a spinning body keeps its
    /// angular momentum.
    #[test]
    fn free_body_conserves_momentum() {
        let mut b = TrunkBody::new(10.0, [0.1, 0.5, 0.6], [0.0, 0.0, 1.0], 0.3);
        b.velocity = Vector3::new(1.0, 0.0, 0.0);
        b.omega = Vector3::new(0.0, 0.0, 2.0);
        let (l0, _) = momentum_and_energy(&b);
        let dt = 1e-4;
        for _ in 0..10_000 {
            free_step(&mut b, dt);
        }
        let s = b.state();
        assert!((s.position[0] - 1.0).abs() < 1e-9);
        assert!((s.position[2] - (1.0 - 0.5 * 9.81)).abs() < 1e-3);
        let (l1, _) = momentum_and_energy(&b);
        assert!((l1 - l0).norm() < 1e-6 * l0.norm(), "{l0} -> {l1}");
        // Spin about a principal axis: yaw advances by 2 rad.
        let dyaw = crate::planner::reference::wrap_angle(s.rpy[2] - 0.3 - 2.0);
        assert!(dyaw.abs() < 1e-6);
    }

    /// World angular momentum and rotational energy after `t_end` s of free flight from a spin
    /// `omega0` (world), relative to their starting values.
    fn free_spin_drift(omega0: [f64; 3], dt: f64, t_end: f64) -> (f64, f64) {
        let mut b = TrunkBody::new(10.0, [0.1, 0.5, 0.6], [0.0, 0.0, 1.0], 0.3);
        b.omega = Vector3::from(omega0);
        let (l0, e0) = momentum_and_energy(&b);
        for _ in 0..(t_end / dt).round() as usize {
            free_step(&mut b, dt);
        }
        let (l1, e1) = momentum_and_energy(&b);
        ((l1 - l0).norm() / l0.norm(), (e1 - e0).abs() / e0)
    }

    /// A spin off the principal axes: the gyroscopic term `omega x I omega` turns the body
    /// frame's spin, and the world's angular momentum and the rotational energy stay constant
    /// up to the explicit step's first-order drift (halving the step halves it). A missing or
    /// sign-flipped gyroscopic term changes the momentum by order one (measured drift at
    /// 1e-4 s: 9.8e-5 of the momentum, 4.4e-5 of the energy).
    #[test]
    fn tumbling_body_conserves_angular_momentum_to_first_order() {
        let omega0 = [1.0, 0.5, 2.0];
        let (l_coarse, e_coarse) = free_spin_drift(omega0, 2e-4, 1.0);
        let (l_fine, e_fine) = free_spin_drift(omega0, 1e-4, 1.0);
        assert!(l_fine < 1e-3 && e_fine < 1e-3, "{l_fine} {e_fine}");
        for (coarse, fine) in [(l_coarse, l_fine), (e_coarse, e_fine)] {
            let ratio = fine / coarse;
            assert!(
                (0.4..0.6).contains(&ratio),
                "not first order: {coarse} -> {fine}"
            );
        }
    }
}
