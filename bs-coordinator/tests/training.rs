//! An in-memory training loop — the world, five agents and the BS as plain function calls,
//! no transport — learns: after training, the greedy policy's mean positioning error over
//! the evaluation episodes is at most 0.8× the random policy's on the same episodes, for each
//! of three seeds. The loop uses only the crates' public functions.

mod common;

use armarl_agents::policy::{HeuristicPolicy, RandomPolicy};
use armarl_agents::{Agent, AgentConfig};
use armarl_bs_coordinator::learner::{BsConfig, BsLearner};
use armarl_bs_coordinator::positioning::{Positioner, SolveOptions};
use armarl_bs_coordinator::reward::reward;
use armarl_protocol::RunConfig;
use armarl_protocol::config::Algo;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::sensing::SensingModel;
use armarl_sim_world::{Vec3, World, WorldParams};

/// Training episodes per seed.
const EPISODES: u64 = 2000;

/// A reduced config that trains in a CI-friendly time: 3 movements (heading −30°, 0, +30°,
/// level) and 4 ports, 10-slot episodes, a 2000-bit report (the deadline threshold rises to
/// about −13 dB, so the port choice decides most deliveries), a smaller network, a penalty
/// of 1 per violation and the error term clipped at 30 m.
fn reduced(seed: u64) -> RunConfig {
    let mut c = RunConfig::default_preset();
    c.seeds.seed = seed;
    c.motion.heading_changes_deg = vec![-30.0, 0.0, 30.0];
    c.motion.climb_angles_deg = vec![0.0];
    c.motion.episode_slots = 10;
    c.fas.ports = 4;
    c.report.payload_bits = 2000.0;
    c.reward.penalty = 1.0;
    c.reward.xi_clip_m = 30.0;
    let l = &mut c.learning;
    l.algo = Algo::Ar;
    l.hidden = 32;
    l.coordinator_dim = 32;
    l.mixer_embed = 16;
    l.batch_episodes = 16;
    l.lr = 1e-3;
    l.eps_anneal_steps = 5_000;
    l.target_sync_updates = 100;
    c.epochs.eval_episodes = 40;
    c.validate().expect("the reduced config is valid");
    c
}

/// Plays one episode with `choose(k, obs, û)` as agent k's policy (`û` the BS's latest
/// estimate); returns the rewards and the mean positioning error (m).
fn play(
    c: &RunConfig,
    params: &WorldParams,
    seed: u64,
    id: EpisodeId,
    mut choose: impl FnMut(usize, &[f32], Vec3) -> u64,
) -> (Vec<f32>, f64) {
    let mut world = World::new(params.clone(), seed, id);
    let passive = &world.state().uavs[1..];
    let centroid = passive.iter().fold(Vec3::zeros(), |s, u| s + u.position) / passive.len() as f64;
    let mut positioner = Positioner::new(
        SensingModel::new(&c.sensing),
        SolveOptions::from(&c.estimator),
        centroid,
    );
    let mut rewards = Vec::new();
    let mut error = 0.0;
    while !world.is_done() {
        let obs = world.observations();
        let estimate = positioner.previous();
        let actions: Vec<u64> = obs
            .iter()
            .enumerate()
            .map(|(k, o)| choose(k, o, estimate))
            .collect();
        let out = world.step(&actions).expect("agents choose valid actions");
        let delivered = out.delivered().map(|r| (r.position, r.estimate_m));
        let estimate = positioner.estimate(out.active_position, delivered);
        let xi = (estimate.position - out.truth).norm();
        error += xi;
        rewards.push(reward(&c.reward, xi, out.violations.total()) as f32);
    }
    (rewards, error / params.episode_slots as f64)
}

/// Mean error of `choose` over the evaluation episodes; `begin(id)` starts each episode.
fn evaluate(
    c: &RunConfig,
    params: &WorldParams,
    mut begin: impl FnMut(EpisodeId),
    mut choose: impl FnMut(usize, &[f32], Vec3) -> u64,
) -> f64 {
    let n = c.epochs.eval_episodes as u64;
    let mut total = 0.0;
    for e in 0..n {
        let id = EpisodeId::eval(e);
        begin(id);
        total += play(c, params, c.seeds.eval_seed, id, &mut choose).1;
    }
    total / n as f64
}

