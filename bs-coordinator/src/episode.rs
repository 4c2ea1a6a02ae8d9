//! What the BS makes of one episode, slot by slot: the estimate from the reports that
//! arrived, the positioning error against the truth, the reward, and the tallies of the
//! epoch's metrics. The BS role feeds it from the wire; [`play`] feeds it from an
//! in-memory world, for the reference policies and the learner's tests.

use armarl_protocol::RunConfig;
use armarl_protocol::config::{SHAPING_CAP_M2, Shaping as ShapingKind};
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::{SlotGeometry, SlotOutcome, Vec3, World, WorldParams};

use armarl_sim_world::StepError;
use armarl_sim_world::planner::{Planner, PlannerOptions, reports_mse};
use armarl_sim_world::policy::{
    HeuristicPolicy, LEVEL_RULE_DB, PortRule, RandomPolicy, StraightPolicy,
};
use armarl_sim_world::world::WorldConfigError;

use crate::positioning::{PositionEstimator, RangeReport};
use crate::reward::reward;

pub use crate::tallies::{DeliveredBucket, Diagnostics, FinalEvaluation, Totals, quantile, score};

/// What the BS learns of one slot: the world's reports and the truth it is scored on.
#[derive(Debug, Clone, Copy)]
pub struct SlotFacts<'a> {
    /// The active UAV's position at slot t.
    pub active: Vec3,
    /// The reports that met their deadline.
    pub delivered: &'a [RangeReport],
    /// The target's true position (for scoring only).
    pub truth: Vec3,
    /// Reports sent, and those that missed their deadline.
    pub sent: u64,
    pub missed: u64,
    /// Violations of the slot (deadline at t, geometry at t+1).
    pub violations: u32,
    pub geometry: SlotGeometry,
}

/// One episode's running score.
#[derive(Debug, Clone)]
pub struct EpisodeScore {
    positioner: PositionEstimator,
    reward_config: armarl_protocol::config::Reward,
    shaping: Shaping,
    pub rewards: Vec<f32>,
    pub totals: Totals,
}

impl EpisodeScore {
    /// An episode whose first estimate starts from `initial`.
    pub fn new(c: &RunConfig, initial: Vec3) -> Self {
        Self {
            positioner: PositionEstimator::new(c, initial),
            reward_config: c.reward.clone(),
            shaping: Shaping::new(c),
            rewards: Vec::with_capacity(c.motion.episode_slots),
            totals: Totals {
                episodes: 1,
                episode_sq_errors_m2: vec![0.0],
                ..Totals::default()
            },
        }
    }

    /// The estimate the next slot's agents act on.
    pub fn estimate(&self) -> Vec3 {
        self.positioner.previous()
    }

    /// Scores one slot; returns the new estimate.
    pub fn slot(&mut self, f: &SlotFacts<'_>) -> Vec3 {
        let estimate = self.positioner.estimate(f.active, f.delivered).position;
        let xi = (estimate - f.truth).norm();
        let slot = self.rewards.len();
        let predicted = match self.shaping.kind {
            ShapingKind::Delivered => Some(reports_mse(
                f.active,
                f.delivered.iter().map(|r| (r.position, r.sigma_m)),
                f.truth,
            )),
            _ => f.geometry.predicted_mse_m2,
        };
        let r = (reward(&self.reward_config, xi, f.violations) + self.shaping.term(slot, predicted))
            as f32;
        let t = &mut self.totals;
        t.error_sum_m += xi;
        t.sq_error_sum_m2 += xi * xi;
        t.reward_sum += f64::from(r);
        t.slots += 1;
        t.reports += f.sent;
        t.missed += f.missed;
        t.violations += u64::from(f.violations);
        t.errors_m.push(xi);
        let b = DeliveredBucket::of(f.delivered.len()) as usize;
        t.sq_error_by_delivered[b] += xi * xi;
        t.slots_by_delivered[b] += 1;
        let g = &f.geometry;
        if let Some(p) = g.predicted_mse_m2 {
            t.predicted_mse_sum_m2 += p;
            t.predicted_slots += 1;
        }
        t.active_to_target_sum_m += g.active_to_target_m;
        t.passive_to_target_sum_m += g.passive_to_target_m;
        t.passive_to_bs_sum_m += g.passive_to_bs_m;
        t.shannon_sum_bps_hz += g.shannon_bps_hz;
        t.cellular_sum_bps_hz += g.cellular_bps_hz;
        t.floor_sum_m2 += g.floor_mse_m2;
        if let Some(p) = self.positioner.turn_probability() {
            t.turn_probability_sum += p;
            t.turn_probability_slots += 1;
        }
        t.episode_sq_errors_m2[0] += xi * xi;
        self.rewards.push(r);
        estimate
    }

