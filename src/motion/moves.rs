//! Per-output references made of rest-to-rest moves: sequences of moves and dwells, periodic
//! waveforms built from such moves with per-output phase shifts (the vibratory feeder's wave of
//! thesis Section 6.3.1: 25 ms rise, 5 ms drop). (Sampled references are [`super::SampledReference`].)
//!
//! Every move follows a [`Law`] with zero velocity and acceleration at both ends, so every
//! reference here is twice continuously differentiable, as the inversion requires (thesis
//! Section 6.2.1: `y_des` at least twice differentiable). Constructors reject what would break
//! that: zero-length moves (jumps) and waves that do not return to their start.

use super::{Kinematics, Law, Reference};

/// Why a reference could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// A move needs a positive duration (a zero-time move is a jump, not twice differentiable).
    #[error("segment {index}: a move needs a positive duration, got {duration}")]
    MoveDuration {
        /// Segment index.
        index: usize,
        /// Duration given.
        duration: f64,
    },
    /// A dwell needs a non-negative duration.
    #[error("segment {index}: a dwell needs a duration of zero or more, got {duration}")]
    DwellDuration {
        /// Segment index.
        index: usize,
        /// Duration given.
        duration: f64,
    },
    /// A vector has the wrong number of entries.
    #[error("{what} has {got} entries, the reference has {dim} outputs")]
    Dimension {
        /// Which vector.
        what: &'static str,
        /// Entries given.
        got: usize,
        /// Outputs.
        dim: usize,
    },
    /// A value is not finite or out of range.
    #[error("{what} = {value}: {requirement}")]
    Value {
        /// Which value.
        what: &'static str,
        /// Value given.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// Not enough segments or samples.
    #[error("{what}")]
    Empty {
        /// What is missing.
        what: &'static str,
    },
}

/// One piece of a [`Moves`] reference.
#[derive(Debug, Clone, PartialEq)]
pub enum Segment {
    /// Rest-to-rest move of every output to `to` in `duration` with `law`.
    Move {
        /// Target of every output.
        to: Vec<f64>,
        /// Duration (s), positive.
        duration: f64,
        /// Motion law.
        law: Law,
    },
    /// Rest for `duration` (s).
    Dwell(f64),
}

/// `(t0, t1, from, to, law)` of one move.
type MovePiece = (f64, f64, Vec<f64>, Vec<f64>, Law);

/// A sequence of rest-to-rest moves and dwells, shared by all outputs, from `start`.
#[derive(Debug, Clone)]
pub struct Moves {
    start: Vec<f64>,
    /// `(t0, t1, from, to, law)` of each move, in time order; dwells leave gaps.
    moves: Vec<MovePiece>,
    motion_end: f64,
    end_time: f64,
}

impl Moves {
    /// A pick-and-place cycle of one output from rest at 0: a move to `reach` in `duration`, a
    /// rest of `rest`, the move back, and another rest (thesis Section 6.5).
    pub fn out_and_back(
        reach: f64,
        duration: f64,
        rest: f64,
        law: Law,
    ) -> Result<Self, MotionError> {
        let out = |to: f64| Segment::Move {
            to: vec![to],
            duration,
            law,
        };
        Moves::new(
            vec![0.0],
            &[
                out(reach),
                Segment::Dwell(rest),
                out(0.0),
                Segment::Dwell(rest),
            ],
        )
    }

    /// Builds the reference; the motion ends with the last move, the trajectory with the last segment.
    pub fn new(start: Vec<f64>, segments: &[Segment]) -> Result<Self, MotionError> {
        let dim = start.len();
        if dim == 0 {
            return Err(MotionError::Empty {
                what: "the start position needs at least one output",
            });
        }
        if let Some(&value) = start.iter().find(|v| !v.is_finite()) {
            return Err(MotionError::Value {
                what: "start",
                value,
                requirement: "must be finite",
            });
        }
        let mut t = 0.0;
        let mut at = start.clone();
        let mut moves = Vec::new();
        let mut motion_end = 0.0;
        for (index, seg) in segments.iter().enumerate() {
            match seg {
                Segment::Move { to, duration, law } => {
                    if !(duration.is_finite() && *duration > 0.0) {
                        return Err(MotionError::MoveDuration {
                            index,
                            duration: *duration,
                        });
                    }
                    if to.len() != dim {
                        return Err(MotionError::Dimension {
                            what: "to",
                            got: to.len(),
                            dim,
                        });
                    }
                    if let Some(&value) = to.iter().find(|v| !v.is_finite()) {
                        return Err(MotionError::Value {
                            what: "to",
                            value,
                            requirement: "must be finite",
                        });
                    }
                    moves.push((t, t + duration, at.clone(), to.clone(), *law));
                    t += duration;
                    motion_end = t;
                    at.clone_from(to);
                }
                Segment::Dwell(duration) => {
                    if !(duration.is_finite() && *duration >= 0.0) {
                        return Err(MotionError::DwellDuration {
                            index,
                            duration: *duration,
                        });
                    }
                    t += duration;
                }
            }
        }
        if t <= 0.0 {
            return Err(MotionError::Empty {
                what: "the reference needs a segment of positive duration",
            });
        }
        Ok(Moves {
            start,
            moves,
            motion_end,
            end_time: t,
        })
    }
}

