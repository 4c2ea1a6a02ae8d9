//! The BS learner: the mixer against the reference, finite-difference checks of the
//! coordinator and each mixer, the weighted loss, and the exactness of the training split.

mod common;

use armarl_agents::{Agent, AgentConfig, AgentTensors};
use armarl_bs_coordinator::learner::coordinator::{
    Coordinator, CoordinatorCache, CoordinatorConfig,
};
use armarl_bs_coordinator::learner::mixer::{Mixer, MixerCache};
use armarl_bs_coordinator::learner::{AgentBatch, BsConfig, BsError, BsLearner, Mixing};
use armarl_nn::gradcheck::{assert_close, max_relative_error, max_relative_error_input, reference};
use armarl_nn::{Module, Param, Real};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, Csi, Split};
use armarl_protocol::ids::EpisodeId;
use rand::SeedableRng;

fn set(p: &mut Param<f64>, v: Vec<f64>) {
    assert_eq!(p.value.len(), v.len(), "{}", p.name);
    p.value = v;
}

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(0)
}

fn pattern(n: usize, seed: f64) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 * (0.7 * i as f64 + seed).sin())
        .collect()
}

fn weighted_sum(y: &[f64], g: &[f64]) -> f64 {
    y.iter().zip(g).map(|(a, b)| a * b).sum()
}

#[test]
fn mixer_matches_the_reference() {
    let mut m = Mixer::<f64>::new("mixer", 3, 4, 2, &mut rng());
    for (layer, name) in [
        (&mut m.hyper_w1, "hyper_w1"),
        (&mut m.hyper_b1, "hyper_b1"),
        (&mut m.hyper_w2, "hyper_w2"),
        (&mut m.v1, "v1"),
        (&mut m.v2, "v2"),
    ] {
        set(
            &mut layer.weight,
            reference(&format!("mixer.{name}.weight")),
        );
        set(&mut layer.bias, reference(&format!("mixer.{name}.bias")));
    }
    let (q, s, g) = (
        reference("mixer.q"),
        reference("mixer.s"),
        reference("mixer.g"),
    );
    let mut cache = MixerCache::default();
    let q_tot = m.forward(&q, &s, 2, &mut cache);
    assert_close(&q_tot, &reference("mixer.q_tot"), "q_tot");
    m.zero_grad();
    let (dq, ds) = m.backward(&q, &s, &cache, &g);
    assert_close(&dq, &reference("mixer.grad.q"), "dq");
    assert_close(&ds, &reference("mixer.grad.s"), "ds");
    m.visit(&mut |p| {
        let key = format!("mixer.grad.{}", p.name.trim_start_matches("mixer."));
        assert_close(&p.grad, &reference(&key), &key);
    });
}

#[test]
fn mixer_weights_are_non_negative_so_q_g_is_monotone() {
    let m = Mixer::<f64>::new("mixer", 3, 4, 5, &mut rng());
    let s = pattern(4, 0.2);
    let mut q = pattern(3, 1.0);
    let base = m.forward(&q, &s, 1, &mut MixerCache::default())[0];
    for k in 0..3 {
        q[k] += 0.5;
        assert!(m.forward(&q, &s, 1, &mut MixerCache::default())[0] >= base);
        q[k] -= 0.5;
    }
}

#[test]
fn mixer_gradients_match_finite_differences() {
    let (n, k, sd, e) = (6, 5, 7, 3);
    let mut m = Mixer::<f64>::new("mixer", k, sd, e, &mut rng());
    let q = pattern(n * k, 0.4);
    let s = pattern(n * sd, 1.9);
    let g = pattern(n, 2.9);
    let run = |m: &Mixer<f64>, q: &[f64], s: &[f64]| {
        weighted_sum(&m.forward(q, s, n, &mut MixerCache::default()), &g)
    };
    let mut cache = MixerCache::default();
    m.forward(&q, &s, n, &mut cache);
    m.zero_grad();
    let (dq, ds) = m.backward(&q, &s, &cache, &g);
    let grads = m.flat_grads();
    assert!(max_relative_error(&mut m, &grads, 1e-6, 1e-7, |m| run(m, &q, &s)) < 1e-6);
    assert!(max_relative_error_input(&q, &dq, 1e-6, 1e-7, |q| run(&m, q, &s)) < 1e-6);
    assert!(max_relative_error_input(&s, &ds, 1e-6, 1e-7, |s| run(&m, &q, s)) < 1e-6);
}

