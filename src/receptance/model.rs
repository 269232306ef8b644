//! The plant seen by the receptance method: its receptance vector `r(s) = H(s) B` (Eq. 53), its
//! open-loop poles, and a first-order realisation for the delay-equation solvers.
//!
//! Two descriptions are accepted:
//!
//! - [`SecondOrderSystem`]: `M q'' + D q' + K q = B u` (Eq. 50), `H(s) = (s^2 M + s D + K)^-1`.
//! - [`ModalSystem`]: `H(s) B = sum_k rho_k / (s - lambda_k)` over the poles and their conjugates,
//!   as identified from measured receptances; the residue vectors must sum to zero, as they do for
//!   any second-order system (`H(s) B ~ M^-1 B / s^2`), so that the velocity `s H(s) B` is strictly
//!   proper and the closed loop is a retarded delay equation.
//!
//! The first-order realisation is `z' = A z + b u`, `q = Cq z`, `q' = Cv z`.

use nalgebra::{DMatrix, DVector};

use super::{ReceptanceError, C64};
use crate::model::{ModelError, SecondOrder};

/// Relative distance below which a pole counts as lying on the imaginary axis.
const AXIS_TOL: f64 = 1e-9;

/// `z' = A z + b u`, `q = Cq z`, `q' = Cv z`: a real first-order realisation of the plant.
#[derive(Debug, Clone)]
pub struct StateSpace {
    /// State matrix (n x n).
    pub a: DMatrix<f64>,
    /// Input vector (n).
    pub b: DVector<f64>,
    /// Displacement output (N x n).
    pub cq: DMatrix<f64>,
    /// Velocity output (N x n).
    pub cv: DMatrix<f64>,
}

/// `M q'' + D q' + K q = B u` with symmetric positive-definite `M` (Eq. 50): a
/// [`SecondOrder`] system with one input column.
#[derive(Debug, Clone)]
pub struct SecondOrderSystem {
    system: SecondOrder,
}

impl SecondOrderSystem {
    /// Checks shapes, finiteness, symmetry and definiteness of the mass matrix and a nonzero input.
    pub fn new(
        mass: DMatrix<f64>,
        damping: DMatrix<f64>,
        stiffness: DMatrix<f64>,
        input: DVector<f64>,
    ) -> Result<Self, ReceptanceError> {
        let n = input.len();
        for (matrix, m) in [
            ("mass", &mass),
            ("damping", &damping),
            ("stiffness", &stiffness),
        ] {
            if m.nrows() != n || m.ncols() != n {
                return Err(ReceptanceError::Shape {
                    matrix,
                    rows: m.nrows(),
                    cols: m.ncols(),
                    expected: n,
                });
            }
            if m.iter().any(|v| !v.is_finite()) {
                return Err(ReceptanceError::NonFinite { what: matrix });
            }
        }
        if n == 0 {
            return Err(ReceptanceError::InputLength {
                len: 0,
                expected: mass.nrows().max(1),
            });
        }
        if input.iter().any(|v| !v.is_finite()) {
            return Err(ReceptanceError::NonFinite { what: "input" });
        }
        if input.iter().all(|v| *v == 0.0) {
            return Err(ReceptanceError::ZeroInput);
        }
        let input = DMatrix::from_column_slice(n, 1, input.as_slice());
        let system = SecondOrder::new(mass, damping, stiffness, input).map_err(|e| match e {
            // The same pair, reported from below the diagonal as this module always did.
            ModelError::NotSymmetric {
                row,
                col,
                asymmetry,
                ..
            } => ReceptanceError::MassNotSymmetric {
                row: col,
                col: row,
                difference: asymmetry,
            },
            ModelError::NonFinite { name } => ReceptanceError::NonFinite { what: name },
            _ => ReceptanceError::MassNotPositiveDefinite,
        })?;
        Ok(SecondOrderSystem { system })
    }

    /// The validated system (shared with [`crate::model::LinearPlant`]): `M`, `C`, `K` through it.
    pub fn system(&self) -> &SecondOrder {
        &self.system
    }
    /// The input column B.
    pub fn input(&self) -> DVector<f64> {
        self.system.input().column(0).into_owned()
    }

    fn state_space(&self) -> StateSpace {
        let n = self.system.dofs();
        let (a, e) = self.system.first_order();
        let b = e.column(0).into_owned();
        let mut cq = DMatrix::zeros(n, 2 * n);
        cq.view_mut((0, 0), (n, n)).fill_with_identity();
        let mut cv = DMatrix::zeros(n, 2 * n);
        cv.view_mut((0, n), (n, n)).fill_with_identity();
        StateSpace { a, b, cq, cv }
    }