    pub fn mean_error_m(&self) -> f64 {
        self.totals.mean_error_m()
    }

    /// Scores the slot an in-memory world played (the BS hears its delivered reports);
    /// returns the new estimate.
    pub fn outcome(&mut self, out: &SlotOutcome) -> Vec3 {
        let delivered: Vec<RangeReport> = out
            .delivered()
            .map(|r| RangeReport {
                position: r.position,
                range_m: r.estimate_m,
                sigma_m: r.sigma_m,
            })
            .collect();
        self.slot(&SlotFacts {
            active: out.active_position,
            delivered: &delivered,
            truth: out.truth,
            sent: out.reports.len() as u64,
            missed: u64::from(out.violations.deadline),
            violations: out.violations.total(),
            geometry: out.geometry,
        })
    }
}

/// The geometry term of `reward.shaping` (see [`armarl_protocol::config::Shaping`]).
#[derive(Debug, Clone)]
struct Shaping {
    kind: ShapingKind,
    scale_m2: f64,
    gamma: f64,
    slots: usize,
    previous: f64,
}

impl Shaping {
    fn new(c: &RunConfig) -> Self {
        Self {
            kind: c.reward.shaping,
            scale_m2: c.reward.shaping_scale_m2,
            gamma: c.learning.gamma,
            slots: c.motion.episode_slots,
            previous: 0.0,
        }
    }

    /// The term of slot `slot`, whose geometry predicts `predicted_mse_m2` (None: a
    /// geometry without a prediction keeps the previous slot's value).
    fn term(&mut self, slot: usize, predicted_mse_m2: Option<f64>) -> f64 {
        if self.kind == ShapingKind::None {
            return 0.0;
        }
        let phi = predicted_mse_m2
            .map(|p| -p.min(SHAPING_CAP_M2) / self.scale_m2)
            .unwrap_or(self.previous);
        let term = match self.kind {
            ShapingKind::Geometry | ShapingKind::Delivered => phi,
            _ if slot + 1 >= self.slots => -self.previous,
            _ => self.gamma * phi - self.previous,
        };
        self.previous = phi;
        term
    }
}

/// Plays one episode on an in-memory world with `choose(k, obs, û)` as agent k's policy
/// (`û` the BS's latest estimate).
pub fn play(
    c: &RunConfig,
    params: &WorldParams,
    id: EpisodeId,
    mut choose: impl FnMut(usize, &[f32], Vec3) -> u64,
) -> Result<EpisodeScore, StepError> {
    play_joint(c, params, id, |world, estimate| {
        world
            .observations()
            .iter()
            .enumerate()
            .map(|(k, o)| choose(k, o, estimate))
            .collect()
    })
}

/// Plays one episode with `act(world, û)` choosing every UAV's action of the slot from the
/// whole world: for reference policies that read the truth (the oracles, and the probes
/// of `examples/coordination_gap.rs`), scored as [`play`] scores.
pub fn play_joint(
    c: &RunConfig,
    params: &WorldParams,
    id: EpisodeId,
    mut act: impl FnMut(&World, Vec3) -> Vec<u64>,
) -> Result<EpisodeScore, StepError> {
    let mut world = World::for_episode(params.clone(), &c.seeds, id);
    let mut score = EpisodeScore::new(c, world.passive_centroid());
    while !world.is_done() {
        let actions = act(&world, score.estimate());
        let out = world.step(&actions)?;
        score.outcome(&out);
    }
    Ok(score)
}

