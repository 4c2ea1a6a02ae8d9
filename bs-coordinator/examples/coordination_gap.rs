//! Where the oracle's gain over flying each UAV alone comes from: movement or ports.
//!
//! Plays the run's final-evaluation episodes with every combination of
//! - a movement: straight and level; the formation heuristic's; each UAV's own plan (`oracle_independent`'s); the
//!   joint plan (`oracle`'s);
//! - a port rule: each UAV its strongest port; the oracle's joint choice on the slot's
//!   channel; the port whose gain is nearest a level — 6 dB above the weakest passive UAV's
//!   mean port gain (one number the BS could broadcast), or a fixed −110 dB (what a UAV can
//!   do alone from its own observation),
//!
//! and prints each one's MSE, misses and score against the run's own straight flight and
//! oracle. The oracle's planners see the truth, as in `armarl train`'s references.
//!
//! `cargo run --release -p armarl-bs-coordinator --example coordination_gap -- [CONFIG]
//! [--seed S]`

use armarl_bs_coordinator::episode::{Totals, final_ids, play_joint, score};
use armarl_protocol::RunConfig;
use armarl_sim_world::link::SlotChannel;
use armarl_sim_world::motion::Action;
use armarl_sim_world::observe::gain_db;
use armarl_sim_world::planner::{Planner, PlannerOptions};
use armarl_sim_world::policy::HeuristicPolicy;
use armarl_sim_world::{World, WorldParams};

#[derive(Clone, Copy)]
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

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut file, mut seed) = (None, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seed" => seed = Some(args.next().ok_or("--seed needs a value")?.parse()?),
            _ => file = Some(a),
        }
    }
    let mut c = match file {
        Some(f) => RunConfig::load(std::path::Path::new(&f))?,
        None => RunConfig::default_preset(),
    };
    if let Some(s) = seed {
        c.seeds.seed = s;
    }
    let params = WorldParams::new(&c).map_err(|e| format!("{e:?}"))?;
    let space = params.actions.clone();
    let (level_h, level_c) = space.closest_to_level();
    let planner = |coordinated| {
        Planner::new(
            &params,
            PlannerOptions::new(&c.planner, coordinated),
            c.seeds.seed,
        )
    };
    let movements = [
        (Movement::Straight, "straight"),
        (Movement::Heuristic, "heuristic"),
        (Movement::Own, "own plan"),
        (Movement::Joint, "joint plan"),
    ];
    let rules = [
        (Ports::Strongest, "strongest".to_string()),
        (Ports::Joint, "joint".to_string()),
        (Ports::AboveWeakest(6.0), "weakest + 6 dB".to_string()),
        (Ports::Fixed(-110.0), "fixed -110 dB".to_string()),
    ];
    let mut rows = Vec::new();
    for &(movement, m_name) in &movements {
        for (rule, p_name) in &rules {
            let (mut joint, mut own) = (planner(true), planner(false));
            let mut heuristic: Vec<HeuristicPolicy> = (0..c.uav_count())
                .map(|k| HeuristicPolicy::new(&c, k))
                .collect();
            let mut totals = Totals::default();
            for id in final_ids(&c) {
                let episode = play_joint(&c, &params, id, |world: &World, estimate| {
                    let st = world.state();
                    let joint_plan = joint.plan(world);
                    let own_plan = matches!(movement, Movement::Own).then(|| own.plan(world));
                    let obs = world.observations();
                    let weakest = st
                        .channels
                        .iter()
                        .map(mean_db)
                        .fold(f64::INFINITY, f64::min);
                    (0..params.uav_count())
                        .map(|k| {
                            let decode =
                                |plan: &[u64]| space.decode(k, plan[k]).expect("a plan's action");
                            let (heading_change, climb) = match movement {
                                Movement::Straight => (level_h, level_c),
                                Movement::Heuristic => {
                                    let a = heuristic[k].act(&obs[k], estimate);
                                    let a = space.decode(k, a).expect("the heuristic's action");
                                    (a.heading_change, a.climb)
                                }
                                Movement::Own => {
                                    let a = decode(own_plan.as_deref().expect("planned"));
                                    (a.heading_change, a.climb)
                                }
                                Movement::Joint => {
                                    let a = decode(&joint_plan);
                                    (a.heading_change, a.climb)
                                }
                            };
                            let port = (k > 0).then(|| {
                                let ch = &st.channels[k - 1];
                                match *rule {
                                    Ports::Strongest => ch.best_port(),
                                    Ports::Joint => {
                                        decode(&joint_plan).port.expect("a passive UAV's port")
                                    }
                                    Ports::AboveWeakest(db) => nearest(ch, weakest + db),
                                    Ports::Fixed(db) => nearest(ch, db),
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
            eprintln!("{m_name} / {p_name}: {:.2} m²", totals.mse_m2());
            rows.push((m_name, p_name.clone(), totals));
        }
    }
    let mse = |m: &str, p: &str| {
        rows.iter()
            .find(|r| r.0 == m && r.1 == p)
            .map(|r| r.2.mse_m2())
            .expect("every combination was played")
    };
    let (zero, one) = (mse("straight", "strongest"), mse("joint plan", "joint"));
    println!(
        "{} final episodes, seed {}; score 0 = straight on the strongest ports, 1 = the joint plan on joint ports",
        c.epochs.final_episodes, c.seeds.seed
    );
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
