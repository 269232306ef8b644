//! Distance from a point to a polyline, with a uniform grid so that a whole trajectory is measured
//! in near-linear time.
//!
//! A reference sampled in time crowds its points where the motion is slow (the ends of a
//! rest-to-rest law, the idle phases), which would put thousands of tiny segments in one cell. The
//! polyline is therefore first simplified by Douglas-Peucker with a tolerance of 10 nm per metre of
//! path extent (at least 10 nm): distances change by at most that, far below any error worth reporting.

/// A polyline (a reference path sampled densely) indexed for nearest-distance queries.
#[derive(Debug, Clone)]
pub struct ContourIndex {
    pts: Vec<[f64; 2]>,
    /// Per segment `s` (from `pts[s]` to `pts[s + 1]`): its direction, squared length and bounding box.
    segs: Vec<Segment>,
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    /// Cell `c` (row-major) lists the segments `entries[cell_start[c]..cell_start[c + 1]]`: every
    /// segment whose bounding box touches it.
    cell_start: Vec<u32>,
    entries: Vec<u32>,
    /// Bounding box `[xmin, ymin, xmax, ymax]` of each chunk of `CHUNK` consecutive segments.
    chunks: Vec<[f64; 4]>,
    /// Per chunk: the chord from its first point to its last, and (inflated by the margin) the
    /// largest distance of its points from the chord, so that the distance to the chord less
    /// that is a lower bound of the distance to the chunk (tighter than the box for a chunk
    /// that runs diagonally, as a smooth path's chunks do).
    chords: Vec<(Segment, f64)>,
    /// Margin (m) on the pruning tests, far above the roundoff of a distance.
    slack: f64,
    /// The largest of the path's extent and its coordinates' magnitudes, at least 1 (m).
    scale: f64,
}

/// A segment's terms of [`segment_distance`], computed once.
#[derive(Debug, Clone, Copy)]
struct Segment {
    a: [f64; 2],
    d: [f64; 2],
    l2: f64,
    bb: [f64; 4],
}

impl Segment {
    fn new(a: [f64; 2], b: [f64; 2]) -> Self {
        let d = [b[0] - a[0], b[1] - a[1]];
        Segment {
            a,
            d,
            l2: d[0] * d[0] + d[1] * d[1],
            bb: [
                a[0].min(b[0]),
                a[1].min(b[1]),
                a[0].max(b[0]),
                a[1].max(b[1]),
            ],
        }
    }

