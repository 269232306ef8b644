//! The simulated robot: rigid cables (Eq. 69, holonomic constraints between end effector and
//! motors) or penalty-flexible cables (Eq. 71-72), with unilateral cables, in the 12 states
//! `[p; p'; theta; theta']`.
//!
//! Both models keep the motor angles as states. With rigid cables every taut cable is the
//! constraint `phi_i = |p - a_i| - (l_i0 - r theta_i) = 0`, its tension the Lagrange multiplier
//! `T_i` of Eq. 63; eliminating the multipliers of all three cables gives exactly the minimal ODE
//! of Eq. 69 (tested against it). A unilateral cable leaves the active set when its multiplier would
//! be negative (it goes slack, its motor spins free) and re-engages with a plastic impact when it is
//! pulled straight again. Drift of the constraints is held by Baumgarte stabilisation.
//!
//! With flexible cables the multiplier becomes the penalty force of Eq. 70/71: `T_i = k_i phi_i +
//! c_i phi_i'` with `k_i = ES / L_i`, `c_i = beta k_i` (Rayleigh, stiffness proportional),
//! `L_i = l_i0 - r theta_i` the unstretched length, and the stretch `phi_i` written as a
//! difference of lengths (ERRATA item 19: Eqs. 67/73 as printed are not dimensionally consistent).
//! A unilateral cable pushes nothing: `T_i = max(k_i phi_i + c_i phi_i', 0)`. The cable mass
//! `rho L_i / 3` of Eq. 72 enters the mass matrix as `J^T M_c J`.

use nalgebra::{Matrix3, Matrix6, SVector, Vector3, Vector6};

use super::robot::Robot;

/// Plant state `[p; p'; theta; theta']`.
pub type State = SVector<f64, 12>;

/// Which cable model the simulator integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CableModel {
    /// Inextensible cables (Eq. 69).
    Rigid,
    /// Axially flexible cables, penalty formulation (Eq. 71).
    Flexible,
}

impl CableModel {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            CableModel::Rigid => "rigid",
            CableModel::Flexible => "flexible",
        }
    }
}

/// Baumgarte stabilisation of the rigid constraints: `phi'' + 2 w phi' + w² phi = 0`.
const BAUMGARTE: f64 = 200.0;
/// A rigid cable counts as taut while `phi > -SLACK_TOLERANCE` (m).
const SLACK_TOLERANCE: f64 = 1e-7;

/// The simulated plant: robot, cable model, unloaded lengths `l_i0` (at `theta = 0`).
#[derive(Debug, Clone)]
pub struct CablePlant {
    /// Robot parameters.
    pub robot: Robot,
    /// Cable model.
    pub model: CableModel,
    /// Whether cables can go slack (`T >= 0`); bilateral cables may push.
    pub unilateral: bool,
    /// Cable lengths at `theta = 0` (m).
    pub l0: [f64; 3],
}

/// Accelerations and tensions at one state.
#[derive(Debug, Clone, Copy)]
pub struct Evaluation {
    /// `d/dt` of the state.
    pub derivative: State,
    /// Cable tensions (N).
    pub tension: [f64; 3],
    /// Which cables are slack.
    pub slack: [bool; 3],
}

/// `(phi, phi', kappa, V, free lengths)` of the three cables at one state.
type Constraint = ([f64; 3], [f64; 3], [f64; 3], Matrix3<f64>, [f64; 3]);

/// Split a state into its four 3-vectors.
pub fn parts(x: &State) -> [Vector3<f64>; 4] {
    std::array::from_fn(|k| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]))
}

/// Assemble a state from `p, p', theta, theta'`.
pub fn assemble(p: &Vector3<f64>, v: &Vector3<f64>, th: &Vector3<f64>, w: &Vector3<f64>) -> State {
    let mut x = State::zeros();
    for i in 0..3 {
        x[i] = p[i];
        x[3 + i] = v[i];
        x[6 + i] = th[i];
        x[9 + i] = w[i];
    }
    x
}

