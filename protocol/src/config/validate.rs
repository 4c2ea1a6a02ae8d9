//! Checking a resolved config: every value against its allowed range, all the problems at
//! once, each naming its key. The simple bounds are one table, [`LIMITS`], that the
//! config fuzz test walks too; the bounds that relate two keys follow it in code.

use std::fmt;

use super::{Geometry, IMM_MODELS, Point, RunConfig, Trajectory};

/// How far from 1 a row of probabilities may sum (rounding of decimal fractions).
pub const PROBABILITY_SUM_TOLERANCE: f64 = 1e-9;

/// One value outside its allowed range.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub key: String,
    pub value: f64,
    pub allowed: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} = {} is out of range (allowed: {})",
            self.key, self.value, self.allowed
        )
    }
}

/// How one key is bounded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// Finite and > 0.
    Positive,
    /// Finite and in `[lo, hi]`; `hi = f64::MAX` is no upper bound.
    Range(f64, f64),
    /// 0 (a rule switched off), or finite and in `[lo, hi]`.
    OffOrRange(f64, f64),
    /// A whole number (or a list's length) from `lo` to `hi`; `hi = usize::MAX` is no upper
    /// bound.
    Count(usize, usize),
}

impl Bound {
    /// Whether `x` is allowed.
    pub fn allows(self, x: f64) -> bool {
        match self {
            Bound::Positive => x > 0.0 && x.is_finite(),
            Bound::Range(lo, hi) => x >= lo && x <= hi && x.is_finite(),
            Bound::OffOrRange(lo, hi) => x == 0.0 || (x >= lo && x <= hi && x.is_finite()),
            Bound::Count(lo, hi) => x >= lo as f64 && x <= hi as f64,
        }
    }

    /// The allowed values, as a violation shows them.
    pub fn allowed(self) -> String {
        match self {
            Bound::Positive => "finite and > 0".into(),
            Bound::Range(lo, hi) if hi == f64::MAX => format!("[{lo}, ∞]"),
            Bound::Range(lo, hi) => format!("[{lo}, {hi}]"),
            Bound::OffOrRange(lo, hi) => format!("0 (off) or [{lo}, {hi}]"),
            Bound::Count(lo, hi) if hi == usize::MAX => format!("{lo} to ∞"),
            Bound::Count(lo, hi) => format!("{lo} to {hi}"),
        }
    }
}

/// One key's bound: the key as a file spells it, and how to read its value.
#[derive(Clone, Copy)]
pub struct Limit {
    pub key: &'static str,
    pub bound: Bound,
    /// The key's value in a config (a count or a list's length as a number).
    pub get: fn(&RunConfig) -> f64,
}

impl fmt::Debug for Limit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} in {}", self.key, self.bound.allowed())
    }
}

const fn limit(key: &'static str, bound: Bound, get: fn(&RunConfig) -> f64) -> Limit {
    Limit { key, bound, get }
}

use Bound::{Count, OffOrRange, Positive, Range};

