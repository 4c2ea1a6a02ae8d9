//! Central finite differences, for checking explicit backward passes in f64.

use crate::param::Module;

/// The largest relative error between `analytic` and a central difference of `loss` with
/// respect to every parameter of `module` (step `h`), measured as
/// `|a − n| / max(|a|, |n|, floor)`.
pub fn max_relative_error<M: Module<f64>>(
    module: &mut M,
    analytic: &[f64],
    h: f64,
    floor: f64,
    mut loss: impl FnMut(&M) -> f64,
) -> f64 {
    let base = module.flat_values();
    assert_eq!(
        base.len(),
        analytic.len(),
        "one analytic gradient per parameter"
    );
    let mut worst: f64 = 0.0;
    let mut x = base.clone();
    for i in 0..base.len() {
        x[i] = base[i] + h;
        module.set_flat_values(&x);
        let up = loss(module);
        x[i] = base[i] - h;
        module.set_flat_values(&x);
        let down = loss(module);
        x[i] = base[i];
        let numeric = (up - down) / (2.0 * h);
        let err = (analytic[i] - numeric).abs() / analytic[i].abs().max(numeric.abs()).max(floor);
        worst = worst.max(err);
    }
    module.set_flat_values(&base);
    worst
}

/// The same for a plain input vector.
pub fn max_relative_error_input(
    x0: &[f64],
    analytic: &[f64],
    h: f64,
    floor: f64,
    mut loss: impl FnMut(&[f64]) -> f64,
) -> f64 {
    let mut x = x0.to_vec();
    let mut worst: f64 = 0.0;
    for i in 0..x.len() {
        x[i] = x0[i] + h;
        let up = loss(&x);
        x[i] = x0[i] - h;
        let down = loss(&x);
        x[i] = x0[i];
        let numeric = (up - down) / (2.0 * h);
        let err = (analytic[i] - numeric).abs() / analytic[i].abs().max(numeric.abs()).max(floor);
        worst = worst.max(err);
    }
    worst
}

/// The reference values computed independently of this crate (numpy + autograd, see
/// `nn/reference/`), as a JSON object of flat arrays.
pub const REFERENCE_JSON: &str = include_str!("../reference/reference.json");

/// One array of the reference values.
///
/// # Panics
/// If the key is missing: a test's programming error.
pub fn reference(key: &str) -> Vec<f64> {
    let all: serde_json::Value =
        serde_json::from_str(REFERENCE_JSON).expect("the reference file is JSON");
    all[key]
        .as_array()
        .unwrap_or_else(|| panic!("the reference has no array {key}"))
        .iter()
        .map(|v| v.as_f64().expect("reference values are numbers"))
        .collect()
}

/// Asserts `got` equals `want` to 1e-10 relative (absolute below 1).
///
/// # Panics
/// On the first element that differs, naming it.
pub fn assert_close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-10 * w.abs().max(1.0),
            "{what}[{i}]: {g} vs reference {w}"
        );
    }
}
