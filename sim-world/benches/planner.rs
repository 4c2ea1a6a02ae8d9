//! One oracle plan at the default config (5 UAVs, N = 32, I = 5; horizon 5, 3 sweeps, 32
//! samples), coordinated and independent, on the first slot of an evaluation episode.

use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::planner::{Planner, PlannerOptions};
use armarl_sim_world::{World, WorldParams};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn planner(c: &mut Criterion) {
    let config = RunConfig::default_preset();
    let params = WorldParams::new(&config).expect("default config is valid");
    let world = World::for_episode(params.clone(), &config.seeds, EpisodeId::eval(0));
    for (name, coordinated) in [
        ("planner_oracle_default", true),
        ("planner_oracle_independent_default", false),
    ] {
        let options = PlannerOptions {
            coordinated,
            ..PlannerOptions::default()
        };
        let mut p = Planner::new(&params, options, 1);
        c.bench_function(name, |b| b.iter(|| black_box(p.plan(black_box(&world)))));
    }
}

criterion_group!(benches, planner);
criterion_main!(benches);