/// Every key with a bound of its own, in the order of the schema.
pub const LIMITS: &[Limit] = &[
    limit("geometry.init_jitter_m", Range(0.0, 1000.0), |c| {
        c.geometry.init_jitter_m
    }),
    limit("motion.slot_s", Positive, |c| c.motion.slot_s),
    limit("motion.episode_slots", Count(1, 100_000), |c| {
        c.motion.episode_slots as f64
    }),
    limit("motion.uav_speed_mps", Positive, |c| c.motion.uav_speed_mps),
    limit("motion.heading_changes_deg", Count(1, 64), |c| {
        c.motion.heading_changes_deg.len() as f64
    }),
    limit("motion.climb_angles_deg", Count(1, 64), |c| {
        c.motion.climb_angles_deg.len() as f64
    }),
    limit("target.speed_mps", Positive, |c| c.target.speed_mps),
    limit("target.uncertainty", Range(0.0, 1.0), |c| {
        c.target.uncertainty
    }),
    limit("target.turn_deg", Range(-180.0, 180.0), |c| {
        c.target.turn_deg
    }),
    limit("target.c_line_radius_m", Positive, |c| {
        c.target.c_line_radius_m
    }),
    limit("target.circle_radius_m", Positive, |c| {
        c.target.circle_radius_m
    }),
    limit("target.circle_climb_mps", Range(0.0, f64::MAX), |c| {
        c.target.circle_climb_mps
    }),
    limit("target.s_line_amplitude_deg", Range(0.0, 180.0), |c| {
        c.target.s_line_amplitude_deg
    }),
    limit("target.s_line_period_s", Positive, |c| {
        c.target.s_line_period_s
    }),
    limit("sensing.active_power_w", Positive, |c| {
        c.sensing.active_power_w
    }),
    limit("sensing.rcs_m2", Positive, |c| c.sensing.rcs_m2),
    limit("sensing.noise_dbm", Range(-300.0, 100.0), |c| {
        c.sensing.noise_dbm
    }),
    limit("sensing.carrier_hz", Positive, |c| c.sensing.carrier_hz),
    limit("sensing.processing_gain", Positive, |c| {
        c.sensing.processing_gain
    }),
    limit("sensing.radar_bandwidth_hz", Positive, |c| {
        c.sensing.radar_bandwidth_hz
    }),
    limit("sensing.prop1_b", Positive, |c| c.sensing.prop1_b),
    limit("report.carrier_hz", Positive, |c| c.report.carrier_hz),
    limit("report.path_loss_exponent", Positive, |c| {
        c.report.path_loss_exponent
    }),
    limit("report.ref_distance_m", Positive, |c| {
        c.report.ref_distance_m
    }),
    limit("report.shadowing_std_db", Range(0.0, 100.0), |c| {
        c.report.shadowing_std_db
    }),
    limit("report.shadowing_corr_m", Range(0.0, f64::MAX), |c| {
        c.report.shadowing_corr_m
    }),
    limit("report.paths", Count(1, 64), |c| c.report.paths as f64),
    limit("report.passive_power_w", Positive, |c| {
        c.report.passive_power_w
    }),
    limit("report.noise_dbm", Range(-300.0, 100.0), |c| {
        c.report.noise_dbm
    }),
    limit("report.payload_bits", Positive, |c| c.report.payload_bits),
    limit("report.bandwidth_hz", Positive, |c| c.report.bandwidth_hz),
    limit("report.deadline_s", Positive, |c| c.report.deadline_s),
    limit("fas.ports", Count(2, 1024), |c| c.fas.ports as f64),
    limit("fas.size_wavelengths", Positive, |c| c.fas.size_wavelengths),
    limit("constraints.l_min_m", Range(0.0, f64::MAX), |c| {
        c.constraints.l_min_m
    }),
    limit("reward.xi_scale_m", Positive, |c| c.reward.xi_scale_m),
    limit("reward.penalty", Range(0.0, f64::MAX), |c| c.reward.penalty),
    limit("reward.xi_clip_m", Range(0.0, f64::MAX), |c| {
        c.reward.xi_clip_m
    }),
    limit("reward.shaping_scale_m2", Positive, |c| {
        c.reward.shaping_scale_m2
    }),
    limit("estimator.max_iterations", Count(1, 1000), |c| {
        c.estimator.max_iterations as f64
    }),
    limit("estimator.tolerance_m", Positive, |c| {
        c.estimator.tolerance_m
    }),
    limit("estimator.process_noise_mps2", Positive, |c| {
        c.estimator.process_noise_mps2
    }),
    limit("estimator.gate_sigma", Range(1.0, 1000.0), |c| {
        c.estimator.gate_sigma
    }),
    limit("estimator.reset_trace_m2", Positive, |c| {
        c.estimator.reset_trace_m2
    }),
    limit("estimator.reset_gated_slots", Count(1, 1000), |c| {
        c.estimator.reset_gated_slots as f64
    }),
    limit("estimator.fix_gate_sigma", OffOrRange(1.0, 1000.0), |c| {
        c.estimator.fix_gate_sigma
    }),
    limit("estimator.imm.cv_noise_mps2", Positive, |c| {
        c.estimator.imm.cv_noise_mps2
    }),
    limit("estimator.imm.ct_noise_mps2", Positive, |c| {
        c.estimator.imm.ct_noise_mps2
    }),
    limit("estimator.imm.turn_noise_dps2", Positive, |c| {
        c.estimator.imm.turn_noise_dps2
    }),
    limit("estimator.imm.turn_rate_start_dps", Positive, |c| {
        c.estimator.imm.turn_rate_start_dps
    }),
    limit("planner.horizon_slots", Count(1, 100), |c| {
        c.planner.horizon_slots as f64
    }),
    limit("planner.sweeps", Count(1, 20), |c| c.planner.sweeps as f64),
    limit("planner.samples", Count(1, 4096), |c| {
        c.planner.samples as f64
    }),
    limit("learning.hidden", Count(1, 4096), |c| {
        c.learning.hidden as f64
    }),
    limit("learning.coordinator_dim", Count(1, 4096), |c| {
        c.learning.coordinator_dim as f64
    }),
    limit("learning.coordinator_heads", Count(1, 64), |c| {
        c.learning.coordinator_heads as f64
    }),
    limit("learning.mixer_embed", Count(1, 4096), |c| {
        c.learning.mixer_embed as f64
    }),
    limit("learning.gamma", Range(0.0, 1.0), |c| c.learning.gamma),
    limit("learning.batch_episodes", Count(1, 4096), |c| {
        c.learning.batch_episodes as f64
    }),
    limit("learning.update_every", Count(1, 1_000_000), |c| {
        c.learning.update_every as f64
    }),
    limit("learning.lr", Positive, |c| c.learning.lr),
    limit("learning.port_level_start_db", Range(-300.0, 100.0), |c| {
        c.learning.port_level_start_db
    }),
    limit("learning.port_level_start_weight", Range(0.0, 1e3), |c| {
        c.learning.port_level_start_weight
    }),
    limit("learning.grad_clip", Positive, |c| c.learning.grad_clip),
    limit("learning.target_sync_updates", Count(1, usize::MAX), |c| {
        c.learning.target_sync_updates as f64
    }),
    limit("learning.eps_start", Range(0.0, 1.0), |c| {
        c.learning.eps_start
    }),
    limit("epochs.count", Count(1, 1_000_000), |c| {
        c.epochs.count as f64
    }),
    limit("epochs.train_episodes", Count(1, 1_000_000), |c| {
        c.epochs.train_episodes as f64
    }),
    limit("epochs.eval_episodes", Count(1, 1_000_000), |c| {
        c.epochs.eval_episodes as f64
    }),
    limit("epochs.final_episodes", Count(1, 1_000_000), |c| {
        c.epochs.final_episodes as f64
    }),
    limit("cluster.hello_timeout_s", Range(0.1, 86_400.0), |c| {
        c.cluster.hello_timeout_s
    }),
    limit("cluster.peer_timeout_s", Range(0.1, 86_400.0), |c| {
        c.cluster.peer_timeout_s
    }),
    limit("cluster.restart.bs.backoff_s", Range(0.0, 3600.0), |c| {
        c.cluster.restart.bs.backoff_s
    }),
    limit("cluster.restart.bs.max_restarts", Count(0, 1000), |c| {
        c.cluster.restart.bs.max_restarts as f64
    }),
    limit(
        "cluster.restart.bs.backoff_max_s",
        Range(0.0, 3600.0),
        |c| c.cluster.restart.bs.backoff_max_s,
    ),
    limit("cluster.restart.world.backoff_s", Range(0.0, 3600.0), |c| {
        c.cluster.restart.world.backoff_s
    }),
    limit("cluster.restart.world.max_restarts", Count(0, 1000), |c| {
        c.cluster.restart.world.max_restarts as f64
    }),
    limit(
        "cluster.restart.world.backoff_max_s",
        Range(0.0, 3600.0),
        |c| c.cluster.restart.world.backoff_max_s,
    ),
    limit(
        "cluster.restart.agents.backoff_s",
        Range(0.0, 3600.0),
        |c| c.cluster.restart.agents.backoff_s,
    ),
    limit("cluster.restart.agents.max_restarts", Count(0, 1000), |c| {
        c.cluster.restart.agents.max_restarts as f64
    }),
    limit(
        "cluster.restart.agents.backoff_max_s",
        Range(0.0, 3600.0),
        |c| c.cluster.restart.agents.backoff_max_s,
    ),
];