impl CablePlant {
    /// Constraint values `phi_i`, their rates `phi_i'` and the velocity terms
    /// `kappa_i = (|p'|² - (u_i . p')²) / |p - a_i|` of `phi_i'' = u_i . p'' + kappa_i + r theta_i''`.
    fn constraint(&self, x: &State) -> Constraint {
        let [p, v, th, w] = parts(x);
        let geo = self.robot.cables(&p);
        let r = self.robot.drum_radius;
        let mut phi = [0.0; 3];
        let mut rate = [0.0; 3];
        let mut kappa = [0.0; 3];
        let mut free = [0.0; 3];
        for i in 0..3 {
            let u = geo.v.column(i);
            let ud = u.dot(&v);
            free[i] = self.l0[i] - r * th[i];
            phi[i] = geo.lengths[i] - free[i];
            rate[i] = ud + r * w[i];
            kappa[i] = (v.norm_squared() - ud * ud) / geo.lengths[i];
        }
        (phi, rate, kappa, geo.v, free)
    }

    /// State derivative under motor torques `tau` (N m).
    pub fn evaluate(&self, x: &State, tau: &Vector3<f64>) -> Evaluation {
        match self.model {
            CableModel::Rigid => self.evaluate_rigid(x, tau),
            CableModel::Flexible => self.evaluate_flexible(x, tau),
        }
    }

    fn evaluate_rigid(&self, x: &State, tau: &Vector3<f64>) -> Evaluation {
        let rb = &self.robot;
        let (m, jm, fv, r) = (
            rb.end_effector_mass,
            rb.motor_inertia,
            rb.motor_friction,
            rb.drum_radius,
        );
        let [_, _, _, w] = parts(x);
        let (phi, rate, kappa, vm, _) = self.constraint(x);
        let g = rb.gravity_vector();
        // G T = rhs on the taut set (see the module docs).
        let mut gm = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        for i in 0..3 {
            let ui = vm.column(i);
            for j in 0..3 {
                gm[(i, j)] = ui.dot(&vm.column(j)) / m;
            }
            gm[(i, i)] += r * r / jm;
            let target = -2.0 * BAUMGARTE * rate[i] - BAUMGARTE * BAUMGARTE * phi[i];
            rhs[i] = ui.dot(&g) + kappa[i] + r / jm * (tau[i] - fv * w[i]) - target;
        }
        let candidates: [bool; 3] =
            std::array::from_fn(|i| !self.unilateral || phi[i] > -SLACK_TOLERANCE);
        let tension = if self.unilateral {
            solve_complementarity(&gm, &rhs, candidates)
        } else {
            solve_subset(&gm, &rhs, [true; 3]).unwrap_or([0.0; 3])
        };
        let slack = std::array::from_fn(|i| self.unilateral && tension[i] <= 0.0);
        Evaluation {
            derivative: self.derivative(x, tau, &tension, &vm),
            tension,
            slack,
        }
    }

