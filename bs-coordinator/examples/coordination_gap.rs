//! Where the oracle's gain over flying each UAV alone comes from: movement or ports.
//!
//! Plays the run's final-evaluation episodes with every combination of
//! - a movement: straight and level; the formation heuristic's; each UAV's own plan
//!   (`oracle_independent`'s); the joint plan (`oracle`'s);
//! - a port rule: each UAV its strongest port; the oracle's joint choice on the slot's
//!   channel; the port whose gain is nearest a level — 6 dB above the weakest passive UAV's
//!   mean port gain (one number the BS could broadcast), or a fixed −110 dB (what a UAV can
//!   do alone from its own observation),
//!
//! and prints each one's MSE, misses and score against straight flight on the strongest
//! ports (0) and the joint plan on joint ports (1). The planners see the truth, as in
//! `armarl train`'s references.
//!
//! With `--equilibria`, on straight flight instead: every fixed level from −120 to −90 dB,
//! and for each passive UAV the MSE when it alone follows the −110 dB level (the others on
//! their strongest ports) and when it alone takes its strongest port (the others at the
//! level) — whether either convention is worth leaving for one UAV.
//!
//! `cargo run --release -p armarl-bs-coordinator --example coordination_gap -- [CONFIG]
//! [--seed S] [--equilibria]`

// Of the tests' glue this example takes only the argument reader.
#[allow(dead_code)]
#[path = "../tests/common/mod.rs"]
mod common;

use armarl_bs_coordinator::episode::{Totals, final_ids, play_joint, score};
use armarl_protocol::RunConfig;
use armarl_sim_world::link::SlotChannel;
use armarl_sim_world::motion::Action;
use armarl_sim_world::observe::gain_db;
use armarl_sim_world::planner::{Planner, PlannerOptions};
use armarl_sim_world::policy::HeuristicPolicy;
use armarl_sim_world::{World, WorldParams};

#[derive(Clone, Copy, PartialEq)]
enum Movement {
    Straight,
    Heuristic,
    Own,
    Joint,
}

#[derive(Clone, Copy)]
enum Ports {
    Strongest,
    Joint,
    AboveWeakest(f64),
    Fixed(f64),
    /// Passive UAV `.0` (1-based agent index) near level `.1`, the others strongest.
    OnlyAt(usize, f64),
    /// Passive UAV `.0` strongest, the others near level `.1`.
    AllButAt(usize, f64),
}

fn mean_db(ch: &SlotChannel) -> f64 {
    ch.port_gain.iter().map(|&g| gain_db(g)).sum::<f64>() / ch.port_gain.len() as f64
}

fn nearest(ch: &SlotChannel, level_db: f64) -> usize {
    let off = |n: usize| (gain_db(ch.port_gain[n]) - level_db).abs();
    (0..ch.port_gain.len())
        .min_by(|&a, &b| off(a).total_cmp(&off(b)))
        .expect("a channel has ports")
}

