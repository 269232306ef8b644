//! The classical RK4 step of a linear time-invariant system, precomputed as one matrix.
//!
//! For `x' = A x + E w(t)` one RK4 step of size `h` is itself a linear map of the state and of the
//! input at the three instants RK4 samples:
//!
//! ```text
//! x_{k+1} = P x_k + G0 w(t_k) + G1 w(t_k + h/2) + G2 w(t_k + h)
//! ```
//!
//! Derivation, with `Z = h A`, `F = h E`, `w0, w½, w1` the inputs at the three instants and
//! `h k_i` the scaled stage slopes of RK4:
//!
//! ```text
//! h k1 = Z x + F w0
//! h k2 = Z (x + h k1 / 2) + F w½ = (Z + Z²/2) x        + (Z/2)  F w0 + F w½
//! h k3 = Z (x + h k2 / 2) + F w½ = (Z + Z²/2 + Z³/4) x + (Z²/4) F w0 + (I + Z/2) F w½
//! h k4 = Z (x + h k3)     + F w1 = (Z + Z² + Z³/2 + Z⁴/4) x + (Z³/4) F w0 + (Z + Z²/2) F w½ + F w1
//! x_{k+1} = x + (h k1 + 2 h k2 + 2 h k3 + h k4) / 6
//! ```
//!
//! and collecting terms:
//!
//! ```text
//! P  = I + Z + Z²/2 + Z³/6 + Z⁴/24      (the RK4 stability polynomial R(Z))
//! G0 = (I + Z + Z²/2 + Z³/4) F / 6
//! G1 = (4 I + 2 Z + Z²/2) F / 6
//! G2 = F / 6
//! ```
//!
//! (Check: for a constant input the fixed point `(I - P)^{-1} (G0 + G1 + G2) w` is `-A^{-1} E w`,
//! the true equilibrium, since `I - P = -Z (I + Z/2 + Z²/6 + Z³/24)` and
//! `G0 + G1 + G2 = (I + Z/2 + Z²/6 + Z³/24) F`.)
//!
//! This is the same method as stepping [`crate::numeric::rk4_step`] on `A x + E w(t)`, to
//! round-off, at one matrix-vector product of size `nx x (nx + 3 nw)` per step instead of four
//! right-hand-side evaluations, and without allocation.

use nalgebra::{DMatrix, DMatrixView, DVector};

/// One RK4 step of `x' = A x + E w(t)`, precomputed (see the module docs).
#[derive(Debug, Clone)]
pub struct LtiRk4 {
    nx: usize,
    nw: usize,
    /// `[P, G0, G1, G2]` (`nx x (nx + 3 nw)`), column-major.
    coefficients: DMatrix<f64>,
    /// The operand `[x; w0; w½; w1]` of the step.
    operand: Vec<f64>,
}

impl LtiRk4 {
    /// The step of size `h` of `x' = A x + E w` (`a`: `nx x nx`, `e`: `nx x nw`).
    ///
    /// # Panics
    /// If the shapes do not match.
    pub fn new(a: &DMatrix<f64>, e: &DMatrix<f64>, h: f64) -> Self {
        let nx = a.nrows();
        assert_eq!(a.ncols(), nx, "A must be square");
        assert_eq!(e.nrows(), nx, "E must have as many rows as A");
        let nw = e.ncols();
        let z = a * h;
        let f = e * h;
        let z2 = &z * &z;
        let z3 = &z2 * &z;
        let z4 = &z3 * &z;
        let id = DMatrix::<f64>::identity(nx, nx);
        let p = &id + &z + &z2 * 0.5 + &z3 * (1.0 / 6.0) + &z4 * (1.0 / 24.0);
        let g0 = (&id + &z + &z2 * 0.5 + &z3 * 0.25) * &f * (1.0 / 6.0);
        let g1 = (&id * 4.0 + &z * 2.0 + &z2 * 0.5) * &f * (1.0 / 6.0);
        let g2 = &f * (1.0 / 6.0);
        let mut coefficients = DMatrix::zeros(nx, nx + 3 * nw);
        coefficients.view_mut((0, 0), (nx, nx)).copy_from(&p);
        coefficients.view_mut((0, nx), (nx, nw)).copy_from(&g0);
        coefficients.view_mut((0, nx + nw), (nx, nw)).copy_from(&g1);
        coefficients
            .view_mut((0, nx + 2 * nw), (nx, nw))
            .copy_from(&g2);
        LtiRk4 {
            nx,
            nw,
            coefficients,
            operand: vec![0.0; nx + 3 * nw],
        }
    }

