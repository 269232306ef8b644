//! The three-cable suspended robot of thesis Section 4.2 (Figure 24, Table 7): geometry, motors,
//! cables, inverse and forward kinematics (Eqs. 65-66, 97) and the static equilibrium.

use nalgebra::{Matrix3, Vector3};

use super::CsprError;

/// Gravity used by the models (m/s²).
pub const GRAVITY: f64 = 9.81;

/// The robot: frame, cable exit points, end effector, motors and cables (thesis Table 7).
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Frame length `l` (m), along x.
    pub frame_length: f64,
    /// Frame width `w` (m), along y.
    pub frame_width: f64,
    /// Frame height `h` (m): the workspace is `-h <= z <= 0` below the exit points.
    pub frame_height: f64,
    /// Cable exit points `a_i` (m).
    pub anchors: [Vector3<f64>; 3],
    /// End-effector mass `m` (kg).
    pub end_effector_mass: f64,
    /// Motor inertia `J_m` (kg m²), rotor, shaft and drum.
    pub motor_inertia: f64,
    /// Motor viscous friction `f_v` (N m s/rad).
    pub motor_friction: f64,
    /// Drum radius `r` (m).
    pub drum_radius: f64,
    /// Cable axial stiffness `ES` (N).
    pub axial_stiffness: f64,
    /// Cable linear density `rho` (kg/m); Eq. 72 lumps `rho l / 3` on the end effector.
    pub cable_density: f64,
    /// Stiffness-proportional (Rayleigh) cable damping `beta` (s): `D_c = beta K_c`.
    pub cable_damping: f64,
    /// Gravity (m/s²).
    pub gravity: f64,
}

impl Default for Robot {
    /// Table 7, with the anchors `a1 = [-l/2, w/2, 0]`, `a2 = [l/2, w/2, 0]`, `a3 = [0, -w/2, 0]`
    /// of Section 4.4.1 and the defaults the thesis does not give (cable density 0, damping 2e-3 s).
    fn default() -> Self {
        Robot::with_frame(1.78, 1.69, 1.95)
    }
}

impl Robot {
    /// Table 7 values on a frame of the given size, anchors as in Section 4.4.1.
    pub fn with_frame(length: f64, width: f64, height: f64) -> Self {
        Robot {
            frame_length: length,
            frame_width: width,
            frame_height: height,
            anchors: default_anchors(length, width),
            end_effector_mass: 10.0,
            motor_inertia: 2.6e-5,
            motor_friction: 5e-3,
            drum_radius: 0.036,
            axial_stiffness: 24.9e3,
            cable_density: 0.0,
            cable_damping: 2e-3,
            gravity: GRAVITY,
        }
    }

