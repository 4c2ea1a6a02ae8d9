//! One agent update at the paper's sizes (B = 32 episodes, T = 25 slots, N = 32 ports so
//! 800 actions, χ of 64): online and target forward over the batch, backward through time
//! from the BS's gradients, gradient clipping and Adam. Also one acting step.

use armarl_agents::{Agent, AgentConfig};
use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn filled_agent() -> (Agent<f32>, Vec<EpisodeId>) {
    let c = RunConfig::default_preset();
    let mut agent = Agent::<f32>::new(AgentConfig::from_run(&c, 1));
    let d = agent.config.obs_dim;
    let ids: Vec<EpisodeId> = (0..32).map(EpisodeId::train).collect();
    for (e, id) in ids.iter().enumerate() {
        agent.begin_episode(*id, true);
        for s in 0..25 {
            let obs: Vec<f32> = (0..d)
                .map(|i| ((i * 7 + s * 3 + e) as f32 * 0.37).sin())
                .collect();
            agent.act(&obs).expect("valid observation");
        }
        agent.end_episode().expect("full episode");
    }
    (agent, ids)
}

fn agent_update(c: &mut Criterion) {
    let (mut agent, ids) = filled_agent();
    let h = agent.config.hidden;
    let dq: Vec<f32> = (0..32 * 25)
        .map(|i| (i as f32 * 0.1).sin() * 1e-3)
        .collect();
    let dchi: Vec<f32> = (0..32 * 25 * h)
        .map(|i| (i as f32 * 0.3).cos() * 1e-4)
        .collect();
    c.bench_function("agent_update_b32_t25_a800", |b| {
        b.iter(|| {
            let t = agent
                .update_forward(black_box(&ids))
                .expect("ids are stored");
            black_box(&t);
            agent.update_backward(&dq, &dchi).expect("gradients fit")
        })
    });
    let obs = vec![0.1f32; agent.config.obs_dim];
    agent.begin_episode(EpisodeId::eval(0), false);
    c.bench_function("agent_act_step_a800", |b| {
        b.iter(|| agent.act(black_box(&obs)).expect("valid observation"))
    });
}

criterion_group!(benches, agent_update);
criterion_main!(benches);
