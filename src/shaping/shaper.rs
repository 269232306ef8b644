//! Impulse sequences and their closed-form designs (see the module docs for the sources).

use std::f64::consts::PI;

use super::ShapingError;

/// Default vibration tolerance of the EI family: 5 % of the unshaped residual vibration.
pub const DEFAULT_TOLERANCE: f64 = 0.05;
/// The damping ratio Klipper assumes for a printer's resonance when none is given
/// (`DEFAULT_DAMPING_RATIO` in its `shaper_defs.py`).
pub const KLIPPER_DAMPING_RATIO: f64 = 0.1;
/// Largest vibration tolerance the EI fits are used for (Singhose's fits cover 0 < V <= 0.15).
pub const MAX_TOLERANCE: f64 = 0.15;
/// Most modes a convolved multi-mode shaper may cancel.
pub const MAX_MODES: usize = 4;

/// One impulse of a shaper: `amplitude * delta(t - time)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impulse {
    /// Time after the first impulse, s.
    pub time: f64,
    /// Amplitude (the amplitudes of a shaper sum to one).
    pub amplitude: f64,
}

/// A lightly damped vibration mode to be cancelled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// Undamped natural frequency `omega_n`, rad/s.
    pub natural_frequency: f64,
    /// Damping ratio `zeta`, in `[0, 1)`.
    pub damping_ratio: f64,
}

impl Mode {
    /// A mode of natural frequency `omega_n` (rad/s) and damping ratio `zeta`.
    pub fn new(natural_frequency: f64, damping_ratio: f64) -> Self {
        Mode {
            natural_frequency,
            damping_ratio,
        }
    }

    /// Damped natural frequency `omega_d = omega_n sqrt(1 - zeta^2)`, rad/s.
    pub(crate) fn damped_frequency(&self) -> f64 {
        self.natural_frequency * (1.0 - self.damping_ratio * self.damping_ratio).sqrt()
    }

    /// Damped period `T_d = 2 pi / omega_d`, s.
    pub(crate) fn damped_period(&self) -> f64 {
        2.0 * PI / self.damped_frequency()
    }
}

/// The shaper families tiptrack designs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShaperKind {
    /// One unit impulse at `t = 0`: the command itself (the thesis's "unshaped" benchmark).
    Unshaped,
    /// Zero Vibration (Singer and Seering 1990).
    Zv,
    /// Zero Vibration and Derivative (Singer and Seering 1990).
    Zvd,
    /// Modified ZV as Klipper defines it: three impulses at `0, 3 T_d/8, 3 T_d/4`, amplitudes
    /// `[1 - 1/sqrt 2, (sqrt 2 - 1) K, (1 - 1/sqrt 2) K^2]`, `K = exp(-0.75 zeta pi / sqrt(1 - zeta^2))`.
    Mzv,
    /// Three-impulse ZV: three impulses a third of the damped period apart (equal amplitudes
    /// when undamped). tiptrack called this shaper `mzv` before it adopted Klipper's names.
    Zv3,
    /// Extra-Insensitive, one hump (Singhose et al.).
    Ei,
    /// Two-hump Extra-Insensitive (`2hump_ei`, alias `ei2`).
    Ei2,
    /// Three-hump Extra-Insensitive (`3hump_ei`, alias `ei3`).
    Ei3,
}

impl ShaperKind {
    /// Every kind, in the order of the wire enum.
    pub(crate) const ALL: [ShaperKind; 8] = [
        ShaperKind::Zv,
        ShaperKind::Zvd,
        ShaperKind::Mzv,
        ShaperKind::Zv3,
        ShaperKind::Ei,
        ShaperKind::Ei2,
        ShaperKind::Ei3,
        ShaperKind::Unshaped,
    ];

