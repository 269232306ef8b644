//! Eigenvalues of real matrices: the one routine every solver uses.
//!
//! [`eigenvalues`] balances the matrix (Parlett-Reinsch), reduces it to upper Hessenberg form and
//! runs the implicit double-shift QR iteration without Schur vectors (`hessenberg_eigenvalues`:
//! about half the work of the Schur form, which no caller needs). Should that iteration stall, the
//! balanced matrix goes to nalgebra's real Schur form *with an iteration limit*: nalgebra's
//! `complex_eigenvalues` neither balances nor stops when the QR iteration stalls, so it is not
//! used on any matrix a client's data reaches.

use nalgebra::{Complex, DMatrix};

/// Eigenvalues of a square real matrix (in no particular order; complex ones in conjugate pairs).
/// `None` if the matrix is not square, holds non-finite entries, or the QR iteration does not
/// converge.
pub fn eigenvalues(mut m: DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let n = m.nrows();
    if m.ncols() != n || m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    if n == 0 {
        return Some(Vec::new());
    }
    nalgebra::linalg::balancing::balance_parlett_reinsch(&mut m);
    let h = m.clone().hessenberg().unpack_h();
    hessenberg_eigenvalues(&mut h.as_slice().to_vec(), n).or_else(|| schur_eigenvalues(m))
}

/// [`eigenvalues`] for callers that report the poles rather than branch on a failure: `n` NaN
/// values when the QR iteration does not converge, so that every test made on them (inside the
/// unit circle, left of the axis) fails instead of passing on an empty list. Unlike nalgebra's
/// `complex_eigenvalues`, it always terminates.
pub fn eigenvalues_or_nan(m: DMatrix<f64>) -> Vec<Complex<f64>> {
    let n = m.nrows();
    eigenvalues(m).unwrap_or_else(|| vec![Complex::new(f64::NAN, f64::NAN); n])
}

/// Eigenvalues by the real Schur form with an iteration limit (the fallback of [`eigenvalues`]).
fn schur_eigenvalues(m: DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let n = m.nrows();
    for eps in [f64::EPSILON, 1e-14, 1e-12] {
        if let Some(s) = nalgebra::Schur::try_new(m.clone(), eps, 100 * n.max(10)) {
            let out: Vec<Complex<f64>> = s.complex_eigenvalues().iter().copied().collect();
            return out
                .iter()
                .all(|e| e.re.is_finite() && e.im.is_finite())
                .then_some(out);
        }
    }
    None
}

