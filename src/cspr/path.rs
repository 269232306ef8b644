//! 3-D references of the end effector: a step, a polyline with a dwell at each vertex, an
//! Archimedean spiral rising in z (thesis Eqs. 98-99), and samples; all run under a [`Timing`] as
//! in `/v1/crane/plan`.

use nalgebra::Vector3;

use crate::motion::{Kinematics, Law, Path, PlanarTrajectory, Reference, SampledReference, Timing};

/// A 3-D path.
#[derive(Debug, Clone)]
pub enum Path3 {
    /// Rest at `from` until `timing.start`, then the reference jumps to `to` (Test 1).
    Step {
        /// Start point (m).
        from: [f64; 3],
        /// End point (m).
        to: [f64; 3],
    },
    /// Rest-to-rest moves along the segments, `dwell` seconds of rest at each inner vertex.
    Polyline {
        /// Vertices (m).
        points: Vec<[f64; 3]>,
        /// Return to the first vertex.
        closed: bool,
        /// Rest at each inner vertex (s).
        dwell: f64,
        /// Duration of each move (s); `None`: `timing.duration` split by segment length.
        segment_durations: Option<Vec<f64>>,
    },
    /// Planar Archimedean spiral (the timing law drives the angle), `z` moving with the same law
    /// from `z_start` to `z_end`.
    Spiral {
        /// Centre in the plane (m).
        center: [f64; 2],
        /// Radius at the start (m).
        radius_start: f64,
        /// Radius at the end (m).
        radius_end: f64,
        /// Angle of the start point (rad).
        start_angle: f64,
        /// Turns.
        turns: f64,
        /// Height at the start (m).
        z_start: f64,
        /// Height at the end (m).
        z_end: f64,
        /// Direction.
        clockwise: bool,
    },
}

/// A 3-D path under a timing, evaluated exactly at any time.
#[derive(Debug, Clone)]
pub enum Trajectory3 {
    /// See [`Path3::Step`].
    Step {
        /// From.
        from: [f64; 3],
        /// To.
        to: [f64; 3],
        /// Jump time (s).
        at: f64,
        /// End time (s).
        end: f64,
    },
    /// Segments, each `(start time, duration, from, to)`.
    Segments {
        /// Moves.
        moves: Vec<(f64, f64, [f64; 3], [f64; 3])>,
        /// Law of each move.
        law: Law,
        /// End of the last move (s).
        motion_end: f64,
        /// End time (s).
        end: f64,
    },
    /// Spiral: planar part and the height.
    Spiral {
        /// Planar trajectory.
        planar: PlanarTrajectory,
        /// Heights.
        z: (f64, f64),
    },
    /// Samples of x, y, z.
    Samples(SampledReference),
}

impl Trajectory3 {
    /// The trajectory of `path` under `timing` (validated by the caller).
    pub fn new(path: &Path3, timing: Timing) -> Self {
        let end = timing.start + timing.duration + timing.hold;
        match path {
            Path3::Step { from, to } => Trajectory3::Step {
                from: *from,
                to: *to,
                at: timing.start,
                end,
            },
            Path3::Polyline {
                points,
                closed,
                dwell,
                segment_durations,
            } => {
                let mut pts = points.clone();
                if *closed && !points.is_empty() {
                    pts.push(points[0]);
                }
                let lengths: Vec<f64> = pts.windows(2).map(|w| dist(&w[0], &w[1])).collect();
                let total: f64 = lengths.iter().sum();
                let durations: Vec<f64> = match segment_durations {
                    Some(d) => d.clone(),
                    None => lengths
                        .iter()
                        .map(|l| timing.duration * l / total.max(1e-300))
                        .collect(),
                };
                let mut t = timing.start;
                let mut moves = Vec::with_capacity(durations.len());
                for (k, w) in pts.windows(2).enumerate() {
                    let d = durations.get(k).copied().unwrap_or(0.0);
                    moves.push((t, d, w[0], w[1]));
                    t += d + dwell;
                }
                let motion_end = t - dwell;
                Trajectory3::Segments {
                    moves,
                    law: timing.law,
                    motion_end,
                    end: motion_end + timing.hold,
                }
            }
            Path3::Spiral {
                center,
                radius_start,
                radius_end,
                start_angle,
                turns,
                z_start,
                z_end,
                clockwise,
            } => Trajectory3::Spiral {
                planar: PlanarTrajectory::new(
                    &Path::Spiral {
                        center: *center,
                        radius_start: *radius_start,
                        radius_end: *radius_end,
                        turns: *turns,
                        start_angle: *start_angle,
                        clockwise: *clockwise,
                    },
                    timing,
                ),
                z: (*z_start, *z_end),
            },
        }
    }

    /// From samples (x, y, z channels).
    pub fn samples(reference: SampledReference) -> Self {
        Trajectory3::Samples(reference)
    }

    /// `(p, p', p'')` at `t`.
    pub fn at(&self, t: f64) -> [Vector3<f64>; 3] {
        let mut k = [Kinematics::default(); 3];
        self.eval(t, &mut k);
        [
            Vector3::new(k[0].p, k[1].p, k[2].p),
            Vector3::new(k[0].v, k[1].v, k[2].v),
            Vector3::new(k[0].a, k[1].a, k[2].a),
        ]
    }

