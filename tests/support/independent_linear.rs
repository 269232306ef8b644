//! An independent simulation of returned forces on a linear plant `M z'' + C z' + K z = B u`,
//! `y = H z`, read from the request's JSON: fixed-step RK4 on the first-order form with `u`
//! linear between the returned samples. It shares no code with `tiptrack`'s simulators.

use nalgebra::DVector;
use serde_json::Value;

use super::json::{floats, matrix, series};

/// RK4 (`substeps` per sample) from rest at zero at the *first* sample, whatever its time: the
/// simulated outputs at the samples and the final state `[z; z']`.
pub fn simulate_linear(
    plant: &Value,
    response: &Value,
    substeps: usize,
) -> (Vec<Vec<f64>>, DVector<f64>) {
    let (m, c, k, b, h) = (
        matrix(&plant["mass"]),
        matrix(&plant["damping"]),
        matrix(&plant["stiffness"]),
        matrix(&plant["input"]),
        matrix(&plant["output"]),
    );
    let n = m.nrows();
    let minv = m.try_inverse().unwrap();
    let t = floats(&response["t"]);
    let forces = series(&response["forces"]);
    let dt = t[1] - t[0];
    let hstep = dt / substeps as f64;
    // Time measured from the first sample, in samples.
    let u_at = |s: f64| {
        let s = s.clamp(0.0, (t.len() - 1) as f64);
        let i = (s.floor() as usize).min(t.len() - 2);
        let f = s - i as f64;
        DVector::from_iterator(
            forces.len(),
            forces.iter().map(|u| u[i] * (1.0 - f) + u[i + 1] * f),
        )
    };
    let rhs = |s: f64, x: &DVector<f64>| {
        let z = x.rows(0, n).clone_owned();
        let zd = x.rows(n, n).clone_owned();
        let acc = &minv * (&b * u_at(s) - &c * &zd - &k * &z);
        let mut out = DVector::zeros(2 * n);
        out.rows_mut(0, n).copy_from(&zd);
        out.rows_mut(n, n).copy_from(&acc);
        out
    };
    let mut x = DVector::zeros(2 * n);
    let mut y: Vec<Vec<f64>> = vec![Vec::with_capacity(t.len()); h.nrows()];
    let ds = 1.0 / substeps as f64;
    for i in 0..t.len() {
        let out = &h * x.rows(0, n);
        for (j, s) in y.iter_mut().enumerate() {
            s.push(out[j]);
        }
        if i + 1 == t.len() {
            break;
        }
        for sub in 0..substeps {
            let s = i as f64 + sub as f64 * ds;
            let k1 = rhs(s, &x);
            let k2 = rhs(s + 0.5 * ds, &(&x + &k1 * (0.5 * hstep)));
            let k3 = rhs(s + 0.5 * ds, &(&x + &k2 * (0.5 * hstep)));
            let k4 = rhs(s + ds, &(&x + &k3 * hstep));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hstep / 6.0);
        }
    }
    (y, x)
}
