//! One BS update at each preset's sizes — the default (hidden χ of 32, coordinator dim 32,
//! mixer embed 16) and the paper's (χ of 64, dim 64, embed 32), both with 5 agents,
//! B = 32 episodes, T = 25 slots, T_H = 8 and 4 heads: target and online coordinator and
//! mixer, the weighted loss, backward to every agent's ∂L/∂Q_k and ∂L/∂χ_k, clipping and
//! Adam; for `ar` and, for comparison, `no_transformer` and `vd`. Every size is read from
//! the preset, so a benchmark's name says what it ran:
//! `bs_update_<preset>_<algo>_b<B>_t<T>_th<T_H>_chi<χ>`.

use armarl_bs_coordinator::learner::{BsConfig, BsLearner};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, Preset};
use armarl_protocol::ids::EpisodeId;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

#[path = "support/inputs.rs"]
mod inputs;

fn bs_update(c: &mut Criterion) {
    for (preset_name, preset) in [("default", Preset::Default), ("paper", Preset::Paper)] {
        for algo in [Algo::Ar, Algo::NoTransformer, Algo::Vd] {
            let mut cfg = RunConfig::preset(preset);
            cfg.learning.algo = algo;
            let bc = BsConfig::from_run(&cfg);
            let (b, t, chi, agents) = (bc.batch, bc.shape.slots, bc.shape.chi_dim, bc.shape.agents);
            let name = format!(
                "bs_update_{preset_name}_{algo:?}_b{b}_t{t}_th{}_chi{chi}",
                bc.shape.band
            )
            .to_lowercase();
            let mut bs = BsLearner::<f32>::new(bc);
            let ids: Vec<EpisodeId> = (0..b as u64).map(EpisodeId::train).collect();
            for id in &ids {
                bs.store_episode(*id, (0..t).map(|s| -(s as f32) * 0.01).collect());
            }
            let rows = b * t;
            let tensors = inputs::agent_tensors(agents, rows, chi);
            let batches = inputs::batches(&tensors);
            c.bench_function(&name, |bench| {
                bench.iter(|| {
                    bs.update(black_box(&ids), black_box(&batches))
                        .expect("tensors of the preset's sizes")
                })
            });
        }
    }
}

criterion_group!(benches, bs_update);
criterion_main!(benches);
