//! One BS update at the paper's sizes (5 agents, B = 32, T = 25, T_H = 8, χ of 64, model
//! dim 64 with 4 heads, mixer embed 32): target and online coordinator and mixer, the
//! weighted loss, backward to every agent's ∂L/∂Q_k and ∂L/∂χ_k, clipping and Adam; for
//! `ar` and, for comparison, `no_transformer` and `vd`.

use armarl_bs_coordinator::learner::{AgentBatch, BsConfig, BsLearner};
use armarl_protocol::RunConfig;
use armarl_protocol::config::Algo;
use armarl_protocol::ids::EpisodeId;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bs_update(c: &mut Criterion) {
    for algo in [Algo::Ar, Algo::NoTransformer, Algo::Vd] {
        let mut cfg = RunConfig::default_preset();
        cfg.learning.algo = algo;
        let mut bs = BsLearner::<f32>::new(BsConfig::from_run(&cfg));
        let ids: Vec<EpisodeId> = (0..32).map(EpisodeId::train).collect();
        for id in &ids {
            bs.store_episode(*id, (0..25).map(|s| -(s as f32) * 0.01).collect());
        }
        let rows = 32 * 25;
        let tensors: Vec<[Vec<f32>; 4]> = (0..5)
            .map(|k| {
                let f = |n: usize, s: f32| {
                    (0..n)
                        .map(|i| ((i + k * 13) as f32 * s).sin() * 0.5)
                        .collect::<Vec<f32>>()
                };
                [
                    f(rows, 0.11),
                    f(rows * 64, 0.07),
                    f(rows, 0.13),
                    f(rows * 64, 0.05),
                ]
            })
            .collect();
        let batches: Vec<AgentBatch<'_, f32>> = tensors
            .iter()
            .map(|t| AgentBatch {
                q_taken: &t[0],
                chi: &t[1],
                q_target: &t[2],
                chi_target: &t[3],
            })
            .collect();
        c.bench_function(
            &format!("bs_update_{algo:?}_b32_t25_th8").to_lowercase(),
            |b| {
                b.iter(|| {
                    bs.update(black_box(&ids), black_box(&batches))
                        .expect("valid tensors")
                })
            },
        );
    }
}

criterion_group!(benches, bs_update);
criterion_main!(benches);