    /// [`segment_distance`] to `p`, the same operations in the same order.
    #[inline]
    fn distance(&self, p: [f64; 2]) -> f64 {
        let ([ax, ay], [dx, dy], l2) = (self.a, self.d, self.l2);
        let t = if l2 > 0.0 {
            (((p[0] - ax) * dx + (p[1] - ay) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        dist(p, [ax + t * dx, ay + t * dy])
    }
}

/// Squared distance from `p` to the box `[xmin, ymin, xmax, ymax]` (zero inside): a lower bound
/// of the distance to anything in it.
#[inline]
fn box_distance2(p: [f64; 2], bb: &[f64; 4]) -> f64 {
    let dx = (bb[0] - p[0]).max(p[0] - bb[2]).max(0.0);
    let dy = (bb[1] - p[1]).max(p[1] - bb[3]).max(0.0);
    dx * dx + dy * dy
}

impl ContourIndex {
    /// Index the polyline through `pts` (consecutive duplicates are harmless).
    pub fn new(pts: Vec<[f64; 2]>) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &pts {
            for i in 0..2 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-9);
        let pts = simplify(&pts, SIMPLIFY_TOLERANCE * span.max(1.0));
        let segs: Vec<Segment> = pts.windows(2).map(|w| Segment::new(w[0], w[1])).collect();
        // 256 cells across the larger extent.
        let cell = span / 256.0;
        let nx = ((hi[0] - lo[0]) / cell).floor() as usize + 1;
        let ny = ((hi[1] - lo[1]) / cell).floor() as usize + 1;
        // (Truncation is the floor of the non-negative quotient.)
        let idx = |v: f64, o: f64, n: usize| ((((v - o) / cell).max(0.0)) as usize).min(n - 1);
        let cell_range = |s: &Segment| {
            (
                idx(s.bb[0], lo[0], nx)..=idx(s.bb[2], lo[0], nx),
                idx(s.bb[1], lo[1], ny)..=idx(s.bb[3], lo[1], ny),
            )
        };
        // Counting sort of the (cell, segment) pairs into one array, segments in order per cell.
        let mut cell_start = vec![0u32; nx * ny + 1];
        for s in &segs {
            let (is, js) = cell_range(s);
            for j in js {
                for i in is.clone() {
                    cell_start[j * nx + i + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            cell_start[c + 1] += cell_start[c];
        }
        let mut fill: Vec<u32> = cell_start[..nx * ny].to_vec();
        let mut entries = vec![0u32; cell_start[nx * ny] as usize];
        for (k, s) in segs.iter().enumerate() {
            let (is, js) = cell_range(s);
            for j in js {
                for i in is.clone() {
                    let c = j * nx + i;
                    entries[fill[c] as usize] = k as u32;
                    fill[c] += 1;
                }
            }
        }
        let chunks = segs
            .chunks(CHUNK)
            .map(|c| {
                c.iter().fold(
                    [
                        f64::INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ],
                    |bb, s| {
                        [
                            bb[0].min(s.bb[0]),
                            bb[1].min(s.bb[1]),
                            bb[2].max(s.bb[2]),
                            bb[3].max(s.bb[3]),
                        ]
                    },
                )
            })
            .collect();
        let scale = lo
            .iter()
            .chain(&hi)
            .fold(span, |m, v| m.max(v.abs()))
            .max(1.0);
        let slack = 1e-12 * scale;
        // The distance to a segment is convex along another segment, so the largest distance
        // of the chunk's polyline from its chord is at a vertex.
        let chords = (0..segs.len().div_ceil(CHUNK))
            .map(|c| {
                let (a, b) = (c * CHUNK, ((c + 1) * CHUNK).min(segs.len()));
                let chord = Segment::new(pts[a], pts[b]);
                let e = pts[a..=b]
                    .iter()
                    .fold(0.0f64, |e, &v| e.max(chord.distance(v)));
                (chord, e * (1.0 + 1e-12) + slack)
            })
            .collect();
        ContourIndex {
            pts,
            segs,
            origin: lo,
            cell,
            nx,
            ny,
            cell_start,
            entries,
            chunks,
            chords,
            slack,
            scale,
        }
    }

    /// Whether something at squared distance at least `lower2` from the query point cannot be
    /// nearer than `best`, with the margin `slack` for the roundoff of both.
    #[inline]
    fn beyond(&self, lower2: f64, best: f64) -> bool {
        let b = best + self.slack;
        lower2 > b * b
    }

    /// Distance from `p` to the polyline, starting the search at segment `*hint` (updated to the
    /// nearest segment). Exact: a local walk from the hint gives an upper bound `d`, then every
    /// cell that overlaps the square of half-side `d` around `p` is visited, skipping the cells
    /// and then the segments whose bounding boxes are farther than the best distance so far. For
    /// a trajectory, passing the previous sample's hint makes each query cost a few segments
    /// ([`ContourTracker`] also carries the chunks' lower bounds from one query to the next).
    pub fn distance_from(&self, p: [f64; 2], hint: &mut usize) -> f64 {
        if self.segs.is_empty() {
            return dist(p, self.pts[0]);
        }
        let (best, mut at) = self.walk(p, *hint);
        let d = if self.is_far(best) {
            // Far from the path: the chunk search is cheaper than a large box of cells.
            self.chunk_search(p, best, &mut at)
        } else {
            self.grid_search(p, best, &mut at)
        };
        *hint = at;
        d
    }

    /// A tracker for a sequence of queries along a trajectory, see [`ContourTracker`].
    pub fn tracker(&self) -> ContourTracker<'_> {
        ContourTracker::new(self)
    }

    /// The downhill walk along the polyline from segment `hint` (the index has segments): the
    /// smallest distance met and its segment.
    #[inline(always)]
    fn walk(&self, p: [f64; 2], hint: usize) -> (f64, usize) {
        let nseg = self.segs.len();
        let seg = |i: usize| self.segs[i].distance(p);
        let mut at = hint.min(nseg - 1);
        let mut best = seg(at);
        for dir in [1isize, -1] {
            loop {
                let next = at as isize + dir;
                if next < 0 || next as usize >= nseg {
                    break;
                }
                let d = seg(next as usize);
                if d < best {
                    best = d;
                    at = next as usize;
                } else {
                    break;
                }
            }
        }
        (best, at)
    }

    /// Whether a query whose upper bound is `best` takes the chunk search rather than the cells.
    #[inline]
    fn is_far(&self, best: f64) -> bool {
        2.0 * (best + self.slack) / self.cell > FAR_SPAN
    }

    /// The exact search over the cells within `best` (plus the margin) of `p`.
    #[inline]
    fn grid_search(&self, p: [f64; 2], mut best: f64, at: &mut usize) -> f64 {
        let reach = best + self.slack;
        let idx = |v: f64, o: f64, n: usize| ((((v - o) / self.cell).max(0.0)) as usize).min(n - 1);
        let (i0, i1) = (
            idx(p[0] - reach, self.origin[0], self.nx),
            idx(p[0] + reach, self.origin[0], self.nx),
        );
        let (j0, j1) = (
            idx(p[1] - reach, self.origin[1], self.ny),
            idx(p[1] + reach, self.origin[1], self.ny),
        );
        for j in j0..=j1 {
            let y0 = self.origin[1] + j as f64 * self.cell;
            for i in i0..=i1 {
                let c = j * self.nx + i;
                let (e0, e1) = (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
                if e0 == e1 {
                    continue;
                }
                let x0 = self.origin[0] + i as f64 * self.cell;
                // The cell's own square (the last row and column hold what lies beyond, too).
                let (x1, y1) = (
                    if i + 1 == self.nx {
                        f64::INFINITY
                    } else {
                        x0 + self.cell
                    },
                    if j + 1 == self.ny {
                        f64::INFINITY
                    } else {
                        y0 + self.cell
                    },
                );
                let (x0, y0) = (
                    if i == 0 { f64::NEG_INFINITY } else { x0 },
                    if j == 0 { f64::NEG_INFINITY } else { y0 },
                );
                if self.beyond(box_distance2(p, &[x0, y0, x1, y1]), best) {
                    continue;
                }
                for &s in &self.entries[e0..e1] {
                    let s = s as usize;
                    if self.beyond(box_distance2(p, &self.segs[s].bb), best) {
                        continue;
                    }
                    let d = self.segs[s].distance(p);
                    if d < best {
                        best = d;
                        *at = s;
                    }
                }
            }
        }
        best
    }

    /// Distance from `p` to the polyline.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let mut hint = 0;
        self.distance_from(p, &mut hint)
    }

    /// Exact search over chunks of consecutive segments, skipping every chunk, then every segment,
    /// whose bounding box is farther than the best distance so far: for points far from the path.
    fn chunk_search(&self, p: [f64; 2], mut best: f64, at: &mut usize) -> f64 {
        for c in 0..self.chunks.len() {
            self.examine_chunk(p, c, &mut best, at);
        }
        best
    }

    /// Chunk `c` in the chunk search: skipped if its chord bound or its box is farther than
    /// `best` (plus the margin), else its segments the same way, `best` and `at` updated by the
    /// nearer ones. Returns a lower bound of the distances computed for the chunk's segments (up
    /// to the roundoff the margin covers): the chord bound or the box's distance, or the
    /// smallest of the segments' distances and of the boxes of the segments skipped.
    #[inline]
    fn examine_chunk(&self, p: [f64; 2], c: usize, best: &mut f64, at: &mut usize) -> f64 {
        let (chord, e) = &self.chords[c];
        let near = chord.distance(p) - e;
        if near > *best + self.slack {
            return near;
        }
        let b2 = box_distance2(p, &self.chunks[c]);
        if self.beyond(b2, *best) {
            return b2.sqrt().max(near);
        }
        let (mut lower, mut lower2) = (f64::INFINITY, f64::INFINITY);
        let s0 = c * CHUNK;
        for (k, s) in self.segs[s0..(s0 + CHUNK).min(self.segs.len())]
            .iter()
            .enumerate()
        {
            let b2 = box_distance2(p, &s.bb);
            if self.beyond(b2, *best) {
                lower2 = lower2.min(b2);
                continue;
            }
            let d = s.distance(p);
            lower = lower.min(d);
            if d < *best {
                *best = d;
                *at = s0 + k;
            }
        }
        lower.min(lower2.sqrt()).max(near)
    }
}

/// Queries of one trajectory against a [`ContourIndex`], each the exact distance of
/// [`ContourIndex::distance_from`] to the bit, cheaper when the points are far from the path.
///
/// Besides the hint of the previous query, the tracker keeps a lower bound of each chunk's
/// distance from the query point, refreshed whenever the chunk search examines the chunk. When
/// the point moves by `delta`, no distance shrinks by more than `delta` (the triangle
/// inequality), so a bound less the distance travelled since it was taken stays a bound; the chunk
/// search examines only the chunks whose carried bound does not exceed the best distance so far
/// (one comparison per chunk instead of a box distance). The bounds are lowered by a relative
/// 1e-12 and the index's margin, and the distance travelled is rounded up at each step, so that
/// roundoff cannot skip a chunk that holds the nearest segment.
#[derive(Debug, Clone)]
pub struct ContourTracker<'a> {
    index: &'a ContourIndex,
    hint: usize,
    /// The previous query point.
    last: [f64; 2],
    /// Distance travelled (an upper bound) since the bounds were taken; tracked only once a
    /// chunk search has taken them (`bounded`), so that queries near the path pay nothing for it.
    travel: f64,
    bounded: bool,
    /// Per chunk: its lower bound plus `travel` when the bound was taken.
    keys: Vec<f64>,
}

/// Distance travelled (in units of the index's scale) after which [`ContourTracker`] forgets its
/// bounds, so that the travelled distance and the keys stay small enough for the margin to cover
/// their roundoff.
const TRAVEL_RESET: f64 = 64.0;

impl<'a> ContourTracker<'a> {
    fn new(index: &'a ContourIndex) -> Self {
        ContourTracker {
            index,
            hint: 0,
            last: [0.0; 2],
            travel: 0.0,
            bounded: false,
            keys: vec![f64::NEG_INFINITY; index.chunks.len()],
        }
    }

    /// Forget the bounds: every chunk is examined by the next chunk search.
    fn reset(&mut self) {
        self.travel = 0.0;
        if self.bounded {
            self.keys.fill(f64::NEG_INFINITY);
            self.bounded = false;
        }
    }

    /// The distance from `p` to the polyline: [`ContourIndex::distance_from`] with the previous
    /// query's hint, to the bit.
    pub fn distance(&mut self, p: [f64; 2]) -> f64 {
        let idx = self.index;
        if idx.segs.is_empty() {
            return dist(p, idx.pts[0]);
        }
        if !(p[0].is_finite() && p[1].is_finite()) {
            self.reset();
            return idx.distance_from(p, &mut self.hint);
        }
        if self.bounded {
            // Rounded up: the relative 1e-12 covers the roundoff of the step's length, the
            // relative 1e-15 (about 4.5 ulp) that of the sum.
            self.travel = (self.travel + dist(p, self.last) * (1.0 + 1e-12)) * (1.0 + 1e-15);
            if self.travel > TRAVEL_RESET * idx.scale {
                self.reset();
            }
        }
        self.last = p;
        let (mut best, mut at) = idx.walk(p, self.hint);
        if !idx.is_far(best) {
            let d = idx.grid_search(p, best, &mut at);
            self.hint = at;
            return d;
        }
        let mut reach = best + idx.slack + self.travel;
        for (c, key) in self.keys.iter_mut().enumerate() {
            if *key > reach {
                continue;
            }
            let lower = idx.examine_chunk(p, c, &mut best, &mut at);
            *key = lower - 1e-12 * lower.abs() - idx.slack + self.travel;
            reach = best + idx.slack + self.travel;
        }
        self.bounded = true;
        self.hint = at;
        best
    }
}

/// Width (in cells) of the square around a query above which the chunk search is used instead
/// (beyond about 12 x 12 cells).
const FAR_SPAN: f64 = 11.0;

/// Segments per chunk of the far-point search.
const CHUNK: usize = 32;

/// Douglas-Peucker tolerance per metre of path extent.
const SIMPLIFY_TOLERANCE: f64 = 1e-8;

/// Douglas-Peucker simplification: keeps the end points and every point farther than `tol` from
/// the chord of its span (iterative, so long inputs cannot overflow the stack).
fn simplify(pts: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    let n = pts.len();
    if n <= 2 {
        return pts.to_vec();
    }
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    let mut stack = vec![(0usize, n - 1)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (mut worst, mut at) = (0.0, a);
        for i in a + 1..b {
            let d = segment_distance(pts[i], pts[a], pts[b]);
            if d > worst {
                worst = d;
                at = i;
            }
        }
        if worst > tol {
            keep[at] = true;
            stack.push((a, at));
            stack.push((at, b));
        }
    }
    pts.iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(p, _)| *p)
        .collect()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn simplification_collapses_crowded_and_straight_points_within_tolerance() {
        // A slow start: 1000 points within 1 um, then a straight line of 1000 points.
        let mut pts: Vec<[f64; 2]> = (0..1000).map(|i| [1e-9 * i as f64, 0.0]).collect();
        pts.extend((0..1000).map(|i| [1e-6 + 1e-3 * i as f64, 0.0]));
        let s = simplify(&pts, 1e-8);
        assert_eq!(s.len(), 2, "{s:?}");
        let circle: Vec<[f64; 2]> = (0..=40000)
            .map(|i| {
                let a = i as f64 / 40000.0 * std::f64::consts::TAU;
                [0.2 * a.cos(), 0.2 * a.sin()]
            })
            .collect();
        let s = simplify(&circle, 1e-8);
        assert!(s.len() < circle.len() / 2, "{}", s.len());
        for p in circle.iter().step_by(7) {
            let d = s
                .windows(2)
                .map(|w| segment_distance(*p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= 1e-8);
        }
    }

    /// The minimum of [`segment_distance`] over the indexed (simplified) polyline, by brute force.
    fn brute(idx: &ContourIndex, p: [f64; 2]) -> f64 {
        idx.pts
            .windows(2)
            .map(|w| segment_distance(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    }

    proptest! {
        /// Random walks of a few hundred steps (some tiny, some repeated, some long jumps) and a
        /// trajectory of query points near and far from them: every query, with the previous
        /// query's hint, is bit for bit the brute-force minimum over the indexed segments.
        #[test]
        fn hinted_queries_equal_brute_force_bit_for_bit(
            steps in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, 0usize..4), 2..300),
            scale in 1e-4f64..10.0,
            offset in -5.0f64..5.0,
            queries in proptest::collection::vec((-1.5f64..1.5, -1.5f64..1.5), 1..60),
            wobble in 0.0f64..1e-2,
        ) {
            let mut pts = vec![[offset, -offset]];
            for &(dx, dy, kind) in &steps {
                let last = *pts.last().unwrap();
                let f = match kind { 0 => 1e-6, 1 => 0.0, 2 => 10.0, _ => 1.0 } * scale * 0.1;
                pts.push([last[0] + f * dx, last[1] + f * dy]);
            }
            let idx = ContourIndex::new(pts.clone());
            let mut hint = 0;
            for (k, &(qx, qy)) in queries.iter().enumerate() {
                // Alternate points near the polyline's vertices with points anywhere in its span.
                let p = if k % 2 == 0 {
                    let v = pts[(k * 7) % pts.len()];
                    [v[0] + wobble * scale * qx, v[1] + wobble * scale * qy]
                } else {
                    [offset + 2.0 * scale * qx, -offset + 2.0 * scale * qy]
                };
                let d = idx.distance_from(p, &mut hint);
                prop_assert_eq!(d.to_bits(), brute(&idx, p).to_bits(), "{:?} {} {}", p, d, brute(&idx, p));
                prop_assert!(hint < idx.pts.len().max(2) - 1);
            }
        }

        /// A tracker along random walks of query points (small and big steps, standing still,
        /// jumps, points on, near and far from the path, before and after a long trip that resets
        /// its bounds): every distance is bit for bit the brute-force minimum, and the one of
        /// `distance_from` with the same hint.
        #[test]
        fn tracked_queries_equal_brute_force_bit_for_bit(
            steps in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, 0usize..4), 2..300),
            scale in 1e-4f64..10.0,
            offset in -5.0f64..5.0,
            start in (-1.5f64..1.5, -1.5f64..1.5),
            moves in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, 0usize..7), 1..200),
        ) {
            let mut pts = vec![[offset, -offset]];
            for &(dx, dy, kind) in &steps {
                let last = *pts.last().unwrap();
                let f = match kind { 0 => 1e-6, 1 => 0.0, 2 => 10.0, _ => 1.0 } * scale * 0.1;
                pts.push([last[0] + f * dx, last[1] + f * dy]);
            }
            let idx = ContourIndex::new(pts.clone());
            let mut tracker = idx.tracker();
            let mut hint = 0;
            let mut p = [offset + 2.0 * scale * start.0, -offset + 2.0 * scale * start.1];
            for (k, &(mx, my, kind)) in moves.iter().enumerate() {
                p = match kind {
                    // Steps of every size, and standing still.
                    0 => [p[0] + 1e-9 * scale * mx, p[1] + 1e-9 * scale * my],
                    1 => [p[0] + 1e-3 * scale * mx, p[1] + 1e-3 * scale * my],
                    2 => [p[0] + 0.1 * scale * mx, p[1] + 0.1 * scale * my],
                    3 => p,
                    // Onto or next to a vertex of the path.
                    4 => {
                        let v = pts[(k * 13) % pts.len()];
                        [v[0] + 1e-7 * scale * mx, v[1] + 1e-7 * scale * my]
                    }
                    // A jump anywhere around the path, or far beyond it (past the reset).
                    5 => [offset + 3.0 * scale * mx, -offset + 3.0 * scale * my],
                    _ => [offset + 200.0 * idx.scale * mx, -offset + 200.0 * idx.scale * my],
                };
                let d = tracker.distance(p);
                let b = brute(&idx, p);
                prop_assert_eq!(d.to_bits(), b.to_bits(), "{:?} {} {}", p, d, b);
                prop_assert_eq!(d.to_bits(), idx.distance_from(p, &mut hint).to_bits());
            }
        }