    fn evaluate_flexible(&self, x: &State, tau: &Vector3<f64>) -> Evaluation {
        let rb = &self.robot;
        let (phi, rate, kappa, vm, free) = self.constraint(x);
        let mut tension = [0.0; 3];
        let mut slack = [false; 3];
        for i in 0..3 {
            let k = rb.axial_stiffness / free[i].max(1e-6);
            let t = k * phi[i] + rb.cable_damping * k * rate[i];
            if self.unilateral && t <= 0.0 {
                slack[i] = true;
            } else {
                tension[i] = t;
            }
        }
        if rb.cable_density == 0.0 {
            return Evaluation {
                derivative: self.derivative(x, tau, &tension, &vm),
                tension,
                slack,
            };
        }
        // Eq. 71 with cable mass: (M + J^T M_c J) q'' = f - J^T (M_c J' q' + T).
        let (m, jm, fv, r) = (
            rb.end_effector_mass,
            rb.motor_inertia,
            rb.motor_friction,
            rb.drum_radius,
        );
        let [_, v, _, w] = parts(x);
        let mut mass = Matrix6::from_diagonal(&Vector6::new(m, m, m, jm, jm, jm));
        let g = rb.gravity_vector();
        let mut f = Vector6::new(m * g.x, m * g.y, m * g.z, 0.0, 0.0, 0.0);
        for i in 0..3 {
            f[3 + i] = tau[i] - fv * w[i];
        }
        for i in 0..3 {
            let mut jrow = Vector6::zeros();
            for c in 0..3 {
                jrow[c] = vm[(c, i)];
            }
            jrow[3 + i] = r;
            let mc = rb.cable_density * free[i].max(0.0) / 3.0;
            mass += jrow * jrow.transpose() * mc;
            f -= jrow * (mc * kappa[i] + tension[i]);
        }
        let acc = mass
            .cholesky()
            .map(|c| c.solve(&f))
            .unwrap_or(Vector6::zeros());
        let mut d = State::zeros();
        for i in 0..3 {
            d[i] = v[i];
            d[3 + i] = acc[i];
            d[6 + i] = w[i];
            d[9 + i] = acc[3 + i];
        }
        Evaluation {
            derivative: d,
            tension,
            slack,
        }
    }

    /// `p'' = g - V T / m`, `theta'' = (tau - f_v theta' - r T) / J` (Eqs. 74, 94).
    fn derivative(
        &self,
        x: &State,
        tau: &Vector3<f64>,
        tension: &[f64; 3],
        vm: &Matrix3<f64>,
    ) -> State {
        let rb = &self.robot;
        let [_, v, _, w] = parts(x);
        let t = Vector3::new(tension[0], tension[1], tension[2]);
        let acc = rb.gravity_vector() - vm * t / rb.end_effector_mass;
        let mut d = State::zeros();
        for i in 0..3 {
            d[i] = v[i];
            d[3 + i] = acc[i];
            d[6 + i] = w[i];
            d[9 + i] =
                (tau[i] - rb.motor_friction * w[i] - rb.drum_radius * t[i]) / rb.motor_inertia;
        }
        d
    }

    /// Rigid unilateral cables: after a step, a slack cable pulled straight again (`phi >= 0`
    /// while lengthening) stops with a plastic impact, shared by the taut cables.
    pub fn impact(&self, x: &mut State) {
        if self.model != CableModel::Rigid || !self.unilateral {
            return;
        }
        let (phi, rate, _, vm, _) = self.constraint(x);
        let rb = &self.robot;
        let (m, jm, r) = (rb.end_effector_mass, rb.motor_inertia, rb.drum_radius);
        let hit: [bool; 3] = std::array::from_fn(|i| phi[i] > -SLACK_TOLERANCE && rate[i] > 0.0);
        if !hit.iter().any(|&h| h) {
            return;
        }
        let mut gm = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                gm[(i, j)] = vm.column(i).dot(&vm.column(j)) / m;
            }
            gm[(i, i)] += r * r / jm;
            rhs[i] = rate[i];
        }
        let imp = solve_complementarity(&gm, &rhs, hit);
        let lam = Vector3::new(imp[0], imp[1], imp[2]);
        let dv = -(vm * lam) / m;
        for i in 0..3 {
            x[3 + i] += dv[i];
            x[9 + i] -= r / jm * lam[i];
        }
    }

    /// Static equilibrium of the end effector with the motors locked at `theta`: the pose where
    /// the cable forces balance gravity (Newton on `m g - V(p) T(p) = 0`). For rigid cables it is
    /// the forward kinematics of the cable lengths.
    pub fn equilibrium(&self, theta: &Vector3<f64>, guess: &Vector3<f64>) -> Option<Vector3<f64>> {
        let rb = &self.robot;
        let free: [f64; 3] = std::array::from_fn(|i| self.l0[i] - rb.drum_radius * theta[i]);
        if self.model == CableModel::Rigid {
            return rb.forward_kinematics(&free);
        }
        let force = |p: &Vector3<f64>| {
            let geo = rb.cables(p);
            let mut f = rb.gravity_vector() * rb.end_effector_mass;
            for i in 0..3 {
                let t = rb.axial_stiffness * (geo.lengths[i] - free[i]) / free[i];
                f -= geo.v.column(i) * t;
            }
            f
        };
        let mut p = *guess;
        for _ in 0..50 {
            let f0 = force(&p);
            if f0.norm() < 1e-10 {
                return Some(p);
            }
            let h = 1e-7;
            let mut jac = Matrix3::zeros();
            for c in 0..3 {
                let mut q = p;
                q[c] += h;
                jac.set_column(c, &((force(&q) - f0) / h));
            }
            let step = jac.lu().solve(&(-f0))?;
            p += step;
        }
        (force(&p).norm() < 1e-6).then_some(p)
    }
}

