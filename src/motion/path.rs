//! Planar paths driven by a rest-to-rest law: the load references of thesis Chapter 7.

use std::f64::consts::TAU;

use super::{Kinematics, Law, Reference};

/// When and how fast the motion runs: idle `start`, motion of `duration` under `law`, idle `hold`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Rest-to-rest law of the motion.
    pub law: Law,
    /// Idle time before the motion (s).
    pub start: f64,
    /// Motion time (s).
    pub duration: f64,
    /// Idle time after the motion (s).
    pub hold: f64,
}

/// A planar path, as a geometric curve `P(s)`, `s` in `[0, 1]` for the curves, or a sequence of
/// rest-to-rest segments for the polyline.
#[derive(Debug, Clone, PartialEq)]
pub enum Path {
    /// Circle: the law drives the angle `start_angle + 2 pi turns s` (negative sense if `clockwise`).
    Circle {
        /// Centre (m).
        center: [f64; 2],
        /// Radius (m).
        radius: f64,
        /// Angle of the start point (rad).
        start_angle: f64,
        /// Number of turns (may be fractional).
        turns: f64,
        /// Direction.
        clockwise: bool,
    },
    /// Archimedean spiral: radius linear in the angle, `r = r0 + (r1 - r0) s`.
    Spiral {
        /// Centre (m).
        center: [f64; 2],
        /// Radius at the start (m).
        radius_start: f64,
        /// Radius at the end (m).
        radius_end: f64,
        /// Number of turns.
        turns: f64,
        /// Angle of the start point (rad).
        start_angle: f64,
        /// Direction.
        clockwise: bool,
    },
    /// Polyline: a rest-to-rest move along each segment, the load at rest at every vertex.
    Polyline {
        /// Vertices (m); a closed polyline returns to the first one.
        points: Vec<[f64; 2]>,
        /// Whether to close the polyline.
        closed: bool,
        /// Duration of each segment (s); `None` gives durations proportional to segment length.
        segment_durations: Option<Vec<f64>>,
    },
}

/// Geometry of a path prepared for evaluation.
#[derive(Debug, Clone, PartialEq)]
pub enum PathGeometry {
    /// Circle or spiral: centre, radius at `s = 0` and `s = 1`, start angle, total signed angle.
    Curve {
        /// Centre.
        center: [f64; 2],
        /// Radius at `s = 0`.
        r0: f64,
        /// Radius at `s = 1`.
        r1: f64,
        /// Angle at `s = 0`.
        phi0: f64,
        /// Signed angle swept.
        sweep: f64,
    },
    /// Segments from vertex `i` to `i + 1`, starting at `times(i)` (relative to the motion start).
    Segments {
        /// Vertices.
        points: Vec<[f64; 2]>,
        /// Start time of each segment, plus the end time: `times.len() == points.len()`.
        times: Vec<f64>,
    },
}

impl Path {
    /// Prepare the geometry for a motion of `duration` seconds.
    ///
    /// The caller has validated the path (at least two distinct vertices, positive durations).
    pub fn geometry(&self, duration: f64) -> PathGeometry {
        match self {
            Path::Circle {
                center,
                radius,
                start_angle,
                turns,
                clockwise,
            } => PathGeometry::Curve {
                center: *center,
                r0: *radius,
                r1: *radius,
                phi0: *start_angle,
                sweep: if *clockwise {
                    -TAU * turns
                } else {
                    TAU * turns
                },
            },
            Path::Spiral {
                center,
                radius_start,
                radius_end,
                turns,
                start_angle,
                clockwise,
            } => PathGeometry::Curve {
                center: *center,
                r0: *radius_start,
                r1: *radius_end,
                phi0: *start_angle,
                sweep: if *clockwise {
                    -TAU * turns
                } else {
                    TAU * turns
                },
            },
            Path::Polyline {
                points,
                closed,
                segment_durations,
            } => {
                let mut pts = points.clone();
                if *closed {
                    pts.push(points[0]);
                }
                let lengths: Vec<f64> = pts
                    .windows(2)
                    .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                    .collect();
                let durations: Vec<f64> = match segment_durations {
                    Some(d) => d.clone(),
                    None => {
                        let total: f64 = lengths.iter().sum();
                        lengths.iter().map(|l| duration * l / total).collect()
                    }
                };
                let mut times = Vec::with_capacity(pts.len());
                let mut acc = 0.0;
                times.push(0.0);
                for d in &durations {
                    acc += d;
                    times.push(acc);
                }
                PathGeometry::Segments { points: pts, times }
            }
        }
    }

    /// Segment lengths of a polyline (after closing); empty for the curves.
    pub fn segment_lengths(&self) -> Vec<f64> {
        match self {
            Path::Polyline { points, closed, .. } => {
                let mut pts = points.clone();
                if *closed {
                    pts.push(points[0]);
                }
                pts.windows(2)
                    .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                    .collect()
            }
            _ => Vec::new(),
        }
    }
}

/// A planar path run under a timing: the load reference `y_ref(t)` of Chapter 7 (dimension 2).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarTrajectory {
    geometry: PathGeometry,
    timing: Timing,
}

impl PlanarTrajectory {
    /// The trajectory of `path` under `timing` (validated by the caller).
    pub fn new(path: &Path, timing: Timing) -> Self {
        PlanarTrajectory {
            geometry: path.geometry(timing.duration),
            timing,
        }
    }

    /// The circle of the thesis's Chapter 7 tests 1 and 2 (Section 7.3.2): one counter-clockwise
    /// turn of radius 0.2 m about the origin from angle 0, by the 7th-order law over `duration`
    /// after `start` at rest, then `hold` at rest (test 1: 2, 8 and 4 s).
    pub fn thesis_circle(start: f64, duration: f64, hold: f64) -> Self {
        PlanarTrajectory::new(
            &Path::Circle {
                center: [0.0, 0.0],
                radius: 0.2,
                start_angle: 0.0,
                turns: 1.0,
                clockwise: false,
            },
            Timing {
                law: super::Law::Poly7,
                start,
                duration,
                hold,
            },
        )
    }

