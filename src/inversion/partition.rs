//! Coordinate partitioning by QR decomposition of the input matrix (thesis Eqs. 102-105).
//!
//! `B_z = Q [B_A; 0]` with `Q` orthonormal; the coordinates `q = Q^T z` split into `m` actuated
//! `q_A` and `n - m` unactuated `q_U`, and the model becomes `M(q) q'' + b(q, q') = [B_A; 0] u` with
//! `M = Q^T M_z Q`, `b = Q^T b_z`, `y = h_z(Q q)`. When `B_z` is already `[B_A; 0]` (the crane, the
//! arm), `Q = I` and the plant is used as it is.

use nalgebra::{DMatrix, DVector};

use super::InversionError;
use crate::model::Plant;

/// `Q` of Eq. 102 with column signs chosen so that `B_A` has a positive diagonal and every
/// unactuated column's largest entry is positive (so a plant that is already partitioned gets `Q = I`).
#[derive(Debug, Clone)]
pub(crate) struct Partition {
    /// `Q` (`n x n`), `z = Q q`.
    pub(crate) q: DMatrix<f64>,
    /// Whether `Q` is the identity.
    pub(crate) identity: bool,
}

impl Partition {
    /// Partition the input matrix `b` (`n x m`, full column rank).
    pub(crate) fn new(b: &DMatrix<f64>) -> Result<Partition, InversionError> {
        let (n, m) = b.shape();
        let scale = b.amax();
        let tol = 1e-12 * scale.max(f64::MIN_POSITIVE);
        let lower_zero = (m..n).all(|i| (0..m).all(|j| b[(i, j)].abs() <= tol));
        if lower_zero {
            let ba = b.view((0, 0), (m, m)).clone_owned();
            if ba.clone().lu().is_invertible() && ba.rank(1e-10 * scale) == m {
                return Ok(Partition {
                    q: DMatrix::identity(n, n),
                    identity: true,
                });
            }
        }
        // Householder QR of [B | I]: its first m columns of R are B's R, and Q is square.
        let mut aug = DMatrix::zeros(n, m + n);
        aug.view_mut((0, 0), (n, m)).copy_from(b);
        aug.view_mut((0, m), (n, n)).fill_with_identity();
        let qr = aug.qr();
        let mut q = qr.q();
        let r = qr.r();
        for j in 0..m {
            if r[(j, j)].abs() <= 1e-10 * scale {
                return Err(InversionError::RankDeficientInput);
            }
            if r[(j, j)] < 0.0 {
                q.column_mut(j).neg_mut();
            }
        }
        for j in m..n {
            let col = q.column(j);
            let imax = col.iamax();
            if col[imax] < 0.0 {
                q.column_mut(j).neg_mut();
            }
        }
        Ok(Partition { q, identity: false })
    }
}

/// A plant seen in the partitioned coordinates `q`, with its own scratch buffers (one per thread).
pub(crate) struct PartitionedPlant<'a> {
    plant: &'a dyn Plant,
    q: &'a DMatrix<f64>,
    identity: bool,
    n: usize,
    m: usize,
    z: DVector<f64>,
    zd: DVector<f64>,
    mz: DMatrix<f64>,
    bz: DVector<f64>,
    inz: DMatrix<f64>,
    hz: DMatrix<f64>,
    tmp_nn: DMatrix<f64>,
}

impl<'a> PartitionedPlant<'a> {
    /// Wrap `plant` with the partition `q`.
    pub(crate) fn new(plant: &'a dyn Plant, partition: &'a Partition) -> Self {
        let n = plant.dofs();
        let m = plant.inputs();
        PartitionedPlant {
            plant,
            q: &partition.q,
            identity: partition.identity,
            n,
            m,
            z: DVector::zeros(n),
            zd: DVector::zeros(n),
            mz: DMatrix::zeros(n, n),
            bz: DVector::zeros(n),
            inz: DMatrix::zeros(n, m),
            hz: DMatrix::zeros(m, n),
            tmp_nn: DMatrix::zeros(n, n),
        }
    }

