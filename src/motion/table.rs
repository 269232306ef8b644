//! A planar reference evaluated once on a uniform grid, for the solvers that visit the same
//! instants several times (the crane planner's RK4 stages, its verification's measurements, the
//! contour polyline, the plans of the automatic beta).

use std::convert::Infallible;

use super::{Kinematics, Reference};
use crate::cancel::{Cancel, Stopped};

/// Samples between two [`Cancel::check`]s of [`ReferenceTable::sample_checked`].
const CHECK_EVERY: usize = 4096;

/// `y, y', y''` of a two-output reference at `t_j = j * h`, `j = 0..=n`.
#[derive(Debug, Clone)]
pub struct ReferenceTable {
    h: f64,
    samples: Vec<[Kinematics; 2]>,
}

impl ReferenceTable {
    /// Evaluate `reference` (two outputs) at `j * h` for `j = 0..=n`.
    pub fn sample(reference: &dyn Reference, h: f64, n: usize) -> Self {
        let Ok(table) = Self::fill(reference, h, n, || Ok::<(), Infallible>(()));
        table
    }

    /// [`ReferenceTable::sample`] that stops at `cancel`'s deadline or cancellation: a long move's
    /// table is millions of samples (a 1500 s move at the 1 ms step, 3 million, which is
    /// a few hundred milliseconds unchecked on a loaded machine).
    pub fn sample_checked(
        reference: &dyn Reference,
        h: f64,
        n: usize,
        cancel: &Cancel,
    ) -> Result<Self, Stopped> {
        Self::fill(reference, h, n, || cancel.check())
    }

    fn fill<E>(
        reference: &dyn Reference,
        h: f64,
        n: usize,
        mut check: impl FnMut() -> Result<(), E>,
    ) -> Result<Self, E> {
        let mut samples = Vec::with_capacity(n + 1);
        let mut r = [Kinematics::default(); 2];
        for j in 0..=n {
            if j % CHECK_EVERY == 0 {
                check()?;
            }
            reference.eval(j as f64 * h, &mut r);
            samples.push(r);
        }
        Ok(ReferenceTable { h, samples })
    }

    /// The grid step.
    pub fn step(&self) -> f64 {
        self.h
    }

    /// The samples, `[x, y]` at each `j * h`.
    pub fn samples(&self) -> &[[Kinematics; 2]] {
        &self.samples
    }

    /// Sample `j` (at `j * h`), if inside the table.
    #[inline]
    pub fn get(&self, j: usize) -> Option<&[Kinematics; 2]> {
        self.samples.get(j)
    }

    /// How many table steps one step `h` spans, if `h` is a whole multiple of the table's step
    /// with the same sample times (`k * h == (k * stride) * step` in floating point for the
    /// strides 1 and 2, `step = h / 2` being exact).
    pub fn stride_for(&self, h: f64) -> Option<usize> {
        if h == self.h {
            Some(1)
        } else if h == 2.0 * self.h && self.h == h * 0.5 {
            Some(2)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{Law, Path, PlanarTrajectory, Timing};

    #[test]
    fn holds_the_reference_at_the_grid_times_bit_for_bit() {
        let traj = PlanarTrajectory::new(
            &Path::Circle {
                center: [0.1, 0.0],
                radius: 0.2,
                start_angle: 0.3,
                turns: 1.0,
                clockwise: true,
            },
            Timing {
                law: Law::Poly7,
                start: 0.5,
                duration: 3.0,
                hold: 0.5,
            },
        );
        let step = 1e-3;
        let table = ReferenceTable::sample(&traj, step / 2.0, 8000);
        assert_eq!(table.samples().len(), 8001);
        assert_eq!(table.stride_for(step / 2.0), Some(1));
        assert_eq!(table.stride_for(step), Some(2));
        assert_eq!(table.stride_for(step / 3.0), None);
        let mut r = [Kinematics::default(); 2];
        for k in [0usize, 1, 777, 2000, 3999, 4000] {
            // The plan's own times k * step are the table's 2k * (step / 2), exactly.
            traj.eval(k as f64 * step, &mut r);
            assert_eq!(table.get(2 * k), Some(&r));
        }
        assert!(table.get(8001).is_none());
        // The checked table is the same, and stops once cancelled.
        let cancel = Cancel::never();
        let checked = ReferenceTable::sample_checked(&traj, step / 2.0, 8000, &cancel).unwrap();
        assert_eq!(checked.samples(), table.samples());
        cancel.cancel();
        assert_eq!(
            ReferenceTable::sample_checked(&traj, step / 2.0, 8000, &cancel).err(),
            Some(Stopped::Cancelled)
        );
    }
}
