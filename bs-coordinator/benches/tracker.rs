//! One tracker update: predict one slot and fuse four reports with σ = 3 m noise at the
//! initial geometry, on a filter that has tracked the (here still) target since 10 slots
//! before the first measured update.

use armarl_bs_coordinator::positioning::RangeReport;
use armarl_bs_coordinator::tracker::{Tracker, TrackerParams};
use armarl_protocol::RunConfig;
use armarl_sim_world::Vec3;
use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;

fn bench_tracker(c: &mut Criterion) {
    let cfg = RunConfig::default_preset();
    let g = &cfg.geometry;
    let active = Vec3::from(g.active_start);
    let target = Vec3::from(g.target_start);
    let d0 = (active - target).norm();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut reports = || -> Vec<RangeReport> {
        g.passive_start
            .iter()
            .map(|p| {
                let q = Vec3::from(*p);
                let z: f64 = StandardNormal.sample(&mut rng);
                RangeReport {
                    position: q,
                    range_m: d0 + (target - q).norm() + 3.0 * z,
                    sigma_m: 3.0,
                }
            })
            .collect()
    };
    let centroid = g.passive_start.iter().map(|p| Vec3::from(*p)).sum::<Vec3>() / 4.0;
    let mut tracked = Tracker::new(TrackerParams::from_config(&cfg), centroid);
    for _ in 0..10 {
        tracked.step(active, &reports());
    }
    let cases: Vec<Vec<RangeReport>> = (0..64).map(|_| reports()).collect();
    let mut i = 0;
    c.bench_function("tracker_update_4_reports", |b| {
        b.iter(|| {
            i = (i + 1) % cases.len();
            black_box(tracked.step(active, black_box(&cases[i])))
        })
    });
}

criterion_group!(benches, bench_tracker);
criterion_main!(benches);
