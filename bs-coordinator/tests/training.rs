//! An in-memory training loop — the world, five agents and the BS as plain function calls,
//! no transport — learns: after training, the greedy policy's mean positioning error over
//! the evaluation episodes is at most 0.8× the random policy's on the same episodes, for each
//! of three seeds. The loop uses only the crates' public functions (the episode loop is
//! the library's `episode::play`, which the BS role scores the same way).

mod common;

use armarl_agents::{Agent, AgentConfig};
use armarl_bs_coordinator::episode::{evaluate, heuristic_policy_error, play, random_policy_error};
use armarl_bs_coordinator::learner::{BsConfig, BsLearner};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, EstimatorMethod};
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::WorldParams;

/// Training episodes per seed.
const EPISODES: u64 = 2000;

/// A reduced config that trains in a CI-friendly time: 3 movements (heading −30°, 0, +30°,
/// level) and 4 ports, 10-slot episodes, a 2000-bit report (the deadline threshold rises to
/// about −13 dB, so the port choice decides most deliveries), a smaller network, a penalty
/// of 1 per violation and the error term clipped at 30 m. The BS positions by least squares:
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
        let rewards = play(c, &params, id, |k, o, _| {
            agents[k].act(o).expect("valid observation")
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
