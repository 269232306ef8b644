//! Linear recurrences and maps over series of small vectors, one kernel call per series.
//!
//! The per-step loops of the noncausal inversion apply a few-entry matrix hundreds of thousands of
//! times: an RK4 step of one part of the zero dynamics (`x_{i+1} = [P, G0, G1, G2] [x_i; w0; w½;
//! w1]`, see [`crate::numeric::LtiRk4`]), `x = V xi`, Eq. 116's `u = U [x; w]`. Called once per
//! step, a general matrix-vector product spends most of its instructions on its own set-up. Here
//! the loop over the steps is inside the kernel, and for vectors of up to [`FIXED`] entries (the
//! state of a [`recurrence`], the result of a [`map`]) the vector's size is a compile-time
//! constant: the accumulators stay in registers and the products are unrolled. The steps come as
//! an iterator of `(pieces, out)`: the operand in pieces (slices of the caller's series, no copy
//! into one vector) and where the result goes; [`Entries`] and [`EntriesMut`] cut a series into
//! its steps without a bounds check per step.
//!
//! Every entry is summed in column order from zero, `out_r = sum_j a_rj v_j`, as
//! [`crate::numeric::matvec`] sums it: a step gives the same numbers, bit for bit, as
//! [`crate::numeric::LtiRk4::step`] on the same operand.

use nalgebra::DMatrix;

use super::matvec;

/// The largest vector with a compile-time kernel; larger ones take [`matvec`] per step.
pub(crate) const FIXED: usize = 8;
// The `fixed!` lists of `recurrence` and `map` run from 1 to FIXED.
const _: () = assert!(FIXED == 8);

/// `x_{i+1} = A [x_i; pieces_i]` over the steps `(pieces_i, out_i)`, from `x_0 = x`, each
/// `x_{i+1}` written to `out_i`; `x` ends as the last state. `A` is `n x (n + c)` (column-major,
/// `n = x.len()`), `c` the length of the pieces together.
///
/// # Panics
/// If `A` has not `x.len()` rows, the pieces of the first step do not fill its columns, or an
/// `out` has not `n` entries.
pub fn recurrence<'a, 'b, const P: usize>(
    a: &DMatrix<f64>,
    x: &mut [f64],
    steps: impl Iterator<Item = ([&'a [f64]; P], &'b mut [f64])>,
) {
    let n = x.len();
    assert_eq!(a.nrows(), n, "recurrence: rows of A");
    assert!(a.ncols() >= n, "recurrence: columns of A");
    macro_rules! fixed {
        ($($n:literal)*) => {
            match n {
                $($n => recurrence_fixed::<$n, P>(a, x, steps),)*
                _ => recurrence_any(a, x, steps),
            }
        };
    }
    fixed!(1 2 3 4 5 6 7 8);
}

/// `out_i = base + A pieces_i` over the steps `(pieces_i, out_i)` (every sum starts at `base`, or
/// at zero without one, and adds the columns in order). `A` is `r x c` column-major, `c` the
/// pieces' length.
///
/// # Panics
/// If `base` or an `out` does not have `A`'s rows, or the pieces of the first step do not fill
/// its columns.
pub fn map<'a, 'b, const P: usize>(
    a: &DMatrix<f64>,
    base: Option<&[f64]>,
    steps: impl Iterator<Item = ([&'a [f64]; P], &'b mut [f64])>,
) {
    let r = a.nrows();
    if let Some(b) = base {
        assert_eq!(b.len(), r, "map: base size");
    }
    macro_rules! fixed {
        ($($n:literal)*) => {
            match r {
                $($n => map_fixed::<$n, P>(a, base, steps),)*
                _ => map_any(a, base, steps),
            }
        };
    }
    fixed!(1 2 3 4 5 6 7 8);
}

/// `count` entries of `width` values each, `stride` values apart (consecutive: `stride ==
/// width`; overlapping: `stride < width`), from the start of a slice, front to back or back to
/// front; `width` 0 gives `count` empty entries.
#[derive(Debug, Clone)]
pub struct Entries<'a> {
    rest: &'a [f64],
    width: usize,
    stride: usize,
    left: usize,
}

/// The values `count` entries `stride` apart span.
fn span(width: usize, stride: usize, count: usize) -> usize {
    if count == 0 {
        0
    } else {
        (count - 1) * stride + width
    }
}

impl<'a> Entries<'a> {
    /// The first `count` consecutive entries of `width` values of `data`.
    ///
    /// # Panics
    /// If `data` is shorter than `count * width`.
    pub fn new(data: &'a [f64], width: usize, count: usize) -> Self {
        Self::strided(data, width, width, count)
    }

    /// `count` entries of `width` values of `data`, the first at 0, each `stride` after the last.
    ///
    /// # Panics
    /// If `data` is shorter than the entries span.
    pub fn strided(data: &'a [f64], width: usize, stride: usize, count: usize) -> Self {
        Entries {
            rest: &data[..span(width, stride, count)],
            width,
            stride,
            left: count,
        }
    }
}

impl<'a> Iterator for Entries<'a> {
    type Item = &'a [f64];
    #[inline]
    fn next(&mut self) -> Option<&'a [f64]> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        let head = &self.rest[..self.width];
        if self.left > 0 {
            self.rest = &self.rest[self.stride..];
        }
        Some(head)
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.left, Some(self.left))
    }
}

