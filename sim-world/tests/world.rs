//! Episode-level behaviour of the world: determinism, common random numbers, observations.

use armarl_protocol::RunConfig;
use armarl_protocol::config::Csi;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::observe::gain_db;
use armarl_sim_world::{SlotOutcome, StepError, World, WorldParams};
use rand::{Rng, SeedableRng};

fn params(c: &RunConfig) -> WorldParams {
    WorldParams::new(c).expect("valid config")
}

/// Plays a whole episode with actions drawn from a policy stream of its own.
fn play(world: &mut World, policy_seed: u64) -> Vec<SlotOutcome> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(policy_seed);
    let counts: Vec<usize> = (0..5).map(|k| world.params().actions.count(k)).collect();
    let mut out = Vec::new();
    while !world.is_done() {
        let actions: Vec<u64> = counts
            .iter()
            .map(|&n| rng.random_range(0..n as u64))
            .collect();
        out.push(world.step(&actions).expect("valid actions"));
    }
    out
}

#[test]
fn same_seed_gives_the_same_episode_twice() {
    let mut c = RunConfig::default_preset();
    c.target.uncertainty = 0.3;
    c.geometry.init_jitter_m = 20.0;
    let p = params(&c);
    let mut a = World::new(p.clone(), 42, EpisodeId::train(7));
    let mut b = World::new(p, 42, EpisodeId::train(7));
    assert_eq!(a.observations(), b.observations());
    let ra = play(&mut a, 1);
    let rb = play(&mut b, 1);
    assert_eq!(ra.len(), 25);
    assert_eq!(ra, rb);
    assert_eq!(a.state(), b.state());
}

#[test]
fn another_seed_or_episode_gives_another_episode() {
    let mut c = RunConfig::default_preset();
    c.target.uncertainty = 0.3;
    let p = params(&c);
    let base = play(&mut World::new(p.clone(), 42, EpisodeId::train(7)), 1);
    let other_seed = play(&mut World::new(p.clone(), 43, EpisodeId::train(7)), 1);
    let other_episode = play(&mut World::new(p.clone(), 42, EpisodeId::train(8)), 1);
    let eval = play(&mut World::new(p, 42, EpisodeId::eval(7)), 1);
    for other in [other_seed, other_episode, eval] {
        assert_ne!(
            base[0].reports[0].estimate_m,
            other[0].reports[0].estimate_m
        );
    }
}

#[test]
fn a_different_policy_meets_the_same_target_and_channel_draws() {
    let mut c = RunConfig::default_preset();
    c.target.uncertainty = 0.4;
    let p = params(&c);
    let mut a = World::new(p.clone(), 5, EpisodeId::train(0));
    let mut b = World::new(p, 5, EpisodeId::train(0));
    let mut ra = Vec::new();
    let mut rb = Vec::new();
    let mut draws_a = Vec::new();
    let mut draws_b = Vec::new();
    let mut rng_a = rand_chacha::ChaCha8Rng::seed_from_u64(100);
    let mut rng_b = rand_chacha::ChaCha8Rng::seed_from_u64(200);
    while !a.is_done() {
        // The NLoS angles, fading and ranging draws of the slot (the LoS angle follows the
        // UAV's own heading, so it legitimately differs).
        let draws = |w: &World| {
            let s = w.state();
            let ch: Vec<_> = s
                .channels
                .iter()
                .map(|c| (c.cos_aod[1..].to_vec(), c.fading.clone()))
                .collect();
            (ch, s.ranging_z.clone())
        };
        draws_a.push(draws(&a));
        draws_b.push(draws(&b));
        let act = |w: &World, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<u64> {
            (0..5)
                .map(|k| rng.random_range(0..w.params().actions.count(k) as u64))
                .collect()
        };
        let aa = act(&a, &mut rng_a);
        let ab = act(&b, &mut rng_b);
        ra.push(a.step(&aa).unwrap());
        rb.push(b.step(&ab).unwrap());
    }
    let truth_a: Vec<_> = ra.iter().map(|o| o.truth).collect();
    let truth_b: Vec<_> = rb.iter().map(|o| o.truth).collect();
    assert_eq!(
        truth_a, truth_b,
        "the target path does not depend on the policy"
    );
    assert_eq!(
        draws_a, draws_b,
        "channel and ranging draws do not depend on the policy"
    );
    assert_eq!(a.state().target, b.state().target);
    assert_ne!(
        a.state().uavs,
        b.state().uavs,
        "the policies did fly differently"
    );
}