    /// Degrees of freedom.
    pub(crate) fn dofs(&self) -> usize {
        self.n
    }
    /// Inputs.
    pub(crate) fn inputs(&self) -> usize {
        self.m
    }
    /// The wrapped plant.
    pub(crate) fn plant(&self) -> &'a dyn Plant {
        self.plant
    }

    fn set_z(&mut self, q: &DVector<f64>) {
        if self.identity {
            self.z.copy_from(q);
        } else {
            self.z.gemv(1.0, self.q, q, 0.0);
        }
    }
    fn set_zd(&mut self, qd: &DVector<f64>) {
        if self.identity {
            self.zd.copy_from(qd);
        } else {
            self.zd.gemv(1.0, self.q, qd, 0.0);
        }
    }

    /// `z = Q q`.
    pub(crate) fn to_original(&self, q: &DVector<f64>, z: &mut DVector<f64>) {
        if self.identity {
            z.copy_from(q);
        } else {
            z.gemv(1.0, self.q, q, 0.0);
        }
    }

    /// `M(q) = Q^T M_z Q`.
    pub(crate) fn mass(&mut self, q: &DVector<f64>, out: &mut DMatrix<f64>) {
        self.set_z(q);
        if self.identity {
            self.plant.mass(&self.z, out);
        } else {
            self.plant.mass(&self.z, &mut self.mz);
            self.tmp_nn.gemm(1.0, &self.mz, self.q, 0.0);
            out.gemm_tr(1.0, self.q, &self.tmp_nn, 0.0);
        }
    }

    /// `b(q, q') = Q^T b_z`.
    pub(crate) fn bias(&mut self, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>) {
        self.set_z(q);
        self.set_zd(qd);
        if self.identity {
            self.plant.bias(&self.z, &self.zd, out);
        } else {
            self.plant.bias(&self.z, &self.zd, &mut self.bz);
            out.gemv_tr(1.0, self.q, &self.bz, 0.0);
        }
    }

    /// [`PartitionedPlant::mass`] and [`PartitionedPlant::bias`] at once
    /// ([`Plant::mass_and_bias`]).
    pub(crate) fn mass_and_bias(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        mass: &mut DMatrix<f64>,
        bias: &mut DVector<f64>,
    ) {
        if self.identity {
            self.set_z(q);
            self.set_zd(qd);
            self.plant.mass_and_bias(&self.z, &self.zd, mass, bias);
        } else {
            self.mass(q, mass);
            self.bias(q, qd, bias);
        }
    }

    /// `Q^T B_z(z)`; its first `m` rows are `B_A`.
    pub(crate) fn input_matrix(&mut self, q: &DVector<f64>, out: &mut DMatrix<f64>) {
        self.set_z(q);
        if self.identity {
            self.plant.input_matrix(&self.z, out);
        } else {
            self.plant.input_matrix(&self.z, &mut self.inz);
            out.gemm_tr(1.0, self.q, &self.inz, 0.0);
        }
    }

    /// `y = h_z(Q q)`.
    pub(crate) fn output(&mut self, q: &DVector<f64>, out: &mut DVector<f64>) {
        self.set_z(q);
        self.plant.output(&self.z, out);
    }

    /// `H(q) = H_z Q`.
    pub(crate) fn output_jacobian(&mut self, q: &DVector<f64>, out: &mut DMatrix<f64>) {
        self.set_z(q);
        if self.identity {
            self.plant.output_jacobian(&self.z, out);
        } else {
            self.plant.output_jacobian(&self.z, &mut self.hz);
            out.gemm(1.0, &self.hz, self.q, 0.0);
        }
    }

    /// `H' q'` (equal to `H_z' z'`).
    pub(crate) fn output_jacobian_rate(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        out: &mut DVector<f64>,
    ) {
        self.set_z(q);
        self.set_zd(qd);
        self.plant.output_jacobian_rate(&self.z, &self.zd, out);
    }

    /// Closed-form `g` of Eq. 113 where the plant has one and `Q = I`.
    pub(crate) fn inverse_output(&self, y: &DVector<f64>, q: &mut DVector<f64>) -> bool {
        self.identity && self.plant.inverse_output(y, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feeder_like_input_gets_orthonormal_q_and_zero_lower_block() {
        // Thesis Eq. 119: pairs of opposite forces on beam nodes and actuator masses.
        let mut b = DMatrix::zeros(13, 3);
        for i in 0..3 {
            b[(2 + 2 * i, i)] = 1.0;
            b[(10 + i, i)] = -1.0;
        }
        let p = Partition::new(&b).unwrap();
        assert!(!p.identity);
        let qtq = p.q.transpose() * &p.q;
        assert!((qtq - DMatrix::identity(13, 13)).amax() < 1e-12);
        let r = p.q.transpose() * &b;
        assert!(
            r.view((3, 0), (10, 3)).amax() < 1e-12,
            "lower block of Q^T B must vanish"
        );
        for j in 0..3 {
            assert!(r[(j, j)] > 0.0);
        }
        // Eq. 121: the actuated coordinates are the relative translations (0.707 entries).
        assert!((p.q[(2, 0)].abs() - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        assert!((p.q[(10, 0)].abs() - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn partitioned_input_keeps_identity() {
        let b = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(Partition::new(&b).unwrap().identity);
        let b = DMatrix::from_row_slice(3, 1, &[0.0, 1.0, 0.0]);
        let p = Partition::new(&b).unwrap();
        assert!(!p.identity);
        assert!(((p.q.transpose() * b).view((1, 0), (2, 1))).amax() < 1e-12);
    }
}
