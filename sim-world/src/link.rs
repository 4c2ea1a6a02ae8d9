//! The report link passive UAV → BS over the FAS (eqs. g_kt, SNR_BS): path loss, AR(1)
//! shadowing, I paths with the LoS angle of departure from geometry, per-slot fading, the
//! gain of every port, SINR with the other reports as interference, latency and deadline.

use armarl_protocol::config::{Fas, ReportLink};
use nalgebra::Complex;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::motion::{UavState, Vec3};
use crate::units::{SPEED_OF_LIGHT, dbm_to_w};

pub type C64 = Complex<f64>;

/// Constants of the report link, derived once from the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkModel {
    /// Free-space loss at the reference distance (dB).
    pub fspl_ref_db: f64,
    pub exponent: f64,
    pub ref_distance_m: f64,
    pub shadowing_std_db: f64,
    pub paths: usize,
    pub ports: usize,
    pub fas_size: f64,
    pub power_w: f64,
    pub noise_w: f64,
    pub payload_bits: f64,
    pub bandwidth_hz: f64,
    pub deadline_s: f64,
    /// The SINR at which the latency equals the deadline: `2^(D/(Bζ)) − 1`.
    pub threshold_sinr: f64,
}

impl LinkModel {
    pub fn new(r: &ReportLink, fas: &Fas) -> Self {
        Self {
            fspl_ref_db: 20.0
                * (4.0 * std::f64::consts::PI * r.carrier_hz * r.ref_distance_m / SPEED_OF_LIGHT)
                    .log10(),
            exponent: r.path_loss_exponent,
            ref_distance_m: r.ref_distance_m,
            shadowing_std_db: r.shadowing_std_db,
            paths: r.paths,
            ports: fas.ports,
            fas_size: fas.size_wavelengths,
            power_w: r.passive_power_w,
            noise_w: dbm_to_w(r.noise_dbm),
            payload_bits: r.payload_bits,
            bandwidth_hz: r.bandwidth_hz,
            deadline_s: r.deadline_s,
            threshold_sinr: 2f64.powf(r.payload_bits / (r.bandwidth_hz * r.deadline_s)) - 1.0,
        }
    }

    /// `L^B = 20 log10(4π f r_0 / c) + 10 μ log10(r/r_0) + κ` (dB).
    pub fn path_loss_db(&self, distance: f64, shadowing_db: f64) -> f64 {
        self.fspl_ref_db
            + 10.0 * self.exponent * (distance / self.ref_distance_m).log10()
            + shadowing_db
    }

    /// Latency `W = D / (B log2(1 + γ))` (s); infinite at γ = 0.
    pub fn latency(&self, sinr: f64) -> f64 {
        self.payload_bits / (self.bandwidth_hz * shannon_efficiency(sinr))
    }

    /// Whether a report at SINR γ meets the deadline (`W ≤ ζ`).
    pub fn meets_deadline(&self, sinr: f64) -> bool {
        sinr >= self.threshold_sinr
    }

    /// Phase step between neighbouring ports for a path leaving at `cos φ`:
    /// `−2π S cos φ / (N−1)`.
    pub fn port_phase_step(&self, cos_aod: f64) -> f64 {
        -std::f64::consts::TAU * self.fas_size * cos_aod / (self.ports as f64 - 1.0)
    }

    /// Shadowing for the first slot of an episode, `N(0, η²)`.
    pub fn initial_shadowing<R: Rng>(&self, rng: &mut R) -> f64 {
        self.shadowing_std_db * rng.sample::<f64, _>(StandardNormal)
    }

    /// Draws one slot's channel of one passive UAV into `out`: NLoS AoDs `U[0, π]`, fading
    /// `CN(0, 1/I)` on every path, the LoS AoD from the geometry, and every port's gain.
    /// Always makes the same number of draws, so that channel streams stay aligned.
    pub fn draw_channel<R: Rng>(
        &self,
        rng: &mut R,
        uav: &UavState,
        bs: Vec3,
        shadowing_db: f64,
        out: &mut SlotChannel,
    ) {
        let to_bs = bs - uav.position;
        let distance = to_bs.norm();
        out.cos_aod[0] = if distance > 0.0 {
            (uav.axis().dot(&to_bs) / distance).clamp(-1.0, 1.0)
        } else {
            1.0
        };
        let std = (0.5 / self.paths as f64).sqrt();
        for i in 0..self.paths {
            let re: f64 = StandardNormal.sample(rng);
            let im: f64 = StandardNormal.sample(rng);
            out.fading[i] = C64::new(std * re, std * im);
        }
        for i in 1..self.paths {
            out.cos_aod[i] = (rng.random::<f64>() * std::f64::consts::PI).cos();
        }
        out.path_loss_db = self.path_loss_db(distance, shadowing_db);
        self.fill_port_gains(out);
    }