impl Reference for Moves {
    fn dim(&self) -> usize {
        self.start.len()
    }
    fn motion_end(&self) -> f64 {
        self.motion_end
    }
    fn end_time(&self) -> f64 {
        self.end_time
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        // The last move that has started (moves are few: a linear scan from the end is fine).
        let current = self.moves.iter().rev().find(|mv| t >= mv.0);
        match current {
            None => {
                for (o, &p) in out.iter_mut().zip(&self.start) {
                    *o = Kinematics { p, v: 0.0, a: 0.0 };
                }
            }
            Some((t0, t1, from, to, law)) => {
                let (s, ds, dds) = law.eval(t - t0, t1 - t0);
                for (i, o) in out.iter_mut().enumerate() {
                    let d = to[i] - from[i];
                    *o = Kinematics {
                        p: from[i] + d * s,
                        v: d * ds,
                        a: d * dds,
                    };
                }
            }
        }
    }
}

/// A periodic wave per output: output `i` rests at `base[i]` until its phase delay
/// `phase[i] / (2 pi) * period`, then runs `cycles` periods of `base[i] + amplitude[i] * w(t)`, then
/// rests again; `w` visits the normalised `levels` cyclically with rest-to-rest moves of the given
/// durations, each period starting and ending at the last level. If that level is not 0, a lead-in
/// move from 0 to it precedes the cycles and a lead-out move returns to 0 after them, each lasting
/// the longest of the durations (so a zero-mean wave, levels `[1, -1]`, starts and ends at rest).
#[derive(Debug, Clone)]
pub struct PeriodicWave {
    base: Vec<f64>,
    amplitude: Vec<f64>,
    delay: Vec<f64>,
    /// `(t0 within the period, duration, from level, to level, law)`.
    pieces: Vec<(f64, f64, f64, f64, Law)>,
    period: f64,
    cycles: usize,
    /// `(duration, level)` of the lead-in and lead-out moves (duration 0 when the wave rests at 0).
    lead: (f64, f64),
    law: Law,
    motion_end: f64,
    end_time: f64,
}