/// Eigenvalues of an upper Hessenberg matrix `h` (column-major, `n x n`, destroyed) by the
/// implicit double-shift QR algorithm without accumulating the transformations (EISPACK `hqr`;
/// Press et al., *Numerical Recipes*, Sec. 11.6): each Francis step touches only the active
/// window, with exceptional shifts after 10 and 20 iterations. `None` when an eigenvalue needs
/// more than 30 iterations.
pub(crate) fn hessenberg_eigenvalues(h: &mut [f64], n: usize) -> Option<Vec<Complex<f64>>> {
    // 1-based indices, as in the reference, to keep the transcription checkable.
    macro_rules! a {
        ($i:expr, $j:expr) => {
            h[($i - 1) + ($j - 1) * n]
        };
    }
    let sign = |a: f64, b: f64| if b >= 0.0 { a.abs() } else { -a.abs() };
    let mut out = vec![Complex::new(0.0, 0.0); n];
    let mut anorm = 0.0;
    for i in 1..=n {
        for j in (i.max(2) - 1)..=n {
            anorm += a!(i, j).abs();
        }
    }
    let mut nn = n;
    let mut t = 0.0;
    while nn >= 1 {
        let mut its = 0;
        loop {
            // Look for a single small subdiagonal element.
            let mut l = nn;
            while l >= 2 {
                let mut s = a!(l - 1, l - 1).abs() + a!(l, l).abs();
                if s == 0.0 {
                    s = anorm;
                }
                if a!(l, l - 1).abs() + s == s {
                    a!(l, l - 1) = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a!(nn, nn);
            if l == nn {
                // One root found.
                out[nn - 1] = Complex::new(x + t, 0.0);
                nn -= 1;
                break;
            }
            let mut y = a!(nn - 1, nn - 1);
            let mut w = a!(nn, nn - 1) * a!(nn - 1, nn);
            if l == nn - 1 {
                // Two roots found.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let mut z = q.abs().sqrt();
                x += t;
                if q >= 0.0 {
                    z = p + sign(z, p);
                    out[nn - 2] = Complex::new(x + z, 0.0);
                    out[nn - 1] = Complex::new(if z != 0.0 { x - w / z } else { x + z }, 0.0);
                } else {
                    out[nn - 2] = Complex::new(x + p, -z);
                    out[nn - 1] = Complex::new(x + p, z);
                }
                nn -= 2;
                break;
            }
            if its == 30 {
                return None;
            }
            if its == 10 || its == 20 {
                // Exceptional shift.
                t += x;
                for i in 1..=nn {
                    a!(i, i) -= x;
                }
                let s = a!(nn, nn - 1).abs() + a!(nn - 1, nn - 2).abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            // Form the shift and look for two consecutive small subdiagonal elements.
            let mut m = nn - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = a!(m, m);
                let r0 = x - z;
                let s0 = y - z;
                p = (r0 * s0 - w) / a!(m + 1, m) + a!(m, m + 1);
                q = a!(m + 1, m + 1) - z - r0 - s0;
                r = a!(m + 2, m + 1);
                let s = p.abs() + q.abs() + r.abs();
                p /= s;
                q /= s;
                r /= s;
                if m == l {
                    break;
                }
                let u = a!(m, m - 1).abs() * (q.abs() + r.abs());
                let v = p.abs() * (a!(m - 1, m - 1).abs() + z.abs() + a!(m + 1, m + 1).abs());
                if u + v == v {
                    break;
                }
                m -= 1;
            }
            for i in (m + 2)..=nn {
                a!(i, i - 2) = 0.0;
                if i != m + 2 {
                    a!(i, i - 3) = 0.0;
                }
            }
            // Double QR step on rows l..nn and columns m..nn.
            for k in m..nn {
                if k != m {
                    p = a!(k, k - 1);
                    q = a!(k + 1, k - 1);
                    r = if k != nn - 1 { a!(k + 2, k - 1) } else { 0.0 };
                    x = p.abs() + q.abs() + r.abs();
                    if x != 0.0 {
                        p /= x;
                        q /= x;
                        r /= x;
                    }
                }
                let s = sign((p * p + q * q + r * r).sqrt(), p);
                if s != 0.0 {
                    if k == m {
                        if l != m {
                            a!(k, k - 1) = -a!(k, k - 1);
                        }
                    } else {
                        a!(k, k - 1) = -s * x;
                    }
                    p += s;
                    x = p / s;
                    y = q / s;
                    let z = r / s;
                    q /= p;
                    r /= p;
                    for j in k..=nn {
                        let mut pj = a!(k, j) + q * a!(k + 1, j);
                        if k != nn - 1 {
                            pj += r * a!(k + 2, j);
                            a!(k + 2, j) -= pj * z;
                        }
                        a!(k + 1, j) -= pj * y;
                        a!(k, j) -= pj * x;
                    }
                    let mmin = nn.min(k + 3);
                    for i in l..=mmin {
                        let mut pi = x * a!(i, k) + y * a!(i, k + 1);
                        if k != nn - 1 {
                            pi += z * a!(i, k + 2);
                            a!(i, k + 2) -= pi * r;
                        }
                        a!(i, k + 1) -= pi * q;
                        a!(i, k) -= pi;
                    }
                }
            }
        }
    }
    out.iter()
        .all(|e| e.re.is_finite() && e.im.is_finite())
        .then_some(out)
}

#[cfg(test)]
/// Each of `a` within `tol` (relative) of a distinct member of `b`.
pub(crate) fn same_spectrum(a: &[Complex<f64>], b: &[Complex<f64>], tol: f64) {
    assert!(a.len() <= b.len());
    let mut used = vec![false; b.len()];
    for x in a {
        let (k, d) = b
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, y)| (k, (x - y).norm()))
            .fold(
                (usize::MAX, f64::INFINITY),
                |m, c| if c.1 < m.1 { c } else { m },
            );
        assert!(d <= tol * x.norm().max(1.0), "{x} is {d} from the nearest");
        used[k] = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hessenberg_qr_gives_the_eigenvalues() {
        use rand::rngs::StdRng;
        use rand::{Rng, SeedableRng};
        let mut rng = StdRng::seed_from_u64(17);
        for case in 0..40 {
            // Known spectrum: blocks [[a, b], [-b, a]] and real roots, hidden by a similarity.
            let n = 2 + case % 25;
            let mut d = DMatrix::<f64>::zeros(n, n);
            let mut expected = Vec::new();
            let mut i = 0;
            while i < n {
                let a = rng.random_range(-50.0..5.0);
                if i + 1 < n && rng.random::<bool>() {
                    let b = rng.random_range(0.1..200.0);
                    d[(i, i)] = a;
                    d[(i + 1, i + 1)] = a;
                    d[(i, i + 1)] = b;
                    d[(i + 1, i)] = -b;
                    expected.push(Complex::new(a, b));
                    expected.push(Complex::new(a, -b));
                    i += 2;
                } else {
                    d[(i, i)] = a;
                    expected.push(Complex::new(a, 0.0));
                    i += 1;
                }
            }
            let t = DMatrix::from_fn(n, n, |i, j| {
                rng.random_range(-1.0..1.0) + if i == j { 3.0 } else { 0.0 }
            });
            let m = &t * d * t.clone().try_inverse().unwrap();
            let h = m.clone().hessenberg().unpack_h();
            let got = hessenberg_eigenvalues(&mut h.as_slice().to_vec(), n).unwrap();
            assert_eq!(got.len(), n);
            same_spectrum(&got, &expected, 1e-7);
            let schur: Vec<Complex<f64>> = nalgebra::Schur::new(m)
                .complex_eigenvalues()
                .iter()
                .copied()
                .collect();
            same_spectrum(&got, &schur, 1e-9);
        }
    }

    #[test]
    fn the_routine_balances_and_handles_the_edge_cases() {
        // A badly scaled matrix that balancing fixes: similar to diag(1, 2, 3).
        let d = DMatrix::from_row_slice(3, 3, &[1.0, 1e8, 0.0, 0.0, 2.0, 1e-8, 0.0, 0.0, 3.0]);
        let mut got = eigenvalues(d).unwrap();
        got.sort_by(|a, b| a.re.total_cmp(&b.re));
        for (g, e) in got.iter().zip([1.0, 2.0, 3.0]) {
            assert!((g - Complex::new(e, 0.0)).norm() < 1e-9, "{g}");
        }
        assert_eq!(eigenvalues(DMatrix::zeros(0, 0)), Some(vec![]));
        assert_eq!(eigenvalues(DMatrix::zeros(2, 3)), None);
        assert_eq!(eigenvalues(DMatrix::from_element(2, 2, f64::NAN)), None);
        // The fallback agrees with the fast path.
        let m = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -0.4]);
        let mut a = eigenvalues(m.clone()).unwrap();
        let mut b = schur_eigenvalues(m).unwrap();
        a.sort_by(|x, y| x.im.total_cmp(&y.im));
        b.sort_by(|x, y| x.im.total_cmp(&y.im));
        same_spectrum(&a, &b, 1e-13);
    }
}
