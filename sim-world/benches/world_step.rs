//! One full world step (5 UAVs, N = 32, I = 5): the slot's reports, the move, the next
//! slot's draws, and every agent's observation.

use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::{World, WorldParams};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn world_step(c: &mut Criterion) {
    let params = WorldParams::new(&RunConfig::default_preset()).expect("default config is valid");
    let template = World::new(params, 1, EpisodeId::train(0));
    let lens: Vec<usize> = (0..5).map(|k| template.observation_len(k)).collect();
    let mut obs: Vec<Vec<f32>> = lens.iter().map(|&n| vec![0.0; n]).collect();
    let actions = [12u64, 12 * 32 + 3, 12 * 32 + 9, 12 * 32 + 17, 12 * 32 + 30];
    let mut world = template.clone();
    c.bench_function("world_step_5uav_n32_i5", |b| {
        b.iter(|| {
            if world.is_done() {
                world = template.clone();
            }
            for (k, o) in obs.iter_mut().enumerate() {
                world.observe(k, o);
            }
            black_box(world.step(black_box(&actions)).expect("valid actions"))
        })
    });
}

criterion_group!(benches, world_step);
criterion_main!(benches);