/// The policies that learn nothing, against which a scheme is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reference {
    /// Uniformly random actions: not the score's zero (its MSE is heavy-tailed).
    Random,
    /// Straight on, level, each UAV its own best port: the score's zero.
    Straight,
    /// MODEL.md's formation around the BS's estimate, each UAV on its strongest port.
    Heuristic,
    /// The same formation, each passive UAV on the port nearest a fixed received level
    /// ([`LEVEL_RULE_DB`]): the best classical policy we know.
    HeuristicLevel,
    /// The oracle planner, each UAV for itself.
    OracleIndependent,
    /// The oracle planner, all UAVs and ports jointly: the score's one.
    Oracle,
}

impl Reference {
    pub const ALL: [Reference; 6] = [
        Self::Random,
        Self::Straight,
        Self::Heuristic,
        Self::HeuristicLevel,
        Self::OracleIndependent,
        Self::Oracle,
    ];

    /// The reference named `name` (as `references.csv` names it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Random => "random",
            Self::Straight => "straight",
            Self::Heuristic => "heuristic",
            Self::HeuristicLevel => "heuristic_level",
            Self::OracleIndependent => "oracle_independent",
            Self::Oracle => "oracle",
        }
    }
}

/// A reference policy's players of one run: each UAV's policy and, for an oracle, the
/// world's planner. Made once for a series of episodes (their random streams run on from
/// one episode to the next, as an agent process's do).
pub struct ReferencePlayers {
    reference: Reference,
    random: Vec<RandomPolicy>,
    straight: Vec<StraightPolicy>,
    heuristic: Vec<HeuristicPolicy>,
    planner: Option<Planner>,
}

impl ReferencePlayers {
    pub fn new(c: &RunConfig, params: &WorldParams, reference: Reference) -> Self {
        let k = c.uav_count();
        let coordinated = match reference {
            Reference::Oracle => Some(true),
            Reference::OracleIndependent => Some(false),
            _ => None,
        };
        let planner = coordinated.map(|coordinated| {
            let options = PlannerOptions::new(&c.planner, coordinated);
            Planner::new(params, options, c.seeds.seed)
        });
        let only = |r: Reference| if reference == r { k } else { 0 };
        Self {
            reference,
            random: (0..only(Reference::Random))
                .map(|i| RandomPolicy::new(c.seeds.seed, i, params.actions.count(i)))
                .collect(),
            straight: (0..only(Reference::Straight))
                .map(|i| StraightPolicy::new(c, i))
                .collect(),
            heuristic: match reference {
                Reference::Heuristic => (0..k).map(|i| HeuristicPolicy::new(c, i)).collect(),
                Reference::HeuristicLevel => (0..k)
                    .map(|i| HeuristicPolicy::with_ports(c, i, PortRule::Level(LEVEL_RULE_DB)))
                    .collect(),
                _ => Vec::new(),
            },
            planner,
        }
    }

    pub fn reference(&self) -> Reference {
        self.reference
    }

    /// Every UAV's action of the world's slot on its observation `obs[k]`, given the BS's
    /// estimate: an oracle plays its plan of the slot (the advice the world role sends),
    /// planned first; the others read only their observation and the estimate.
    ///
    /// # Panics
    /// When `obs` holds fewer observations than the run has UAVs.
    pub fn act_on<O: AsRef<[f32]>>(
        &mut self,
        world: &World,
        obs: &[O],
        estimate: Vec3,
    ) -> Vec<u64> {
        if let Some(p) = self.planner.as_mut() {
            return p.plan(world);
        }
        obs.iter()
            .enumerate()
            .map(|(k, o)| {
                let o = o.as_ref();
                match self.reference {
                    Reference::Random => self.random[k].act(),
                    Reference::Straight => self.straight[k].act(o),
                    Reference::Heuristic | Reference::HeuristicLevel => {
                        self.heuristic[k].act(o, estimate)
                    }
                    Reference::Oracle | Reference::OracleIndependent => {
                        unreachable!("an oracle reference has a planner")
                    }
                }
            })
            .collect()
    }

    /// Every UAV's action of the world's slot on the observations the world writes.
    pub fn act_all(&mut self, world: &World, estimate: Vec3) -> Vec<u64> {
        self.act_on(world, &world.observations(), estimate)
    }
}