#[test]
fn coordinator_gradients_match_finite_differences() {
    // 2 episodes, 4 slots, 3 agents, χ of 5, model dim 4 with 2 heads, band 2.
    let (b, t, k, h) = (2, 4, 3, 5);
    let shape = CoordinatorConfig {
        agents: k,
        slots: t,
        chi_dim: h,
        dim: 4,
        heads: 2,
        band: 2,
    };
    let mut c = Coordinator::<f64>::new("coordinator", &shape, &mut rng());
    let chi = pattern(b * t * k * h, 0.6);
    let g = pattern(b * t * 4, 3.3);
    let run = |c: &Coordinator<f64>, chi: &[f64]| {
        weighted_sum(&c.forward(chi, b, &mut CoordinatorCache::default()), &g)
    };
    let mut cache = CoordinatorCache::default();
    c.forward(&chi, b, &mut cache);
    c.zero_grad();
    let d_chi = c.backward(&chi, &cache, &g);
    let grads = c.flat_grads();
    // Attention's key bias has a zero gradient (a shift of every score of a query): its
    // central difference is pure round-off, hence the floor of 1e-4.
    let e = max_relative_error(&mut c, &grads, 1e-6, 1e-4, |c| run(c, &chi));
    assert!(e < 1e-5, "parameters: {e}");
    let e = max_relative_error_input(&chi, &d_chi, 1e-6, 1e-6, |x| run(&c, x));
    assert!(e < 1e-5, "inputs: {e}");
}

/// A tiny run config: 2×2 movements, 2 ports, 4 slots, χ of 4, batch 2.
fn tiny(algo: Algo) -> RunConfig {
    let mut c = RunConfig::default_preset();
    c.motion.heading_changes_deg = vec![-30.0, 30.0];
    c.motion.climb_angles_deg = vec![0.0, 30.0];
    c.motion.episode_slots = 4;
    c.fas.ports = 2;
    c.fas.csi = Csi::Aod;
    let l = &mut c.learning;
    l.algo = algo;
    l.hidden = 4;
    l.coordinator_dim = 4;
    l.coordinator_heads = 2;
    l.history_slots = 2;
    l.mixer_embed = 3;
    l.batch_episodes = 2;
    c.validate().expect("tiny config is valid");
    c
}

/// Agents in f64 with two recorded training episodes of synthetic observations, and a BS
/// learner with those episodes' rewards.
fn setup(algo: Algo) -> (Vec<Agent<f64>>, BsLearner<f64>, Vec<EpisodeId>, Vec<f64>) {
    setup_with(tiny(algo))
}

/// Agent `a` acts training episode `id` (the `e`-th) on 4 slots of synthetic observations;
/// returns what it keeps of it with the acting split.
fn act_episode<T: Real>(a: &mut Agent<T>, id: EpisodeId, e: usize) -> Option<AgentTensors<T>> {
    a.begin_episode(id, true);
    for s in 0..4 {
        let obs: Vec<f32> = pattern(a.config.obs_dim, (e * 10 + s + a.config.index * 3) as f64)
            .iter()
            .map(|&v| v as f32)
            .collect();
        a.act(&obs).unwrap();
    }
    a.end_episode().unwrap()
}