impl RunConfig {
    /// Checks every value against its allowed range; returns all the problems at once.
    pub fn validate(&self) -> Result<(), Vec<Violation>> {
        let mut v = Checker::default();
        for l in LIMITS {
            v.bound(l.key, (l.get)(self), l.bound);
        }
        self.check_geometry(&mut v);
        self.check_imm(&mut v);
        self.check_relations(&mut v);
        v.finish()
    }

    /// The world box, the positions inside it, the angle lists' values.
    fn check_geometry(&self, v: &mut Checker) {
        let g = &self.geometry;
        for axis in 0..3 {
            let key = format!("geometry.box_max[{axis}]");
            if !(g.box_max[axis] > g.box_min[axis]) || !g.box_max[axis].is_finite() {
                v.push(
                    &key,
                    g.box_max[axis],
                    &format!(
                        "finite and > geometry.box_min[{axis}] = {}",
                        g.box_min[axis]
                    ),
                );
            }
            v.finite(&format!("geometry.box_min[{axis}]"), g.box_min[axis]);
            v.finite(&format!("geometry.bs[{axis}]"), g.bs[axis]);
        }
        v.inside_box("geometry.active_start", g.active_start, g);
        v.inside_box("geometry.target_start", g.target_start, g);
        if g.passive_start.len() < 3 || g.passive_start.len() > 16 {
            v.push(
                "geometry.passive_start",
                g.passive_start.len() as f64,
                "3 to 16 passive UAVs (the BS needs 3 reports to position)",
            );
        }
        for (i, p) in g.passive_start.iter().enumerate() {
            v.inside_box(&format!("geometry.passive_start[{i}]"), *p, g);
        }
        let m = &self.motion;
        for (i, a) in m.heading_changes_deg.iter().enumerate() {
            v.bound(
                &format!("motion.heading_changes_deg[{i}]"),
                *a,
                Range(-180.0, 180.0),
            );
        }
        for (i, a) in m.climb_angles_deg.iter().enumerate() {
            v.bound(
                &format!("motion.climb_angles_deg[{i}]"),
                *a,
                Range(-90.0, 90.0),
            );
        }
    }

