//! One agent update of a passive UAV (agent 1) at each preset's sizes: B = 32 episodes,
//! T = 25 slots, N = 32 ports and 25 movements in both; the default preset's factorised
//! head (25 movement + 32 port values, χ of 32) and the paper's joint head (800 actions,
//! χ of 64). The update is the online and target forward over the batch, the backward
//! through time from the BS's gradients, gradient clipping and Adam. Also one acting step.
//! Every size is read from the preset, so a benchmark's name says what it ran:
//! `agent_update_<preset>_b<B>_t<T>_<head>_chi<χ>`, `agent_act_step_<preset>_<head>_chi<χ>`,
//! where `<head>` is `m<M>p<N>` (factorised) or `a<A>` (joint).

use armarl_agents::network::Head;
use armarl_agents::{Agent, AgentConfig};
use armarl_protocol::RunConfig;
use armarl_protocol::config::Preset;
use armarl_protocol::ids::EpisodeId;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn filled_agent(c: &RunConfig) -> (Agent<f32>, Vec<EpisodeId>) {
    let mut agent = Agent::<f32>::new(AgentConfig::from_run(c, 1));
    let d = agent.config.obs_dim;
    let ids: Vec<EpisodeId> = (0..c.learning.batch_episodes as u64)
        .map(EpisodeId::train)
        .collect();
    for (e, id) in ids.iter().enumerate() {
        agent.begin_episode(*id, true);
        for s in 0..c.motion.episode_slots {
            let obs: Vec<f32> = (0..d)
                .map(|i| ((i * 7 + s * 3 + e) as f32 * 0.37).sin())
                .collect();
            agent.act(&obs).expect("valid observation");
        }
        agent.end_episode().expect("full episode");
    }
    (agent, ids)
}

fn head_name(head: &Head) -> String {
    match *head {
        Head::Joint { actions } => format!("a{actions}"),
        Head::Factorised { movements, ports } => format!("m{movements}p{ports}"),
    }
}

fn agent_update(c: &mut Criterion) {
    for (preset_name, preset) in [("default", Preset::Default), ("paper", Preset::Paper)] {
        let cfg = RunConfig::preset(preset);
        let (mut agent, ids) = filled_agent(&cfg);
        let (b, t, h) = (ids.len(), agent.config.slots, agent.config.hidden);
        let head = head_name(&agent.config.head);
        let dq: Vec<f32> = (0..b * t).map(|i| (i as f32 * 0.1).sin() * 1e-3).collect();
        let dchi: Vec<f32> = (0..b * t * h)
            .map(|i| (i as f32 * 0.3).cos() * 1e-4)
            .collect();
        c.bench_function(
            &format!("agent_update_{preset_name}_b{b}_t{t}_{head}_chi{h}"),
            |bench| {
                bench.iter(|| {
                    let out = agent
                        .update_forward(black_box(&ids))
                        .expect("ids are stored");
                    black_box(&out);
                    agent.update_backward(&dq, &dchi).expect("gradients fit")
                })
            },
        );
        let obs = vec![0.1f32; agent.config.obs_dim];
        agent.begin_episode(EpisodeId::eval(0), false);
        c.bench_function(
            &format!("agent_act_step_{preset_name}_{head}_chi{h}"),
            |bench| {
                // An evaluation episode records nothing, so it can act on without end.
                bench.iter(|| agent.act(black_box(&obs)).expect("valid observation"))
            },
        );
    }
}

criterion_group!(benches, agent_update);
criterion_main!(benches);