    /// Gravity as a vector `g = [0, 0, -g]` (Eq. 64).
    pub fn gravity_vector(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.gravity)
    }

    /// Check the parameters: positive sizes and masses, anchors spanning a triangle.
    pub fn validate(&self) -> Result<(), CsprError> {
        let positive = [
            ("frame_length", self.frame_length),
            ("frame_width", self.frame_width),
            ("frame_height", self.frame_height),
            ("end_effector_mass", self.end_effector_mass),
            ("motor_inertia", self.motor_inertia),
            ("drum_radius", self.drum_radius),
            ("axial_stiffness", self.axial_stiffness),
            ("gravity", self.gravity),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(CsprError::Parameter {
                    name,
                    message: "must be positive and finite".into(),
                });
            }
        }
        let nonneg = [
            ("motor_friction", self.motor_friction),
            ("cable_density", self.cable_density),
            ("cable_damping", self.cable_damping),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CsprError::Parameter {
                    name,
                    message: "must be non-negative and finite".into(),
                });
            }
        }
        let [a1, a2, a3] = &self.anchors;
        let area = 0.5 * (a2 - a1).cross(&(a3 - a1)).norm();
        let scale = (a2 - a1).norm().max((a3 - a1).norm()).max(1e-9);
        if !(area.is_finite() && area > 1e-3 * scale * scale) {
            return Err(CsprError::Anchors {
                message:
                    "the three exit points are (nearly) collinear: they do not span a workspace"
                        .into(),
            });
        }
        Ok(())
    }

    /// Cable vectors `p - a_i`, lengths `|p - a_i|` (Eq. 66) and unit vectors: the columns of `V(p)`.
    pub fn cables(&self, p: &Vector3<f64>) -> CableGeometry {
        let mut lengths = [0.0; 3];
        let mut v = Matrix3::zeros();
        for i in 0..3 {
            let d = p - self.anchors[i];
            let l = d.norm();
            lengths[i] = l;
            v.set_column(i, &(d / l));
        }
        CableGeometry { lengths, v }
    }

    /// Whether `p` lies in the frame (`|x| <= l/2`, `|y| <= w/2`, `-h <= z`) below every exit point.
    pub fn in_workspace(&self, p: &Vector3<f64>) -> bool {
        let top = self
            .anchors
            .iter()
            .map(|a| a.z)
            .fold(f64::INFINITY, f64::min);
        p.x.abs() <= 0.5 * self.frame_length + 1e-12
            && p.y.abs() <= 0.5 * self.frame_width + 1e-12
            && p.z >= -self.frame_height - 1e-12
            && p.z < top - 1e-6
    }

    /// Forward kinematics from the three cable lengths `rho_i` (Eq. 97 for the default anchors,
    /// three-sphere intersection in general), the solution below the exit points.
    ///
    /// Returns `None` when the spheres do not meet (lengths inconsistent with the geometry).
    pub fn forward_kinematics(&self, rho: &[f64; 3]) -> Option<Vector3<f64>> {
        let [a1, a2, a3] = &self.anchors;
        // Frame on the anchors: e_x along a1->a2, e_y in the anchor plane, e_z normal, pointing down
        // the side where the end effector hangs (negative world z).
        let d = (a2 - a1).norm();
        let ex = (a2 - a1) / d;
        let t = a3 - a1;
        let i = ex.dot(&t);
        let ey_raw = t - ex * i;
        let j = ey_raw.norm();
        let ey = ey_raw / j;
        let mut ez = ex.cross(&ey);
        if ez.z > 0.0 {
            ez = -ez;
        }
        let (r1, r2, r3) = (rho[0] * rho[0], rho[1] * rho[1], rho[2] * rho[2]);
        let x = (r1 - r2 + d * d) / (2.0 * d);
        let y = (r1 - r3 + i * i + j * j) / (2.0 * j) - i / j * x;
        let zz = r1 - x * x - y * y;
        if zz.is_nan() || zz < 0.0 {
            return None;
        }
        Some(a1 + ex * x + ey * y + ez * zz.sqrt())
    }

    /// The thesis's closed form Eq. 97 (valid only for the default anchors).
    pub fn forward_kinematics_eq97(&self, rho: &[f64; 3]) -> Option<Vector3<f64>> {
        let (l, w) = (self.frame_length, self.frame_width);
        let (r1, r2, r3) = (rho[0] * rho[0], rho[1] * rho[1], rho[2] * rho[2]);
        let x = (r1 - r2) / (2.0 * l);
        let y = (-2.0 * r1 - 2.0 * r2 + 4.0 * r3 + l * l) / (8.0 * w);
        let zz = r3 - x * x - (y + w / 2.0).powi(2);
        if zz.is_nan() || zz < 0.0 {
            return None;
        }
        Some(Vector3::new(x, y, -zz.sqrt()))
    }

    /// Static cable tensions holding the end effector at `p` with acceleration `acc`:
    /// `m p'' = m g - V(p) T` (Eq. 74) solved for `T`. `None` where `V(p)` is singular.
    pub fn tensions_for(&self, p: &Vector3<f64>, acc: &Vector3<f64>) -> Option<Vector3<f64>> {
        let geo = self.cables(p);
        let rhs = (self.gravity_vector() - acc) * self.end_effector_mass;
        geo.v.lu().solve(&rhs)
    }

    /// Reflected inertia `J / r²` (kg) of a motor at its cable.
    pub fn reflected_inertia(&self) -> f64 {
        self.motor_inertia / (self.drum_radius * self.drum_radius)
    }
}

/// The anchors of Section 4.4.1 for a frame of length `l` and width `w`.
pub fn default_anchors(l: f64, w: f64) -> [Vector3<f64>; 3] {
    [
        Vector3::new(-0.5 * l, 0.5 * w, 0.0),
        Vector3::new(0.5 * l, 0.5 * w, 0.0),
        Vector3::new(0.0, -0.5 * w, 0.0),
    ]
}

