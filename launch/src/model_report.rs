//! `armarl model-report`: the system model's key numbers at the config's initial geometry,
//! a check anyone can run (MODEL.md, "The model report").

use armarl_bs_coordinator::positioning::{Measurement, SolveOptions, gdop_trace, solve};
use armarl_protocol::RunConfig;
use armarl_sim_world::link::SlotChannel;
use armarl_sim_world::motion::UavState;
use armarl_sim_world::streams::{StreamPurpose, stream};
use armarl_sim_world::units::to_db;
use armarl_sim_world::{Vec3, WorldParams};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

/// Monte Carlo trials of the solver and slots of the miss-rate estimate.
pub const TRIALS: usize = 20_000;
/// Ranging standard deviation of the solver's Monte Carlo (m).
pub const MC_SIGMA_M: f64 = 3.0;

/// The report, with MODEL.md's JSON keys.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelReport {
    /// Sensing SNR of each passive UAV (dB).
    pub snr_p_db: Vec<f64>,
    /// Ranging standard deviation of each passive UAV (m).
    pub sigma_m: Vec<f64>,
    /// `Tr((WᵀW)^{-1})` at the initial geometry.
    pub gdop_trace: f64,
    /// The solver's Monte Carlo MSE (m²) with σ = 3 m on all reports, started at the truth.
    pub ls_mc_mse_sigma3: f64,
    /// Fraction of reports missing the deadline when every UAV picks a random port.
    pub miss_rate_random_port: f64,
    /// Fraction missing when every UAV picks its own best port.
    pub miss_rate_best_port: f64,
    /// The SINR at which the latency equals the deadline (dB).
    pub threshold_sinr_db: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum ModelReportError {
    #[error(transparent)]
    Config(#[from] armarl_sim_world::world::WorldConfigError),
    #[error("the initial geometry is degenerate: WᵀW is singular")]
    DegenerateGeometry,
    #[error("the solver failed on a Monte Carlo trial: {0}")]
    Solve(#[from] armarl_bs_coordinator::positioning::SolveError),
}

/// Domain of the model report's random draws (separate from every episode's).
const REPORT_DOMAIN: u64 = 0x4D4F_4445_4C52_5054;

pub fn model_report(config: &RunConfig) -> Result<ModelReport, ModelReportError> {
    let p = WorldParams::new(config)?;
    let active = p.active_start;
    let target = p.target_start;
    let passives = &p.passive_start;
    let d0 = (active - target).norm();

    let mut snr_p_db = Vec::new();
    let mut sigma_m = Vec::new();
    for q in passives {
        let dk = (target - q).norm();
        snr_p_db.push(to_db(p.sensing.snr(d0, dk)));
        sigma_m.push(p.sensing.sigma(d0, dk));
    }

    let gdop = gdop_trace(active, passives, target).ok_or(ModelReportError::DegenerateGeometry)?;

    let seed = config.seeds.seed;
    let mut rng = stream(seed, REPORT_DOMAIN, 0, StreamPurpose::Analysis as u64);
    let opts = SolveOptions::from(&config.estimator);
    let clean: Vec<Measurement> = passives
        .iter()
        .map(|q| Measurement {
            position: *q,
            range_m: d0 + (target - q).norm(),
            weight: 1.0,
        })
        .collect();
    let mut noisy = clean.clone();
    let mut sum_sq = 0.0;
    for _ in 0..TRIALS {
        for (n, c) in noisy.iter_mut().zip(&clean) {
            let z: f64 = StandardNormal.sample(&mut rng);
            n.range_m = c.range_m + MC_SIGMA_M * z;
        }
        sum_sq += (solve(active, &noisy, target, &opts)?.position - target).norm_squared();
    }

    let (random, best) = miss_rates(&p, &mut rng, target);
    Ok(ModelReport {
        snr_p_db,
        sigma_m,
        gdop_trace: gdop,
        ls_mc_mse_sigma3: sum_sq / TRIALS as f64,
        miss_rate_random_port: random,
        miss_rate_best_port: best,
        threshold_sinr_db: to_db(p.link.threshold_sinr),
    })
}

/// Deadline miss rates over independent slots at the initial geometry: shadowing, NLoS
/// angles and fading drawn afresh each slot, every UAV facing the target.
fn miss_rates<R: Rng>(p: &WorldParams, rng: &mut R, target: Vec3) -> (f64, f64) {
    let link = &p.link;
    let uavs: Vec<UavState> = p
        .passive_start
        .iter()
        .map(|q| UavState::facing(*q, target))
        .collect();
    let n = uavs.len();
    let mut channels = vec![SlotChannel::new(link.paths, link.ports); n];
    let mut random_rx = vec![0.0; n];
    let mut best_rx = vec![0.0; n];
    let mut sinr = vec![0.0; n];
    let (mut random_misses, mut best_misses) = (0usize, 0usize);
    for _ in 0..TRIALS {
        for (i, (uav, ch)) in uavs.iter().zip(channels.iter_mut()).enumerate() {
            let shadowing = link.initial_shadowing(rng);
            link.draw_channel(rng, uav, p.bs, shadowing, ch);
            let port = rng.random_range(0..link.ports);
            random_rx[i] = link.power_w * ch.port_gain[port];
            best_rx[i] = link.power_w * ch.port_gain[ch.best_port()];
        }
        link.sinr(&random_rx, &mut sinr);
        random_misses += sinr.iter().filter(|&&g| !link.meets_deadline(g)).count();
        link.sinr(&best_rx, &mut sinr);
        best_misses += sinr.iter().filter(|&&g| !link.meets_deadline(g)).count();
    }
    let reports = (TRIALS * n) as f64;
    (random_misses as f64 / reports, best_misses as f64 / reports)
}

impl ModelReport {
    /// A table for people.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str("model report at the initial geometry\n\n");
        s.push_str("passive UAV   sensing SNR (dB)   ranging sigma (m)\n");
        for (i, (snr, sigma)) in self.snr_p_db.iter().zip(&self.sigma_m).enumerate() {
            s.push_str(&format!("{:>11}   {snr:>16.2}   {sigma:>17.3}\n", i + 1));
        }
        s.push_str(&format!(
            "\nGDOP trace Tr((W^T W)^-1)                    {:>9.4}\n",
            self.gdop_trace
        ));
        s.push_str(&format!(
            "solver MC MSE, sigma = 3 m ({TRIALS} trials)   {:>9.3} m^2   (Theorem 1: {:.3} m^2)\n",
            self.ls_mc_mse_sigma3,
            MC_SIGMA_M * MC_SIGMA_M * self.gdop_trace
        ));
        s.push_str(&format!(
            "deadline SINR threshold                      {:>9.3} dB\n",
            self.threshold_sinr_db
        ));
        s.push_str(&format!(
            "report miss rate, random port ({TRIALS} slots) {:>8.2} %\n",
            100.0 * self.miss_rate_random_port
        ));
        s.push_str(&format!(
            "report miss rate, own best port              {:>9.2} %\n",
            100.0 * self.miss_rate_best_port
        ));
        s
    }
}