impl PeriodicWave {
    /// `levels[k]` is reached at the end of the `k`-th move, which lasts `durations[k]`.
    /// `hold` is the rest after the last output's lead-out.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        base: Vec<f64>,
        amplitude: Vec<f64>,
        phase: Vec<f64>,
        levels: &[f64],
        durations: &[f64],
        law: Law,
        cycles: usize,
        hold: f64,
    ) -> Result<Self, MotionError> {
        let dim = base.len();
        if dim == 0 {
            return Err(MotionError::Empty {
                what: "the wave needs at least one output",
            });
        }
        if amplitude.len() != dim {
            return Err(MotionError::Dimension {
                what: "amplitude",
                got: amplitude.len(),
                dim,
            });
        }
        if phase.len() != dim {
            return Err(MotionError::Dimension {
                what: "phase",
                got: phase.len(),
                dim,
            });
        }
        if levels.is_empty() || levels.len() != durations.len() {
            return Err(MotionError::Empty {
                what: "the wave needs one duration per level, and at least one level",
            });
        }
        if cycles == 0 {
            return Err(MotionError::Empty {
                what: "the wave needs at least one cycle",
            });
        }
        for (what, values) in [
            ("base", &base),
            ("amplitude", &amplitude),
            ("levels", &levels.to_vec()),
        ] {
            if let Some(&value) = values.iter().find(|v| !v.is_finite()) {
                return Err(MotionError::Value {
                    what,
                    value,
                    requirement: "must be finite",
                });
            }
        }
        if let Some(&value) = phase.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(MotionError::Value {
                what: "phase",
                value,
                requirement: "must be zero or positive",
            });
        }
        if !(hold.is_finite() && hold >= 0.0) {
            return Err(MotionError::Value {
                what: "hold",
                value: hold,
                requirement: "must be zero or positive",
            });
        }
        let Some(&last) = levels.last() else {
            return Err(MotionError::Empty {
                what: "the wave needs at least one level",
            });
        };
        let mut pieces = Vec::with_capacity(levels.len());
        let mut t = 0.0;
        let mut from = last;
        for (index, (&to, &duration)) in levels.iter().zip(durations).enumerate() {
            if !(duration.is_finite() && duration > 0.0) {
                return Err(MotionError::MoveDuration { index, duration });
            }
            pieces.push((t, duration, from, to, law));
            t += duration;
            from = to;
        }
        let period = t;
        let lead = if last == 0.0 {
            0.0
        } else {
            durations.iter().cloned().fold(0.0, f64::max)
        };
        let delay: Vec<f64> = phase
            .iter()
            .map(|p| p / std::f64::consts::TAU * period)
            .collect();
        let motion_end =
            delay.iter().cloned().fold(0.0, f64::max) + cycles as f64 * period + 2.0 * lead;
        Ok(PeriodicWave {
            base,
            amplitude,
            delay,
            pieces,
            period,
            cycles,
            lead: (lead, last),
            law,
            motion_end,
            end_time: motion_end + hold,
        })
    }

    /// The period (s).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// `(w, w', w'')` of the normalised wave at time `tau` since the output's start.
    fn wave(&self, tau: f64) -> (f64, f64, f64) {
        let (lead, level) = self.lead;
        if tau <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        if tau < lead {
            let (s, ds, dds) = self.law.eval(tau, lead);
            return (level * s, level * ds, level * dds);
        }
        let tau = tau - lead;
        let cycles_end = self.cycles as f64 * self.period;
        if tau >= cycles_end {
            let (s, ds, dds) = self.law.eval(tau - cycles_end, lead.max(f64::MIN_POSITIVE));
            return if lead > 0.0 {
                (level * (1.0 - s), -level * ds, -level * dds)
            } else {
                (0.0, 0.0, 0.0)
            };
        }
        let within = tau - (tau / self.period).floor() * self.period;
        let piece = self
            .pieces
            .iter()
            .rev()
            .find(|p| within >= p.0)
            .unwrap_or(&self.pieces[0]);
        let (t0, duration, from, to, law) = *piece;
        let (s, ds, dds) = law.eval(within - t0, duration);
        let d = to - from;
        (from + d * s, d * ds, d * dds)
    }
}