    /// `[P, G0, G1, G2]` (`nx x (nx + 3 nw)`): the step is this matrix times `[x; w0; w½; w1]`.
    pub(crate) fn coefficients(&self) -> &DMatrix<f64> {
        &self.coefficients
    }

    /// `P`, the state-transition matrix of one step.
    pub(crate) fn transition(&self) -> DMatrixView<'_, f64> {
        self.coefficients.view((0, 0), (self.nx, self.nx))
    }

    /// `G0`, `G1` or `G2` (`stage` 0, 1, 2): the gain of the input at `t_k`, `t_k + h/2`, `t_k + h`.
    ///
    /// # Panics
    /// If `stage > 2`.
    pub(crate) fn input_gain(&self, stage: usize) -> DMatrixView<'_, f64> {
        assert!(stage <= 2, "RK4 samples the input at three instants");
        self.coefficients
            .view((0, self.nx + stage * self.nw), (self.nx, self.nw))
    }

    /// The input buffers `(w(t_k), w(t_k + h/2), w(t_k + h))` of the next [`LtiRk4::step`]; they
    /// keep their values between steps.
    pub(crate) fn inputs_mut(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        let (_, w) = self.operand.split_at_mut(self.nx);
        let (w0, rest) = w.split_at_mut(self.nw);
        let (wh, w1) = rest.split_at_mut(self.nw);
        (w0, wh, w1)
    }

    /// Copy `w(t_k + h)` of the step just taken into `w(t_k)` of the next one.
    pub(crate) fn shift_inputs(&mut self) {
        let start = self.nx + 2 * self.nw;
        self.operand.copy_within(start..start + self.nw, self.nx);
    }

    /// One step from `x` (in place), with the inputs set by [`LtiRk4::inputs_mut`].
    ///
    /// # Panics
    /// If `x` does not have [`LtiRk4::states`] entries.
    pub fn step(&mut self, x: &mut DVector<f64>) {
        let nx = self.nx;
        assert_eq!(x.len(), nx, "state size");
        for (o, v) in self.operand[..nx].iter_mut().zip(x.iter()) {
            *o = *v;
        }
        matvec(
            self.coefficients.as_slice(),
            nx,
            &self.operand,
            x.as_mut_slice(),
        );
    }
}

/// `s` steps of [`LtiRk4`] at once, with the outputs `y = C x` at the `s` states reached:
///
/// ```text
/// [x_{k+s}; y_{k+1}; ...; y_{k+s}] = T [x_k; w(t_k); w(t_k + h/2); ...; w(t_k + s h)]
/// ```
///
/// `T` is built by applying the single step `s` times to the block matrix, with the inputs in
/// half-step indices (`x_{k+j+1} = P x_{k+j} + G0 w_{2j} + G1 w_{2j+1} + G2 w_{2j+2}`), so it is
/// the same recursion, to round-off. For a state much larger than the output and the input (the open-loop verification
/// of a linear plant) this halves the work per step: the intermediate states are never formed.
#[derive(Debug, Clone)]
pub struct LtiRk4Block {
    nx: usize,
    ny: usize,
    s: usize,
    /// `T` (`(nx + s ny) x (nx + (2s + 1) nw)`), column-major.
    coefficients: DMatrix<f64>,
    /// `[x_k; w_0; ...; w_{2s}]`.
    operand: Vec<f64>,
    /// `[x_{k+s}; y_{k+1}; ...; y_{k+s}]`.
    result: Vec<f64>,
}

impl LtiRk4Block {
    /// Steps per block.
    #[cfg(test)]
    pub(crate) fn steps(&self) -> usize {
        self.s
    }

    /// `s` steps of `step` (`s >= 1`) with the output matrix `c` (`ny x nx`).
    ///
    /// # Panics
    /// If `s == 0` or `c` does not have `step.states()` columns.
    pub fn new(step: &LtiRk4, c: &DMatrix<f64>, s: usize) -> Self {
        assert!(s >= 1, "at least one step per block");
        let (nx, nw) = (step.nx, step.nw);
        assert_eq!(c.ncols(), nx, "C must have as many columns as the state");
        let ny = c.nrows();
        let cols = nx + (2 * s + 1) * nw;
        let p = step.transition();
        // The state x_{k+j} as a map of the operand.
        let mut state = DMatrix::zeros(nx, cols);
        state.view_mut((0, 0), (nx, nx)).fill_with_identity();
        let mut coefficients = DMatrix::zeros(nx + s * ny, cols);
        for j in 0..s {
            let mut next = p * &state;
            for stage in 0..3 {
                let col = nx + (2 * j + stage) * nw;
                let mut target = next.view_mut((0, col), (nx, nw));
                target += step.input_gain(stage);
            }
            coefficients
                .view_mut((nx + j * ny, 0), (ny, cols))
                .copy_from(&(c * &next));
            state = next;
        }
        coefficients.view_mut((0, 0), (nx, cols)).copy_from(&state);
        LtiRk4Block {
            nx,
            ny,
            s,
            coefficients,
            operand: vec![0.0; cols],
            result: vec![0.0; nx + s * ny],
        }
    }