    /// `|g(n)|²` of every port from the channel's paths:
    /// `g(n) = √(10^(−L/10)) Σ_i ε_i exp(−j 2π S n cos φ_i / (N−1))`.
    pub fn fill_port_gains(&self, ch: &mut SlotChannel) {
        let amplitude_sq = 10f64.powf(-ch.path_loss_db / 10.0);
        // exp(j n Δ_i) by recurrence: one sin/cos per path instead of one per port.
        let mut rot = [C64::new(1.0, 0.0); MAX_PATHS];
        let mut cur = [C64::new(0.0, 0.0); MAX_PATHS];
        for i in 0..self.paths {
            let step = self.port_phase_step(ch.cos_aod[i]);
            rot[i] = C64::new(step.cos(), step.sin());
            cur[i] = ch.fading[i];
        }
        for gain in ch.port_gain.iter_mut().take(self.ports) {
            let mut sum = C64::new(0.0, 0.0);
            for i in 0..self.paths {
                sum += cur[i];
                cur[i] *= rot[i];
            }
            *gain = amplitude_sq * sum.norm_sqr();
        }
    }

    /// `|g(n)|²` of one port computed directly from the formula (no recurrence).
    pub fn port_gain(&self, ch: &SlotChannel, port: usize) -> f64 {
        let amplitude_sq = 10f64.powf(-ch.path_loss_db / 10.0);
        let mut sum = C64::new(0.0, 0.0);
        for i in 0..self.paths {
            let phase = self.port_phase_step(ch.cos_aod[i]) * port as f64;
            sum += ch.fading[i] * C64::new(phase.cos(), phase.sin());
        }
        amplitude_sq * sum.norm_sqr()
    }

    /// SINR of every report for the received powers `p_k |g_k(n_k)|²`:
    /// `γ_k = P_k / (Σ_{j≠k} P_j + ρ²)`.
    pub fn sinr(&self, received_w: &[f64], out: &mut [f64]) {
        let total: f64 = received_w.iter().sum();
        for (o, &p) in out.iter_mut().zip(received_w) {
            *o = p / ((total - p).max(0.0) + self.noise_w);
        }
    }
}

/// Upper bound on the number of paths: the config's validation allows `report.paths` in
/// 1..=64, and the port-gain recurrence keeps one rotation per path on the stack.
pub const MAX_PATHS: usize = 64;

/// One slot's report channel of one passive UAV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlotChannel {
    /// `cos φ_i` of each path; path 0 is line of sight.
    pub cos_aod: Vec<f64>,
    /// Small-scale fading `ε_i` of each path.
    pub fading: Vec<C64>,
    /// Large-scale loss `L^B` including shadowing (dB).
    pub path_loss_db: f64,
    /// `|g(n)|²` of every port (linear power gain).
    pub port_gain: Vec<f64>,
}

impl SlotChannel {
    pub fn new(paths: usize, ports: usize) -> Self {
        Self {
            cos_aod: vec![1.0; paths],
            fading: vec![C64::new(0.0, 0.0); paths],
            path_loss_db: 0.0,
            port_gain: vec![0.0; ports],
        }
    }

    /// The port with the largest gain.
    pub fn best_port(&self) -> usize {
        crate::argmax(&self.port_gain)
    }
}

/// AR(1) coefficient of the shadowing for a UAV moving `step_m` per slot with
/// decorrelation distance `corr_m` (0: independent every slot).
pub fn shadowing_correlation(step_m: f64, corr_m: f64) -> f64 {
    if corr_m > 0.0 {
        (-step_m / corr_m).exp()
    } else {
        0.0
    }
}

/// Spectral efficiency of a link at SINR γ by Shannon's bound, `log2(1 + γ)` (bit/s/Hz):
/// the rate `B log2(1 + γ)` per hertz that the latency `W` is derived from.
pub fn shannon_efficiency(sinr: f64) -> f64 {
    (1.0 + sinr.max(0.0)).log2()
}