impl DoubleEndedIterator for Entries<'_> {
    #[inline]
    fn next_back(&mut self) -> Option<Self::Item> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        let at = self.left * self.stride;
        Some(&self.rest[at..at + self.width])
    }
}

/// [`Entries`] to write (they may not overlap: `stride >= width`).
#[derive(Debug)]
pub struct EntriesMut<'a> {
    rest: &'a mut [f64],
    width: usize,
    stride: usize,
    left: usize,
}

impl<'a> EntriesMut<'a> {
    /// The first `count` consecutive entries of `width` values of `data`.
    ///
    /// # Panics
    /// If `data` is shorter than `count * width`.
    pub fn new(data: &'a mut [f64], width: usize, count: usize) -> Self {
        Self::strided(data, width, width, count)
    }

    /// `count` entries of `width` values of `data`, the first at 0, each `stride` after the last.
    ///
    /// # Panics
    /// If `stride < width` or `data` is shorter than the entries span.
    pub fn strided(data: &'a mut [f64], width: usize, stride: usize, count: usize) -> Self {
        assert!(stride >= width, "EntriesMut: overlapping entries");
        EntriesMut {
            rest: &mut data[..span(width, stride, count)],
            width,
            stride,
            left: count,
        }
    }
}

impl<'a> Iterator for EntriesMut<'a> {
    type Item = &'a mut [f64];
    #[inline]
    fn next(&mut self) -> Option<&'a mut [f64]> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        let rest = std::mem::take(&mut self.rest);
        if self.left > 0 {
            let (head, tail) = rest.split_at_mut(self.stride);
            self.rest = tail;
            Some(&mut head[..self.width])
        } else {
            Some(&mut rest[..self.width])
        }
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.left, Some(self.left))
    }
}

impl DoubleEndedIterator for EntriesMut<'_> {
    #[inline]
    fn next_back(&mut self) -> Option<Self::Item> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        let at = self.left * self.stride;
        let (head, tail) = std::mem::take(&mut self.rest).split_at_mut(at);
        self.rest = head;
        Some(&mut tail[..self.width])
    }
}

/// The pieces of a step fill `cols` columns.
fn check_parts<const P: usize>(parts: &[&[f64]; P], cols: usize, what: &str) {
    let total: usize = parts.iter().map(|p| p.len()).sum();
    assert_eq!(total, cols, "{what}: operand size");
}

/// `acc += sum_j col_j v_j` over the columns in order, `N` rows; `cols` as long as `v`.
#[inline(always)]
fn accumulate<const N: usize>(cols: &[[f64; N]], v: &[f64], acc: &mut [f64; N]) {
    for (x, col) in v.iter().zip(cols) {
        for r in 0..N {
            acc[r] += col[r] * x;
        }
    }
}

/// [`accumulate`] over the pieces in order, from the columns `cols`.
#[inline(always)]
fn accumulate_parts<const N: usize, const P: usize>(
    mut cols: &[[f64; N]],
    pieces: [&[f64]; P],
    acc: &mut [f64; N],
) {
    for p in pieces {
        let (head, tail) = cols.split_at(p.len());
        accumulate(head, p, acc);
        cols = tail;
    }
}