    /// The input at the `2 s + 1` half steps `t_k + l h / 2`, `l = 0..=2s` (`nw` values each).
    pub(crate) fn inputs_mut(&mut self) -> &mut [f64] {
        &mut self.operand[self.nx..]
    }

    /// Advance `x` by `s` steps (in place) and return `[y_{k+1}; ...; y_{k+s}]`.
    ///
    /// # Panics
    /// If `x` does not have the state's size.
    pub fn step(&mut self, x: &mut DVector<f64>) -> &[f64] {
        let nx = self.nx;
        assert_eq!(x.len(), nx, "state size");
        self.operand[..nx].copy_from_slice(x.as_slice());
        matvec(
            self.coefficients.as_slice(),
            nx + self.s * self.ny,
            &self.operand,
            &mut self.result,
        );
        x.as_mut_slice().copy_from_slice(&self.result[..nx]);
        &self.result[nx..]
    }
}

/// `out = A v` for `A` column-major with `out.len()` rows, allocation-free.
///
/// Every entry is the sum over the columns in order, `out_i = sum_j a_ij v_j`, as in nalgebra's
/// `gemv`; the rows are taken in blocks of 16, 8, 4, 2 and 1 whose partial sums stay in
/// registers (several times faster than scaling whole columns into `out`, which loads and stores
/// `out` per column; 16 rows are eight independent SSE2 addition chains, enough to hide their
/// latency).
pub fn matvec(a: &[f64], rows: usize, v: &[f64], out: &mut [f64]) {
    assert_eq!(a.len(), rows * v.len(), "matvec: matrix size");
    assert_eq!(out.len(), rows, "matvec: output size");
    let mut r0 = 0;
    while r0 + 16 <= rows {
        row_block::<16>(a, rows, r0, v, out);
        r0 += 16;
    }
    if r0 + 8 <= rows {
        row_block::<8>(a, rows, r0, v, out);
        r0 += 8;
    }
    if r0 + 4 <= rows {
        row_block::<4>(a, rows, r0, v, out);
        r0 += 4;
    }
    if r0 + 2 <= rows {
        row_block::<2>(a, rows, r0, v, out);
        r0 += 2;
    }
    if r0 < rows {
        row_block::<1>(a, rows, r0, v, out);
    }
}