    /// Name as Klipper spells it (`zv`, `mzv`, `2hump_ei`, ...), as on the wire.
    pub fn name(self) -> &'static str {
        match self {
            ShaperKind::Unshaped => "unshaped",
            ShaperKind::Zv => "zv",
            ShaperKind::Zvd => "zvd",
            ShaperKind::Mzv => "mzv",
            ShaperKind::Zv3 => "zv3",
            ShaperKind::Ei => "ei",
            ShaperKind::Ei2 => "2hump_ei",
            ShaperKind::Ei3 => "3hump_ei",
        }
    }

    /// Other names accepted for the kind (`ei2`, `ei3`: tiptrack's names before Klipper's).
    pub(crate) fn aliases(self) -> &'static [&'static str] {
        match self {
            ShaperKind::Ei2 => &["ei2"],
            ShaperKind::Ei3 => &["ei3"],
            _ => &[],
        }
    }

    /// Whether the design uses a vibration tolerance.
    pub(crate) fn uses_tolerance(self) -> bool {
        matches!(self, ShaperKind::Ei | ShaperKind::Ei2 | ShaperKind::Ei3)
    }

    /// Damping ratios `[min, max]` for which the design holds. ZV, ZVD, MZV and ZV3 are exact
    /// for any underdamped mode (`max` = 1 is exclusive); the EI family's fits hold over Klipper's
    /// ranges (`max_damping_ratio` in its `shaper_defs.py`): 0.4 for EI, 0.3 for 2-hump EI, 0.2
    /// for 3-hump EI, where the fit exceeds its tolerance inside the band above (checked in the tests).
    pub(crate) fn damping_range(self) -> (f64, f64) {
        match self {
            ShaperKind::Unshaped
            | ShaperKind::Zv
            | ShaperKind::Zvd
            | ShaperKind::Mzv
            | ShaperKind::Zv3 => (0.0, 1.0),
            ShaperKind::Ei => (0.0, 0.4),
            ShaperKind::Ei2 => (0.0, 0.3),
            ShaperKind::Ei3 => (0.0, 0.2),
        }
    }
}

impl std::str::FromStr for ShaperKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ShaperKind::ALL
            .into_iter()
            .find(|k| k.name() == s || k.aliases().contains(&s))
            .ok_or_else(|| {
                let names: Vec<&str> = ShaperKind::ALL.iter().map(|k| k.name()).collect();
                format!("unknown shaper `{s}`; expected one of {}", names.join(", "))
            })
    }
}

/// An input shaper in causal form: impulses sorted by time, the first at `t = 0`, amplitudes
/// summing to one.
#[derive(Debug, Clone, PartialEq)]
pub struct Shaper {
    impulses: Vec<Impulse>,
}

// Singhose et al. 1997, damped fits of the hump EI shapers for V = 5 %: row i holds the
// coefficients of `c0 + c1 zeta + c2 zeta^2 + c3 zeta^3` for impulse i; times in undamped periods
// `2 pi / omega_n`.
const EI2_TIMES: [[f64; 4]; 4] = [
    [0.0, 0.0, 0.0, 0.0],
    [0.49890, 0.16270, -0.54262, 6.16180],
    [0.99748, 0.18382, -1.58270, 8.17120],
    [1.49920, -0.09297, -0.28338, 1.85710],
];
const EI2_AMPLITUDES: [[f64; 4]; 4] = [
    [0.16054, 0.76699, 2.26560, -1.22750],
    [0.33911, 0.45081, -2.58080, 1.73650],
    [0.34089, -0.61533, -0.68765, 0.42261],
    [0.15997, -0.60246, 1.00280, -0.93145],
];
const EI3_TIMES: [[f64; 4]; 5] = [
    [0.0, 0.0, 0.0, 0.0],
    [0.49974, 0.23834, 0.44559, 12.4720],
    [0.99849, 0.29808, -2.36460, 23.3990],
    [1.49870, 0.10306, -2.01390, 17.0320],
    [1.99960, -0.28231, 0.61536, 5.40450],
];
const EI3_AMPLITUDES: [[f64; 4]; 5] = [
    [0.11275, 0.76632, 3.29160, -1.44380],
    [0.23698, 0.61164, -2.57850, 4.85220],
    [0.30008, -0.19062, -2.14560, 0.13744],
    [0.23775, -0.73297, 0.46885, -2.08650],
    [0.11244, -0.45439, 0.96382, -1.46000],
];

fn cubic(c: &[f64; 4], z: f64) -> f64 {
    c[0] + z * (c[1] + z * (c[2] + z * c[3]))
}

impl Shaper {
    /// The identity shaper: one unit impulse at `t = 0`.
    pub fn unshaped() -> Self {
        Shaper {
            impulses: vec![Impulse {
                time: 0.0,
                amplitude: 1.0,
            }],
        }
    }