/// One update: the agents' forward halves, the BS's update, the agents' backward halves.
fn update(agents: &mut [Agent<f32>], bs: &mut BsLearner<f32>, ids: &[EpisodeId]) {
    let tensors = common::forward_all(agents, ids);
    let batches = common::batches(&tensors);
    let update = bs.update(ids, &batches).expect("a finite update");
    for (a, (dq, dchi)) in agents
        .iter_mut()
        .zip(update.output.dq.iter().zip(&update.output.dchi))
    {
        a.update_backward(dq, dchi).expect("the BS's gradients fit");
        if update.sync_targets {
            a.sync_target();
        }
    }
}

/// Trains `ar` on `c` and returns the greedy policy's evaluation error.
fn train_and_evaluate(c: &RunConfig) -> f64 {
    let params = WorldParams::new(c).expect("valid config");
    let mut agents: Vec<Agent<f32>> = (0..c.uav_count())
        .map(|k| Agent::new(AgentConfig::from_run(c, k)))
        .collect();
    let mut bs = BsLearner::<f32>::new(BsConfig::from_run(c));
    for e in 0..EPISODES {
        let id = EpisodeId::train(e);
        agents.iter_mut().for_each(|a| a.begin_episode(id, true));
        let (rewards, _) = play(c, &params, c.seeds.seed, id, |k, o, _| {
            agents[k].act(o).expect("valid observation")
        });
        for a in agents.iter_mut() {
            a.end_episode().expect("a full episode");
        }
        bs.store_episode(id, rewards);
        if let Some(ids) = bs.sample_batch() {
            update(&mut agents, &mut bs, &ids);
        }
    }
    let agents = std::cell::RefCell::new(agents);
    evaluate(
        c,
        &params,
        |id| {
            for a in agents.borrow_mut().iter_mut() {
                a.begin_episode(id, false);
            }
        },
        |k, o, _| agents.borrow_mut()[k].act(o).expect("valid observation"),
    )
}

fn random_error(c: &RunConfig) -> f64 {
    let params = WorldParams::new(c).expect("valid config");
    let mut policies: Vec<RandomPolicy> = (0..c.uav_count())
        .map(|k| RandomPolicy::new(c.seeds.seed, k, params.actions.count(k)))
        .collect();
    evaluate(c, &params, |_| {}, |k, _, _| policies[k].act())
}

fn heuristic_error(c: &RunConfig) -> f64 {
    let params = WorldParams::new(c).expect("valid config");
    let mut policies: Vec<HeuristicPolicy> = (0..c.uav_count())
        .map(|k| HeuristicPolicy::new(c, k))
        .collect();
    evaluate(c, &params, |_| {}, |k, o, u| policies[k].act(o, u))
}

#[test]
fn the_heuristic_beats_the_random_policy_on_the_default_config() {
    // The classical baseline: fly a formation around the BS's estimate, take the best port.
    for seed in [1, 2] {
        let mut c = RunConfig::default_preset();
        c.seeds.seed = seed;
        c.epochs.eval_episodes = 40;
        let random = random_error(&c);
        let heuristic = heuristic_error(&c);
        eprintln!(
            "seed {seed}: random {random:.3} m, heuristic {heuristic:.3} m ({:.3}×)",
            heuristic / random
        );
        assert!(
            heuristic <= 0.8 * random,
            "seed {seed}: {heuristic} m vs {random} m"
        );
    }
}

#[test]
fn ar_learns_to_beat_the_random_policy_on_three_seeds() {
    for seed in [1, 2, 3] {
        let c = reduced(seed);
        let random = random_error(&c);
        let learned = train_and_evaluate(&c);
        eprintln!(
            "seed {seed}: random {random:.3} m, learned {learned:.3} m ({:.3}×)",
            learned / random
        );
        assert!(
            learned <= 0.8 * random,
            "seed {seed}: learned {learned} m vs random {random} m"
        );
    }
}
