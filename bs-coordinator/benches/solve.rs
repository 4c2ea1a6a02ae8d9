//! One positioning solve at each preset's initial geometry and estimator settings: four
//! reports with σ = 3 m noise, started at the previous slot's estimate (5 m away, one slot
//! of target motion). Named `solve_<preset>_<R>_reports_sigma3`. (The two presets share
//! their geometry and estimator today; both are measured so that a change to either shows.)

use armarl_bs_coordinator::positioning::{Measurement, SolveOptions, solve};
use armarl_protocol::RunConfig;
use armarl_protocol::config::Preset;
use armarl_sim_world::Vec3;
use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;

fn bench_solve(c: &mut Criterion) {
    for (preset_name, preset) in [("default", Preset::Default), ("paper", Preset::Paper)] {
        let cfg = RunConfig::preset(preset);
        let g = &cfg.geometry;
        let active = Vec3::from(g.active_start);
        let target = Vec3::from(g.target_start);
        let d0 = (active - target).norm();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let cases: Vec<Vec<Measurement>> = (0..64)
            .map(|_| {
                g.passive_start
                    .iter()
                    .map(|p| {
                        let q = Vec3::from(*p);
                        let z: f64 = StandardNormal.sample(&mut rng);
                        Measurement {
                            position: q,
                            range_m: d0 + (target - q).norm() + 3.0 * z,
                            weight: 1.0 / 9.0,
                        }
                    })
                    .collect()
            })
            .collect();
        let opts = SolveOptions::from(&cfg.estimator);
        let start = target - Vec3::new(5.0, 0.0, 0.0);
        let mut i = 0;
        c.bench_function(
            &format!(
                "solve_{preset_name}_{}_reports_sigma3",
                g.passive_start.len()
            ),
            |b| {
                b.iter(|| {
                    i = (i + 1) % cases.len();
                    black_box(
                        solve(active, black_box(&cases[i]), start, &opts).expect("valid reports"),
                    )
                })
            },
        );
    }
}

criterion_group!(benches, bench_solve);
criterion_main!(benches);