    /// Design a shaper of `kind` for `mode`; `tolerance` is the EI family's vibration tolerance `V`
    /// (a fraction; ignored by the other kinds).
    ///
    /// Returns an error if the frequency is not positive, the damping ratio is outside
    /// `ShaperKind::damping_range`, or the tolerance is outside `(0, MAX_TOLERANCE]`.
    pub fn design(kind: ShaperKind, mode: Mode, tolerance: f64) -> Result<Self, ShapingError> {
        let w = mode.natural_frequency;
        if !(w.is_finite() && w > 0.0) {
            return Err(ShapingError::FrequencyNotPositive { frequency: w });
        }
        let z = mode.damping_ratio;
        let (lo, hi) = kind.damping_range();
        let damping_ok = z.is_finite() && z >= lo && if hi >= 1.0 { z < hi } else { z <= hi };
        if !damping_ok {
            return Err(ShapingError::DampingOutOfRange {
                kind: kind.name(),
                damping_ratio: z,
                min: lo,
                max: hi,
            });
        }
        if kind.uses_tolerance()
            && !(tolerance.is_finite() && tolerance > 0.0 && tolerance <= MAX_TOLERANCE)
        {
            return Err(ShapingError::ToleranceOutOfRange {
                kind: kind.name(),
                tolerance,
                max: MAX_TOLERANCE,
            });
        }
        let td = mode.damped_period();
        let tn = 2.0 * PI / w;
        let root = (1.0 - z * z).sqrt();
        let pairs: Vec<(f64, f64)> = match kind {
            ShaperKind::Unshaped => vec![(0.0, 1.0)],
            ShaperKind::Zv => {
                // Singer and Seering 1990: K = exp(-zeta pi / sqrt(1 - zeta^2)).
                let k = (-z * PI / root).exp();
                vec![(0.0, 1.0), (0.5 * td, k)]
            }
            ShaperKind::Zvd => {
                let k = (-z * PI / root).exp();
                vec![(0.0, 1.0), (0.5 * td, 2.0 * k), (td, k * k)]
            }
            ShaperKind::Mzv => {
                // Klipper's `get_mzv_shaper`: undamped, the vectors at 0, 135 and 270 degrees
                // cancel with a1 = a3 = 1 - 1/sqrt 2, a2 = sqrt 2 - 1; each impulse is scaled
                // by exp(-zeta w t_i) of its time, K per 3/8 of a damped period.
                let k = (-0.75 * z * PI / root).exp();
                let a1 = 1.0 - std::f64::consts::FRAC_1_SQRT_2;
                let a2 = std::f64::consts::SQRT_2 - 1.0;
                vec![(0.0, a1), (0.375 * td, a2 * k), (0.75 * td, a1 * k * k)]
            }
            ShaperKind::Zv3 => {
                // Damped impulse vectors A_i exp(zeta w t_i) equal and 120 degrees apart.
                let m = (-2.0 * PI * z / (3.0 * root)).exp();
                vec![(0.0, 1.0), (td / 3.0, m), (2.0 * td / 3.0, m * m)]
            }
            ShaperKind::Ei => {
                // Singhose et al.'s fits in V and zeta, times in damped periods, used as Klipper
                // uses them (`get_ei_shaper`). At zero damping and V = 5 % they are within 7e-4
                // of the exact undamped shaper and kept (Klipper's shaper); for another V the
                // exact undamped closed form is used there.
                let v = tolerance;
                let fitted = (v - DEFAULT_TOLERANCE).abs() <= 1e-12;
                let a1 = 0.24968
                    + 0.24961 * v
                    + (0.80008 + 1.23328 * v) * z
                    + (0.49599 + 3.17316 * v) * z * z;
                let a3 = 0.25149
                    + 0.21474 * v
                    + (-0.83249 + 1.41498 * v) * z
                    + (0.85181 - 4.90094 * v) * z * z;
                let t2 = 0.4999
                    + z * ((0.46159 + 8.57843 * v) * v
                        + z * ((4.26169 - 108.644 * v) * v + z * (1.75601 + 336.989 * v) * v));
                if z == 0.0 && !fitted {
                    vec![
                        (0.0, (1.0 + v) / 4.0),
                        (0.5 * td, (1.0 - v) / 2.0),
                        (td, (1.0 + v) / 4.0),
                    ]
                } else {
                    vec![(0.0, a1), (t2 * td, 1.0 - a1 - a3), (td, a3)]
                }
            }
            ShaperKind::Ei2 | ShaperKind::Ei3 => {
                // For V = 5 % the damped fits, as Klipper uses them (also at zero damping); for
                // another V the exact undamped closed form, which exists for zero damping only.
                let v = tolerance;
                let fitted = (v - DEFAULT_TOLERANCE).abs() <= 1e-12;
                if !fitted && z == 0.0 {
                    hump_undamped(kind, v, tn)
                } else if !fitted {
                    return Err(ShapingError::ToleranceNeedsUndamped {
                        kind: kind.name(),
                        tolerance: v,
                        damping_ratio: z,
                    });
                } else {
                    let (times, amps): (&[[f64; 4]], &[[f64; 4]]) = if kind == ShaperKind::Ei2 {
                        (&EI2_TIMES, &EI2_AMPLITUDES)
                    } else {
                        (&EI3_TIMES, &EI3_AMPLITUDES)
                    };
                    times
                        .iter()
                        .zip(amps)
                        .map(|(t, a)| (cubic(t, z) * tn, cubic(a, z)))
                        .collect()
                }
            }
        };
        Ok(Shaper::normalised(pairs))
    }

