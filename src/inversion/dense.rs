//! Small allocation-free helpers for the inner loops: dense solves and an in-place RK4 step.

use nalgebra::{DMatrix, DVector};

/// Solve `a x = b` in place (`b` becomes `x`) by Gaussian elimination with partial pivoting;
/// `a` is destroyed. Returns `false` if `a` is numerically singular.
pub fn solve_in_place(a: &mut DMatrix<f64>, b: &mut DVector<f64>) -> bool {
    let n = a.nrows();
    assert!(a.ncols() == n && b.len() == n, "a square system");
    // Column-major storage: a[(i, j)] is a[i + j n]. The operations and their order are those of
    // textbook elimination; only the indexing is by slice, for the tiny systems of the inner loops.
    let (a, b) = (a.as_mut_slice(), b.as_mut_slice());
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return false;
    }
    for k in 0..n {
        let col = k * n;
        let mut p = k;
        for i in k + 1..n {
            if a[i + col].abs() > a[p + col].abs() {
                p = i;
            }
        }
        if a[p + col].abs() <= 1e-14 * scale {
            return false;
        }
        if p != k {
            for j in 0..n {
                a.swap(p + j * n, k + j * n);
            }
            b.swap(p, k);
        }
        let pivot = a[k + col];
        for i in k + 1..n {
            let f = a[i + col] / pivot;
            if f != 0.0 {
                for j in k + 1..n {
                    a[i + j * n] -= f * a[k + j * n];
                }
                b[i] -= f * b[k];
            }
        }
    }
    for k in (0..n).rev() {
        let mut s = b[k];
        for j in k + 1..n {
            s -= a[k + j * n] * b[j];
        }
        b[k] = s / a[k + k * n];
    }
    true
}

/// Buffers of an RK4 step for a state of fixed size.
pub struct Rk4 {
    k1: DVector<f64>,
    k2: DVector<f64>,
    k3: DVector<f64>,
    k4: DVector<f64>,
    tmp: DVector<f64>,
}

impl Rk4 {
    /// Buffers for states of size `n`.
    pub fn new(n: usize) -> Self {
        Rk4 {
            k1: DVector::zeros(n),
            k2: DVector::zeros(n),
            k3: DVector::zeros(n),
            k4: DVector::zeros(n),
            tmp: DVector::zeros(n),
        }
    }

    /// The slope buffer of the first stage: fill it with `f(t, x)` and call [`Rk4::step_with_k1`]
    /// to reuse a derivative that the caller needed anyway.
    pub fn k1_mut(&mut self) -> &mut DVector<f64> {
        &mut self.k1
    }

    /// One step of `x' = f(t, x)` from `(t, x)`, in place; `f(t, x, out)` writes the derivative.
    pub fn step<F>(&mut self, f: &mut F, t: f64, x: &mut DVector<f64>, h: f64) -> bool
    where
        F: FnMut(f64, &DVector<f64>, &mut DVector<f64>) -> bool,
    {
        if !f(t, x, &mut self.k1) {
            return false;
        }
        self.step_with_k1(f, t, x, h)
    }

    /// As [`Rk4::step`], with `k1` already holding `f(t, x)`.
    pub fn step_with_k1<F>(&mut self, f: &mut F, t: f64, x: &mut DVector<f64>, h: f64) -> bool
    where
        F: FnMut(f64, &DVector<f64>, &mut DVector<f64>) -> bool,
    {
        self.tmp.copy_from(x);
        self.tmp.axpy(0.5 * h, &self.k1, 1.0);
        if !f(t + 0.5 * h, &self.tmp, &mut self.k2) {
            return false;
        }
        self.tmp.copy_from(x);
        self.tmp.axpy(0.5 * h, &self.k2, 1.0);
        if !f(t + 0.5 * h, &self.tmp, &mut self.k3) {
            return false;
        }
        self.tmp.copy_from(x);
        self.tmp.axpy(h, &self.k3, 1.0);
        if !f(t + h, &self.tmp, &mut self.k4) {
            return false;
        }
        x.axpy(h / 6.0, &self.k1, 1.0);
        x.axpy(h / 3.0, &self.k2, 1.0);
        x.axpy(h / 3.0, &self.k3, 1.0);
        x.axpy(h / 6.0, &self.k4, 1.0);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_like_lu() {
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 4.0]);
        let b = DVector::from_vec(vec![1.0, 2.0, 3.0]);
        let expected = a.clone().lu().solve(&b).unwrap();
        let (mut a2, mut x) = (a.clone(), b.clone());
        assert!(solve_in_place(&mut a2, &mut x));
        assert!((x - expected).norm() < 1e-12);
        let mut singular = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 4.0]);
        assert!(!solve_in_place(
            &mut singular,
            &mut DVector::from_vec(vec![1.0, 1.0])
        ));
    }

    #[test]
    fn solves_random_systems_like_lu() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for n in 1..=13 {
            let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let b = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let expected = a.clone().lu().solve(&b).unwrap();
            let (mut a2, mut x) = (a.clone(), b.clone());
            assert!(solve_in_place(&mut a2, &mut x));
            let residual = (&a * &x - &b).norm();
            assert!(
                residual < 1e-10 && (x - &expected).norm() < 1e-8 * expected.norm().max(1.0),
                "n = {n}"
            );
        }
    }

    #[test]
    fn rk4_matches_the_generic_step() {
        fn f(_t: f64, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
            out[0] = x[1];
            out[1] = -x[0] - 0.1 * x[1];
            true
        }
        let mut g = |t: f64, x: &DVector<f64>| {
            let mut o = DVector::zeros(2);
            f(t, x, &mut o);
            o
        };
        let mut f = f;
        let mut x = DVector::from_vec(vec![1.0, 0.0]);
        let mut y = x.clone();
        let mut rk = Rk4::new(2);
        for i in 0..100 {
            let t = i as f64 * 0.01;
            rk.step(&mut f, t, &mut x, 0.01);
            y = crate::numeric::rk4_step(&mut g, t, &y, 0.01);
        }
        assert!((x - y).norm() < 1e-14);
    }
}