    fn receptance(&self, s: C64) -> Option<DVector<C64>> {
        self.system.receptance(s, 0)
    }
}

/// `H(s) B = sum_k rho_k / (s - lambda_k)`: poles with `im >= 0` listed once, each complex one
/// standing for its conjugate pair with the conjugate residue.
#[derive(Debug, Clone)]
pub struct ModalSystem {
    poles: Vec<C64>,
    residues: Vec<DVector<C64>>,
}

impl ModalSystem {
    /// The poles, one per conjugate pair (`im >= 0`).
    pub fn poles(&self) -> &[C64] {
        &self.poles
    }

    /// The residue vector of each pole.
    pub fn residues(&self) -> &[DVector<C64>] {
        &self.residues
    }

    /// A pole with a negative imaginary part is replaced by its conjugate (and its residue by the
    /// conjugate residue). Residues of real poles must be real; all residues must sum to zero
    /// (relative tolerance `1e-6`).
    pub fn new(poles: Vec<C64>, residues: Vec<DVector<C64>>) -> Result<Self, ReceptanceError> {
        if poles.is_empty() {
            return Err(ReceptanceError::NoModes);
        }
        let n = residues.first().map_or(0, |r| r.len());
        if residues.len() != poles.len() {
            return Err(ReceptanceError::Setting {
                setting: "residues",
                message: format!(
                    "one residue vector per pole is needed: {} poles, {} residues",
                    poles.len(),
                    residues.len()
                ),
            });
        }
        let mut out_p = Vec::with_capacity(poles.len());
        let mut out_r = Vec::with_capacity(poles.len());
        let mut sum = DVector::<C64>::zeros(n);
        let mut total = 0.0;
        for (index, (p, r)) in poles.into_iter().zip(residues).enumerate() {
            if r.len() != n || n == 0 {
                return Err(ReceptanceError::ResidueLength {
                    index,
                    len: r.len(),
                    expected: n.max(1),
                });
            }
            if !(p.re.is_finite() && p.im.is_finite()) {
                return Err(ReceptanceError::NonFinite { what: "poles" });
            }
            if r.iter().any(|v| !(v.re.is_finite() && v.im.is_finite())) {
                return Err(ReceptanceError::NonFinite { what: "residues" });
            }
            let (p, r) = if p.im < 0.0 {
                (p.conj(), r.map(|v| v.conj()))
            } else {
                (p, r)
            };
            if p.im == 0.0 {
                if r.iter().any(|v| v.im.abs() > 1e-12 * v.norm().max(1e-300)) {
                    return Err(ReceptanceError::ComplexResidueOfRealPole { index });
                }
                sum += &r;
                total += r.norm();
            } else {
                sum += r.map(|v| C64::new(2.0 * v.re, 0.0));
                total += 2.0 * r.norm();
            }
            out_p.push(p);
            out_r.push(r);
        }
        if total == 0.0 {
            return Err(ReceptanceError::ZeroInput);
        }
        if sum.norm() > 1e-6 * total {
            return Err(ReceptanceError::ResiduesDoNotSumToZero {
                norm: sum.norm() / total,
            });
        }
        Ok(ModalSystem {
            poles: out_p,
            residues: out_r,
        })
    }

    /// The modal model of a second-order system (for tests and cross-checks): eigen-decomposition
    /// of its first-order form.
    pub fn from_second_order(sys: &SecondOrderSystem) -> Result<Self, ReceptanceError> {
        let ss = sys.state_space();
        let poles = open_loop_poles_of(&ss.a)?;
        let mut p_out = Vec::new();
        let mut r_out = Vec::new();
        for p in poles.into_iter().filter(|p| p.im >= 0.0) {
            // Residue of Cq (sI - A)^-1 b at a simple pole: limit (s - p) r(s), by a tiny offset.
            let eps = 1e-7 * p.norm().max(1.0);
            let s = p + C64::new(eps, 0.0);
            let r = sys
                .receptance(s)
                .ok_or(ReceptanceError::EigenvaluesFailed)?
                * C64::new(eps, 0.0);
            p_out.push(p);
            r_out.push(r);
        }
        Ok(ModalSystem {
            poles: p_out,
            residues: r_out,
        })
    }

    fn coordinates(&self) -> usize {
        self.residues[0].len()
    }