#[test]
fn step_is_a_pure_function_of_state_and_actions() {
    let p = params(&RunConfig::default_preset());
    let mut w = World::new(p, 9, EpisodeId::train(1));
    let actions = [3u64, 100, 200, 300, 400];
    w.step(&actions).unwrap();
    let mut copy = w.clone();
    assert_eq!(w.step(&actions).unwrap(), copy.step(&actions).unwrap());
    assert_eq!(w.state(), copy.state());
}

#[test]
fn bad_actions_are_refused_and_change_nothing() {
    let p = params(&RunConfig::default_preset());
    let mut w = World::new(p, 9, EpisodeId::train(1));
    let before = w.state().clone();
    assert_eq!(
        w.step(&[0, 0, 0]),
        Err(StepError::ActionCount {
            expected: 5,
            got: 3
        })
    );
    let err = w.step(&[25, 0, 0, 0, 0]).unwrap_err();
    assert!(err.to_string().contains("agent 0"), "{err}");
    let err = w.step(&[0, 0, 800, 0, 0]).unwrap_err();
    assert!(err.to_string().contains("agent 2") && err.to_string().contains("0..800"));
    assert_eq!(w.state(), &before);
}

#[test]
fn the_episode_ends_after_its_slots() {
    let p = params(&RunConfig::default_preset());
    let mut w = World::new(p, 1, EpisodeId::train(0));
    let out = play(&mut w, 3);
    assert!(out[24].done && !out[23].done);
    assert_eq!(
        out.iter().map(|o| o.slot).collect::<Vec<_>>(),
        (0..25).collect::<Vec<_>>()
    );
    assert_eq!(w.step(&[0; 5]), Err(StepError::EpisodeOver { slots: 25 }));
}

#[test]
fn reports_follow_the_slot_channel_and_ranging_model() {
    let p = params(&RunConfig::default_preset());
    let mut w = World::new(p, 3, EpisodeId::train(0));
    let s = w.state().clone();
    let ports = [4usize, 9, 17, 30];
    let mut actions = vec![12u64];
    actions.extend(ports.iter().map(|&n| (12 * 32 + n) as u64));
    let out = w.step(&actions).unwrap();
    let truth = s.target.position;
    let d0 = (s.uavs[0].position - truth).norm();
    let received: Vec<f64> = (0..4)
        .map(|i| 5.0 * s.channels[i].port_gain[ports[i]])
        .collect();
    let total: f64 = received.iter().sum();
    for (i, r) in out.reports.iter().enumerate() {
        let dk = (truth - s.uavs[i + 1].position).norm();
        assert_eq!(r.port, ports[i]);
        assert!((r.true_range_m - (d0 + dk)).abs() < 1e-9);
        assert!((r.estimate_m - (d0 + dk + r.sigma_m * s.ranging_z[i])).abs() < 1e-9);
        let sinr = received[i] / (total - received[i] + 1e-12);
        assert!((r.sinr / sinr - 1.0).abs() < 1e-9);
        assert_eq!(r.delivered, r.sinr >= 2f64.powf(1.0 / 30.0) - 1.0);
    }
    assert_eq!(
        out.violations.deadline as usize,
        out.reports.iter().filter(|r| !r.delivered).count()
    );
    // Straight, level flight: every UAV moved 5 m along its heading.
    for (before, after) in s.uavs.iter().zip(&w.state().uavs) {
        assert!(((after.position - before.position).norm() - 5.0).abs() < 1e-9);
        assert_eq!(after.heading, before.heading);
    }
}

