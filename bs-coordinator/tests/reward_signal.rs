//! How much of the shared reward a movement can change: per-slot rewards of straight flight
//! and of the formation heuristic (which flies toward the target) on the same 100 final
//! evaluation episodes, under several reward configs. Prints the table the choice of the
//! default reward rests on:
//! `cargo test --release -p armarl-bs-coordinator --test reward_signal -- --nocapture`.

use armarl_bs_coordinator::episode::{final_ids, play};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Reward, Shaping};
use armarl_sim_world::WorldParams;
use armarl_sim_world::policy::{HeuristicPolicy, StraightPolicy};

/// Per-slot rewards of one policy over the final evaluation episodes, and each slot's
/// discounted return to the episode's end (what a Q value estimates).
fn rewards(c: &RunConfig, heuristic: bool) -> (Vec<f64>, Vec<f64>) {
    let params = WorldParams::new(c).unwrap();
    let k = c.uav_count();
    let mut straight: Vec<StraightPolicy> = (0..k).map(|i| StraightPolicy::new(c, i)).collect();
    let mut formation: Vec<HeuristicPolicy> = (0..k).map(|i| HeuristicPolicy::new(c, i)).collect();
    let (mut per_slot, mut returns) = (Vec::new(), Vec::new());
    for id in final_ids(c) {
        let score = play(c, &params, id, |i, o, u| {
            if heuristic {
                formation[i].act(o, u)
            } else {
                straight[i].act(o)
            }
        })
        .unwrap();
        let r: Vec<f64> = score.rewards.iter().map(|&r| f64::from(r)).collect();
        let mut g = vec![0.0; r.len()];
        let mut acc = 0.0;
        for t in (0..r.len()).rev() {
            acc = r[t] + c.learning.gamma * acc;
            g[t] = acc;
        }
        per_slot.extend(r);
        returns.extend(g);
    }
    (per_slot, returns)
}

fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0),
    )
}

/// The mean difference heuristic − straight of `x`, the pooled within-policy standard
/// deviation, and the share of the two policies' pooled variance that is the difference
/// of their means.
struct Signal {
    gap: f64,
    noise: f64,
    share: f64,
}

fn signal(straight: &[f64], heuristic: &[f64]) -> Signal {
    let (ms, vs) = mean_var(straight);
    let (mh, vh) = mean_var(heuristic);
    let gap = mh - ms;
    let within = 0.5 * (vs + vh);
    let between = (gap / 2.0).powi(2);
    Signal {
        gap,
        noise: within.sqrt(),
        share: between / (between + within),
    }
}

#[test]
fn the_default_reward_lets_a_movement_show() {
    let base = RunConfig::default_preset();
    let with = |gamma: f64, f: &dyn Fn(&mut Reward)| {
        let mut c = base.clone();
        c.learning.gamma = gamma;
        f(&mut c.reward);
        c
    };
    let old = |r: &mut Reward| {
        r.xi_scale_m = 100.0;
        r.penalty = 1.0;
        r.shaping = Shaping::None;
    };
    let small = |r: &mut Reward| {
        r.xi_scale_m = 10.0;
        r.penalty = 0.1;
        r.shaping = Shaping::None;
    };
    let rows: Vec<(&str, RunConfig)> = vec![
        ("ξ/100, miss −1, γ 0.5 (before)", with(0.5, &old)),
        ("ξ/100, miss −1, γ 0.9", with(0.9, &old)),
        ("ξ/10, miss −0.1, γ 0.9", with(0.9, &small)),
        (
            "  + potential P/10",
            with(0.9, &|r| {
                small(r);
                r.shaping = Shaping::Potential;
            }),
        ),
        (
            "  + geometry −P/10",
            with(0.9, &|r| {
                small(r);
                r.shaping = Shaping::Geometry;
            }),
        ),
        (
            "  + geometry −P/100",
            with(0.9, &|r| {
                small(r);
                r.shaping = Shaping::Geometry;
                r.shaping_scale_m2 = 100.0;
            }),
        ),
        ("the default", base.clone()),
    ];
    println!(
        "heuristic − straight, 100 final episodes: per slot (gap, sd, share) | return (gap, sd, share)"
    );
    let mut shares = Vec::new();
    for (name, c) in &rows {
        let (rs, gs) = rewards(c, false);
        let (rh, gh) = rewards(c, true);
        let (r, g) = (signal(&rs, &rh), signal(&gs, &gh));
        println!(
            "{name:<32} {:>8.4} {:>7.4} {:>7.4} | {:>8.4} {:>7.4} {:>7.4}",
            r.gap, r.noise, r.share, g.gap, g.noise, g.share
        );
        shares.push(g.share);
    }
    let (before, default) = (shares[0], shares[shares.len() - 1]);
    assert!(
        default > 2.0 * before,
        "the default's share of the return's variance, {default}, against {before} before"
    );
}
