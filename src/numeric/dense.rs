//! Dense linear solves for the small systems of the inner loops.
//!
//! [`solve_in_place`] is Gaussian elimination with partial pivoting on nalgebra's storage, without
//! allocation: the per-step systems of the inversion (Eqs. 113-116) and of the verification's
//! plant acceleration. One-off solves use nalgebra's LU or Cholesky directly.

use nalgebra::{DMatrix, DVector};

/// Solve `a x = b` in place (`b` becomes `x`) by Gaussian elimination with partial pivoting;
/// `a` is destroyed. Returns `false` if `a` is numerically singular
/// (or the shapes do not match).
pub fn solve_in_place(a: &mut DMatrix<f64>, b: &mut DVector<f64>) -> bool {
    let n = a.nrows();
    if a.ncols() != n || b.len() != n {
        return false;
    }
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
}