impl Reference for PeriodicWave {
    fn dim(&self) -> usize {
        self.base.len()
    }
    fn motion_end(&self) -> f64 {
        self.motion_end
    }
    fn end_time(&self) -> f64 {
        self.end_time
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        for (i, o) in out.iter_mut().enumerate() {
            let (w, dw, ddw) = self.wave(t - self.delay[i]);
            let a = self.amplitude[i];
            *o = Kinematics {
                p: self.base[i] + a * w,
                v: a * dw,
                a: a * ddw,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Velocity and acceleration agree with central differences of position and velocity, and
    /// both are continuous (no jump larger than a smooth signal's change over the probe step).
    fn check_c2(r: &dyn Reference) {
        let n = r.dim();
        let (mut a, mut b, mut c) = (
            vec![Kinematics::default(); n],
            vec![Kinematics::default(); n],
            vec![Kinematics::default(); n],
        );
        let h = 1e-7;
        let samples = 4000;
        for k in 1..samples {
            let t = r.end_time() * k as f64 / samples as f64 + 1.234e-5;
            r.eval(t - h, &mut a);
            r.eval(t, &mut b);
            r.eval(t + h, &mut c);
            for i in 0..n {
                let fd_v = (c[i].p - a[i].p) / (2.0 * h);
                let fd_a = (c[i].v - a[i].v) / (2.0 * h);
                let scale_v = 1.0 + b[i].v.abs();
                let scale_a = 1.0 + b[i].a.abs();
                assert!(
                    (fd_v - b[i].v).abs() < 1e-4 * scale_v,
                    "v of output {i} at {t}: {} vs {fd_v}",
                    b[i].v
                );
                assert!(
                    (fd_a - b[i].a).abs() < 1e-2 * scale_a,
                    "a of output {i} at {t}: {} vs {fd_a}",
                    b[i].a
                );
            }
        }
    }

    #[test]
    fn moves_and_dwells() {
        let r = Moves::new(
            vec![0.0, 1.0],
            &[
                Segment::Dwell(0.5),
                Segment::Move {
                    to: vec![0.1, 0.5],
                    duration: 1.0,
                    law: Law::Poly5,
                },
                Segment::Dwell(0.3),
                Segment::Move {
                    to: vec![0.0, 1.0],
                    duration: 0.7,
                    law: Law::Poly7,
                },
                Segment::Dwell(1.0),
            ],
        )
        .unwrap();
        assert_eq!((r.motion_end(), r.end_time()), (2.5, 3.5));
        let mut out = vec![Kinematics::default(); 2];
        r.eval(0.25, &mut out);
        assert_eq!(
            out[1],
            Kinematics {
                p: 1.0,
                v: 0.0,
                a: 0.0
            }
        );
        r.eval(1.0, &mut out);
        assert!((out[0].p - 0.05).abs() < 1e-12 && (out[1].p - 0.75).abs() < 1e-12);
        r.eval(1.7, &mut out);
        assert_eq!(
            out[0],
            Kinematics {
                p: 0.1,
                v: 0.0,
                a: 0.0
            }
        );
        r.eval(3.0, &mut out);
        assert_eq!(
            out[1],
            Kinematics {
                p: 1.0,
                v: 0.0,
                a: 0.0
            }
        );
        check_c2(&r);
    }

    #[test]
    fn moves_reject_jumps_and_wrong_sizes() {
        let jump = Moves::new(
            vec![0.0],
            &[Segment::Move {
                to: vec![1.0],
                duration: 0.0,
                law: Law::Poly5,
            }],
        );
        assert!(matches!(
            jump,
            Err(MotionError::MoveDuration { index: 0, .. })
        ));
        let wrong = Moves::new(
            vec![0.0],
            &[Segment::Move {
                to: vec![1.0, 2.0],
                duration: 1.0,
                law: Law::Poly5,
            }],
        );
        assert!(matches!(wrong, Err(MotionError::Dimension { .. })));
        assert!(Moves::new(vec![0.0], &[]).is_err());
    }

    #[test]
    fn feeder_wave_has_its_period_phases_and_peaks() {
        let a = 5e-3;
        let phase = 40f64.to_radians();
        let w = PeriodicWave::new(
            vec![0.0; 3],
            vec![a; 3],
            vec![0.0, phase, 2.0 * phase],
            &[1.0, 0.0],
            &[0.025, 0.005],
            Law::Poly5,
            4,
            0.1,
        )
        .unwrap();
        assert!((w.period() - 0.030).abs() < 1e-15);
        let delay = phase / std::f64::consts::TAU * 0.030;
        assert!((w.motion_end() - (2.0 * delay + 0.12)).abs() < 1e-12);
        let mut out = vec![Kinematics::default(); 3];
        // Peaks at the end of each rise, shifted by the phase delay.
        w.eval(0.025 + 0.030, &mut out);
        assert!((out[0].p - a).abs() < 1e-12);
        w.eval(delay + 0.025 + 0.060, &mut out);
        assert!((out[1].p - a).abs() < 1e-12);
        w.eval(delay * 0.5, &mut out);
        assert_eq!(out[2].p, 0.0);
        check_c2(&w);
        // A zero-mean wave gets a lead-in to its last level and a lead-out back to rest.
        let z = PeriodicWave::new(
            vec![0.0],
            vec![1.0],
            vec![0.0],
            &[1.0, -1.0],
            &[0.025, 0.005],
            Law::Poly5,
            3,
            0.1,
        )
        .unwrap();
        assert!((z.motion_end() - (0.09 + 0.05)).abs() < 1e-12);
        let mut o = vec![Kinematics::default()];
        z.eval(0.025, &mut o);
        assert!((o[0].p + 1.0).abs() < 1e-12);
        z.eval(0.05, &mut o);
        assert!((o[0].p - 1.0).abs() < 1e-12);
        z.eval(0.2, &mut o);
        assert_eq!(o[0].p, 0.0);
        check_c2(&z);
    }
}