/// Cable lengths and unit vectors at one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CableGeometry {
    /// `|p - a_i|` (m).
    pub lengths: [f64; 3],
    /// `V(p)`: column `i` is the unit vector `(p - a_i) / |p - a_i|` (Eq. 74, 76).
    pub v: Matrix3<f64>,
}

/// Motor angles, speeds and accelerations that make rigid cables follow a reference
/// `(p, p', p'')`: Eq. 65-66 inverted, `theta_i = (l_i0 - |p - a_i|) / r`, and its derivatives.
pub fn motor_kinematics(
    robot: &Robot,
    l0: &[f64; 3],
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    a: &Vector3<f64>,
) -> [(f64, f64, f64); 3] {
    let geo = robot.cables(p);
    let r = robot.drum_radius;
    std::array::from_fn(|i| {
        let u = geo.v.column(i);
        let l = geo.lengths[i];
        let ld = u.dot(v);
        let ldd = u.dot(a) + (v.norm_squared() - ld * ld) / l;
        ((l0[i] - l) / r, -ld / r, -ldd / r)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Forward kinematics inverts the inverse kinematics (Eq. 66) everywhere below the anchors,
        /// in the general form and in the thesis's Eq. 97.
        #[test]
        fn forward_of_inverse_is_identity(
            x in -0.85f64..0.85, y in -0.8f64..0.8, z in -1.95f64..-0.05,
        ) {
            let robot = Robot::default();
            let p = Vector3::new(x, y, z);
            let rho = robot.cables(&p).lengths;
            let q = robot.forward_kinematics(&rho).unwrap();
            prop_assert!((q - p).norm() < 1e-9, "{q} vs {p}");
            let q97 = robot.forward_kinematics_eq97(&rho).unwrap();
            prop_assert!((q97 - p).norm() < 1e-9, "{q97} vs {p}");
        }

        /// The same for random (tilted) anchors.
        #[test]
        fn forward_of_inverse_general_anchors(
            ax in -1.0f64..-0.3, bx in 0.3f64..1.0, cy in -1.0f64..-0.3, tilt in -0.1f64..0.1,
            x in -0.2f64..0.2, y in -0.2f64..0.2, z in -1.5f64..-0.3,
        ) {
            let robot = Robot {
                anchors: [
                    Vector3::new(ax, 0.6, 0.0),
                    Vector3::new(bx, 0.5, tilt),
                    Vector3::new(0.1, cy, -tilt),
                ],
                ..Robot::default()
            };
            let p = Vector3::new(x, y, z);
            let q = robot.forward_kinematics(&robot.cables(&p).lengths).unwrap();
            prop_assert!((q - p).norm() < 1e-8);
        }
    }

    #[test]
    fn static_tensions_balance_gravity_and_motor_kinematics_match_differences() {
        let robot = Robot::default();
        let p = Vector3::new(0.1, 0.2, -1.0);
        let t = robot.tensions_for(&p, &Vector3::zeros()).unwrap();
        let geo = robot.cables(&p);
        let residual = robot.gravity_vector() * robot.end_effector_mass - geo.v * t;
        assert!(residual.norm() < 1e-10);
        assert!(t.iter().all(|&ti| ti > 0.0));
        // theta', theta'' against central differences along p(t) = p0 + v t + a t²/2.
        let (v, a) = (Vector3::new(0.3, -0.2, 0.5), Vector3::new(-1.0, 0.4, 2.0));
        let l0 = geo.lengths;
        let at = |t: f64| {
            motor_kinematics(
                &robot,
                &l0,
                &(p + v * t + a * (0.5 * t * t)),
                &(v + a * t),
                &a,
            )
        };
        let h = 1e-5;
        let (m, c, pl) = (at(-h), at(0.0), at(h));
        for i in 0..3 {
            assert!(((pl[i].0 - m[i].0) / (2.0 * h) - c[i].1).abs() < 1e-6);
            assert!(((pl[i].1 - m[i].1) / (2.0 * h) - c[i].2).abs() < 1e-4);
        }
    }

    #[test]
    fn collinear_anchors_are_rejected() {
        let mut robot = Robot::default();
        robot.anchors[2] = Vector3::new(0.0, 0.845, 0.0);
        assert!(matches!(robot.validate(), Err(CsprError::Anchors { .. })));
        assert!(Robot::default().validate().is_ok());
    }
}
