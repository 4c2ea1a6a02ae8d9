//! How far the acting split's gradient is from the exact split's over a training run.
//!
//! Trains the default preset (or a config file) in memory with `learning.split = "acting"`
//! — the world, the agents and the BS as function calls, as in the training tests — and at
//! every N-th update also computes the exact split's gradient on the same batch (the agents'
//! forward pass through their current networks), without stepping on it. Each probe prints
//! one CSV line: the update, how many updates old the batch's acting values are on average,
//! and for the agents' parameter gradients (all agents' as one vector) and for the BS's own
//! the cosine between the two gradients and the relative error `‖g_acting − g_exact‖ /
//! ‖g_exact‖`. At the end it prints each column's median over the probes.
//!
//! `cargo run --release -p armarl-bs-coordinator --example split_distance -- [CONFIG]
//! [--seed S] [--every N]`

#[path = "../tests/common/mod.rs"]
mod common;

use std::collections::HashMap;

use armarl_agents::{Agent, AgentConfig};
use armarl_bs_coordinator::episode::play;
use armarl_bs_coordinator::learner::{AgentBatch, BsConfig, BsLearner};
use armarl_nn::Module;
use armarl_protocol::config::Split;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::WorldParams;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut every = 25u64;
    let mut c = common::config_from_args(|a, args| {
        if a == "--every" {
            every = args.next().ok_or("--every needs a value")?.parse()?;
            return Ok(true);
        }
        Ok(false)
    })?;
    c.learning.split = Split::Acting;
    c.validate().map_err(|v| format!("{v:?}"))?;
    let every = every.max(1);
    let params = WorldParams::new(&c)?;
    let mut agents: Vec<Agent<f32>> = (0..c.uav_count())
        .map(|k| Agent::new(AgentConfig::from_run(&c, k)))
        .collect();
    let mut bs = BsLearner::<f32>::new(BsConfig::from_run(&c));
    let observe = common::observe(&c);
    let episodes = c.epochs.count as u64 * c.epochs.train_episodes as u64;
    // The update count when each stored episode was acted: its values' age.
    let mut acted_at: HashMap<EpisodeId, u64> = HashMap::new();
    let mut probes: Vec<[f64; 5]> = Vec::new();
    println!("update,mean_age_updates,agents_cos,agents_rel,bs_cos,bs_rel");
    for e in 0..episodes {
        let id = EpisodeId::train(e);
        agents.iter_mut().for_each(|a| a.begin_episode(id, true));
        let rewards = play(&c, &params, id, |k, o, u| {
            agents[k].act(&observe(o, u)).expect("a valid observation")
        })?
        .rewards;
        let mut acted = Vec::with_capacity(agents.len());
        for a in agents.iter_mut() {
            let v = a.end_episode()?.ok_or("the acting split keeps values")?;
            acted.push(v.parts().parts().concat());
        }
        bs.store_acted_episode(id, rewards, acted);
        acted_at.insert(id, bs.updates);
        if (e + 1) % c.learning.update_every as u64 != 0 {
            continue;
        }
        let Some(ids) = bs.sample_batch() else {
            continue;
        };
        let probe = bs.updates % every == 0;
        let update_no = bs.updates;
        let (exact, acting) = acting_update(&mut agents, &mut bs, &ids, probe)?;
        if let Some((agents_exact, bs_exact)) = exact {
            let age = ids
                .iter()
                .map(|id| (update_no - acted_at[id]) as f64)
                .sum::<f64>()
                / ids.len() as f64;
            let (ac, ar) = distance(&acting.0, &agents_exact);
            let (bc, br) = distance(&acting.1, &bs_exact);
            println!("{update_no},{age:.1},{ac:.6},{ar:.6},{bc:.6},{br:.6}");
            probes.push([age, ac, ar, bc, br]);
        }
    }
    let median = |i: usize| {
        let mut v: Vec<f64> = probes.iter().map(|p| p[i]).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    println!(
        "# medians over {} probes: age {:.1} updates, agents cos {:.4} rel {:.4}, bs cos {:.4} rel {:.4}",
        probes.len(),
        median(0),
        median(1),
        median(2),
        median(3),
        median(4)
    );
    Ok(())
}

/// Gradients as one vector of every agent's parameters, and the BS's own.
type Gradients = (Vec<f32>, Vec<f32>);

/// One update of the acting split on the batch `ids`, stepped; with `probe`, first the exact
/// split's gradients on the same batch (nothing steps on them), then the acting split's.
fn acting_update(
    agents: &mut [Agent<f32>],
    bs: &mut BsLearner<f32>,
    ids: &[EpisodeId],
    probe: bool,
) -> Result<(Option<Gradients>, Gradients), Box<dyn std::error::Error>> {
    let batch = rewards_of(bs, ids);
    let exact = probe
        .then(|| exact_gradients(agents, bs, ids, &batch))
        .transpose()?;
    let payloads = bs.acted_batch(ids)?;
    let (t, h) = (bs.config.shape.slots, bs.config.shape.chi_dim);
    let batches: Vec<AgentBatch<'_, f32>> = payloads
        .iter()
        .map(|p| AgentBatch::split(p, ids.len(), t, h).ok_or("a batch's tensors"))
        .collect::<Result<_, _>>()?;
    let bs_acting = match probe {
        true => {
            bs.loss_and_grads(&batch, &batches)?;
            bs.online.flat_grads()
        }
        false => Vec::new(),
    };
    let up = bs.update(ids, &batches)?;
    let mut acting = Vec::new();
    for (k, a) in agents.iter_mut().enumerate() {
        a.prepare_backward(ids)?;
        a.backward(&up.output.dq[k], &up.output.dchi[k])?;
        if probe {
            acting.extend(a.online.flat_grads());
        }
        a.step();
        if up.sync_targets {
            a.sync_target();
        }
    }
    Ok((exact, (acting, bs_acting)))
}

/// The rewards `[B, T]` of the batch `ids`.
fn rewards_of(bs: &BsLearner<f32>, ids: &[EpisodeId]) -> Vec<f32> {
    ids.iter()
        .flat_map(|id| bs.replay.rewards(id).unwrap_or(&[]).to_vec())
        .collect()
}

/// The exact split's gradients on the batch: every agent's parameter gradient (one vector)
/// and the BS's own. Nothing steps.
fn exact_gradients(
    agents: &mut [Agent<f32>],
    bs: &mut BsLearner<f32>,
    ids: &[EpisodeId],
    rewards: &[f32],
) -> Result<(Vec<f32>, Vec<f32>), Box<dyn std::error::Error>> {
    let tensors = common::forward_all(agents, ids);
    let out = bs.loss_and_grads(rewards, &common::batches(&tensors))?;
    let mut grads = Vec::new();
    for (k, a) in agents.iter_mut().enumerate() {
        a.backward(&out.dq[k], &out.dchi[k])?;
        grads.extend(a.online.flat_grads());
    }
    Ok((grads, bs.online.flat_grads()))
}

/// The cosine between `a` and the reference `b`, and `‖a − b‖ / ‖b‖`.
fn distance(a: &[f32], b: &[f32]) -> (f64, f64) {
    let (mut ab, mut aa, mut bb, mut dd) = (0.0, 0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (f64::from(x), f64::from(y));
        ab += x * y;
        aa += x * x;
        bb += y * y;
        dd += (x - y) * (x - y);
    }
    (ab / (aa.sqrt() * bb.sqrt()), (dd / bb).sqrt())
}
