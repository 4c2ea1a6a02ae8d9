//! `armarl model-report` gives the numbers MODEL.md states for the default config.

use armarl_tests::{TempDir, armarl};
use serde_json::Value;

fn report(args: &[&str]) -> Value {
    let out = armarl(args);
    assert!(
        out.status.success(),
        "armarl {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("model-report --json prints JSON")
}

fn floats(v: &Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is an array"))
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn float(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number"))
}

#[test]
fn default_config_gives_the_model_numbers() {
    let r = report(&["model-report", "--json"]);
    let keys: Vec<&str> = r.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    for key in [
        "snr_p_db",
        "sigma_m",
        "gdop_trace",
        "ls_mc_mse_sigma3",
        "miss_rate_random_port",
        "miss_rate_best_port",
        "threshold_sinr_db",
    ] {
        assert!(keys.contains(&key), "missing key {key}: {keys:?}");
    }
    // MODEL.md: σ ≈ [4.67, 4.63, 3.93, 1.22] m, GDOP trace ≈ 2.852, LS MSE ≈ 25.7 m²,
    // misses ≈ 13 % random and ≈ 4 % best port, threshold ≈ −16.31 dB.
    let sigma = floats(&r, "sigma_m");
    for (s, expect) in sigma.iter().zip([4.67, 4.63, 3.93, 1.22]) {
        assert!((s - expect).abs() < 0.01, "sigma {sigma:?}");
    }
    assert_eq!(floats(&r, "snr_p_db").len(), 4);
    assert!((float(&r, "gdop_trace") - 2.852).abs() < 1e-3);
    let mse = float(&r, "ls_mc_mse_sigma3");
    assert!((mse / 25.7 - 1.0).abs() < 0.03, "LS MSE {mse}");
    let random = float(&r, "miss_rate_random_port");
    let best = float(&r, "miss_rate_best_port");
    assert!((random - 0.13).abs() < 0.01, "random-port misses {random}");
    assert!((best - 0.04).abs() < 0.01, "best-port misses {best}");
    assert!((float(&r, "threshold_sinr_db") + 16.31).abs() < 0.01);
}

#[test]
fn the_same_seed_gives_the_same_report() {
    assert_eq!(
        report(&["model-report", "--json"]),
        report(&["model-report", "--json"])
    );
}

#[test]
fn paper_preset_ranging_is_inverse_root_snr() {
    let dir = TempDir::new("paper-report");
    let path = dir.write("paper.toml", "preset = \"paper\"\n");
    let r = report(&["model-report", "--json", "--config", path.to_str().unwrap()]);
    let sigma = floats(&r, "sigma_m");
    let snr_db = floats(&r, "snr_p_db");
    // σ² = 1/γ (Prop. 1), with no processing gain: at the initial geometry 21–80 m.
    for (s, g) in sigma.iter().zip(&snr_db) {
        let gamma = 10f64.powf(g / 10.0);
        assert!((s * s * gamma - 1.0).abs() < 1e-9, "σ {s} at {g} dB");
    }
    assert!(sigma.iter().all(|&s| s > 20.0), "{sigma:?}");
}

#[test]
fn text_report_is_a_table() {
    let out = armarl(&["model-report"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("ranging sigma (m)"));
    assert!(text.contains("GDOP trace"));
    assert!(text.contains("miss rate, random port"));
}
