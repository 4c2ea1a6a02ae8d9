//! One full world step at each preset (5 UAVs, N = 32 ports, I = 5 paths in both; the
//! default preset observes every port's gain and draws correlated shadowing, the paper's
//! observes the AoD only and draws shadowing afresh): the slot's reports, the move, the
//! next slot's draws, and every agent's observation. Named
//! `world_step_<preset>_<K>uav_n<N>_i<I>` from the preset's sizes.

use armarl_protocol::RunConfig;
use armarl_protocol::config::Preset;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::{World, WorldParams};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn world_step(c: &mut Criterion) {
    for (preset_name, preset) in [("default", Preset::Default), ("paper", Preset::Paper)] {
        let cfg = RunConfig::preset(preset);
        let (ports, paths, uavs) = (cfg.fas.ports, cfg.report.paths, cfg.uav_count());
        let params = WorldParams::new(&cfg).expect("a preset is a valid config");
        let template = World::new(params, 1, EpisodeId::train(0));
        let lens: Vec<usize> = (0..uavs).map(|k| template.observation_len(k)).collect();
        let mut obs: Vec<Vec<f32>> = lens.iter().map(|&n| vec![0.0; n]).collect();
        // Movement 12 (straight on, level) for the active UAV; for each passive one
        // movement 12 with a port of its own.
        let n = ports as u64;
        let actions: Vec<u64> = (0..uavs as u64)
            .map(|k| if k == 0 { 12 } else { 12 * n + (k * 7) % n })
            .collect();
        let mut world = template.clone();
        c.bench_function(
            &format!("world_step_{preset_name}_{uavs}uav_n{ports}_i{paths}"),
            |b| {
                b.iter(|| {
                    if world.is_done() {
                        world = template.clone();
                    }
                    for (k, o) in obs.iter_mut().enumerate() {
                        world.observe(k, o);
                    }
                    black_box(world.step(black_box(&actions)).expect("valid actions"))
                })
            },
        );
    }
}

criterion_group!(benches, world_step);
criterion_main!(benches);
