//! What a controller's cycle does to a shaped command: the command reaches the controller as
//! points every `output_step`, so a mode above the Nyquist frequency `pi / output_step` is aliased
//! in the executed motion, and impulses closer together than one cycle shape frequencies the
//! points do not resolve. Either way the shaper no longer cancels the mode it was designed for as
//! the analysis at `step` says (docs/errata.md item 23 is the same effect for the crane planner).

use super::{Mode, Shaper};

/// The warnings of a shaper designed for `design` and applied to a plant whose vibration is
/// `plant` (both undamped natural frequencies in rad/s), executed from points every
/// `output_step` seconds: one for each mode above the Nyquist frequency, and one when two
/// consecutive impulses lie less than one `output_step` apart. Empty when the cycle resolves all.
pub fn sampling_warnings(
    shaper: &Shaper,
    design: &Mode,
    plant: &Mode,
    output_step: f64,
) -> Vec<String> {
    let nyquist = std::f64::consts::PI / output_step;
    let mut out = Vec::new();
    let mut mode = |what: &str, w: f64| {
        if w > nyquist {
            out.push(format!(
                "aliasing: {what} ({w:.1} rad/s, {:.2} Hz) lies above the Nyquist frequency of output_step ({nyquist:.1} rad/s at {output_step} s); the points at output_step alias it and the executed command does not cancel it as designed (see metrics against metrics_at_step)",
                w / (2.0 * std::f64::consts::PI)
            ));
        }
    };
    mode("the shaper's design mode", design.natural_frequency);
    if (plant.natural_frequency - design.natural_frequency).abs() > 1e-9 * design.natural_frequency
    {
        mode("the load's pendulum mode", plant.natural_frequency);
    }
    let gap = shaper
        .impulses()
        .windows(2)
        .map(|w| w[1].time - w[0].time)
        .fold(f64::INFINITY, f64::min);
    if gap < output_step * (1.0 - 1e-9) {
        out.push(format!(
            "aliasing: the shaper's impulses lie {gap:.4} s apart, less than one output_step ({output_step} s); the points at output_step do not resolve the shaping and the executed command does not cancel the mode as designed (see metrics against metrics_at_step)"
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shaping::ShaperKind;
    use std::f64::consts::PI;

    #[test]
    fn warns_above_nyquist_and_for_impulses_closer_than_a_cycle() {
        let dt = 0.016;
        let at = |hz: f64| Mode::new(2.0 * PI * hz, 0.0);
        let zv = |hz: f64| Shaper::design(ShaperKind::Zv, at(hz), 0.05).unwrap();
        // 25 Hz: 157 rad/s below 196 rad/s, impulses 20 ms apart: nothing to say.
        assert!(sampling_warnings(&zv(25.0), &at(25.0), &at(25.0), dt).is_empty());
        // 40 Hz: 251 rad/s above the Nyquist frequency, and the ZV's half period is 12.5 ms.
        let w = sampling_warnings(&zv(40.0), &at(40.0), &at(40.0), dt);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].contains("251.3 rad/s") && w[0].contains("196.3 rad/s"),
            "{w:?}"
        );
        assert!(w[1].contains("0.0125 s apart"), "{w:?}");
        // MZV at 25 Hz: impulses 3 T / 8 = 15 ms apart, below the cycle, the mode below Nyquist.
        let mzv = Shaper::design(ShaperKind::Mzv, at(25.0), 0.05).unwrap();
        let w = sampling_warnings(&mzv, &at(25.0), &at(25.0), dt);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("0.0150 s apart"), "{w:?}");
        // A shaper for a slow mode on a plant whose mode is fast: the plant's mode is named.
        let w = sampling_warnings(&zv(1.0), &at(1.0), &at(40.0), dt);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("pendulum"), "{w:?}");
        // The unshaped command has one impulse: no spacing.
        assert!(sampling_warnings(&Shaper::unshaped(), &at(1.0), &at(1.0), dt).is_empty());
    }
}