/// The tallies of a reference policy over the episodes `ids` of the run `c`, played and
/// scored as the cluster plays and scores them (the same policy code as the agents', the
/// same planner as the world's).
pub fn reference_totals(
    c: &RunConfig,
    reference: Reference,
    ids: impl IntoIterator<Item = EpisodeId>,
) -> Result<Totals, WorldConfigError> {
    reference_totals_with(c, reference, ids, &mut || {})
}

/// [`reference_totals`], calling `played` after each episode (a progress bar's tick).
pub fn reference_totals_with(
    c: &RunConfig,
    reference: Reference,
    ids: impl IntoIterator<Item = EpisodeId>,
    played: &mut dyn FnMut(),
) -> Result<Totals, WorldConfigError> {
    let params = WorldParams::new(c)?;
    let mut players = ReferencePlayers::new(c, &params, reference);
    let mut totals = Totals::default();
    for id in ids {
        let score = play_joint(c, &params, id, |world, estimate| {
            players.act_all(world, estimate)
        })
        .expect("the policies choose from each agent's own action set");
        totals.add(&score.totals);
        played();
    }
    Ok(totals)
}

/// The run's per-epoch evaluation episodes.
pub fn eval_ids(c: &RunConfig) -> impl Iterator<Item = EpisodeId> + use<> {
    (0..c.epochs.eval_episodes as u64).map(EpisodeId::eval)
}

/// The run's final evaluation episodes (their own stream, see [`EpisodeId::final_eval`]).
pub fn final_ids(c: &RunConfig) -> impl Iterator<Item = EpisodeId> + use<> {
    (0..c.epochs.final_episodes as u64).map(EpisodeId::final_eval)
}

/// Mean positioning error (m) of the uniformly random policy over the run's evaluation
/// episodes: the reference a learned scheme is measured against.
pub fn random_policy_error(c: &RunConfig) -> Result<f64, WorldConfigError> {
    Ok(reference_totals(c, Reference::Random, eval_ids(c))?.mean_error_m())
}

/// Mean positioning error (m) of MODEL.md's formation heuristic over the run's evaluation
/// episodes: the classical baseline.
pub fn heuristic_policy_error(c: &RunConfig) -> Result<f64, WorldConfigError> {
    Ok(heuristic_policy_totals(c)?.mean_error_m())
}

/// The formation heuristic's tallies over the run's evaluation episodes, added up the way
/// the BS adds an epoch's (`mse_m2()` is `metrics.csv`'s MSE).
pub fn heuristic_policy_totals(c: &RunConfig) -> Result<Totals, WorldConfigError> {
    reference_totals(c, Reference::Heuristic, eval_ids(c))
}

/// A policy's score over the run's evaluation episodes.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// The mean over episodes of each episode's mean positioning error (m).
    pub mean_error_m: f64,
    /// The episodes' tallies added up, as the BS adds an epoch's.
    pub totals: Totals,
}

/// Mean positioning error (m) of `choose` over the run's evaluation episodes;
/// `begin(id)` runs before each episode (a learned policy starts its episode there).
pub fn evaluate(
    c: &RunConfig,
    params: &WorldParams,
    begin: impl FnMut(EpisodeId),
    choose: impl FnMut(usize, &[f32], Vec3) -> u64,
) -> f64 {
    evaluation(c, params, begin, choose).mean_error_m
}