#[test]
fn observations_in_every_csi_mode() {
    for (csi, extra) in [(Csi::Ports, 33), (Csi::Paths, 11), (Csi::Aod, 0)] {
        let mut c = RunConfig::default_preset();
        c.fas.csi = csi;
        // The world's part; the agent appends the BS's estimate (3 values) by default.
        c.learning.observe_estimate = false;
        let p = params(&c);
        let mut w = World::new(p, 2, EpisodeId::eval(0));
        assert_eq!(w.observation_len(0), 6);
        assert_eq!(w.observation_len(1), 6 + 5 + 2 + extra, "{csi:?}");
        let o = w.observations();
        // t = 0: previous estimate and delivery flag are 0.
        assert_eq!(o[1][11], 0.0);
        assert_eq!(o[1][12], 0.0);
        let g = &c.geometry;
        for (k, obs) in o.iter().enumerate() {
            assert!(obs.iter().all(|x| x.is_finite()));
            let start = if k == 0 {
                g.active_start
            } else {
                g.passive_start[k - 1]
            };
            for a in 0..3 {
                let expect = (start[a] - g.box_min[a]) / (g.box_max[a] - g.box_min[a]);
                assert!((obs[a] as f64 - expect).abs() < 1e-6);
            }
            assert!(((obs[3] * obs[3] + obs[4] * obs[4]) - 1.0).abs() < 1e-6);
        }
        let ch = w.state().channels[0].clone();
        for i in 0..5 {
            assert_eq!(o[1][6 + i], ch.cos_aod[i] as f32);
        }
        match csi {
            Csi::Ports => {
                let mean = ch.port_gain.iter().map(|&g| gain_db(g)).sum::<f64>() / 32.0;
                for n in 0..32 {
                    let expect = (gain_db(ch.port_gain[n]) - mean) / 6.0;
                    assert!((f64::from(o[1][13 + n]) - expect).abs() < 1e-5);
                }
                let rel_sum: f32 = o[1][13..45].iter().sum();
                assert!(rel_sum.abs() < 1e-4, "relative gains average to zero");
                assert!((f64::from(o[1][45]) - (mean + 100.0) / 10.0).abs() < 1e-5);
                // The best port has the largest feature.
                let best = (0..32)
                    .max_by(|&a, &b| o[1][13 + a].total_cmp(&o[1][13 + b]))
                    .unwrap();
                assert_eq!(best, ch.best_port());
            }
            Csi::Paths => {
                let s5 = 5f64.sqrt();
                assert_eq!(o[1][13], (s5 * ch.fading[0].re) as f32);
                assert_eq!(o[1][14], (s5 * ch.fading[0].im) as f32);
                assert_eq!(o[1][23], ((ch.path_loss_db - 100.0) / 10.0) as f32);
            }
            Csi::Aod => {}
        }
        let out = w.step(&[12, 12 * 32, 12 * 32, 12 * 32, 12 * 32]).unwrap();
        let o = w.observations();
        let r = &out.reports[0];
        assert_eq!(o[1][11], (r.estimate_m / 1000.0) as f32);
        assert_eq!(o[1][12], if r.delivered { 1.0 } else { 0.0 });
    }
}

#[test]
fn violations_are_counted_at_the_next_slot() {
    // A tiny box that the active UAV leaves at once by climbing.
    let mut c = RunConfig::default_preset();
    c.geometry.box_max[2] = 300.5 + 2.0;
    c.geometry.passive_start = vec![
        [237.0, 890.0, 300.0],
        [310.0, 743.0, 300.0],
        [832.0, 497.0, 300.0],
        [548.0, 647.0, 300.0],
    ];
    c.geometry.target_start = [500.0, 600.0, 300.0];
    let p = params(&c);
    let mut w = World::new(p, 1, EpisodeId::train(0));
    // Active: Δψ = 0 (index 2), θ = 60° (index 4) → climbs 4.33 m, out of the box.
    let out = w
        .step(&[2 * 5 + 4, 12 * 32, 12 * 32, 12 * 32, 12 * 32])
        .unwrap();
    assert_eq!(out.violations.out_of_box, 1);
}