/// A practical link: Shannon's bound attenuated by `alpha`, zero below `min_sinr_db` and
/// capped at `max_bps_hz` — the "attenuated and truncated Shannon bound" that 3GPP uses to
/// map an SINR to an LTE link's throughput in system simulations (TR 36.942, Annex A.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttenuatedShannon {
    pub alpha: f64,
    pub min_sinr_db: f64,
    pub max_bps_hz: f64,
}

/// TR 36.942 Annex A.2's uplink parameters: α = 0.4, SINR_MIN = −10 dB, Thr_MAX =
/// 2.0 bit/s/Hz.
pub const CELLULAR_UPLINK: AttenuatedShannon = AttenuatedShannon {
    alpha: 0.4,
    min_sinr_db: -10.0,
    max_bps_hz: 2.0,
};

impl AttenuatedShannon {
    /// Spectral efficiency at SINR γ (bit/s/Hz).
    pub fn efficiency(&self, sinr: f64) -> f64 {
        if sinr.is_nan() || sinr <= 0.0 || crate::units::to_db(sinr) < self.min_sinr_db {
            return 0.0;
        }
        (self.alpha * shannon_efficiency(sinr)).min(self.max_bps_hz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_protocol::RunConfig;
    use rand::SeedableRng;

    fn model() -> LinkModel {
        let c = RunConfig::default_preset();
        LinkModel::new(&c.report, &c.fas)
    }

    #[test]
    fn path_loss_matches_hand_value() {
        // 20 log10(4π·2e9/3e8) = 20 log10(83.775_804) = 38.462_4 dB;
        // at 1000 m: + 22·3 = 104.462_4 dB; shadowing adds dB for dB.
        let m = model();
        assert!((m.fspl_ref_db - 38.462_4).abs() < 1e-4);
        assert!((m.path_loss_db(1000.0, 0.0) - 104.462_4).abs() < 1e-4);
        assert!((m.path_loss_db(1000.0, -3.0) - 101.462_4).abs() < 1e-4);
    }

    #[test]
    fn port_gain_matches_hand_value() {
        // Two paths, L = 100 dB (amplitude² 1e-10), N = 32, S = 5:
        // ε = [1, j], cos φ = [1, 0]. Port n: g = 1e-5·(e^{−j2π·5n/31} + j).
        // n = 0: |1 + j|² = 2 → 2e-10. n = 31: phase −10π ≡ 0 → 2e-10 too.
        // n = 1: phase θ = −10π/31; |e^{jθ} + j|² = 2 + 2 sin θ = 2 − 2 sin(10π/31).
        let mut m = model();
        m.paths = 2;
        let mut ch = SlotChannel::new(2, 32);
        ch.cos_aod = vec![1.0, 0.0];
        ch.fading = vec![C64::new(1.0, 0.0), C64::new(0.0, 1.0)];
        ch.path_loss_db = 100.0;
        m.fill_port_gains(&mut ch);
        let expect1 = 1e-10 * (2.0 - 2.0 * (10.0 * std::f64::consts::PI / 31.0).sin());
        assert!((ch.port_gain[0] - 2e-10).abs() < 1e-22);
        assert!((ch.port_gain[31] - 2e-10).abs() < 1e-21);
        assert!((ch.port_gain[1] - expect1).abs() < 1e-22);
        assert!((m.port_gain(&ch, 1) - expect1).abs() < 1e-22);
    }

    #[test]
    fn recurrence_matches_direct_formula_on_random_channels() {
        let m = model();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let uav = UavState::facing(Vec3::new(300.0, 700.0, 500.0), Vec3::new(0.0, 0.0, 0.0));
        let mut ch = SlotChannel::new(m.paths, m.ports);
        for _ in 0..50 {
            m.draw_channel(&mut rng, &uav, Vec3::new(0.0, 0.0, 20.0), 1.5, &mut ch);
            for n in 0..m.ports {
                let direct = m.port_gain(&ch, n);
                assert!((ch.port_gain[n] - direct).abs() <= 1e-9 * direct.max(1e-30));
            }
        }
    }

    #[test]
    fn los_aod_comes_from_the_geometry() {
        let m = model();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut ch = SlotChannel::new(m.paths, m.ports);
        // Heading +x, BS straight behind along -x, same height: φ = 180°.
        let uav = UavState {
            position: Vec3::new(100.0, 0.0, 20.0),
            heading: 0.0,
            climb: 0.0,
        };
        m.draw_channel(&mut rng, &uav, Vec3::new(0.0, 0.0, 20.0), 0.0, &mut ch);
        assert!((ch.cos_aod[0] + 1.0).abs() < 1e-12);
        // BS 100 m below and 100 m ahead: φ = 45°.
        let uav = UavState {
            position: Vec3::new(0.0, 0.0, 120.0),
            ..uav
        };
        m.draw_channel(&mut rng, &uav, Vec3::new(100.0, 0.0, 20.0), 0.0, &mut ch);
        assert!((ch.cos_aod[0] - 0.5f64.sqrt()).abs() < 1e-12);
        for c in &ch.cos_aod[1..] {
            assert!((-1.0..=1.0).contains(c));
        }
    }

    #[test]
    fn sinr_treats_the_other_reports_as_interference() {
        // P = [4, 2, 1, 1] pW, ρ² = 1 pW: γ_0 = 4/(2+1+1+1) = 0.8, γ_1 = 2/7, γ_2 = 1/8.
        let m = model();
        let p = [4e-12, 2e-12, 1e-12, 1e-12];
        let mut out = [0.0; 4];
        m.sinr(&p, &mut out);
        assert!((out[0] - 0.8).abs() < 1e-12);
        assert!((out[1] - 2.0 / 7.0).abs() < 1e-12);
        assert!((out[2] - 0.125).abs() < 1e-12);
        assert!((out[3] - 0.125).abs() < 1e-12);
    }

    #[test]
    fn latency_and_deadline_threshold() {
        // γ_th = 2^(1000/(1e6·0.03)) − 1 = 2^(1/30) − 1 = 0.023_374 → −16.313 dB.
        let m = model();
        assert!((m.threshold_sinr - 0.023_373_9).abs() < 1e-6);
        assert!((crate::units::to_db(m.threshold_sinr) + 16.313).abs() < 1e-3);
        // At the threshold the latency is the deadline; γ = 1 gives 1000 bit / 1 Mbit/s = 1 ms.
        assert!((m.latency(m.threshold_sinr) - 0.03).abs() < 1e-12);
        assert!((m.latency(1.0) - 1e-3).abs() < 1e-15);
        assert!(m.meets_deadline(m.threshold_sinr));
        assert!(!m.meets_deadline(m.threshold_sinr * 0.999));
        assert!(m.latency(0.0).is_infinite());
    }

    #[test]
    fn the_rate_models_follow_shannon_and_the_3gpp_uplink_mapping() {
        // γ = 1: Shannon gives 1 bit/s/Hz, the uplink mapping 0.4 of it.
        assert!((shannon_efficiency(1.0) - 1.0).abs() < 1e-15);
        assert!((CELLULAR_UPLINK.efficiency(1.0) - 0.4).abs() < 1e-15);
        // Below −10 dB the practical link carries nothing; Shannon still does.
        let low = crate::units::from_db(-10.5);
        assert_eq!(CELLULAR_UPLINK.efficiency(low), 0.0);
        assert!(shannon_efficiency(low) > 0.1);
        // At 40 dB: 0.4 · log2(10001) = 5.3 is capped at 2 bit/s/Hz.
        assert_eq!(CELLULAR_UPLINK.efficiency(1e4), 2.0);
        assert_eq!(CELLULAR_UPLINK.efficiency(0.0), 0.0);
        // At the deadline threshold Shannon's rate is the deadline rate D/ζ by construction.
        let m = model();
        let rate = m.bandwidth_hz * shannon_efficiency(m.threshold_sinr);
        assert!((rate - m.payload_bits / m.deadline_s).abs() < 1e-6);
    }

    #[test]
    fn the_config_never_allows_more_paths_than_the_recurrence_holds() {
        let mut c = RunConfig::default_preset();
        c.report.paths = MAX_PATHS;
        assert!(c.validate().is_ok());
        c.report.paths = MAX_PATHS + 1;
        assert!(c.validate().is_err());
    }

    #[test]
    fn shadowing_correlation_follows_distance() {
        assert!((shadowing_correlation(5.0, 50.0) - (-0.1f64).exp()).abs() < 1e-15);
        assert_eq!(shadowing_correlation(5.0, 0.0), 0.0);
    }
}