        /// A tracker following a point that circles around a wiggly closed path at a steady
        /// distance (the crane's case: consecutive samples close together, millimetres to
        /// centimetres from the path), at every distance from on the path to far outside it.
        #[test]
        fn tracked_orbits_equal_brute_force_bit_for_bit(
            seed in 0u64..50,
            gap in prop_oneof![0.0f64..1e-6, 1e-6f64..1e-2, 1e-2f64..1.0],
            n in 50usize..2000,
            phase in 0.0f64..1.0,
        ) {
            let wiggle = |a: f64, extra: f64| {
                let r = 0.5 + 0.1 * ((seed as f64 + 3.0) * a).sin() + extra;
                [r * a.cos(), r * a.sin()]
            };
            let pts: Vec<[f64; 2]> = (0..=3000)
                .map(|i| wiggle(i as f64 / 3000.0 * std::f64::consts::TAU, 0.0))
                .collect();
            let idx = ContourIndex::new(pts);
            let mut tracker = idx.tracker();
            for k in 0..n {
                let a = (phase + 1.3 * k as f64 / n as f64) * std::f64::consts::TAU;
                let p = wiggle(a, gap * (1.0 + 0.5 * (7.0 * a).sin()));
                let d = tracker.distance(p);
                prop_assert_eq!(d.to_bits(), brute(&idx, p).to_bits(), "{:?} {}", p, k);
            }
        }

        #[test]
        fn grid_distance_equals_brute_force(seed in 0u64..200, px in -2.0f64..2.0, py in -2.0f64..2.0) {
            // A wiggly closed curve of 300 points.
            let pts: Vec<[f64; 2]> = (0..300).map(|i| {
                let a = i as f64 / 299.0 * std::f64::consts::TAU;
                let r = 0.5 + 0.2 * ((seed as f64 + 3.0) * a).sin();
                [r * a.cos(), r * a.sin()]
            }).collect();
            let brute = pts.windows(2).map(|w| segment_distance([px, py], w[0], w[1])).fold(f64::INFINITY, f64::min);
            let idx = ContourIndex::new(pts);
            prop_assert!((idx.distance([px, py]) - brute).abs() < 2e-8);
            for start in [0, 77, 150, 298] {
                let mut hint = start;
                prop_assert!((idx.distance_from([px, py], &mut hint) - brute).abs() < 2e-8);
            }
        }
    }
}