/// [`evaluate`], with the episodes' tallies as well.
pub fn evaluation(
    c: &RunConfig,
    params: &WorldParams,
    mut begin: impl FnMut(EpisodeId),
    mut choose: impl FnMut(usize, &[f32], Vec3) -> u64,
) -> Evaluation {
    let n = c.epochs.eval_episodes as u64;
    let mut out = Evaluation::default();
    for e in 0..n {
        let id = EpisodeId::eval(e);
        begin(id);
        let score = play(c, params, id, &mut choose)
            .expect("the policies choose from each agent's own action set");
        out.mean_error_m += score.mean_error_m();
        out.totals.add(&score.totals);
    }
    out.mean_error_m /= n as f64;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_sim_world::geometry::predicted_mse;
    use armarl_sim_world::planner::LOST_SLOT_MSE_M2;

    #[test]
    fn shaping_terms_telescope_to_zero_over_an_episode() {
        let mut c = RunConfig::default_preset();
        c.reward.shaping = ShapingKind::Potential;
        c.reward.shaping_scale_m2 = 10.0;
        c.learning.gamma = 0.9;
        c.motion.episode_slots = 6;
        let mut s = super::Shaping::new(&c);
        let predicted = [
            Some(40.0),
            Some(30.0),
            None,
            Some(2e5),
            Some(12.0),
            Some(9.0),
        ];
        let terms: Vec<f64> = (0..6).map(|t| s.term(t, predicted[t])).collect();
        let discounted: f64 = terms.iter().rev().fold(0.0, |acc, &f| f + 0.9 * acc);
        assert!(discounted.abs() < 1e-12, "{terms:?}");
        // Closing in from 40 to 30 m² is credited in the slot it happens: γ·(−3) − (−4).
        assert!((terms[1] - (0.9 * -3.0 + 4.0)).abs() < 1e-12);
        // A prediction above the cap counts as the cap.
        assert!((terms[3] - (0.9 * -1e3 + 3.0)).abs() < 1e-9);
        c.reward.shaping = ShapingKind::Geometry;
        let mut g = super::Shaping::new(&c);
        let terms: Vec<f64> = (0..6).map(|t| g.term(t, predicted[t])).collect();
        assert_eq!(terms, [-4.0, -3.0, -3.0, -1e3, -1.2, -0.9]);
        c.reward.shaping = ShapingKind::None;
        let mut off = super::Shaping::new(&c);
        assert!((0..6).all(|t| off.term(t, predicted[t]) == 0.0));
    }

    /// A slot at the config's starting positions with exact ranges (σ 2 m) to a target at
    /// (500, 600, 500), and a world geometry of made-up values.
    fn exact_slot(c: &RunConfig) -> (Vec3, Vec3, Vec<RangeReport>, SlotGeometry) {
        let truth = Vec3::new(500.0, 600.0, 500.0);
        let active = Vec3::from(c.geometry.active_start);
        let reports: Vec<RangeReport> = c
            .geometry
            .passive_start
            .iter()
            .map(|p| {
                let q = Vec3::from(*p);
                RangeReport {
                    position: q,
                    range_m: (truth - active).norm() + (truth - q).norm(),
                    sigma_m: 2.0,
                }
            })
            .collect();
        let geometry = SlotGeometry {
            predicted_mse_m2: Some(10.0),
            active_to_target_m: 300.0,
            passive_to_target_m: 200.0,
            passive_to_bs_m: 900.0,
            shannon_bps_hz: 1.5,
            cellular_bps_hz: 0.6,
            floor_mse_m2: 0.5,
        };
        (truth, active, reports, geometry)
    }

    #[test]
    fn the_delivered_shaping_charges_a_drowned_report_and_a_lost_slot() {
        // Exact ranges, so ξ = 0 and only the shaping term differs between the slots.
        let mut c = RunConfig::default_preset();
        c.reward.shaping = ShapingKind::Delivered;
        c.reward.shaping_scale_m2 = 10.0;
        let (truth, active, reports, geometry) = exact_slot(&c);
        let mut s = EpisodeScore::new(&c, truth);
        for n in [4usize, 3, 2] {
            s.slot(&SlotFacts {
                active,
                delivered: &reports[..n],
                truth,
                sent: 4,
                missed: 0,
                violations: 0,
                geometry,
            });
        }
        let p = |n: usize| {
            predicted_mse(
                active,
                reports[..n].iter().map(|r| (r.position, r.sigma_m)),
                truth,
            )
            .unwrap()
        };
        assert!(p(3) > p(4), "a missing report worsens the geometry");
        // Not the world's all-reports geometry (10 m²): the delivered set's, and the
        // lost-slot cost with two reports. The third slot's ξ is the BS's extrapolation.
        let r = &s.rewards;
        assert!((f64::from(r[0]) + p(4) / 10.0).abs() < 1e-4, "{r:?}");
        assert!((f64::from(r[1]) + p(3) / 10.0).abs() < 1e-4, "{r:?}");
        assert!(f64::from(r[2]) <= -LOST_SLOT_MSE_M2 / 10.0, "{r:?}");
    }

    #[test]
    fn the_score_is_0_at_straight_1_at_the_oracle_and_falls_as_the_mse_rises() {
        let (straight, oracle) = (120.0, 20.0);
        assert_eq!(score(straight, straight, oracle), 0.0);
        assert_eq!(score(oracle, straight, oracle), 1.0);
        let mut last = f64::INFINITY;
        for mse in [5.0, 20.0, 60.0, 120.0, 500.0] {
            let s = score(mse, straight, oracle);
            assert!(s < last, "{mse}: {s} after {last}");
            last = s;
        }
        assert!(
            score(500.0, straight, oracle) < 0.0,
            "worse than straight is below 0"
        );
        assert!(score(50.0, 20.0, 20.0).is_nan(), "no scale without a gap");
    }

    #[test]
    fn the_oracle_is_never_worse_than_straight_on_the_same_episodes() {
        // Scored by the BS's own estimator, as the cluster scores them.
        let mut c = RunConfig::default_preset();
        c.epochs.eval_episodes = 12;
        let ids = || eval_ids(&c);
        let straight = reference_totals(&c, Reference::Straight, ids()).unwrap();
        let independent = reference_totals(&c, Reference::OracleIndependent, ids()).unwrap();
        let oracle = reference_totals(&c, Reference::Oracle, ids()).unwrap();
        assert_eq!(straight.slots, oracle.slots);
        assert!(
            oracle.sq_error_sum_m2 <= straight.sq_error_sum_m2
                && independent.sq_error_sum_m2 <= straight.sq_error_sum_m2,
            "oracle {} independent {} straight {}",
            oracle.mse_m2(),
            independent.mse_m2(),
            straight.mse_m2()
        );
        // Its geometry, too, whatever the estimator made of it.
        assert!(oracle.predicted_mse_m2() < straight.predicted_mse_m2());
    }

    #[test]
    fn a_final_evaluation_reads_back_what_it_wrote() {
        let c = RunConfig::default_preset();
        let t = reference_totals(&c, Reference::Straight, final_ids(&c).take(3)).unwrap();
        let e = FinalEvaluation::of(&t);
        let back = FinalEvaluation::parse(&e.csv()).unwrap();
        assert_eq!(back.csv(), e.csv());
        assert_eq!(back.episodes, 3);
        assert_eq!(FinalEvaluation::parse("episodes\n1,2\n"), None);
    }

    #[test]
    fn the_quantiles_interpolate_between_order_statistics() {
        let v = [4.0, 1.0, 3.0, 2.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert!((quantile(&v, 0.95) - 4.8).abs() < 1e-12);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn diagnostics_split_the_mse_by_the_reports_that_arrived() {
        let c = RunConfig::default_preset();
        let mut s = EpisodeScore::new(&c, Vec3::new(500.0, 600.0, 500.0));
        let (truth, active, reports, geometry) = exact_slot(&c);
        for n in [4usize, 3, 1] {
            s.slot(&SlotFacts {
                active,
                delivered: &reports[..n],
                truth,
                sent: 4,
                missed: 4 - n as u64,
                violations: 0,
                geometry,
            });
        }
        let t = &s.totals;
        assert_eq!(t.slots_by_delivered, [1, 1, 1]);
        let d = Diagnostics::of(t);
        assert!(
            d.mse_4plus_m2 < 1e-6 && d.mse_3_m2 < 1e-6,
            "exact ranges: {d:?}"
        );
        assert_eq!(d.share_2minus, 1.0 / 3.0);
        assert_eq!(d.predicted_mse_m2, 10.0);
        assert_eq!(d.passive_to_bs_m, 900.0);
        assert_eq!((d.shannon_bps_hz, d.cellular_bps_hz), (1.5, 0.6));
        // The world's floor is passed through; the tracker has no turn model.
        assert_eq!(d.floor_mse_m2, 0.5);
        assert!(d.turn_probability.is_nan());
        assert_eq!(t.episode_sq_errors_m2.len(), 1);
        // The bucket MSEs, weighted by their shares, add up to the MSE.
        let parts = d.mse_4plus_m2 * d.share_4plus
            + d.mse_3_m2 * d.share_3
            + d.mse_2minus_m2 * d.share_2minus;
        assert!((parts - t.mse_m2()).abs() < 1e-9 * t.mse_m2().max(1.0));
    }
}