fn recurrence_fixed<'a, 'b, const N: usize, const P: usize>(
    a: &DMatrix<f64>,
    x: &mut [f64],
    steps: impl Iterator<Item = ([&'a [f64]; P], &'b mut [f64])>,
) {
    let (cols, _) = a.as_slice().as_chunks::<N>();
    let (own, inputs) = cols.split_at(N);
    let mut state = [0.0; N];
    state.copy_from_slice(x);
    let mut first = true;
    for (pieces, out) in steps {
        if first {
            check_parts(&pieces, inputs.len(), "recurrence");
            first = false;
        }
        let mut acc = [0.0; N];
        accumulate(own, &state, &mut acc);
        accumulate_parts(inputs, pieces, &mut acc);
        state = acc;
        out.copy_from_slice(&state);
    }
    x.copy_from_slice(&state);
}

fn recurrence_any<'a, 'b, const P: usize>(
    a: &DMatrix<f64>,
    x: &mut [f64],
    steps: impl Iterator<Item = ([&'a [f64]; P], &'b mut [f64])>,
) {
    let n = x.len();
    let mut operand = vec![0.0; a.ncols()];
    for (pieces, out) in steps {
        check_parts(&pieces, a.ncols() - n, "recurrence");
        operand[..n].copy_from_slice(x);
        let mut at = n;
        for p in pieces {
            operand[at..at + p.len()].copy_from_slice(p);
            at += p.len();
        }
        matvec(a.as_slice(), n, &operand, x);
        out.copy_from_slice(x);
    }
}

fn map_fixed<'a, 'b, const N: usize, const P: usize>(
    a: &DMatrix<f64>,
    base: Option<&[f64]>,
    steps: impl Iterator<Item = ([&'a [f64]; P], &'b mut [f64])>,
) {
    let (cols, _) = a.as_slice().as_chunks::<N>();
    let mut start = [0.0; N];
    if let Some(b) = base {
        start.copy_from_slice(b);
    }
    let mut first = true;
    for (pieces, out) in steps {
        if first {
            check_parts(&pieces, cols.len(), "map");
            first = false;
        }
        let mut acc = start;
        accumulate_parts(cols, pieces, &mut acc);
        out.copy_from_slice(&acc);
    }
}

fn map_any<'a, 'b, const P: usize>(
    a: &DMatrix<f64>,
    base: Option<&[f64]>,
    steps: impl Iterator<Item = ([&'a [f64]; P], &'b mut [f64])>,
) {
    let r = a.nrows();
    for (pieces, out) in steps {
        check_parts(&pieces, a.ncols(), "map");
        match base {
            Some(b) => out.copy_from_slice(b),
            None => out.fill(0.0),
        }
        let mut cols = a.as_slice().chunks_exact(r.max(1));
        for p in pieces {
            for (x, col) in p.iter().zip(cols.by_ref()) {
                for (o, c) in out.iter_mut().zip(col) {
                    *o += c * x;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::DVector;

    use super::*;
    use crate::numeric::testing::random;
    use crate::numeric::LtiRk4;

    /// The recurrence is [`LtiRk4::step`] repeated, bit for bit, for the fixed sizes and beyond.
    #[test]
    fn recurrence_is_the_rk4_step_bit_for_bit() {
        let mut seed = 3;
        for (nx, nw) in [(1, 1), (2, 3), (4, 2), (8, 1), (9, 3), (12, 0)] {
            let a = random(nx, nx, &mut seed) * 2.0;
            let e = random(nx, nw, &mut seed);
            let h = 0.01;
            let count = 40;
            // The input at the half steps, one after the other.
            let w = random(nw, 2 * count + 1, &mut seed);
            let samples = w.as_slice();
            let mut lti = LtiRk4::new(&a, &e, h);
            let x0 = random(nx, 1, &mut seed);
            let mut expected = Vec::new();
            let mut xs = DVector::from_column_slice(x0.as_slice());
            for i in 0..count {
                let (w0, wh, w1) = lti.inputs_mut();
                w0.copy_from_slice(&samples[2 * i * nw..(2 * i + 1) * nw]);
                wh.copy_from_slice(&samples[(2 * i + 1) * nw..(2 * i + 2) * nw]);
                w1.copy_from_slice(&samples[(2 * i + 2) * nw..(2 * i + 3) * nw]);
                lti.step(&mut xs);
                expected.extend_from_slice(xs.as_slice());
            }
            let mut x = x0.as_slice().to_vec();
            let mut got = vec![0.0; count * nx];
            let w0 = Entries::strided(samples, nw, 2 * nw, count);
            let wh = Entries::strided(&samples[nw..], nw, 2 * nw, count);
            let w1 = Entries::strided(&samples[2 * nw..], nw, 2 * nw, count);
            recurrence(
                lti.coefficients(),
                &mut x,
                w0.zip(wh)
                    .zip(w1)
                    .zip(EntriesMut::new(&mut got, nx, count))
                    .map(|(((a, b), c), o)| ([a, b, c], o)),
            );
            assert_eq!(got, expected, "nx {nx}");
            assert_eq!(x.as_slice(), &expected[(count - 1) * nx..], "nx {nx}");
        }
    }

    /// The map is the sum from the base (or zero) over the columns in order, bit for bit, and
    /// without a base [`matvec`] on the joined operand.
    #[test]
    fn map_is_the_product_on_the_joined_operand() {
        let mut seed = 9;
        for (r, split) in [(1, [4, 3]), (4, [2, 2]), (8, [1, 0]), (11, [3, 5])] {
            let cols = split[0] + split[1];
            let a = random(r, cols, &mut seed);
            let base = random(r, 1, &mut seed);
            let v = random(cols, 5, &mut seed);
            for with_base in [false, true] {
                let mut got = vec![0.0; 5 * r];
                map(
                    &a,
                    with_base.then_some(base.as_slice()),
                    Entries::new(v.as_slice(), cols, 5)
                        .map(|c| [&c[..split[0]], &c[split[0]..]])
                        .zip(EntriesMut::new(&mut got, r, 5)),
                );
                for i in 0..5 {
                    let out = &got[i * r..(i + 1) * r];
                    let mut expected = vec![0.0; r];
                    for (row, e) in expected.iter_mut().enumerate() {
                        let mut sum = if with_base { base[row] } else { 0.0 };
                        for c in 0..cols {
                            sum += a[(row, c)] * v[(c, i)];
                        }
                        *e = sum;
                    }
                    assert_eq!(out, expected.as_slice(), "rows {r}");
                    if !with_base {
                        let mut whole = vec![0.0; r];
                        matvec(a.as_slice(), r, v.column(i).as_slice(), &mut whole);
                        assert_eq!(out, whole.as_slice(), "rows {r}");
                    }
                }
            }
        }
    }

    /// Entries front to back and back to front, and empty ones.
    #[test]
    fn entries_cut_a_series() {
        let data: Vec<f64> = (0..7).map(f64::from).collect();
        let front: Vec<&[f64]> = Entries::new(&data, 2, 3).collect();
        assert_eq!(front, vec![&[0.0, 1.0][..], &[2.0, 3.0], &[4.0, 5.0]]);
        let back: Vec<&[f64]> = Entries::new(&data, 2, 3).rev().collect();
        assert_eq!(back, vec![&[4.0, 5.0][..], &[2.0, 3.0], &[0.0, 1.0]]);
        assert_eq!(
            Entries::new(&data, 0, 4).filter(|e| e.is_empty()).count(),
            4
        );
        let mut out = vec![0.0; 6];
        for (k, e) in EntriesMut::new(&mut out, 3, 2).rev().enumerate() {
            e.fill(k as f64 + 1.0);
        }
        assert_eq!(out, vec![2.0, 2.0, 2.0, 1.0, 1.0, 1.0]);
        // Overlapping (width 3, stride 2) and strided (width 1, stride 3) entries.
        let overlapping: Vec<&[f64]> = Entries::strided(&data, 3, 2, 3).collect();
        assert_eq!(
            overlapping,
            vec![&[0.0, 1.0, 2.0][..], &[2.0, 3.0, 4.0], &[4.0, 5.0, 6.0]]
        );
        let back: Vec<&[f64]> = Entries::strided(&data, 3, 2, 3).rev().collect();
        assert_eq!(back[0], &[4.0, 5.0, 6.0]);
        let mut out = vec![0.0; 7];
        for (k, e) in EntriesMut::strided(&mut out[1..], 1, 3, 2).enumerate() {
            e[0] = k as f64 + 1.0;
        }
        for e in EntriesMut::strided(&mut out, 1, 3, 3).rev() {
            e[0] -= 1.0;
        }
        assert_eq!(out, vec![-1.0, 1.0, 0.0, -1.0, 2.0, 0.0, -1.0]);
    }

    #[test]
    #[should_panic(expected = "operand size")]
    fn a_short_operand_panics() {
        let a = DMatrix::<f64>::zeros(2, 5);
        let mut x = vec![0.0; 2];
        let mut out = [0.0; 2];
        recurrence(&a, &mut x, std::iter::once(([&[1.0][..]], &mut out[..])));
    }
}