    fn receptance(&self, s: C64) -> Option<DVector<C64>> {
        let mut r = DVector::<C64>::zeros(self.coordinates());
        for (p, rho) in self.poles.iter().zip(&self.residues) {
            let d = s - p;
            if d.norm() == 0.0 {
                return None;
            }
            r.axpy(C64::new(1.0, 0.0) / d, rho, C64::new(1.0, 0.0));
            if p.im != 0.0 {
                let dc = s - p.conj();
                if dc.norm() == 0.0 {
                    return None;
                }
                for (ri, rho_i) in r.iter_mut().zip(rho.iter()) {
                    *ri += rho_i.conj() / dc;
                }
            }
        }
        Some(r)
    }

    /// Real realisation: a real pole is one state `x' = lambda x + u`; a complex pair is the real
    /// and imaginary part of `x' = lambda x + u`, whose contribution to `q` is `2 Re(rho x)`.
    fn state_space(&self) -> StateSpace {
        let n_coord = self.coordinates();
        let n: usize = self
            .poles
            .iter()
            .map(|p| if p.im == 0.0 { 1 } else { 2 })
            .sum();
        let mut a = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        let mut cq = DMatrix::zeros(n_coord, n);
        let mut cv = DMatrix::zeros(n_coord, n);
        let mut i = 0;
        for (p, rho) in self.poles.iter().zip(&self.residues) {
            if p.im == 0.0 {
                a[(i, i)] = p.re;
                b[i] = 1.0;
                for c in 0..n_coord {
                    cq[(c, i)] = rho[c].re;
                    cv[(c, i)] = rho[c].re * p.re; // + rho u: the feedthrough cancels in the sum
                }
                i += 1;
            } else {
                a[(i, i)] = p.re;
                a[(i, i + 1)] = -p.im;
                a[(i + 1, i)] = p.im;
                a[(i + 1, i + 1)] = p.re;
                b[i] = 1.0;
                for c in 0..n_coord {
                    let rl = rho[c] * p;
                    cq[(c, i)] = 2.0 * rho[c].re;
                    cq[(c, i + 1)] = -2.0 * rho[c].im;
                    cv[(c, i)] = 2.0 * rl.re;
                    cv[(c, i + 1)] = -2.0 * rl.im;
                }
                i += 2;
            }
        }
        StateSpace { a, b, cq, cv }
    }
}

/// A plant for the receptance method, validated, with its open-loop poles and realisation.
#[derive(Debug, Clone)]
pub struct ReceptancePlant {
    kind: PlantKind,
    poles: Vec<C64>,
    state_space: StateSpace,
}

#[derive(Debug, Clone)]
enum PlantKind {
    SecondOrder(SecondOrderSystem),
    Modal(ModalSystem),
}

impl ReceptancePlant {
    /// A plant from its matrices. Fails if an open-loop pole lies on the imaginary axis.
    pub fn second_order(sys: SecondOrderSystem) -> Result<Self, ReceptanceError> {
        let state_space = sys.state_space();
        let poles = open_loop_poles_of(&state_space.a)?;
        Self::finish(PlantKind::SecondOrder(sys), poles, state_space)
    }

    /// A plant from its modal model. Fails if an open-loop pole lies on the imaginary axis.
    pub fn modal(sys: ModalSystem) -> Result<Self, ReceptanceError> {
        let state_space = sys.state_space();
        let mut poles = Vec::new();
        for p in &sys.poles {
            poles.push(*p);
            if p.im != 0.0 {
                poles.push(p.conj());
            }
        }
        sort_rightmost_first(&mut poles);
        Self::finish(PlantKind::Modal(sys), poles, state_space)
    }

    fn finish(
        kind: PlantKind,
        poles: Vec<C64>,
        state_space: StateSpace,
    ) -> Result<Self, ReceptanceError> {
        if let Some(p) = poles
            .iter()
            .find(|p| p.re.abs() <= AXIS_TOL * p.norm().max(1.0))
        {
            return Err(ReceptanceError::OpenLoopPoleOnImaginaryAxis { re: p.re, im: p.im });
        }
        Ok(ReceptancePlant {
            kind,
            poles,
            state_space,
        })
    }

    /// N, the number of coordinates (length of `f` and `g`).
    pub fn coordinates(&self) -> usize {
        self.state_space.cq.nrows()
    }

    /// States of the first-order realisation (`2 N` for a second-order system).
    pub fn states(&self) -> usize {
        self.state_space.a.nrows()
    }

    /// Open-loop poles, conjugates included, rightmost first.
    pub fn open_loop_poles(&self) -> &[C64] {
        &self.poles
    }

    /// Number of open-loop poles in the right half-plane (P of the Nyquist criterion).
    pub(crate) fn unstable_open_loop_poles(&self) -> usize {
        self.poles.iter().filter(|p| p.re > 0.0).count()
    }