fn setup_with(c: RunConfig) -> (Vec<Agent<f64>>, BsLearner<f64>, Vec<EpisodeId>, Vec<f64>) {
    let mut agents: Vec<Agent<f64>> = (0..c.uav_count())
        .map(|k| Agent::new(AgentConfig::from_run(&c, k)))
        .collect();
    let mut bs = BsLearner::<f64>::new(BsConfig::from_run(&c));
    let ids = vec![EpisodeId::train(0), EpisodeId::train(1)];
    let mut rewards = Vec::new();
    for (e, id) in ids.iter().enumerate() {
        for a in agents.iter_mut() {
            act_episode(a, *id, e);
        }
        let r: Vec<f32> = (0..4).map(|s| -0.3 - 0.1 * (s + e) as f32).collect();
        rewards.extend(r.iter().map(|&x| f64::from(x)));
        bs.store_episode(*id, r);
    }
    (agents, bs, ids, rewards)
}

fn composed_loss(
    agents: &mut [Agent<f64>],
    bs: &mut BsLearner<f64>,
    ids: &[EpisodeId],
    rewards: &[f64],
) -> f64 {
    let tensors = common::forward_all(agents, ids);
    let batches = common::batches(&tensors);
    bs.loss_and_grads(rewards, &batches).unwrap().loss
}

/// Central differences of the composed loss with respect to a flat parameter vector.
fn numeric_grad(values: &[f64], h: f64, mut set_and_eval: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut x = values.to_vec();
    let mut out = vec![0.0; values.len()];
    for i in 0..values.len() {
        x[i] = values[i] + h;
        let up = set_and_eval(&x);
        x[i] = values[i] - h;
        let down = set_and_eval(&x);
        x[i] = values[i];
        out[i] = (up - down) / (2.0 * h);
    }
    set_and_eval(values);
    out
}

/// Below a thousandth of the largest component, a central difference's round-off (about
/// 1e-10 absolute here) dominates its value: such components are compared against that
/// floor instead of their own size.
fn scale_floor(g: &[f64]) -> f64 {
    1e-3 * g.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The largest componentwise relative difference, `|a − b| / max(|a|, |b|, floor)`.
fn max_rel(a: &[f64], b: &[f64], floor: f64) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(floor))
        .fold(0.0, f64::max)
}

#[test]
fn the_split_is_exact() {
    for algo in [
        Algo::Ar,
        Algo::NoTransformer,
        Algo::Vd,
        Algo::Iql,
        Algo::NoRnn,
    ] {
        let (mut agents, mut bs, ids, rewards) = setup(algo);
        // Make the target networks differ from the online ones, as after training.
        for a in agents.iter_mut() {
            let v: Vec<f64> = a
                .target
                .flat_values()
                .iter()
                .map(|x| x * 0.9 + 0.01)
                .collect();
            a.target.set_flat_values(&v);
        }
        // The split: the BS's gradients, then each agent's own backward.
        let tensors = common::forward_all(&mut agents, &ids);
        let batches = common::batches(&tensors);
        let out = bs.loss_and_grads(&rewards, &batches).unwrap();
        let bs_grads = bs.online.flat_grads();
        let mut agent_grads = Vec::new();
        for (a, (dq, dchi)) in agents.iter_mut().zip(out.dq.iter().zip(&out.dchi)) {
            a.backward(dq, dchi).unwrap();
            agent_grads.push(a.online.flat_grads());
        }
        // The whole loss, composed, differentiated numerically.
        for k in 0..agents.len() {
            let base = agents[k].online.flat_values();
            let numeric = numeric_grad(&base, 1e-6, |x| {
                agents[k].online.set_flat_values(x);
                composed_loss(&mut agents, &mut bs, &ids, &rewards)
            });
            let e = max_rel(&agent_grads[k], &numeric, scale_floor(&numeric));
            assert!(e < 1e-5, "{algo:?}: agent {k}: relative error {e}");
        }
        if !bs_grads.is_empty() {
            let base = bs.online.flat_values();
            let numeric = numeric_grad(&base, 1e-6, |x| {
                bs.online.set_flat_values(x);
                composed_loss(&mut agents, &mut bs, &ids, &rewards)
            });
            let e = max_rel(&bs_grads, &numeric, scale_floor(&numeric));
            assert!(e < 1e-5, "{algo:?}: BS (Φ, Θ): relative error {e}");
        }
    }
}

