//! The plant in the partitioned coordinates with the buffers of the inversion's algebraic part
//! (Eqs. 112-116), and the steps that the causal method (`feedforward.rs`) and the nonlinear
//! noncausal iteration (`noncausal_nonlinear.rs`) take the same way: `q_A` from the output map
//! (Eq. 113) and the input (Eq. 116).

use nalgebra::{DMatrix, DVector};

use super::{InversionError, Partition, PartitionedPlant};
use crate::model::Plant;
use crate::numeric::solve_in_place;

/// The partitioned plant and its buffers (one per thread).
pub(crate) struct Scratch<'a> {
    /// The plant in the coordinates `q = Q^T z`.
    pub(crate) pp: PartitionedPlant<'a>,
    /// Inputs (and outputs).
    pub(crate) m: usize,
    /// Unactuated coordinates, `n - m`.
    pub(crate) k: usize,
    /// `q`, `q'` and `q''`.
    pub(crate) q: DVector<f64>,
    pub(crate) qd: DVector<f64>,
    pub(crate) qdd: DVector<f64>,
    /// `M(q)` and `b(q, q')`.
    pub(crate) mass: DMatrix<f64>,
    pub(crate) bias: DVector<f64>,
    /// `Q^T B_z`, whose first `m` rows are `B_A`.
    pub(crate) bmat: DMatrix<f64>,
    /// `H(q)`, whose first `m` columns are `H_A`.
    pub(crate) hmat: DMatrix<f64>,
    /// Work space of the unactuated rows (`k x k`, `k`) and of the actuated ones (`m x m`, `m`,
    /// `m`).
    pub(crate) a_kk: DMatrix<f64>,
    pub(crate) r_k: DVector<f64>,
    pub(crate) a_mm: DMatrix<f64>,
    pub(crate) r_m: DVector<f64>,
    pub(crate) tmp_m: DVector<f64>,
}

impl<'a> Scratch<'a> {
    /// Buffers for `plant` in the coordinates of `partition`.
    pub(crate) fn new(plant: &'a dyn Plant, partition: &'a Partition) -> Self {
        let n = plant.dofs();
        let m = plant.inputs();
        let k = n - m;
        Scratch {
            pp: PartitionedPlant::new(plant, partition),
            m,
            k,
            q: DVector::zeros(n),
            qd: DVector::zeros(n),
            qdd: DVector::zeros(n),
            mass: DMatrix::zeros(n, n),
            bias: DVector::zeros(n),
            bmat: DMatrix::zeros(n, m),
            hmat: DMatrix::zeros(m, n),
            a_kk: DMatrix::zeros(k, k),
            r_k: DVector::zeros(k),
            a_mm: DMatrix::zeros(m, m),
            r_m: DVector::zeros(m),
            tmp_m: DVector::zeros(m),
        }
    }

    /// `b <- H_A^{-1} b` (`b` of length `m`), `H_A` from `hmat`; `false` where it is singular.
    pub(crate) fn solve_ha(&mut self, b: &mut DVector<f64>) -> bool {
        solve_ha(&self.hmat, &mut self.a_mm, b)
    }

    /// `q_A` with `h(q_A, q_U) = y` (Eq. 113): the closed form where the plant has one, else
    /// Newton from the current `q_A`.
    pub(crate) fn inverse_output(
        &mut self,
        y: &DVector<f64>,
        time: f64,
    ) -> Result<(), InversionError> {
        if self.pp.inverse_output(y, &mut self.q) {
            return Ok(());
        }
        let m = self.m;
        let scale = 1.0 + y.amax();
        for _ in 0..50 {
            self.pp.output(&self.q, &mut self.tmp_m);
            self.r_m.copy_from(&self.tmp_m);
            self.r_m -= y;
            if self.r_m.amax() <= 1e-13 * scale {
                return Ok(());
            }
            self.pp.output_jacobian(&self.q, &mut self.hmat);
            if !solve_ha(&self.hmat, &mut self.a_mm, &mut self.r_m) {
                break;
            }
            let mut head = self.q.rows_mut(0, m);
            head -= &self.r_m;
        }
        self.pp.output(&self.q, &mut self.tmp_m);
        self.tmp_m -= y;
        if self.tmp_m.amax() <= 1e-9 * scale {
            Ok(())
        } else {
            Err(InversionError::InverseOutput { time })
        }
    }

    /// Eq. 116, `u = B_A^{-1} (M_A q'' + b_A)`, at `q`, `q''` and the `mass` and `bias` of the
    /// last [`PartitionedPlant::mass_and_bias`].
    pub(crate) fn force(&mut self, u: &mut DVector<f64>, time: f64) -> Result<(), InversionError> {
        let m = self.m;
        self.pp.input_matrix(&self.q, &mut self.bmat);
        self.r_m.copy_from(&self.bias.rows(0, m));
        self.r_m.gemv(1.0, &self.mass.rows(0, m), &self.qdd, 1.0);
        self.a_mm.copy_from(&self.bmat.view((0, 0), (m, m)));
        if !solve_in_place(&mut self.a_mm, &mut self.r_m) {
            return Err(InversionError::RankDeficientInput);
        }
        u.copy_from(&self.r_m);
        if u.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(InversionError::Diverged { time })
        }
    }
}

/// `b <- H_A^{-1} b` with `H_A` the first `m` columns of `h`, through the buffer `a`.
pub(crate) fn solve_ha(h: &DMatrix<f64>, a: &mut DMatrix<f64>, b: &mut DVector<f64>) -> bool {
    let m = a.nrows();
    a.copy_from(&h.view((0, 0), (m, m)));
    solve_in_place(a, b)
}