/// The run's final episodes under one movement and one port rule.
fn play(
    c: &RunConfig,
    params: &WorldParams,
    movement: Movement,
    rule: Ports,
) -> Result<Totals, Box<dyn std::error::Error>> {
    let space = &params.actions;
    let (level_h, level_c) = space.closest_to_level();
    let planner = |coordinated| {
        Planner::new(
            params,
            PlannerOptions::new(&c.planner, coordinated),
            c.seeds.seed,
        )
    };
    let (mut joint, mut own) = (planner(true), planner(false));
    let mut heuristic: Vec<HeuristicPolicy> = (0..c.uav_count())
        .map(|k| HeuristicPolicy::new(c, k))
        .collect();
    let mut totals = Totals::default();
    for id in final_ids(c) {
        let episode = play_joint(c, params, id, |world: &World, estimate| {
            let st = world.state();
            // Each plan only where it is used: a plan is a pure function of the world and
            // the planner's seed, so skipping one changes no other.
            let joint_plan = (movement == Movement::Joint || matches!(rule, Ports::Joint))
                .then(|| joint.plan(world));
            let own_plan = (movement == Movement::Own).then(|| own.plan(world));
            let obs = (movement == Movement::Heuristic).then(|| world.observations());
            let weakest = st
                .channels
                .iter()
                .map(mean_db)
                .fold(f64::INFINITY, f64::min);
            (0..params.uav_count())
                .map(|k| {
                    let decode = |a: u64| space.decode(k, a).expect("a reference's action");
                    let moved = match movement {
                        Movement::Straight => None,
                        Movement::Heuristic => {
                            let o = &obs.as_ref().expect("observed for the heuristic")[k];
                            Some(decode(heuristic[k].act(o, estimate)))
                        }
                        Movement::Own => own_plan.as_ref().map(|p| decode(p[k])),
                        Movement::Joint => joint_plan.as_ref().map(|p| decode(p[k])),
                    };
                    let (heading_change, climb) =
                        moved.map_or((level_h, level_c), |a| (a.heading_change, a.climb));
                    let port = (k > 0).then(|| {
                        let ch = &st.channels[k - 1];
                        match rule {
                            Ports::Strongest => ch.best_port(),
                            Ports::Joint => {
                                let plan = joint_plan.as_ref().expect("planned for its ports");
                                decode(plan[k]).port.expect("a passive port")
                            }
                            Ports::AboveWeakest(db) => nearest(ch, weakest + db),
                            Ports::Fixed(db) => nearest(ch, db),
                            Ports::OnlyAt(j, db) if j == k => nearest(ch, db),
                            Ports::OnlyAt(..) => ch.best_port(),
                            Ports::AllButAt(j, _) if j == k => ch.best_port(),
                            Ports::AllButAt(_, db) => nearest(ch, db),
                        }
                    });
                    space.encode(Action {
                        heading_change,
                        climb,
                        port,
                    })
                })
                .collect()
        })?;
        totals.add(&episode.totals);
    }
    Ok(totals)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut equilibria = false;
    let c = common::config_from_args(|a, _| {
        equilibria |= a == "--equilibria";
        Ok(a == "--equilibria")
    })?;
    let params = WorldParams::new(&c).map_err(|e| format!("{e:?}"))?;
    println!(
        "{} final episodes, seed {}",
        c.epochs.final_episodes, c.seeds.seed
    );
    if equilibria {
        println!("straight flight; MSE (m²), misses");
        for db in [-120.0, -115.0, -110.0, -105.0, -100.0, -95.0, -90.0] {
            let t = play(&c, &params, Movement::Straight, Ports::Fixed(db))?;
            println!(
                "every UAV near {db} dB: {:.2}, {:.2} %",
                t.mse_m2(),
                100.0 * t.miss_rate()
            );
        }
        for k in 1..params.uav_count() {
            let only = play(&c, &params, Movement::Straight, Ports::OnlyAt(k, -110.0))?;
            let but = play(&c, &params, Movement::Straight, Ports::AllButAt(k, -110.0))?;
            println!(
                "UAV {k} alone near -110 dB: {:.2}, {:.2} %; UAV {k} alone on its strongest port: {:.2}, {:.2} %",
                only.mse_m2(),
                100.0 * only.miss_rate(),
                but.mse_m2(),
                100.0 * but.miss_rate()
            );
        }
        return Ok(());
    }
    let movements = [
        (Movement::Straight, "straight"),
        (Movement::Heuristic, "heuristic"),
        (Movement::Own, "own plan"),
        (Movement::Joint, "joint plan"),
    ];
    let rules = [
        (Ports::Strongest, "strongest"),
        (Ports::Joint, "joint"),
        (Ports::AboveWeakest(6.0), "weakest + 6 dB"),
        (Ports::Fixed(-110.0), "fixed -110 dB"),
    ];
    let mut rows = Vec::new();
    for &(movement, m_name) in &movements {
        for &(rule, p_name) in &rules {
            let t = play(&c, &params, movement, rule)?;
            eprintln!("{m_name} / {p_name}: {:.2} m²", t.mse_m2());
            rows.push((m_name, p_name, t));
        }
    }
    let mse = |m: &str, p: &str| {
        rows.iter()
            .find(|r| r.0 == m && r.1 == p)
            .map(|r| r.2.mse_m2())
            .expect("every combination was played")
    };
    let (zero, one) = (mse("straight", "strongest"), mse("joint plan", "joint"));
    println!("score 0 = straight on the strongest ports, 1 = the joint plan on joint ports");
    println!(
        "{:<12} {:<16} {:>9} {:>8} {:>7}",
        "movement", "ports", "MSE (m²)", "misses", "score"
    );
    for (m, p, t) in &rows {
        println!(
            "{:<12} {:<16} {:>9.2} {:>7.2}% {:>7.3}",
            m,
            p,
            t.mse_m2(),
            100.0 * t.miss_rate(),
            score(t.mse_m2(), zero, one)
        );
    }
    Ok(())
}