    /// Convolve shapers, one per mode: the result cancels every mode its factors cancel.
    pub(crate) fn convolve(&self, other: &Shaper) -> Shaper {
        let mut pairs = Vec::with_capacity(self.impulses.len() * other.impulses.len());
        for a in &self.impulses {
            for b in &other.impulses {
                pairs.push((a.time + b.time, a.amplitude * b.amplitude));
            }
        }
        Shaper::normalised(pairs)
    }

    /// One shaper of `kind` per mode, convolved (at most `MAX_MODES` modes).
    pub fn design_multi(
        kind: ShaperKind,
        modes: &[Mode],
        tolerance: f64,
    ) -> Result<Self, ShapingError> {
        if modes.is_empty() {
            return Err(ShapingError::NoModes);
        }
        if modes.len() > MAX_MODES {
            return Err(ShapingError::TooManyModes {
                count: modes.len(),
                max: MAX_MODES,
            });
        }
        let mut shaper = Shaper::unshaped();
        for m in modes {
            shaper = shaper.convolve(&Shaper::design(kind, *m, tolerance)?);
        }
        Ok(shaper)
    }

    /// Sort, merge coincident impulses, shift the first to `t = 0` and scale the sum to one.
    fn normalised(mut pairs: Vec<(f64, f64)>) -> Shaper {
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let t0 = pairs[0].0;
        let span = pairs[pairs.len() - 1].0 - t0;
        let merge = 1e-12 * span.max(1e-300);
        let total: f64 = pairs.iter().map(|p| p.1).sum();
        let mut impulses: Vec<Impulse> = Vec::with_capacity(pairs.len());
        for (t, a) in pairs {
            let time = t - t0;
            match impulses.last_mut() {
                Some(last) if time - last.time <= merge => last.amplitude += a / total,
                _ => impulses.push(Impulse {
                    time,
                    amplitude: a / total,
                }),
            }
        }
        Shaper { impulses }
    }

    /// The impulses, sorted by time, the first at `t = 0`.
    pub fn impulses(&self) -> &[Impulse] {
        &self.impulses
    }

    /// Time of the last impulse: the delay the shaper adds to a move, s.
    pub fn duration(&self) -> f64 {
        self.impulses.last().map_or(0.0, |i| i.time)
    }
}