    /// The first-order realisation.
    pub(crate) fn state_space(&self) -> &StateSpace {
        &self.state_space
    }

    /// The matrices, when the plant was given by them.
    pub fn as_second_order(&self) -> Option<&SecondOrderSystem> {
        match &self.kind {
            PlantKind::SecondOrder(s) => Some(s),
            PlantKind::Modal(_) => None,
        }
    }

    /// `r(s) = H(s) B` (Eq. 53); `None` at an open-loop pole.
    pub fn receptance(&self, s: C64) -> Option<DVector<C64>> {
        match &self.kind {
            PlantKind::SecondOrder(sys) => sys.receptance(s),
            PlantKind::Modal(sys) => sys.receptance(s),
        }
    }

    /// The largest modulus of the open-loop poles: a frequency scale of the plant (rad/s).
    pub(crate) fn frequency_scale(&self) -> f64 {
        self.poles.iter().map(|p| p.norm()).fold(0.0, f64::max)
    }
}

fn open_loop_poles_of(a: &DMatrix<f64>) -> Result<Vec<C64>, ReceptanceError> {
    let mut poles =
        crate::numeric::eigenvalues(a.clone()).ok_or(ReceptanceError::EigenvaluesFailed)?;
    // Eigenvalues of a real matrix come in exact conjugate pairs; clean up the rounding.
    for p in poles.iter_mut() {
        if p.im.abs() <= 1e-13 * p.norm() {
            p.im = 0.0;
        }
    }
    sort_rightmost_first(&mut poles);
    Ok(poles)
}