/// Solve `G T = rhs` restricted to `set` (other tensions zero). `None` if singular.
fn solve_subset(gm: &Matrix3<f64>, rhs: &Vector3<f64>, set: [bool; 3]) -> Option<[f64; 3]> {
    let idx: Vec<usize> = (0..3).filter(|&i| set[i]).collect();
    let n = idx.len();
    let mut out = [0.0; 3];
    if n == 0 {
        return Some(out);
    }
    let mut a = nalgebra::DMatrix::zeros(n, n);
    let mut b = nalgebra::DVector::zeros(n);
    for (r, &i) in idx.iter().enumerate() {
        b[r] = rhs[i];
        for (c, &j) in idx.iter().enumerate() {
            a[(r, c)] = gm[(i, j)];
        }
    }
    let sol = a.lu().solve(&b)?;
    for (r, &i) in idx.iter().enumerate() {
        out[i] = sol[r];
    }
    Some(out)
}

/// The complementarity problem `w = G T - rhs >= 0`... written for tensions: find `T >= 0` on the
/// candidate cables with `G T = rhs` where `T > 0` and `(G T - rhs)_i >= 0` (the free cable would
/// not be stretched) where `T_i = 0`. Three unknowns: enumerate the active sets, largest first.
fn solve_complementarity(gm: &Matrix3<f64>, rhs: &Vector3<f64>, candidates: [bool; 3]) -> [f64; 3] {
    let mut best = [0.0; 3];
    let mut best_size = None;
    for mask in (0u8..8).rev() {
        let set: [bool; 3] = std::array::from_fn(|i| mask & (1 << i) != 0 && candidates[i]);
        if (0..3).any(|i| mask & (1 << i) != 0 && !candidates[i]) {
            continue;
        }
        let Some(t) = solve_subset(gm, rhs, set) else {
            continue;
        };
        if (0..3).any(|i| set[i] && t[i] < 0.0) {
            continue;
        }
        let tv = Vector3::new(t[0], t[1], t[2]);
        let w = gm * tv - rhs;
        // A cable left out must not be stretched by the motion: its constraint acceleration, with
        // the others' tensions, keeps it slack (w_i >= 0 means phi_i'' <= target).
        if (0..3).any(|i| candidates[i] && !set[i] && w[i] < -1e-9) {
            continue;
        }
        let size = set.iter().filter(|&&s| s).count();
        if best_size.is_none_or(|b| size > b) {
            best = t;
            best_size = Some(size);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cspr::robot::motor_kinematics;

    fn plant(model: CableModel, p0: &Vector3<f64>) -> CablePlant {
        let robot = Robot::default();
        let l0 = robot.cables(p0).lengths;
        CablePlant {
            robot,
            model,
            unilateral: true,
            l0,
        }
    }

    /// Eq. 69 written out on its own: `(m I + J/r² V V^T) p'' + J/r² V V'^T p' = m g - V/r (tau -
    /// f_v theta')`, `theta' = -V^T p' / r`.
    fn eq69_acceleration(
        rb: &Robot,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        tau: &Vector3<f64>,
    ) -> Vector3<f64> {
        let geo = rb.cables(p);
        let vm = geo.v;
        let r = rb.drum_radius;
        let jr = rb.motor_inertia / (r * r);
        let mut vdot = Matrix3::zeros();
        for i in 0..3 {
            let u = vm.column(i);
            vdot.set_column(i, &((v - u * u.dot(v)) / geo.lengths[i]));
        }
        let thd = -(vm.transpose() * v) / r;
        let lhs = Matrix3::identity() * rb.end_effector_mass + vm * vm.transpose() * jr;
        let rhs = rb.gravity_vector() * rb.end_effector_mass
            - vm * (tau - thd * rb.motor_friction) / r
            - vm * vdot.transpose() * v * jr;
        lhs.lu().solve(&rhs).unwrap()
    }

    #[test]
    fn rigid_model_is_eq69_on_the_constraint_manifold() {
        let p = Vector3::new(0.1, 0.25, -0.9);
        let pl = plant(CableModel::Rigid, &p);
        let v = Vector3::new(0.4, -0.3, 0.2);
        let mk = motor_kinematics(&pl.robot, &pl.l0, &p, &v, &Vector3::zeros());
        let th = Vector3::new(mk[0].0, mk[1].0, mk[2].0);
        let w = Vector3::new(mk[0].1, mk[1].1, mk[2].1);
        let x = assemble(&p, &v, &th, &w);
        let tau = Vector3::new(1.2, 1.0, 1.4);
        let e = pl.evaluate(&x, &tau);
        let acc = Vector3::new(e.derivative[3], e.derivative[4], e.derivative[5]);
        let expect = eq69_acceleration(&pl.robot, &p, &v, &tau);
        assert!(
            (acc - expect).norm() < 1e-9 * expect.norm().max(1.0),
            "{acc} vs {expect}"
        );
        assert!(e.tension.iter().all(|&t| t > 0.0));
    }

    #[test]
    fn holding_torque_is_static_equilibrium_for_both_models() {
        let p = Vector3::new(-0.1, 0.3, -1.2);
        for model in [CableModel::Rigid, CableModel::Flexible] {
            let pl = plant(model, &p);
            let pe = pl.equilibrium(&Vector3::zeros(), &p).unwrap();
            let t = pl.robot.tensions_for(&pe, &Vector3::zeros()).unwrap();
            let x = assemble(&pe, &Vector3::zeros(), &Vector3::zeros(), &Vector3::zeros());
            let e = pl.evaluate(&x, &(t * pl.robot.drum_radius));
            assert!(
                e.derivative.norm() < 1e-8,
                "{model:?}: {}",
                e.derivative.norm()
            );
        }
    }

    /// Static sag of the flexible model against the closed form: for small stretch, the end
    /// effector moves by `delta = (V K V^T)^-1 m g` with `K = diag(ES / l_i)` (stiffness of the
    /// three springs projected on their directions).
    #[test]
    fn flexible_static_sag_matches_the_linear_spring_closed_form() {
        let p = Vector3::new(0.05, 0.3, -1.0);
        let pl = plant(CableModel::Flexible, &p);
        let pe = pl.equilibrium(&Vector3::zeros(), &p).unwrap();
        let geo = pl.robot.cables(&p);
        let k = Matrix3::from_diagonal(&Vector3::from_fn(|i, _| {
            pl.robot.axial_stiffness / geo.lengths[i]
        }));
        // Cables already carrying tension also have a geometric (string) stiffness T / l across them;
        // it is second order here (T/l ~ 30 N/m against ES/l ~ 2e4 N/m): tolerance 1 %.
        let delta = (geo.v * k * geo.v.transpose())
            .lu()
            .solve(&(pl.robot.gravity_vector() * pl.robot.end_effector_mass))
            .unwrap();
        let got = pe - p;
        assert!(
            (got - delta).norm() < 0.01 * delta.norm(),
            "{got} vs {delta}"
        );
        assert!(
            delta.norm() > 1e-4,
            "sag of {} m is too small to test",
            delta.norm()
        );
    }

    /// Energy with no friction and no damping, the motors driven by constant torques: kinetic
    /// energy plus gravity, motor work and spring potential is conserved. Rigid cables (bilateral,
    /// the motors moving with the end effector) and flexible cables with the motors held (very large
    /// inertia: `T = ES phi / L` with the free length `L` changing is not a potential force).
    fn energy_drift(model: CableModel, motor_inertia: f64, torque_scale: f64) -> (f64, f64) {
        let p = Vector3::new(0.0, 0.3, -1.0);
        let mut pl = plant(model, &p);
        pl.robot.motor_friction = 0.0;
        pl.robot.cable_damping = 0.0;
        pl.robot.motor_inertia = motor_inertia;
        pl.unilateral = false;
        let rb = pl.robot.clone();
        let t0 = rb.tensions_for(&p, &Vector3::zeros()).unwrap();
        let tau = t0 * rb.drum_radius * torque_scale;
        let energy = |x: &State| {
            let [p, v, th, w] = parts(x);
            let geo = rb.cables(&p);
            let mut e = 0.5 * rb.end_effector_mass * v.norm_squared()
                + 0.5 * rb.motor_inertia * w.norm_squared()
                + rb.end_effector_mass * rb.gravity * p.z
                - tau.dot(&th);
            if model == CableModel::Flexible {
                for i in 0..3 {
                    let free = pl.l0[i] - rb.drum_radius * th[i];
                    let phi = geo.lengths[i] - free;
                    e += 0.5 * rb.axial_stiffness * phi * phi / free;
                }
            }
            e
        };
        let mut x = assemble(
            &p,
            &Vector3::new(0.05, -0.02, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        if model == CableModel::Rigid {
            // Start on the velocity constraint: theta' = -V^T p' / r.
            let w =
                -(rb.cables(&p).v.transpose() * Vector3::new(0.05, -0.02, 0.0)) / rb.drum_radius;
            x = assemble(&p, &Vector3::new(0.05, -0.02, 0.0), &Vector3::zeros(), &w);
        }
        let e0 = energy(&x);
        let h = 5e-5;
        let mut f = |_t: f64, s: &State| pl.evaluate(s, &tau).derivative;
        for k in 0..10000 {
            x = crate::numeric::rk4_step(&mut f, k as f64 * h, &x, h);
        }
        ((energy(&x) - e0).abs(), (parts(&x)[0] - p).norm())
    }

    #[test]
    fn models_conserve_energy_without_dissipation() {
        let (drift, moved) = energy_drift(CableModel::Rigid, 2.6e-5, 0.95);
        assert!(
            moved > 1e-2,
            "the rigid test must move the robot ({moved} m)"
        );
        assert!(drift < 1e-6, "rigid drift {drift} J");
        let (drift, moved) = energy_drift(CableModel::Flexible, 1e6, 1.0);
        assert!(
            moved > 1e-3,
            "the flexible test must move the robot ({moved} m)"
        );
        assert!(drift < 1e-6, "flexible drift {drift} J");
    }

    #[test]
    fn a_cable_pushed_slack_carries_no_tension() {
        let p = Vector3::new(0.0, 0.3, -1.0);
        let pl = plant(CableModel::Rigid, &p);
        // Motor 3 winds out hard: its cable goes slack, the other two carry the load.
        let t0 = pl.robot.tensions_for(&p, &Vector3::zeros()).unwrap();
        let mut tau = t0 * pl.robot.drum_radius;
        tau[2] = -5.0;
        let x = assemble(&p, &Vector3::zeros(), &Vector3::zeros(), &Vector3::zeros());
        let e = pl.evaluate(&x, &tau);
        assert!(e.slack[2] && e.tension[2] == 0.0 && e.tension[0] > 0.0 && e.tension[1] > 0.0);
        let flex = plant(CableModel::Flexible, &p);
        let mut xs = x;
        xs[2] += 0.01; // end effector 1 cm up: every cable shorter than its free length
        let e = flex.evaluate(&xs, &tau);
        assert!(e.slack.iter().all(|&s| s) && e.tension == [0.0; 3]);
    }
}
