//! What the BS makes of one episode, slot by slot: the estimate from the reports that
//! arrived, the positioning error against the truth, the reward, and the tallies of the
//! epoch's metrics. The BS role feeds it from the wire; [`play`] feeds it from an
//! in-memory world, for the reference policies and the learner's tests.

use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::sensing::SensingModel;
use armarl_sim_world::{Vec3, World, WorldParams};

use armarl_agents::policy::{HeuristicPolicy, RandomPolicy};
use armarl_sim_world::StepError;
use armarl_sim_world::world::WorldConfigError;

use crate::positioning::{Positioner, SolveOptions};
use crate::reward::reward;

/// Tallies of one episode, or of several added together: what an epoch's metrics are
/// computed from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Totals {
    pub episodes: u64,
    pub slots: u64,
    pub error_sum_m: f64,
    pub sq_error_sum_m2: f64,
    pub reward_sum: f64,
    /// Reports sent, and those that missed their deadline.
    pub reports: u64,
    pub missed: u64,
    pub violations: u64,
}

impl Totals {
    /// Adds another set of tallies (an episode's to an epoch's).
    pub fn add(&mut self, o: &Totals) {
        self.episodes += o.episodes;
        self.slots += o.slots;
        self.error_sum_m += o.error_sum_m;
        self.sq_error_sum_m2 += o.sq_error_sum_m2;
        self.reward_sum += o.reward_sum;
        self.reports += o.reports;
        self.missed += o.missed;
        self.violations += o.violations;
    }

    pub fn mean_error_m(&self) -> f64 {
        self.error_sum_m / self.slots.max(1) as f64
    }

    pub fn mse_m2(&self) -> f64 {
        self.sq_error_sum_m2 / self.slots.max(1) as f64
    }

    pub fn mean_reward(&self) -> f64 {
        self.reward_sum / self.slots.max(1) as f64
    }

    /// Share of the reports that missed their deadline.
    pub fn miss_rate(&self) -> f64 {
        self.missed as f64 / self.reports.max(1) as f64
    }

    pub fn violations_per_episode(&self) -> f64 {
        self.violations as f64 / self.episodes.max(1) as f64
    }
}

/// One episode's running score.
#[derive(Debug, Clone)]
pub struct EpisodeScore {
    positioner: Positioner,
    reward_config: armarl_protocol::config::Reward,
    pub rewards: Vec<f32>,
    pub totals: Totals,
}

impl EpisodeScore {
    /// An episode whose first estimate starts from `initial`.
    pub fn new(c: &RunConfig, initial: Vec3) -> Self {
        Self {
            positioner: Positioner::new(
                SensingModel::new(&c.sensing),
                SolveOptions::from(&c.estimator),
                initial,
            ),
            reward_config: c.reward.clone(),
            rewards: Vec::with_capacity(c.motion.episode_slots),
            totals: Totals {
                episodes: 1,
                ..Totals::default()
            },
        }
    }

    /// The estimate the next slot's agents act on.
    pub fn estimate(&self) -> Vec3 {
        self.positioner.previous()
    }

    /// Scores one slot; returns the new estimate.
    pub fn slot(
        &mut self,
        active: Vec3,
        delivered: impl IntoIterator<Item = (Vec3, f64)>,
        truth: Vec3,
        sent: u64,
        missed: u64,
        violations: u32,
    ) -> Vec3 {
        let estimate = self.positioner.estimate(active, delivered).position;
        let xi = (estimate - truth).norm();
        let r = reward(&self.reward_config, xi, violations) as f32;
        let t = &mut self.totals;
        t.error_sum_m += xi;
        t.sq_error_sum_m2 += xi * xi;
        t.reward_sum += f64::from(r);
        t.slots += 1;
        t.reports += sent;
        t.missed += missed;
        t.violations += u64::from(violations);
        self.rewards.push(r);
        estimate
    }

    pub fn mean_error_m(&self) -> f64 {
        self.totals.mean_error_m()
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
    let mut world = World::for_episode(params.clone(), &c.seeds, id);
    let mut score = EpisodeScore::new(c, world.passive_centroid());
    while !world.is_done() {
        let obs = world.observations();
        let estimate = score.estimate();
        let actions: Vec<u64> = obs
            .iter()
            .enumerate()
            .map(|(k, o)| choose(k, o, estimate))
            .collect();
        let out = world.step(&actions)?;
        score.slot(
            out.active_position,
            out.delivered().map(|r| (r.position, r.estimate_m)),
            out.truth,
            out.reports.len() as u64,
            u64::from(out.violations.deadline),
            out.violations.total(),
        );
    }
    Ok(score)
}

/// Mean positioning error (m) of the uniformly random policy over the run's evaluation
/// episodes: the reference a learned scheme is measured against.
pub fn random_policy_error(c: &RunConfig) -> Result<f64, WorldConfigError> {
    let params = WorldParams::new(c)?;
    let mut policies: Vec<RandomPolicy> = (0..c.uav_count())
        .map(|k| RandomPolicy::new(c.seeds.seed, k, params.actions.count(k)))
        .collect();
    Ok(evaluate(c, &params, |_| {}, |k, _, _| policies[k].act()))
}

/// Mean positioning error (m) of MODEL.md's formation heuristic over the run's evaluation
/// episodes: the classical baseline.
pub fn heuristic_policy_error(c: &RunConfig) -> Result<f64, WorldConfigError> {
    Ok(heuristic_evaluation(c)?.mean_error_m)
}

/// The formation heuristic's tallies over the run's evaluation episodes, added up the way
/// the BS adds an epoch's (`mse_m2()` is `metrics.csv`'s MSE).
pub fn heuristic_policy_totals(c: &RunConfig) -> Result<Totals, WorldConfigError> {
    Ok(heuristic_evaluation(c)?.totals)
}

fn heuristic_evaluation(c: &RunConfig) -> Result<Evaluation, WorldConfigError> {
    let params = WorldParams::new(c)?;
    let mut policies: Vec<HeuristicPolicy> = (0..c.uav_count())
        .map(|k| HeuristicPolicy::new(c, k))
        .collect();
    Ok(evaluation(
        c,
        &params,
        |_| {},
        |k, o, u| policies[k].act(o, u),
    ))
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
