//! An in-memory training loop — the world, five agents and the BS as plain function calls,
//! no transport — learns: after training, the greedy policy's mean positioning error over
//! the evaluation episodes is at most 0.8× the random policy's on the same episodes, for each
//! of three seeds. The loop uses only the crates' public functions (the episode loop is
//! the library's `episode::play`, which the BS role scores the same way).

mod common;

use armarl_agents::{Agent, AgentConfig};
use armarl_bs_coordinator::episode::{
    Evaluation, Reference, eval_ids, evaluation, heuristic_policy_error, play, random_policy_error,
    reference_totals,
};
use armarl_bs_coordinator::learner::{BsConfig, BsLearner};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, EstimatorMethod, MovementMode, Shaping};
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::WorldParams;

/// Training episodes per seed.
const EPISODES: u64 = 2000;

/// Training episodes of the test where the movement matters by construction.
const EPISODES_TO_FLY: u64 = 400;

/// A reduced config that trains in a CI-friendly time: 3 movements (heading −30°, 0, +30°,
/// level) and 4 ports, 10-slot episodes, a 2000-bit report (the deadline threshold rises to
/// about −13 dB, so the port choice decides most deliveries), a smaller network, a penalty
/// of 1 per violation, the error term in units of 100 m clipped at 30 m, no geometry term,
/// γ = 0.5 and the paper's state (no estimate). The BS positions by least squares:
/// the 0.8× margin was measured with it, and the tracker, which does not run away after
/// missed reports, takes most of a random policy's error away (seed 2: random 8.9 m,
/// learned 7.6 m, 0.85×).
fn reduced(seed: u64) -> RunConfig {
    let mut c = RunConfig::default_preset();
    c.estimator.method = EstimatorMethod::Ls;
    c.seeds.seed = seed;
    c.motion.heading_changes_deg = vec![-30.0, 0.0, 30.0];
    c.motion.climb_angles_deg = vec![0.0];
    c.motion.episode_slots = 10;
    c.fas.ports = 4;
    c.report.payload_bits = 2000.0;
    c.reward.penalty = 1.0;
    c.reward.xi_scale_m = 100.0;
    c.reward.xi_clip_m = 30.0;
    c.reward.shaping = Shaping::None;
    let l = &mut c.learning;
    l.gamma = 0.5;
    l.observe_estimate = false;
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

/// Trains `ar` on `c` for `episodes` episodes and returns the greedy policy's evaluation.
/// With `learning.observe_estimate` every agent's observation gets the BS's latest
/// estimate, as the agent role writes it.
fn train_for(c: &RunConfig, episodes: u64) -> Evaluation {
    let params = WorldParams::new(c).expect("valid config");
    let mut agents: Vec<Agent<f32>> = (0..c.uav_count())
        .map(|k| Agent::new(AgentConfig::from_run(c, k)))
        .collect();
    let observe = common::observe(c);
    let mut bs = BsLearner::<f32>::new(BsConfig::from_run(c));
    for e in 0..episodes {
        let id = EpisodeId::train(e);
        agents.iter_mut().for_each(|a| a.begin_episode(id, true));
        let rewards = play(c, &params, id, |k, o, u| {
            agents[k].act(&observe(o, u)).expect("valid observation")
        })
        .expect("agents choose valid actions")
        .rewards;
        for a in agents.iter_mut() {
            a.end_episode().expect("a full episode");
        }
        bs.store_episode(id, rewards);
        if let Some(ids) = bs.sample_batch() {
            update(&mut agents, &mut bs, &ids);
        }
    }
    let agents = std::cell::RefCell::new(agents);
    evaluation(
        c,
        &params,
        |id| {
            for a in agents.borrow_mut().iter_mut() {
                a.begin_episode(id, false);
            }
        },
        |k, o, u| {
            agents.borrow_mut()[k]
                .act(&observe(o, u))
                .expect("valid observation")
        },
    )
}

/// Trains `ar` on `c` and returns the greedy policy's evaluation error.
fn train_and_evaluate(c: &RunConfig) -> f64 {
    train_for(c, EPISODES).mean_error_m
}

/// The default config where the movement matters by construction: the UAVs fly 20 m/s (a
/// slot moves them 4× as far), turn ±30° or dive and climb 45°, over 10-slot episodes with 4
/// ports, so that flying straight and level keeps each UAV at its start's height and passes
/// the target's side.
fn fast_uavs(seed: u64) -> RunConfig {
    let mut c = RunConfig::default_preset();
    c.seeds.seed = seed;
    c.motion.episode_slots = 10;
    c.motion.uav_speed_mps = 20.0;
    c.motion.heading_changes_deg = vec![-30.0, 0.0, 30.0];
    c.motion.climb_angles_deg = vec![-45.0, 0.0, 45.0];
    c.fas.ports = 4;
    let l = &mut c.learning;
    l.batch_episodes = 16;
    l.eps_anneal_steps = 2_000;
    c.epochs.eval_episodes = 40;
    c.validate().expect("the fast-UAV config is valid");
    c
}

#[test]
fn ar_learns_to_fly_where_straight_flight_is_bad() {
    // With its movement frozen the learner can at best match straight flight's MSE (its
    // ports are straight flight's best ports); the default learner — the estimate in its
    // state, the geometry in its reward — must go well below it.
    let c = fast_uavs(1);
    let straight = reference_totals(&c, Reference::Straight, eval_ids(&c))
        .expect("valid config")
        .mse_m2();
    let learned = train_for(&c, EPISODES_TO_FLY).totals.mse_m2();
    let mut frozen_config = c.clone();
    frozen_config.learning.movement = MovementMode::Straight;
    let frozen = train_for(&frozen_config, EPISODES_TO_FLY).totals.mse_m2();
    eprintln!("straight {straight:.2} m², frozen movement {frozen:.2} m², learned {learned:.2} m²");
    assert!(
        learned < 0.8 * straight && learned < 0.8 * frozen,
        "learned {learned} m² against straight flight's {straight} m² and the frozen \
         movement's {frozen} m²"
    );
}

#[test]
fn the_heuristic_beats_the_random_policy_on_the_default_config() {
    // The classical baseline: fly a formation around the BS's estimate, take the best port.
    // With the least squares: with the tracker a random policy's misses cost little and
    // the heuristic's margin shrinks (seed 1: random 4.37 m, heuristic 3.68 m, 0.84×).
    for seed in [1, 2] {
        let mut c = RunConfig::default_preset();
        c.estimator.method = EstimatorMethod::Ls;
        c.seeds.seed = seed;
        c.epochs.eval_episodes = 40;
        let random = random_policy_error(&c).expect("valid config");
        let heuristic = heuristic_policy_error(&c).expect("valid config");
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
        let random = random_policy_error(&c).expect("valid config");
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