    /// The timing.
    pub fn timing(&self) -> &Timing {
        &self.timing
    }

    /// Position, velocity and acceleration in x and y at `t`.
    pub fn kinematics(&self, t: f64) -> [Kinematics; 2] {
        let tau = t - self.timing.start;
        match &self.geometry {
            PathGeometry::Curve {
                center,
                r0,
                r1,
                phi0,
                sweep,
            } => {
                let (s, sd, sdd) = self.timing.law.eval(tau, self.timing.duration);
                let (dr, phi) = (r1 - r0, phi0 + sweep * s);
                let r = r0 + dr * s;
                let (sn, cs) = phi.sin_cos();
                // P(s) = c + r(s) [cos phi(s), sin phi(s)]; first and second derivatives in s.
                let p = [center[0] + r * cs, center[1] + r * sn];
                let d1 = [dr * cs - r * sweep * sn, dr * sn + r * sweep * cs];
                let d2 = [
                    -2.0 * dr * sweep * sn - r * sweep * sweep * cs,
                    2.0 * dr * sweep * cs - r * sweep * sweep * sn,
                ];
                std::array::from_fn(|i| Kinematics {
                    p: p[i],
                    v: d1[i] * sd,
                    a: d2[i] * sd * sd + d1[i] * sdd,
                })
            }
            PathGeometry::Segments { points, times } => {
                let n = points.len() - 1;
                let k = match times[1..].iter().position(|&te| tau < te) {
                    Some(k) => k,
                    None => {
                        let last = points[n];
                        return [
                            Kinematics {
                                p: last[0],
                                ..Default::default()
                            },
                            Kinematics {
                                p: last[1],
                                ..Default::default()
                            },
                        ];
                    }
                };
                let (a, b) = (points[k], points[k + 1]);
                let (s, sd, sdd) = self
                    .timing
                    .law
                    .eval(tau - times[k], times[k + 1] - times[k]);
                std::array::from_fn(|i| {
                    let d = b[i] - a[i];
                    Kinematics {
                        p: a[i] + d * s,
                        v: d * sd,
                        a: d * sdd,
                    }
                })
            }
        }
    }
}

impl Reference for PlanarTrajectory {
    fn dim(&self) -> usize {
        2
    }
    fn motion_end(&self) -> f64 {
        self.timing.start + self.timing.duration
    }
    fn end_time(&self) -> f64 {
        self.timing.start + self.timing.duration + self.timing.hold
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        let k = self.kinematics(t);
        out[0] = k[0];
        out[1] = k[1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(traj: &PlanarTrajectory) {
        let h = 1e-6;
        let end = traj.end_time();
        for k in 0..400 {
            let t = end * (k as f64 + 0.37) / 400.0;
            let (m, c, p) = (
                traj.kinematics(t - h),
                traj.kinematics(t),
                traj.kinematics(t + h),
            );
            for i in 0..2 {
                assert!(
                    ((p[i].p - m[i].p) / (2.0 * h) - c[i].v).abs() < 1e-6,
                    "v at {t}"
                );
                assert!(
                    ((p[i].v - m[i].v) / (2.0 * h) - c[i].a).abs() < 1e-5,
                    "a at {t}"
                );
            }
        }
    }

    #[test]
    fn circle_starts_and_ends_on_the_circle_at_rest() {
        let path = Path::Circle {
            center: [0.1, -0.2],
            radius: 0.2,
            start_angle: 0.5,
            turns: 1.0,
            clockwise: false,
        };
        let traj = PlanarTrajectory::new(
            &path,
            Timing {
                law: Law::Poly7,
                start: 2.0,
                duration: 8.0,
                hold: 4.0,
            },
        );
        for t in [0.0, 2.0, 5.3, 10.0, 14.0] {
            let k = traj.kinematics(t);
            let r = ((k[0].p - 0.1).powi(2) + (k[1].p + 0.2).powi(2)).sqrt();
            assert!((r - 0.2).abs() < 1e-12);
        }
        let k = traj.kinematics(10.0);
        assert!(k[0].v.abs() < 1e-12 && k[1].a.abs() < 1e-12);
        check_derivatives(&traj);
    }

    #[test]
    fn spiral_and_rhombus_derivatives_are_consistent() {
        let spiral = Path::Spiral {
            center: [0.0, 0.0],
            radius_start: 0.2,
            radius_end: 0.0,
            turns: 2.0,
            start_angle: 0.0,
            clockwise: true,
        };
        check_derivatives(&PlanarTrajectory::new(
            &spiral,
            Timing {
                law: Law::Poly7,
                start: 2.0,
                duration: 6.0,
                hold: 2.0,
            },
        ));
        let rhombus = Path::Polyline {
            points: vec![
                [0.0, 0.0],
                [0.3, 0.0],
                [0.45, 0.15 * 3f64.sqrt()],
                [0.15, 0.15 * 3f64.sqrt()],
            ],
            closed: true,
            segment_durations: None,
        };
        let traj = PlanarTrajectory::new(
            &rhombus,
            Timing {
                law: Law::Poly5,
                start: 1.0,
                duration: 6.0,
                hold: 1.0,
            },
        );
        check_derivatives(&traj);
        // At rest at each vertex: the second vertex is reached after a quarter of the motion.
        let k = traj.kinematics(1.0 + 1.5);
        assert!((k[0].p - 0.3).abs() < 1e-12 && k[0].v.abs() < 1e-12);
    }
}