    /// The times at which the reference rests and must be held statically: start, end, and
    /// every dwell.
    pub fn rest_points(&self) -> Vec<(f64, Vector3<f64>)> {
        let mut out = vec![(0.0, self.at(0.0)[0])];
        match self {
            Trajectory3::Segments { moves, .. } => {
                for (t, d, _, b) in moves {
                    out.push((t + d, Vector3::new(b[0], b[1], b[2])));
                }
            }
            _ => {
                let e = self.end_time();
                out.push((e, self.at(e)[0]));
            }
        }
        out
    }
}

/// Test 3 of thesis Section 4.4.2.4 with the geometry of `docs/cspr.md` (the thesis gives none):
/// an Archimedean spiral about `[0, 0.3]`, radius 0.05 -> 0.4 m, 4 turns from 1.57 rad, `z` rising
/// from -1.5 to -0.5 m in 12 s under the poly5 law, with 1 s rests before and after.
pub fn test3_spiral() -> (Path3, Timing) {
    (
        Path3::Spiral {
            center: [0.0, 0.3],
            radius_start: 0.05,
            radius_end: 0.4,
            start_angle: 1.57,
            turns: 4.0,
            z_start: -1.5,
            z_end: -0.5,
            clockwise: false,
        },
        Timing {
            law: Law::Poly5,
            start: 1.0,
            duration: 12.0,
            hold: 1.0,
        },
    )
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Reference for Trajectory3 {
    fn dim(&self) -> usize {
        3
    }
    fn motion_end(&self) -> f64 {
        match self {
            Trajectory3::Step { at, .. } => *at,
            Trajectory3::Segments { motion_end, .. } => *motion_end,
            Trajectory3::Spiral { planar, .. } => planar.motion_end(),
            Trajectory3::Samples(s) => s.motion_end(),
        }
    }
    fn end_time(&self) -> f64 {
        match self {
            Trajectory3::Step { end, .. } | Trajectory3::Segments { end, .. } => *end,
            Trajectory3::Spiral { planar, .. } => planar.end_time(),
            Trajectory3::Samples(s) => s.end_time(),
        }
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        match self {
            Trajectory3::Step { from, to, at, .. } => {
                let p = if t < *at { from } else { to };
                for i in 0..3 {
                    out[i] = Kinematics {
                        p: p[i],
                        v: 0.0,
                        a: 0.0,
                    };
                }
            }
            Trajectory3::Segments { moves, law, .. } => {
                // The last move that has started (or the first, before the motion).
                let k = moves.iter().rposition(|m| t >= m.0).unwrap_or(0);
                let (t0, d, a, b) = moves[k];
                let (s, sd, sdd) = law.eval(t - t0, d);
                for i in 0..3 {
                    let dl = b[i] - a[i];
                    out[i] = Kinematics {
                        p: a[i] + dl * s,
                        v: dl * sd,
                        a: dl * sdd,
                    };
                }
            }
            Trajectory3::Spiral { planar, z } => {
                let xy = planar.kinematics(t);
                let timing = planar.timing();
                let (s, sd, sdd) = timing.law.eval(t - timing.start, timing.duration);
                let dz = z.1 - z.0;
                out[0] = xy[0];
                out[1] = xy[1];
                out[2] = Kinematics {
                    p: z.0 + dz * s,
                    v: dz * sd,
                    a: dz * sdd,
                };
            }
            Trajectory3::Samples(s) => s.eval(t, out),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing(start: f64, duration: f64, hold: f64) -> Timing {
        Timing {
            law: Law::Poly5,
            start,
            duration,
            hold,
        }
    }

    #[test]
    fn triangle_with_dwells_takes_ten_seconds_and_rests_at_the_vertices() {
        let tri = Path3::Polyline {
            points: vec![[0.0, 0.6, -0.5], [0.26, 0.15, -0.5], [-0.26, 0.15, -0.5]],
            closed: true,
            dwell: 1.0,
            segment_durations: Some(vec![2.0; 3]),
        };
        let tr = Trajectory3::new(&tri, timing(1.0, 6.0, 1.0));
        assert!((tr.end_time() - 10.0).abs() < 1e-12);
        for (t, p) in tr.rest_points() {
            let [q, v, a] = tr.at(t);
            assert!(
                (q - p).norm() < 1e-12 && v.norm() < 1e-12 && a.norm() < 1e-9,
                "{t}"
            );
        }
        let [q, _, _] = tr.at(3.5);
        assert!((q - Vector3::new(0.26, 0.15, -0.5)).norm() < 1e-12);
    }

    #[test]
    fn spiral_derivatives_match_differences() {
        let (sp, timing) = test3_spiral();
        let tr = Trajectory3::new(&sp, timing);
        let h = 1e-6;
        for k in 0..100 {
            let t = 14.0 * (k as f64 + 0.31) / 100.0;
            let [_, v, a] = tr.at(t);
            let (m, p) = (tr.at(t - h), tr.at(t + h));
            assert!(((p[0] - m[0]) / (2.0 * h) - v).norm() < 1e-6);
            assert!(((p[1] - m[1]) / (2.0 * h) - a).norm() < 1e-5);
        }
        assert!((tr.at(0.0)[0].z + 1.5).abs() < 1e-12 && (tr.at(14.0)[0].z + 0.5).abs() < 1e-12);
    }
}
