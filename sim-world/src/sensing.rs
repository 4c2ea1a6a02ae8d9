//! The sensing link active → target → passive (eqs. u2u_received signal, SNR_passiveUAV)
//! and the two ranging-error models.

use armarl_protocol::config::{Ranging, Sensing};
use serde::{Deserialize, Serialize};

use crate::units::{SPEED_OF_LIGHT, dbm_to_w};

/// The sensing SNR and ranging error as functions of the two distances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensingModel {
    ranging: Ranging,
    /// `α_0 = (λ/4π)²`, the LoS power gain at 1 m.
    pub alpha0: f64,
    /// `β² = 4π σ_RCS / λ²`, the target's bistatic reflection (power).
    pub beta_sq: f64,
    /// `ρ²`, the receiver noise power (W).
    pub noise_w: f64,
    pub power_w: f64,
    pub processing_gain: f64,
    /// RMS bandwidth `B_r/√12` (Hz).
    pub rms_bandwidth_hz: f64,
    /// `G_p p_0 α_0² β² / ρ²`: the SNR at `d_0 d_k = 1 m²`.
    snr_at_unit: f64,
}

impl SensingModel {
    pub fn new(s: &Sensing) -> Self {
        let lambda = SPEED_OF_LIGHT / s.carrier_hz;
        let alpha0 = (lambda / (4.0 * std::f64::consts::PI)).powi(2);
        let beta_sq = 4.0 * std::f64::consts::PI * s.rcs_m2 / (lambda * lambda);
        let noise_w = dbm_to_w(s.noise_dbm);
        Self {
            ranging: s.ranging,
            alpha0,
            beta_sq,
            noise_w,
            power_w: s.active_power_w,
            processing_gain: s.processing_gain,
            rms_bandwidth_hz: s.radar_bandwidth_hz / 12f64.sqrt(),
            snr_at_unit: s.processing_gain * s.active_power_w * alpha0 * alpha0 * beta_sq / noise_w,
        }
    }

    /// `γ^P = G_p p_0 α_0² β² / (ρ² d_0² d_k²)` (linear).
    pub fn snr(&self, d0: f64, dk: f64) -> f64 {
        self.snr_at_unit / (d0 * d0 * dk * dk)
    }

    /// Ranging standard deviation (m) at SNR γ.
    pub fn sigma_for_snr(&self, snr: f64) -> f64 {
        match self.ranging {
            Ranging::Crlb => {
                SPEED_OF_LIGHT
                    / (2.0 * std::f64::consts::PI * self.rms_bandwidth_hz * (2.0 * snr).sqrt())
            }
            Ranging::Paper => 1.0 / snr.sqrt(),
        }
    }

    /// Ranging standard deviation (m) for the distances active→target and target→passive.
    pub fn sigma(&self, d0: f64, dk: f64) -> f64 {
        self.sigma_for_snr(self.snr(d0, dk))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_protocol::RunConfig;

    #[test]
    fn snr_matches_hand_value() {
        // λ = 0.15 m; α0 = (0.15/4π)² = 1.424_829e-4; β² = 4π·0.1/0.0225 = 55.850_54;
        // ρ² = 1e-12 W; G_p p0 α0² β² / ρ² = 1e4·5·2.030_137e-8·55.850_54/1e-12
        //      = 5.669_215e10. At d0 = 400, dk = 500: γ = 5.669_215e10/4e10 = 1.417_304.
        let m = SensingModel::new(&RunConfig::default_preset().sensing);
        assert!((m.alpha0 - 1.424_829_1e-4).abs() < 1e-10);
        assert!((m.beta_sq - 55.850_536).abs() < 1e-5);
        let g = m.snr(400.0, 500.0);
        assert!((g - 1.417_304).abs() < 1e-5, "{g}");
    }

    #[test]
    fn crlb_sigma_matches_hand_value() {
        // B_rms = 20e6/√12 = 5.773_503e6 Hz; σ = 3e8/(2π·5.773_503e6·√(2·1.417_304))
        //       = 8.269_933/1.683_607 = 4.911_97 m.
        let m = SensingModel::new(&RunConfig::default_preset().sensing);
        let s = m.sigma(400.0, 500.0);
        assert!((s - 4.911_97).abs() < 1e-4, "{s}");
    }

    #[test]
    fn paper_sigma_is_inverse_root_snr() {
        // Paper preset: G_p = 1, so γ = 5.669_215e6/4e10 = 1.417_304e-4 and σ = 1/√γ = 83.998 m.
        let m = SensingModel::new(&RunConfig::paper_preset().sensing);
        let s = m.sigma(400.0, 500.0);
        assert!((s - 83.997_9).abs() < 1e-3, "{s}");
    }

    #[test]
    fn sigma_squared_scales_with_distance_product_squared() {
        for preset in [RunConfig::default_preset(), RunConfig::paper_preset()] {
            let m = SensingModel::new(&preset.sensing);
            let r = m.sigma(800.0, 500.0) / m.sigma(400.0, 500.0);
            assert!((r - 2.0).abs() < 1e-12);
        }
    }
}