    /// The IMM's probabilities: one row of the transition matrix per model and one
    /// probability per model in each row and in the start, each in [0, 1], each row and the
    /// start summing to 1.
    fn check_imm(&self, v: &mut Checker) {
        let imm = &self.estimator.imm;
        let n = IMM_MODELS.len();
        if imm.transition.len() != n {
            v.push(
                "estimator.imm.transition",
                imm.transition.len() as f64,
                &format!("{n} rows, one per model ({})", IMM_MODELS.join(", ")),
            );
        }
        for (i, row) in imm.transition.iter().enumerate() {
            v.distribution(&format!("estimator.imm.transition[{i}]"), row, n);
        }
        v.distribution("estimator.imm.start", &imm.start, n);
    }

    /// Bounds set by another key: each names that key, so the message points at both.
    fn check_relations(&self, v: &mut Checker) {
        let (m, t, c, l) = (
            &self.motion,
            &self.target,
            &self.constraints,
            &self.learning,
        );
        let chord_limit = |radius: f64| 2.0 * radius / m.slot_s;
        match t.trajectory {
            Trajectory::CLine if t.speed_mps >= chord_limit(t.c_line_radius_m) => v.push(
                "target.speed_mps",
                t.speed_mps,
                &format!(
                    "< 2·target.c_line_radius_m/motion.slot_s = {} (one slot's chord must fit the arc)",
                    chord_limit(t.c_line_radius_m)
                ),
            ),
            Trajectory::UniformCircle => {
                if t.speed_mps <= t.circle_climb_mps {
                    v.push(
                        "target.speed_mps",
                        t.speed_mps,
                        &format!(
                            "> target.circle_climb_mps = {} (the helix needs horizontal speed)",
                            t.circle_climb_mps
                        ),
                    );
                } else {
                    let horizontal = (t.speed_mps.powi(2) - t.circle_climb_mps.powi(2)).sqrt();
                    if horizontal >= chord_limit(t.circle_radius_m) {
                        v.push(
                            "target.speed_mps",
                            t.speed_mps,
                            &format!(
                                "horizontal speed < 2·target.circle_radius_m/motion.slot_s = {}",
                                chord_limit(t.circle_radius_m)
                            ),
                        );
                    }
                }
            }
            _ => {}
        }

        if !(c.l_max_m > c.l_min_m) || !c.l_max_m.is_finite() {
            v.push(
                "constraints.l_max_m",
                c.l_max_m,
                &format!("finite and > constraints.l_min_m = {}", c.l_min_m),
            );
        }

        if l.coordinator_heads > 0 && l.coordinator_dim % l.coordinator_heads != 0 {
            v.push(
                "learning.coordinator_heads",
                l.coordinator_heads as f64,
                &format!(
                    "a divisor of learning.coordinator_dim = {}",
                    l.coordinator_dim
                ),
            );
        }
        // Limits set by another key name that key, so the message points at both.
        if l.history_slots < 1 || l.history_slots > m.episode_slots {
            v.push(
                "learning.history_slots",
                l.history_slots as f64,
                &format!("1 to motion.episode_slots = {}", m.episode_slots),
            );
        }
        if !(l.delta > 0.0 && l.delta <= 1.0) {
            v.push("learning.delta", l.delta, "in (0, 1]");
        }
        if l.buffer_episodes < l.batch_episodes.max(1) || l.buffer_episodes > 10_000_000 {
            v.push(
                "learning.buffer_episodes",
                l.buffer_episodes as f64,
                &format!("learning.batch_episodes = {} to 10000000", l.batch_episodes),
            );
        }
        if !(l.eps_end >= 0.0 && l.eps_end <= l.eps_start.clamp(0.0, 1.0)) {
            v.push(
                "learning.eps_end",
                l.eps_end,
                &format!("[0, learning.eps_start = {}]", l.eps_start),
            );
        }

        let r = &self.cluster.restart;
        for (role, p) in [("bs", &r.bs), ("world", &r.world), ("agents", &r.agents)] {
            if p.backoff_max_s < p.backoff_s {
                v.push(
                    &format!("cluster.restart.{role}.backoff_max_s"),
                    p.backoff_max_s,
                    &format!("≥ cluster.restart.{role}.backoff_s = {}", p.backoff_s),
                );
            }
        }

        // TOML integers are i64: anything larger could not be written to config.toml.
        const TOML_MAX: u64 = i64::MAX as u64;
        for (key, x) in [
            ("seeds.seed", self.seeds.seed),
            ("seeds.eval_seed", self.seeds.eval_seed),
            ("learning.eps_anneal_steps", l.eps_anneal_steps),
            ("learning.target_sync_updates", l.target_sync_updates as u64),
        ] {
            if x > TOML_MAX {
                v.push(key, x as f64, &format!("0 to {TOML_MAX} (a TOML integer)"));
            }
        }
    }
}