/// Sort by decreasing real part, then by decreasing imaginary part (a pair's upper root first).
pub(crate) fn sort_rightmost_first(v: &mut [C64]) {
    v.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{dmatrix, dvector};

    /// The arm model of ERRATA item 1 (reproduces the Chapter 3 numbers), B = [1, 0].
    pub(crate) fn errata_arm() -> SecondOrderSystem {
        SecondOrderSystem::new(
            dmatrix![4.7364e-3, 2.7733e-4; 2.7733e-4, 1.6855e-4],
            dmatrix![1.1985e-2, 4.0453e-4; 4.0453e-4, 3.0140e-4],
            dmatrix![0.44579, -0.17717; -0.17717, 0.19352],
            dvector![1.0, 0.0],
        )
        .unwrap()
    }

    /// Table 1 with Eqs. 45-48 as printed (ERRATA item 1: another valid test system).
    pub(crate) fn table1_arm() -> SecondOrderSystem {
        let (m1, m2, l1, l2, j1, j2, menc, mb, g, jm, jd, ks) = (
            0.05, 0.021, 0.16, 0.15, 4.27e-4, 1.58e-4, 0.10, 0.025, 9.81, 2.70e-5, 1.08e-5, 0.1772,
        );
        let m11 = jm + jd + j1 + (m2 + menc + mb) * l1 * l1;
        let m12 = 0.5 * m2 * l1 * l2;
        SecondOrderSystem::new(
            dmatrix![m11, m12; m12, j2],
            dmatrix![6.30e-3, 4.00e-4; 4.00e-4, 3.00e-4],
            dmatrix![ks + (0.5 * m1 + menc + mb + m2) * g * l1, -ks; -ks, ks + 0.5 * m2 * g * l2],
            dvector![1.0, 0.0],
        )
        .unwrap()
    }

    #[test]
    fn open_loop_poles_of_the_errata_arm_match_table_3() {
        // Table 3, "Open-Loop Poles": -1.197 +/- 7.122j, -1.037 +/- 38.177j (3 significant digits).
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let p = plant.open_loop_poles();
        let expect = [
            (-1.037, 38.177),
            (-1.037, -38.177),
            (-1.197, 7.122),
            (-1.197, -7.122),
        ];
        assert_eq!(p.len(), 4);
        for (pi, (re, im)) in p.iter().zip(expect) {
            assert!(
                (pi.re - re).abs() < 0.0015 && (pi.im - im).abs() < 0.0015 * im.abs().max(1.0),
                "{pi}"
            );
        }
    }

    #[test]
    fn table_1_as_printed_gives_the_errata_poles() {
        // ERRATA item 1: Table 1 with Eqs. 45-48 gives -0.761 +/- 7.596j and -0.949 +/- 39.434j.
        let plant = ReceptancePlant::second_order(table1_arm()).unwrap();
        let p = plant.open_loop_poles();
        assert!(
            (p[0].re + 0.761).abs() < 1e-3 && (p[0].im - 7.596).abs() < 1e-3,
            "{p:?}"
        );
        assert!(
            (p[2].re + 0.949).abs() < 1e-3 && (p[2].im - 39.434).abs() < 1e-3,
            "{p:?}"
        );
    }

    #[test]
    fn receptance_solves_the_dynamic_stiffness() {
        let sys = errata_arm();
        let plant = ReceptancePlant::second_order(sys.clone()).unwrap();
        let s = C64::new(-0.3, 12.0);
        let r = plant.receptance(s).unwrap();
        let m = sys.system();
        let z = DMatrix::from_fn(2, 2, |i, j| {
            s * s * m.mass()[(i, j)] + s * m.damping()[(i, j)] + m.stiffness()[(i, j)]
        });
        let back = z * &r;
        assert!((back[0] - 1.0).norm() < 1e-12 && back[1].norm() < 1e-12);
        // And agrees with the realisation Cq (sI - A)^-1 b.
        let ss = plant.state_space();
        let n = ss.a.nrows();
        let si_a = DMatrix::from_fn(n, n, |i, j| if i == j { s } else { C64::new(0.0, 0.0) })
            - ss.a.map(|v| C64::new(v, 0.0));
        let x = si_a.lu().solve(&ss.b.map(|v| C64::new(v, 0.0))).unwrap();
        let r2 = ss.cq.map(|v| C64::new(v, 0.0)) * &x;
        let v2 = ss.cv.map(|v| C64::new(v, 0.0)) * &x;
        assert!((r2 - &r).norm() < 1e-12 * r.norm());
        assert!((v2 - r * s).norm() < 1e-10);
    }

    #[test]
    fn modal_model_reproduces_the_receptance_and_realisation() {
        let sys = errata_arm();
        let direct = ReceptancePlant::second_order(sys.clone()).unwrap();
        let modal = ModalSystem::from_second_order(&sys).unwrap();
        let modal = ModalSystem::new(modal.poles.clone(), modal.residues.clone()).unwrap();
        let plant = ReceptancePlant::modal(modal).unwrap();
        for s in [C64::new(0.0, 3.0), C64::new(-2.0, 40.0), C64::new(1.0, 0.0)] {
            let a = direct.receptance(s).unwrap();
            let b = plant.receptance(s).unwrap();
            assert!((&a - &b).norm() < 1e-5 * a.norm(), "{a} {b}");
        }
        for (a, b) in direct.open_loop_poles().iter().zip(plant.open_loop_poles()) {
            assert!((a - b).norm() < 1e-12);
        }
        let ss = plant.state_space();
        let mut eig = crate::numeric::eigenvalues(ss.a.clone()).unwrap();
        sort_rightmost_first(&mut eig);
        for (a, b) in direct.open_loop_poles().iter().zip(&eig) {
            assert!((a - b).norm() < 1e-9);
        }
    }

    #[test]
    fn bad_matrices_are_rejected_with_the_reason() {
        let m = dmatrix![1.0, 0.1; 0.2, 1.0];
        let e = SecondOrderSystem::new(
            m,
            DMatrix::zeros(2, 2),
            DMatrix::identity(2, 2),
            dvector![1.0, 0.0],
        );
        assert!(matches!(
            e,
            Err(ReceptanceError::MassNotSymmetric { row: 1, col: 0, .. })
        ));
        let m = dmatrix![1.0, 2.0; 2.0, 1.0];
        let e = SecondOrderSystem::new(
            m,
            DMatrix::zeros(2, 2),
            DMatrix::identity(2, 2),
            dvector![1.0, 0.0],
        );
        assert_eq!(e.unwrap_err(), ReceptanceError::MassNotPositiveDefinite);
        let e = SecondOrderSystem::new(
            DMatrix::identity(2, 2),
            DMatrix::zeros(3, 2),
            DMatrix::identity(2, 2),
            dvector![1.0, 0.0],
        );
        assert!(matches!(
            e,
            Err(ReceptanceError::Shape {
                matrix: "damping",
                rows: 3,
                cols: 2,
                expected: 2
            })
        ));
        let free = SecondOrderSystem::new(
            DMatrix::identity(1, 1),
            DMatrix::identity(1, 1),
            DMatrix::zeros(1, 1),
            dvector![1.0],
        )
        .unwrap();
        assert!(matches!(
            ReceptancePlant::second_order(free),
            Err(ReceptanceError::OpenLoopPoleOnImaginaryAxis { .. })
        ));
        let e = ModalSystem::new(
            vec![C64::new(-1.0, 2.0)],
            vec![dvector![C64::new(1.0, 0.0)]],
        );
        assert!(matches!(
            e,
            Err(ReceptanceError::ResiduesDoNotSumToZero { .. })
        ));
    }
}