#[test]
fn the_shared_port_scorer_is_differentiated_exactly() {
    // `ports` observations: each passive agent's factorised head adds α·g_n to port n.
    shared_port_scorer_gradients(false);
}

#[test]
fn the_port_level_term_is_differentiated_exactly() {
    // ... and with `learning.port_level`, c(χ)·ℓ_n + β·ℓ_n² as well.
    shared_port_scorer_gradients(true);
}

fn shared_port_scorer_gradients(level: bool) {
    let mut c = tiny(Algo::Ar);
    c.fas.csi = Csi::Ports;
    c.learning.port_level = level;
    let (mut agents, mut bs, ids, rewards) = setup_with(c);
    for a in agents.iter_mut().skip(1) {
        let pg = a
            .online
            .port_gain
            .as_mut()
            .expect("passive agents carry the skip");
        pg.alpha.value[0] = 0.3;
        assert_eq!(
            pg.beta.is_some(),
            level,
            "the level term is there iff asked for"
        );
        if let Some(beta) = &mut pg.beta {
            beta.value[0] = -0.2;
        }
    }
    assert!(
        agents[0].online.port_gain.is_none(),
        "the active UAV has no port"
    );
    let tensors = common::forward_all(&mut agents, &ids);
    let batches = common::batches(&tensors);
    let out = bs.loss_and_grads(&rewards, &batches).unwrap();
    for k in 1..agents.len() {
        agents[k].backward(&out.dq[k], &out.dchi[k]).unwrap();
        let analytic = agents[k].online.flat_grads();
        let base = agents[k].online.flat_values();
        let numeric = numeric_grad(&base, 1e-6, |x| {
            agents[k].online.set_flat_values(x);
            composed_loss(&mut agents, &mut bs, &ids, &rewards)
        });
        let e = max_rel(&analytic, &numeric, scale_floor(&numeric));
        assert!(e < 1e-5, "agent {k}: relative error {e}");
        let n = analytic.len();
        let (alpha_grad, beta_grad) = if level {
            (analytic[n - 2], Some(analytic[n - 1]))
        } else {
            (analytic[n - 1], None)
        };
        assert!(alpha_grad != 0.0, "agent {k}: α gets a gradient");
        assert!(beta_grad != Some(0.0), "agent {k}: β gets a gradient");
    }
}

#[test]
fn vd_gives_every_agent_the_same_dq() {
    let (mut agents, mut bs, ids, rewards) = setup(Algo::Vd);
    let tensors = common::forward_all(&mut agents, &ids);
    let batches = common::batches(&tensors);
    let out = bs.loss_and_grads(&rewards, &batches).unwrap();
    for dq in &out.dq[1..] {
        assert_eq!(dq, &out.dq[0]);
    }
    assert!(out.dq[0].iter().any(|&g| g != 0.0));
    assert!(out.dchi.iter().all(|d| d.iter().all(|&g| g == 0.0)));
    assert!(matches!(bs.online, Mixing::Sum));
}

#[test]
fn weighted_loss_uses_one_below_the_target_and_delta_above() {
    // vd, one episode of 2 slots, two agents' worth of values chosen by hand.
    let mut c = tiny(Algo::Vd);
    c.motion.episode_slots = 2;
    c.learning.history_slots = 1;
    c.learning.batch_episodes = 1;
    c.learning.delta = 0.25;
    c.learning.gamma = 0.5;
    let mut bs = BsLearner::<f64>::new(BsConfig::from_run(&c));
    let k = c.uav_count();
    // Q_G = Σ Q_k: slot 0 → 1.0, slot 1 → 3.0; target Q_G at slot 1 → 2.0.
    let mut q = vec![vec![0.0; 2]; k];
    q[0] = vec![1.0, 3.0];
    let mut qt = vec![vec![0.0; 2]; k];
    qt[0] = vec![0.0, 2.0];
    let zeros = vec![0.0; 2 * 4];
    let batches: Vec<AgentBatch<'_, f64>> = (0..k)
        .map(|a| AgentBatch {
            q_taken: &q[a],
            chi: &zeros,
            q_target: &qt[a],
            chi_target: &zeros,
        })
        .collect();
    // Rewards 1, 1: y_0 = 1 + 0.5·2 = 2 (diff −1 → weight 1), y_1 = 1 (last slot; diff 2 →
    // weight δ). L = (1·1 + 0.25·4)/2 = 1; ∂L/∂Q_G = 2·w·diff/2 = [−1, 0.5].
    let out = bs.loss_and_grads(&[1.0, 1.0], &batches).unwrap();
    assert!((out.loss - 1.0).abs() < 1e-12, "{}", out.loss);
    assert!((out.dq[0][0] + 1.0).abs() < 1e-12);
    assert!((out.dq[0][1] - 0.5).abs() < 1e-12);
    assert!((out.mean_target - 1.5).abs() < 1e-12);
}