/// Rows `r0..r0 + B` of [`matvec`].
#[inline(always)]
fn row_block<const B: usize>(a: &[f64], rows: usize, r0: usize, v: &[f64], out: &mut [f64]) {
    let mut acc = [0.0f64; B];
    for (col, &s) in a.chunks_exact(rows).zip(v) {
        // `matvec` calls this with `r0 + B <= rows`, and the slice has exactly `B` entries, so
        // the conversion cannot fail (no client data decides these sizes' relation).
        let c: &[f64; B] = col[r0..r0 + B].try_into().expect("block within the column");
        for i in 0..B {
            acc[i] += c[i] * s;
        }
    }
    out[r0..r0 + B].copy_from_slice(&acc);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::rk4_step;
    use crate::numeric::testing::random;

    /// The precomputed step and the generic RK4 step of `A x + E w(t)` agree to round-off over a
    /// long run, for random stable and unstable systems and a smooth input.
    #[test]
    fn matches_the_generic_rk4_step() {
        let mut seed = 7;
        for (nx, nw) in [(1, 1), (4, 2), (9, 3), (20, 9)] {
            let a = random(nx, nx, &mut seed) * 3.0;
            let e = random(nx, nw, &mut seed);
            let w = |t: f64| DVector::from_fn(nw, |i, _| (t * (1.0 + i as f64)).sin() + 0.3);
            let h = 0.01;
            let mut lti = LtiRk4::new(&a, &e, h);
            let mut x = DVector::from_fn(nx, |i, _| 1.0 - 0.1 * i as f64);
            let mut reference = x.clone();
            for k in 0..300 {
                let t = k as f64 * h;
                {
                    let (w0, wh, w1) = lti.inputs_mut();
                    w0.copy_from_slice(w(t).as_slice());
                    wh.copy_from_slice(w(t + 0.5 * h).as_slice());
                    w1.copy_from_slice(w(t + h).as_slice());
                }
                lti.step(&mut x);
                reference = rk4_step(
                    &mut |t, x: &DVector<f64>| &a * x + &e * w(t),
                    t,
                    &reference,
                    h,
                );
            }
            let scale = reference.amax().max(1.0);
            assert!(
                (&x - &reference).amax() <= 1e-12 * scale,
                "nx {nx}: {} vs scale {scale}",
                (&x - &reference).amax()
            );
        }
    }

    /// Blocks of `s` steps reproduce `s` single steps and their outputs.
    #[test]
    fn block_matches_single_steps() {
        let mut seed = 11;
        for (nx, nw, ny, s) in [(2, 1, 1, 1), (6, 2, 3, 4), (26, 3, 3, 4), (5, 1, 2, 7)] {
            let a = random(nx, nx, &mut seed) * 2.0;
            let e = random(nx, nw, &mut seed);
            let c = random(ny, nx, &mut seed);
            let h = 0.02;
            let w = |l: usize| {
                DVector::from_fn(nw, |i, _| (0.5 * h * l as f64 * (1.0 + i as f64)).cos())
            };
            let mut single = LtiRk4::new(&a, &e, h);
            let mut block = LtiRk4Block::new(&single, &c, s);
            assert_eq!(block.steps(), s);
            let x0 = DVector::from_fn(nx, |i, _| 0.5 - 0.05 * i as f64);
            let (mut xs, mut xb) = (x0.clone(), x0);
            for k in 0..5 {
                let base = 2 * s * k;
                for l in 0..=2 * s {
                    block.inputs_mut()[l * nw..(l + 1) * nw]
                        .copy_from_slice(w(base + l).as_slice());
                }
                let ys = block.step(&mut xb).to_vec();
                for j in 0..s {
                    let (w0, wh, w1) = single.inputs_mut();
                    w0.copy_from_slice(w(base + 2 * j).as_slice());
                    wh.copy_from_slice(w(base + 2 * j + 1).as_slice());
                    w1.copy_from_slice(w(base + 2 * j + 2).as_slice());
                    single.step(&mut xs);
                    let y = &c * &xs;
                    for r in 0..ny {
                        let got = ys[j * ny + r];
                        assert!(
                            (got - y[r]).abs() <= 1e-12 * (1.0 + y[r].abs()),
                            "{got} vs {}",
                            y[r]
                        );
                    }
                }
                assert!((&xb - &xs).amax() <= 1e-12 * (1.0 + xs.amax()));
            }
        }
    }

    #[test]
    fn shift_inputs_moves_the_end_sample_to_the_start() {
        let a = DMatrix::from_row_slice(1, 1, &[-1.0]);
        let e = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let mut lti = LtiRk4::new(&a, &e, 0.1);
        lti.inputs_mut().2.copy_from_slice(&[3.0, 4.0]);
        lti.shift_inputs();
        assert_eq!(lti.inputs_mut().0, &[3.0, 4.0]);
        // The fixed point of a constant input is the true equilibrium -A^{-1} E w.
        let (w0, wh, w1) = lti.inputs_mut();
        for w in [w0, wh, w1] {
            w.copy_from_slice(&[1.0, 1.0]);
        }
        let mut x = DVector::from_vec(vec![3.0]);
        lti.step(&mut x);
        assert!((x[0] - 3.0).abs() < 1e-15, "{}", x[0]);
    }

    #[test]
    fn matvec_is_the_matrix_product() {
        let mut seed = 3;
        // Every combination of row blocks (16, 8, 4, 2, 1) and a single column.
        for (rows, cols) in [
            (1, 1),
            (2, 3),
            (3, 5),
            (5, 7),
            (8, 2),
            (15, 4),
            (26, 35),
            (4, 1),
            (47, 9),
        ] {
            let a = random(rows, cols, &mut seed);
            let v = random(cols, 1, &mut seed);
            let mut out = vec![f64::NAN; rows];
            matvec(a.as_slice(), rows, v.as_slice(), &mut out);
            let expected = &a * &v;
            for (o, e) in out.iter().zip(expected.iter()) {
                assert!((o - e).abs() < 1e-14, "{rows} x {cols}: {o} vs {e}");
            }
        }
    }
}