#[derive(Default)]
struct Checker(Vec<Violation>);

impl Checker {
    fn push(&mut self, key: &str, value: f64, allowed: &str) {
        self.0.push(Violation {
            key: key.to_string(),
            value,
            allowed: allowed.to_string(),
        });
    }

    fn finite(&mut self, key: &str, x: f64) {
        if !x.is_finite() {
            self.push(key, x, "a finite number");
        }
    }

    fn bound(&mut self, key: &str, x: f64, bound: Bound) {
        if !bound.allows(x) {
            self.push(key, x, &bound.allowed());
        }
    }

    /// `p` as `n` probabilities, one per IMM model: each in [0, 1] (so not NaN), summing
    /// to 1.
    fn distribution(&mut self, key: &str, p: &[f64], n: usize) {
        if p.len() != n {
            self.push(
                key,
                p.len() as f64,
                &format!(
                    "{n} probabilities, one per model ({})",
                    IMM_MODELS.join(", ")
                ),
            );
            return;
        }
        let mut each = true;
        for (j, x) in p.iter().enumerate() {
            each &= Range(0.0, 1.0).allows(*x);
            self.bound(&format!("{key}[{j}]"), *x, Range(0.0, 1.0));
        }
        let sum: f64 = p.iter().sum();
        if each && !((sum - 1.0).abs() <= PROBABILITY_SUM_TOLERANCE) {
            self.push(
                key,
                sum,
                &format!(
                    "probabilities that sum to 1 (±{PROBABILITY_SUM_TOLERANCE:e}); the value is their sum"
                ),
            );
        }
    }

    fn inside_box(&mut self, key: &str, p: Point, g: &Geometry) {
        for (axis, ((&x, &lo), &hi)) in p.iter().zip(&g.box_min).zip(&g.box_max).enumerate() {
            if !(x >= lo && x <= hi) {
                self.push(
                    &format!("{key}[{axis}]"),
                    x,
                    &format!(
                        "inside the world box, geometry.box_min[{axis}] = {lo} to geometry.box_max[{axis}] = {hi}"
                    ),
                );
            }
        }
    }