/// Exact undamped two- and three-hump EI shapers (Singhose et al. 1997), `tn` the period.
fn hump_undamped(kind: ShaperKind, v: f64, tn: f64) -> Vec<(f64, f64)> {
    if kind == ShaperKind::Ei2 {
        let x = (v * v * ((1.0 - v * v).sqrt() + 1.0)).cbrt();
        let a1 = (3.0 * x * x + 2.0 * x + 3.0 * v * v) / (16.0 * x);
        let a2 = 0.5 - a1;
        vec![(0.0, a1), (0.5 * tn, a2), (tn, a2), (1.5 * tn, a1)]
    } else {
        let a1 = (1.0 + 3.0 * v + 2.0 * (2.0 * v * (v + 1.0)).sqrt()) / 16.0;
        let a2 = (1.0 - v) / 4.0;
        let a3 = 1.0 - 2.0 * (a1 + a2);
        vec![
            (0.0, a1),
            (0.5 * tn, a2),
            (tn, a3),
            (1.5 * tn, a2),
            (2.0 * tn, a1),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shaping::residual_vibration;
    use crate::shaping::testkit::simulated_residual;

    const W: f64 = 3.0;

    fn assert_impulses(s: &Shaper, expected: &[(f64, f64)], tol: f64) {
        assert_eq!(s.impulses().len(), expected.len(), "{s:?}");
        for (i, (&(t, a), imp)) in expected.iter().zip(s.impulses()).enumerate() {
            assert!(
                (imp.time - t).abs() < tol,
                "impulse {i} time {} vs {t}",
                imp.time
            );
            assert!(
                (imp.amplitude - a).abs() < tol,
                "impulse {i} amplitude {} vs {a}",
                imp.amplitude
            );
        }
    }

    /// Values worked out by hand from the closed forms (omega_n = 1, so T_d/2 = pi / sqrt(1 - zeta^2)).
    #[test]
    fn zv_zvd_zv3_match_closed_forms_at_several_dampings() {
        let cases = [
            (
                0.0,
                [0.5, 0.5],
                [0.25, 0.5, 0.25],
                [1.0 / 3.0; 3],
                std::f64::consts::PI,
            ),
            (
                0.05,
                [0.5392382385109088, 0.4607617614890911],
                [0.29077787787234777, 0.496920721277122, 0.21230140085053006],
                [0.368828834235192, 0.3321151585242291, 0.29905600724057885],
                3.1455270228880017,
            ),
            (
                0.1,
                [0.5782861816535916, 0.42171381834640836],
                [0.33441490789149075, 0.4877425475242017, 0.1778425445843075],
                [0.4054195575764378, 0.32846419866863263, 0.2661162437549295],
                3.1574194169982763,
            ),
            (
                0.3,
                [0.7286897745441457, 0.2713102254558542],
                [0.530988787525198, 0.3954019740378955, 0.07360923843690645],
                [0.5600985939997539, 0.2898768102713885, 0.1500245957288575],
                3.293283941915154,
            ),
        ];
        for (z, zv, zvd, zv3, half) in cases {
            let m = Mode::new(1.0, z);
            let s = Shaper::design(ShaperKind::Zv, m, 0.05).unwrap();
            assert_impulses(&s, &[(0.0, zv[0]), (half, zv[1])], 1e-12);
            let s = Shaper::design(ShaperKind::Zvd, m, 0.05).unwrap();
            assert_impulses(
                &s,
                &[(0.0, zvd[0]), (half, zvd[1]), (2.0 * half, zvd[2])],
                1e-12,
            );
            let s = Shaper::design(ShaperKind::Zv3, m, 0.05).unwrap();
            assert_impulses(
                &s,
                &[
                    (0.0, zv3[0]),
                    (2.0 * half / 3.0, zv3[1]),
                    (4.0 * half / 3.0, zv3[2]),
                ],
                1e-12,
            );
        }
    }

    #[test]
    fn zv3_undamped_is_three_equal_impulses_a_third_period_apart() {
        let t = 2.0 * std::f64::consts::PI / W;
        let s = Shaper::design(ShaperKind::Zv3, Mode::new(W, 0.0), 0.05).unwrap();
        assert_impulses(
            &s,
            &[
                (0.0, 1.0 / 3.0),
                (t / 3.0, 1.0 / 3.0),
                (2.0 * t / 3.0, 1.0 / 3.0),
            ],
            1e-14,
        );
    }

    #[test]
    fn ei_family_undamped_matches_exact_closed_forms() {
        let t = 2.0 * std::f64::consts::PI / W;
        // EI at zero damping: the exact [(1+V)/4, (1-V)/2, (1+V)/4] for V != 5 %; for V = 5 %
        // Klipper's fit, within 7e-4 of it.
        for (v, tol) in [(0.02, 1e-14), (0.05, 7e-4), (0.1, 1e-14)] {
            let s = Shaper::design(ShaperKind::Ei, Mode::new(W, 0.0), v).unwrap();
            let exact = [
                (0.0, (1.0 + v) / 4.0),
                (0.5 * t, (1.0 - v) / 2.0),
                (t, (1.0 + v) / 4.0),
            ];
            assert_impulses(&s, &exact, tol);
        }
        // The humps for V != 5 % at zero damping are the exact closed forms (V = 0.1 here).
        let v: f64 = 0.1;
        // 2-hump: X = (V^2 (sqrt(1 - V^2) + 1))^(1/3), A1 = (3X^2 + 2X + 3V^2) / (16 X).
        let x: f64 = (v * v * ((1.0 - v * v).sqrt() + 1.0)).cbrt();
        let a1 = (3.0 * x * x + 2.0 * x + 3.0 * v * v) / (16.0 * x);
        let s = Shaper::design(ShaperKind::Ei2, Mode::new(W, 0.0), v).unwrap();
        assert_impulses(
            &s,
            &[(0.0, a1), (0.5 * t, 0.5 - a1), (t, 0.5 - a1), (1.5 * t, a1)],
            1e-14,
        );
        let s = Shaper::design(ShaperKind::Ei3, Mode::new(W, 0.0), v).unwrap();
        let a1 = (1.3 + 2.0 * 0.22f64.sqrt()) / 16.0;
        let a3 = 1.0 - 2.0 * (a1 + 0.225);
        assert_impulses(
            &s,
            &[
                (0.0, a1),
                (0.5 * t, 0.225),
                (t, a3),
                (1.5 * t, 0.225),
                (2.0 * t, a1),
            ],
            1e-14,
        );
    }

    /// Klipper's own output (`klippy/extras/shaper_defs.py` at commit 84104bb, run with Python 3;
    /// amplitudes divided by their sum as Klipper's `input_shaper` does): times (s) and amplitudes
    /// for shaper frequencies in Hz and damping ratios. tiptrack's `Mode` takes rad/s.
    #[test]
    fn shapers_equal_klippers_at_its_names() {
        type Case = (&'static str, f64, f64, &'static [(f64, f64)]);
        #[rustfmt::skip]
        let cases: &[Case] = &[
            ("zv", 40.0, 0.1, &[(0.0, 0.5782861816535916), (0.012562972690740151, 0.42171381834640836)]),
            ("zvd", 2.3, 0.2, &[(0.0, 0.4290794977491987), (0.2218740709042734, 0.45192420453005683), (0.4437481418085468, 0.11899629772074448)]),
            ("mzv", 40.0, 0.1, &[(0.0, 0.3651278882926408), (0.009422229518055113, 0.4074893531511666), (0.018844459036110227, 0.2273827585561927)]),
            ("mzv", 0.5081, 0.0, &[(0.0, 0.2928932188134525), (0.7380436921865775, 0.4142135623730951), (1.476087384373155, 0.2928932188134525)]),
            ("mzv", 2.3, 0.2, &[(0.0, 0.4431805200487007), (0.16640555317820505, 0.3874530133140962), (0.3328111063564101, 0.16936646663720312)]),
            ("ei", 40.0, 0.1, &[(0.0, 0.35488138), (0.012681003716178533, 0.45299809), (0.025125945381480302, 0.19212052999999998)]),
            ("ei", 0.5081, 0.0, &[(0.0, 0.2621605), (0.9838614445975202, 0.4756125), (1.96811651249754, 0.262227)]),
            ("ei", 2.3, 0.2, &[(0.0, 0.46069522000000007), (0.2280449563699946, 0.4051554599999999), (0.4437481418085468, 0.13414932)]),
            ("2hump_ei", 40.0, 0.1, &[(0.0, 0.25853547627368606), (0.01289764, 0.3599356952378699), (0.025205155000000003, 0.2727638204274605), (0.037223157500000006, 0.10876500806098358)]),
            ("2hump_ei", 0.5081, 0.0, &[(0.0, 0.16045816633516904), (0.9818933280850227, 0.33893714205755066), (1.9631568588860462, 0.34071623472029267), (2.950600275536312, 0.15988845688698763)]),
            ("2hump_ei", 2.3, 0.2, &[(0.0, 0.39454027944592485), (0.24305634782608698, 0.3397582883823159), (0.45056765217391304, 0.19359989624504784), (0.6452728695652175, 0.07210153592671138)]),
            ("3hump_ei", 40.0, 0.1, &[(0.0, 0.22085441202023554), (0.0135125475, 0.27721146612300746), (0.025701275000000003, 0.25969968931170173), (0.037647475, 0.16705516037295395), (0.0495731775, 0.07517927217210128)]),
            ("3hump_ei", 0.5081, 0.0, &[(0.0, 0.11275), (0.9835465459555206, 0.23698), (1.9651446565636685, 0.30008), (2.949616217280063, 0.23775), (3.935445778390081, 0.11244)]),
            ("3hump_ei", 2.3, 0.2, &[(0.0, 0.3861285575988228), (0.28913373913043483, 0.2949863315661022), (0.5003104347826087, 0.17723195953525966), (0.6847878260869565, 0.09321823118121332), (0.8743427826086957, 0.04843492011860188)]),
        ];
        for &(name, hz, z, expected) in cases {
            let kind: ShaperKind = name.parse().unwrap();
            assert_eq!(kind.name(), name);
            let s = Shaper::design(kind, Mode::new(2.0 * PI * hz, z), DEFAULT_TOLERANCE).unwrap();
            // Same formulas, different order of operations: equal to a few ulps.
            let tol = 1e-13 * expected.last().unwrap().0.max(1.0);
            assert_impulses(&s, expected, tol);
        }
        assert_eq!("ei2".parse::<ShaperKind>(), Ok(ShaperKind::Ei2));
        assert_eq!("ei3".parse::<ShaperKind>(), Ok(ShaperKind::Ei3));
    }

    /// Klipper's MZV in its general form (`get_mzv_coeffs` with n = 3, t = 3/4): the amplitudes
    /// that put the shaper's zeros at the design frequency and at 5/3 of it, by least squares.
    #[test]
    fn mzv_is_klippers_least_squares_shaper() {
        use nalgebra::{DMatrix, DVector};
        let t = [0.0, 0.375, 0.75];
        let mut rows = vec![vec![1.0; 3]];
        let mut rhs = vec![1.0];
        for f in [1.0, 1.0 + 1.0 / 1.5] {
            rows.push(t.iter().map(|tj| (2.0 * PI * f * tj).cos()).collect());
            rows.push(t.iter().map(|tj| (2.0 * PI * f * tj).sin()).collect());
            rhs.extend([0.0, 0.0]);
        }
        let m = DMatrix::from_fn(rows.len(), 3, |i, j| rows[i][j]);
        let a = m
            .svd(true, true)
            .solve(&DVector::from_vec(rhs), 1e-12)
            .unwrap();
        let s = Shaper::design(ShaperKind::Mzv, Mode::new(2.0 * PI, 0.0), 0.05).unwrap();
        assert_impulses(&s, &[(0.0, a[0]), (0.375, a[1]), (0.75, a[2])], 1e-14);
    }

    #[test]
    fn damped_fits_meet_the_undamped_closed_forms_at_zero_damping() {
        // The fits evaluated at zeta = 0 (i.e. their constant terms) must agree with the exact
        // undamped shapers to the fits' own precision (~1e-3): a check on the transcribed coefficients.
        let w = 1.0;
        let tn = 2.0 * std::f64::consts::PI / w;
        let exact2 = Shaper::normalised(hump_undamped(ShaperKind::Ei2, 0.05, tn));
        let exact3 = Shaper::normalised(hump_undamped(ShaperKind::Ei3, 0.05, tn));
        let total2: f64 = EI2_AMPLITUDES.iter().map(|r| r[0]).sum();
        for (i, imp) in exact2.impulses().iter().enumerate() {
            assert!(
                (EI2_AMPLITUDES[i][0] / total2 - imp.amplitude).abs() < 1.5e-3,
                "ei2 a{i}"
            );
            assert!(
                (EI2_TIMES[i][0] * tn - imp.time).abs() < 3e-3 * tn,
                "ei2 t{i}"
            );
        }
        for (i, imp) in exact3.impulses().iter().enumerate() {
            assert!(
                (EI3_AMPLITUDES[i][0] - imp.amplitude).abs() < 1e-3,
                "ei3 a{i}"
            );
            assert!(
                (EI3_TIMES[i][0] * tn - imp.time).abs() < 2e-3 * tn,
                "ei3 t{i}"
            );
        }
    }

    #[test]
    fn causal_form_amplitudes_sum_to_one_positive_and_sorted() {
        for kind in ShaperKind::ALL {
            let (_, hi) = kind.damping_range();
            for z in [0.0, 0.01, 0.1, hi.min(0.9) * 0.999] {
                let s = Shaper::design(kind, Mode::new(2.0, z), 0.05).unwrap();
                let sum: f64 = s.impulses().iter().map(|i| i.amplitude).sum();
                assert!((sum - 1.0).abs() < 1e-14, "{kind:?} z={z} sum {sum}");
                assert_eq!(s.impulses()[0].time, 0.0);
                assert!(s.impulses().windows(2).all(|p| p[1].time > p[0].time));
                assert!(
                    s.impulses().iter().all(|i| i.amplitude > 0.0),
                    "{kind:?} z={z}"
                );
            }
        }
    }

    /// The defining property, by simulation of the damped oscillator under a shaped step.
    #[test]
    fn zero_vibration_shapers_cancel_the_design_mode_in_simulation() {
        for kind in [
            ShaperKind::Zv,
            ShaperKind::Zvd,
            ShaperKind::Mzv,
            ShaperKind::Zv3,
        ] {
            for z in [0.0, 0.02, 0.1, 0.3, 0.6] {
                let s = Shaper::design(kind, Mode::new(W, z), 0.05).unwrap();
                let v = simulated_residual(&s, W, z, 4000);
                assert!(v < 1e-9, "{kind:?} zeta={z}: residual {v:e}");
            }
        }
        // The simulation is able to see vibration: the unshaped step leaves all of it.
        let v = simulated_residual(&Shaper::unshaped(), W, 0.1, 4000);
        assert!((v - 1.0).abs() < 1e-9);
    }

    #[test]
    fn ei_family_stays_within_tolerance_at_the_design_frequency_in_simulation() {
        for kind in [ShaperKind::Ei, ShaperKind::Ei2, ShaperKind::Ei3] {
            let (_, hi) = kind.damping_range();
            for z in [0.0, 0.05, 0.1, hi] {
                for v_tol in [0.05] {
                    let s = Shaper::design(kind, Mode::new(W, z), v_tol).unwrap();
                    let v = simulated_residual(&s, W, z, 4000);
                    // The fits are accurate to a few tenths of a percent of vibration.
                    assert!(v <= v_tol + 2.5e-3, "{kind:?} zeta={z}: {v}");
                    // And across +-15 % of frequency the hump(s) stay near the tolerance.
                    for r in [0.85, 0.9, 0.95, 1.05, 1.1, 1.15] {
                        let vr = residual_vibration(&s, r * W, z);
                        assert!(vr <= v_tol + 2.5e-3, "{kind:?} zeta={z} ratio {r}: {vr}");
                    }
                }
            }
        }
        // EI with other tolerances (its fit covers V): V at the design frequency is near V.
        for v_tol in [0.02, 0.1, 0.15] {
            for z in [0.0, 0.1, 0.3] {
                let s = Shaper::design(ShaperKind::Ei, Mode::new(W, z), v_tol).unwrap();
                let v = simulated_residual(&s, W, z, 4000);
                assert!(
                    (v - v_tol).abs() < 0.1 * v_tol + 2e-3,
                    "EI V={v_tol} zeta={z}: {v}"
                );
            }
        }
    }

    #[test]
    fn multi_mode_convolution_cancels_both_modes() {
        let modes = [Mode::new(2.0, 0.02), Mode::new(7.3, 0.1)];
        for kind in [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Mzv] {
            let s = Shaper::design_multi(kind, &modes, 0.05).unwrap();
            let n1 = Shaper::design(kind, modes[0], 0.05)
                .unwrap()
                .impulses()
                .len();
            let n2 = Shaper::design(kind, modes[1], 0.05)
                .unwrap()
                .impulses()
                .len();
            assert_eq!(s.impulses().len(), n1 * n2);
            let sum: f64 = s.impulses().iter().map(|i| i.amplitude).sum();
            assert!((sum - 1.0).abs() < 1e-14);
            for m in modes {
                let v = simulated_residual(&s, m.natural_frequency, m.damping_ratio, 4000);
                assert!(v < 1e-9, "{kind:?} mode {m:?}: {v:e}");
            }
        }
        assert_eq!(
            Shaper::design_multi(ShaperKind::Zv, &[Mode::new(1.0, 0.0); 5], 0.05),
            Err(ShapingError::TooManyModes {
                count: 5,
                max: MAX_MODES
            })
        );
        assert_eq!(
            Shaper::design_multi(ShaperKind::Zv, &[], 0.05),
            Err(ShapingError::NoModes)
        );
    }

    #[test]
    fn convolution_merges_coincident_impulses() {
        // ZV * ZV of the same mode is ZVD.
        let m = Mode::new(W, 0.07);
        let zv = Shaper::design(ShaperKind::Zv, m, 0.05).unwrap();
        let zvd = Shaper::design(ShaperKind::Zvd, m, 0.05).unwrap();
        let c = zv.convolve(&zv);
        assert_eq!(c.impulses().len(), 3);
        assert_impulses(
            &c,
            &zvd.impulses()
                .iter()
                .map(|i| (i.time, i.amplitude))
                .collect::<Vec<_>>(),
            1e-14,
        );
    }

    #[test]
    fn rejects_designs_outside_their_range() {
        let bad = |k, w, z, v| Shaper::design(k, Mode::new(w, z), v).unwrap_err();
        assert!(matches!(
            bad(ShaperKind::Zv, 0.0, 0.1, 0.05),
            ShapingError::FrequencyNotPositive { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Zv, f64::NAN, 0.1, 0.05),
            ShapingError::FrequencyNotPositive { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Zv, 1.0, 1.0, 0.05),
            ShapingError::DampingOutOfRange { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Zvd, 1.0, -0.01, 0.05),
            ShapingError::DampingOutOfRange { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Ei, 1.0, 0.41, 0.05),
            ShapingError::DampingOutOfRange { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Ei3, 1.0, 0.21, 0.05),
            ShapingError::DampingOutOfRange { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Ei, 1.0, 0.1, 0.2),
            ShapingError::ToleranceOutOfRange { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Ei, 1.0, 0.1, 0.0),
            ShapingError::ToleranceOutOfRange { .. }
        ));
        assert!(matches!(
            bad(ShaperKind::Ei2, 1.0, 0.1, 0.1),
            ShapingError::ToleranceNeedsUndamped { .. }
        ));
        assert!(Shaper::design(ShaperKind::Ei2, Mode::new(1.0, 0.0), 0.1).is_ok());
        // A tolerance is irrelevant to ZV and not checked.
        assert!(Shaper::design(ShaperKind::Zv, Mode::new(1.0, 0.1), f64::NAN).is_ok());
        assert_eq!("ei2".parse::<ShaperKind>(), Ok(ShaperKind::Ei2));
        assert_eq!("2hump_ei".parse::<ShaperKind>(), Ok(ShaperKind::Ei2));
        assert!("zvdd".parse::<ShaperKind>().is_err());
        assert!(bad(ShaperKind::Ei2, 1.0, 0.31, 0.05)
            .to_string()
            .contains("2hump_ei"));
    }
}