#[test]
fn bad_agent_tensors_are_refused() {
    let (mut agents, mut bs, ids, rewards) = setup(Algo::Ar);
    let tensors = common::forward_all(&mut agents, &ids);
    let mut batches = common::batches(&tensors);
    let short = vec![0.0; 3];
    batches[2].q_taken = &short;
    let err = bs.loss_and_grads(&rewards, &batches).unwrap_err();
    assert!(
        err.to_string().contains("agent 2") && err.to_string().contains("expected 8"),
        "{err}"
    );
    let nan = vec![f64::NAN; tensors[1].chi.len()];
    batches[2].q_taken = &tensors[2].q_taken;
    batches[1].chi = &nan;
    assert!(
        bs.loss_and_grads(&rewards, &batches)
            .unwrap_err()
            .to_string()
            .contains("not finite")
    );
    assert!(bs.loss_and_grads(&rewards, &batches[..4]).is_err());
}

#[test]
fn checkpoints_restore_agents_and_the_bs_exactly() {
    let (mut agents, mut bs, ids, rewards) = setup(Algo::Ar);
    let dir = std::env::temp_dir().join(format!("armarl-bs-ck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // One real update so that the optimizer states are not trivial.
    let tensors = common::forward_all(&mut agents, &ids);
    let batches = common::batches(&tensors);
    let up = bs.update(&ids, &batches).unwrap();
    agents[1]
        .update_backward(&up.output.dq[1], &up.output.dchi[1])
        .unwrap();
    let agent_path = dir.join("agent1.safetensors");
    let bs_path = dir.join("bs.safetensors");
    agents[1].save(&agent_path).unwrap();
    bs.save(&bs_path, 7).unwrap();

    // A fresh setup that has acted and stored nothing: memory, replay, streams and counts
    // all come from the files.
    let c = tiny(Algo::Ar);
    let mut fresh_agents: Vec<Agent<f64>> = (0..c.uav_count())
        .map(|k| Agent::new(AgentConfig::from_run(&c, k)))
        .collect();
    let mut fresh_bs = BsLearner::<f64>::new(BsConfig::from_run(&c));
    // A different initialisation, so that a no-op load would be caught.
    let shifted: Vec<f64> = fresh_agents[1]
        .online
        .flat_values()
        .iter()
        .map(|x| x + 0.5)
        .collect();
    fresh_agents[1].online.set_flat_values(&shifted);
    fresh_agents[1].load(&agent_path).unwrap();
    assert_eq!(
        fresh_bs.load(&bs_path).unwrap(),
        7,
        "the epoch saved beside"
    );
    assert_eq!(
        fresh_agents[1].online.flat_values(),
        agents[1].online.flat_values()
    );
    assert_eq!(
        fresh_agents[1].target.flat_values(),
        agents[1].target.flat_values()
    );
    assert_eq!(fresh_agents[1].adam, agents[1].adam);
    assert_eq!(fresh_bs.online.flat_values(), bs.online.flat_values());
    assert_eq!(fresh_bs.adam, bs.adam);
    assert_eq!(fresh_bs.updates, 1);
    assert_eq!(fresh_bs.replay, bs.replay);
    assert_eq!(fresh_agents[1].steps, agents[1].steps);
    assert_eq!(
        fresh_agents[1].memory.ids(),
        agents[1].memory.ids(),
        "the episode memory, in its order"
    );
    // Both continue exactly alike: the same batch drawn, the same ε-greedy actions (the
    // exploration streams resume where they were), the same forward tensors.
    assert_eq!(fresh_bs.sample_batch(), bs.sample_batch());
    let id = EpisodeId::train(2);
    fresh_agents[1].begin_episode(id, true);
    agents[1].begin_episode(id, true);
    for s in 0..4 {
        let obs: Vec<f32> = pattern(agents[1].config.obs_dim, 50.0 + s as f64)
            .iter()
            .map(|&v| v as f32)
            .collect();
        assert_eq!(
            fresh_agents[1].act(&obs).unwrap(),
            agents[1].act(&obs).unwrap()
        );
    }
    fresh_agents[1].end_episode().unwrap();
    agents[1].end_episode().unwrap();
    let a = fresh_agents[1].update_forward(&ids).unwrap();
    let b = agents[1].update_forward(&ids).unwrap();
    assert_eq!(a.q_taken, b.q_taken);
    assert_eq!(a.chi, b.chi);
    let _ = rewards;

    // An agent of another index refuses a passive agent's checkpoint: the shapes differ.
    let err = fresh_agents[0].load(&agent_path).unwrap_err();
    assert!(err.to_string().contains("agent.fc1.weight"), "{err}");
    // A vd learner refuses an ar checkpoint.
    let (_, mut vd, _, _) = setup(Algo::Vd);
    assert!(vd.load(&bs_path).unwrap_err().to_string().contains("algo"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Agents in f32 that act `episodes` training episodes of synthetic observations with the
/// acting split, and a BS learner that stores each with every agent's acting values, as
/// the BS role does with the values it receives.
fn acting_setup(episodes: u64) -> (Vec<Agent<f32>>, BsLearner<f32>, Vec<EpisodeId>, Vec<f32>) {
    let mut c = tiny(Algo::Ar);
    c.learning.split = Split::Acting;
    let mut agents: Vec<Agent<f32>> = (0..c.uav_count())
        .map(|k| Agent::new(AgentConfig::from_run(&c, k)))
        .collect();
    let mut bs = BsLearner::<f32>::new(BsConfig::from_run(&c));
    assert!(bs.config.acting_split);
    let ids: Vec<EpisodeId> = (0..episodes).map(EpisodeId::train).collect();
    let mut rewards = Vec::new();
    for (e, id) in ids.iter().enumerate() {
        let mut acted = Vec::new();
        for a in agents.iter_mut() {
            let v = act_episode(a, *id, e).expect("the acting split keeps values");
            acted.push(v.parts().parts().concat());
        }
        let r: Vec<f32> = (0..4).map(|s| -0.3 - 0.1 * (s + e) as f32).collect();
        rewards.extend_from_slice(&r);
        bs.store_acted_episode(*id, r, acted);
    }
    (agents, bs, ids, rewards)
}

/// The BS's loss and `∂L/∂Q_k`, `∂L/∂χ_k` on the values kept while acting, and every
/// agent's parameter gradient through its current network from them.
fn acting_gradients(
    agents: &mut [Agent<f32>],
    bs: &mut BsLearner<f32>,
    ids: &[EpisodeId],
    rewards: &[f32],
) -> (
    armarl_bs_coordinator::learner::LossOutput<f32>,
    Vec<Vec<f32>>,
) {
    let payloads = bs.acted_batch(ids).unwrap();
    let (t, h) = (bs.config.shape.slots, bs.config.shape.chi_dim);
    let batches: Vec<AgentBatch<'_, f32>> = payloads
        .iter()
        .map(|p| AgentBatch::split(p, ids.len(), t, h).expect("a batch's tensors"))
        .collect();
    let out = bs.loss_and_grads(rewards, &batches).unwrap();
    let grads = agents
        .iter_mut()
        .enumerate()
        .map(|(k, a)| {
            a.prepare_backward(ids).unwrap();
            a.backward(&out.dq[k], &out.dchi[k]).unwrap();
            a.online.flat_grads()
        })
        .collect();
    (out, grads)
}

/// The exact split's: the agents' forward pass over the batch now.
fn exact_gradients(
    agents: &mut [Agent<f32>],
    bs: &mut BsLearner<f32>,
    ids: &[EpisodeId],
    rewards: &[f32],
) -> (
    armarl_bs_coordinator::learner::LossOutput<f32>,
    Vec<Vec<f32>>,
) {
    let tensors = common::forward_all(agents, ids);
    let out = bs
        .loss_and_grads(rewards, &common::batches(&tensors))
        .unwrap();
    let grads = agents
        .iter_mut()
        .enumerate()
        .map(|(k, a)| {
            a.backward(&out.dq[k], &out.dchi[k]).unwrap();
            a.online.flat_grads()
        })
        .collect();
    (out, grads)
}

#[test]
fn the_acting_split_gives_the_exact_splits_gradients_while_the_networks_have_not_changed() {
    let (mut agents, mut bs, ids, rewards) = acting_setup(2);
    let (exact, exact_grads) = exact_gradients(&mut agents, &mut bs, &ids, &rewards);
    let exact_bs = bs.online.flat_grads();
    let (acting, acting_grads) = acting_gradients(&mut agents, &mut bs, &ids, &rewards);
    assert_eq!(
        acting, exact,
        "the BS's loss and the agents' dL/dQ, dL/dchi"
    );
    assert_eq!(bs.online.flat_grads(), exact_bs, "the BS's own gradient");
    assert_eq!(
        acting_grads, exact_grads,
        "every agent's parameter gradient"
    );
    assert!(exact_grads.iter().all(|g| g.iter().any(|&x| x != 0.0)));

    // Once the agents have stepped, the values kept while acting are stale: the acting
    // split's gradient is no longer the exact one.
    for (k, a) in agents.iter_mut().enumerate() {
        a.prepare_backward(&ids).unwrap();
        a.backward(&exact.dq[k], &exact.dchi[k]).unwrap();
        a.step();
    }
    let (exact, _) = exact_gradients(&mut agents, &mut bs, &ids, &rewards);
    let (acting, _) = acting_gradients(&mut agents, &mut bs, &ids, &rewards);
    assert_ne!(acting.dq, exact.dq);
}

#[test]
fn the_acting_splits_replay_survives_a_checkpoint_and_refuses_an_episode_without_values() {
    let (_, bs, ids, _) = acting_setup(3);
    let dir = std::env::temp_dir().join(format!("armarl-acting-ck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bs.safetensors");
    bs.save(&path, 2).unwrap();
    let mut fresh = BsLearner::<f32>::new(bs.config.clone());
    assert_eq!(fresh.load(&path).unwrap(), 2);
    assert_eq!(fresh.replay, bs.replay, "the rewards and the acting values");
    assert_eq!(
        fresh.acted_batch(&ids).unwrap(),
        bs.acted_batch(&ids).unwrap()
    );
    // An exact-split learner's checkpoint has no acting values: an acting-split learner
    // refuses it by the missing tensor's name.
    let mut exact = BsLearner::<f32>::new(BsConfig {
        acting_split: false,
        ..bs.config.clone()
    });
    exact.store_episode(EpisodeId::train(0), vec![0.0; 4]);
    let exact_path = dir.join("exact.safetensors");
    exact.save(&exact_path, 1).unwrap();
    let err = fresh.load(&exact_path).unwrap_err();
    assert!(err.to_string().contains("replay.acting"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
    // An episode stored without acting values cannot be batched from them.
    let mut bare = BsLearner::<f32>::new(bs.config.clone());
    bare.store_episode(EpisodeId::train(0), vec![0.0; 4]);
    assert_eq!(
        bare.acted_batch(&[EpisodeId::train(0)]),
        Err(BsError::NoActingValues(EpisodeId::train(0)))
    );
    assert_eq!(
        bare.acted_batch(&[EpisodeId::train(5)]),
        Err(BsError::UnknownEpisode(EpisodeId::train(5)))
    );
}