    fn finish(self) -> Result<(), Vec<Violation>> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(self.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{EstimatorMethod, RunConfig};

    /// The error of loading `[estimator.imm]` with `lines`, as text.
    fn refused(lines: &str) -> String {
        RunConfig::from_toml_str(&format!(
            "[estimator]\nmethod = \"imm\"\n[estimator.imm]\n{lines}\n"
        ))
        .expect_err(lines)
        .to_string()
    }

    #[test]
    fn the_imm_keys_are_read_over_the_preset() {
        let c = RunConfig::from_toml_str(
            "[estimator]\nmethod = \"imm\"\n[estimator.imm]\ntransition = [[0.9, 0.1], [0.2, 0.8]]\nct_noise_mps2 = 2.0\n",
        )
        .unwrap();
        assert_eq!(c.estimator.method, EstimatorMethod::Imm);
        assert_eq!(c.estimator.imm.transition, [[0.9, 0.1], [0.2, 0.8]]);
        assert_eq!(c.estimator.imm.ct_noise_mps2, 2.0);
        let d = RunConfig::default_preset();
        assert_eq!(c.estimator.imm.start, d.estimator.imm.start);
        assert_eq!(c.estimator.imm.cv_noise_mps2, d.estimator.imm.cv_noise_mps2);
        assert!(d.validate().is_ok() && RunConfig::paper_preset().validate().is_ok());
    }

    #[test]
    fn imm_probabilities_that_do_not_sum_to_one_or_are_negative_or_nan_are_refused_naming_the_key()
    {
        for (lines, key, says) in [
            (
                "transition = [[0.9, 0.2], [0.1, 0.9]]",
                "estimator.imm.transition[0] = 1.1",
                "sum to 1",
            ),
            (
                "transition = [[0.95, 0.05], [0.5, 0.4]]",
                "estimator.imm.transition[1] = 0.9",
                "sum to 1",
            ),
            (
                "transition = [[1.05, -0.05], [0.1, 0.9]]",
                "estimator.imm.transition[0][1] = -0.05",
                "[0, 1]",
            ),
            (
                "transition = [[0.95, 0.05], [nan, 0.9]]",
                "estimator.imm.transition[1][0] = NaN",
                "[0, 1]",
            ),
            (
                "transition = [[0.95, 0.05]]",
                "estimator.imm.transition = 1",
                "2 rows",
            ),
            (
                "transition = [[1.0], [0.0, 1.0]]",
                "estimator.imm.transition[0] = 1",
                "2 probabilities",
            ),
            (
                "start = [0.7, 0.7]",
                "estimator.imm.start = 1.4",
                "sum to 1",
            ),
            (
                "start = [-0.5, 1.5]",
                "estimator.imm.start[0] = -0.5",
                "[0, 1]",
            ),
            (
                "start = [nan, 0.5]",
                "estimator.imm.start[0] = NaN",
                "[0, 1]",
            ),
        ] {
            let e = refused(lines);
            assert!(e.contains(key) && e.contains(says), "{lines}: {e}");
        }
        // Decimal fractions that sum to 1 up to rounding are accepted.
        RunConfig::from_toml_str(
            "[estimator.imm]\ntransition = [[0.7, 0.3], [0.1, 0.9]]\nstart = [0.1, 0.9]\n",
        )
        .expect("rows summing to 1 up to rounding");
    }

    #[test]
    fn imm_noise_that_is_not_positive_is_refused_naming_the_key() {
        for key in [
            "cv_noise_mps2",
            "ct_noise_mps2",
            "turn_noise_dps2",
            "turn_rate_start_dps",
        ] {
            for value in ["0.0", "-1.0", "nan", "inf"] {
                let e = refused(&format!("{key} = {value}"));
                assert!(
                    e.contains(&format!("estimator.imm.{key}")) && e.contains("finite and > 0"),
                    "{key} = {value}: {e}"
                );
            }
        }
        // The table is checked whatever the method: a config is valid or not on its own.
        let e = RunConfig::from_toml_str("[estimator.imm]\ncv_noise_mps2 = 0.0\n")
            .expect_err("a tracker config with a bad IMM key")
            .to_string();
        assert!(e.contains("estimator.imm.cv_noise_mps2"), "{e}");
    }
}
