//! The BS's estimators side by side on the same report streams.
//!
//! Plays the reference policies whose actions do not depend on the BS's estimate —
//! `straight` and the oracles, which plan from the truth — on a run's episodes, records
//! every slot the world produced, and scores each estimator variant on the recorded slots
//! exactly as the BS scores an episode (`episode::EpisodeScore`): so every variant sees the
//! same reports, and an oracle's or straight flight's figures equal `references.csv`'s for
//! the run's estimator. Prints one CSV row per (policy, seed, variant): MSE, median, p95,
//! the world's floor (the posterior Cramér–Rao bound, docs/floor.md), MSE ÷ floor, the
//! share of the squared error in the worst 5 % of the episodes, and the IMM's mean
//! turn-model probability.
//!
//! `cargo run --release -p armarl-bs-coordinator --example estimators -- [CONFIG]
//! [--seeds 11,12] [--episodes final|train] [--count N] [--policies straight,oracle]
//! [--trajectory c_line] [--speed 15] [--per-slot] [--variant NAME:KEY=VALUE;KEY=VALUE]...`
//!
//! - `--episodes final` (default): the run's final-evaluation episodes, drawn from
//!   `seeds.eval_seed` (the same for every seed; the oracle's channel samples follow the
//!   seed); `train`: the first `--count` training episodes of each seed, a stream of its
//!   own — the tuning seeds' episodes, disjoint from the final ones.
//! - `--per-slot`: after each policy's rows, the MSE of each slot of the episode (over the
//!   episodes) of every variant beside the slot's mean floor.
//! - A variant sets keys of `[estimator]` (TOML values; `imm.KEY` for `[estimator.imm]`),
//!   e.g. `--variant 'imm-slow:method="imm";imm.cv_noise_mps2=0.1'`. Without one, the
//!   variants are `tracker` and `imm` at their defaults.

// Of the tests' glue this example takes only the argument reader.
#[allow(dead_code)]
#[path = "../tests/common/mod.rs"]
mod common;

use armarl_bs_coordinator::episode::{
    EpisodeScore, Reference, ReferencePlayers, Totals, final_ids,
};
use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::{SlotOutcome, Vec3, World, WorldParams};

/// One episode's recorded slots and the BS's starting guess.
struct Stream {
    start: Vec3,
    slots: Vec<SlotOutcome>,
}

fn record(c: &RunConfig, reference: Reference, ids: &[EpisodeId]) -> Vec<Stream> {
    let params = WorldParams::new(c).expect("a valid config");
    let mut players = ReferencePlayers::new(c, &params, reference);
    ids.iter()
        .map(|&id| {
            let mut world = World::for_episode(params.clone(), &c.seeds, id);
            let start = world.passive_centroid();
            let mut slots = Vec::new();
            while !world.is_done() {
                // The policies recorded here do not read the estimate.
                let actions = players.act_all(&world, start);
                slots.push(world.step(&actions).expect("a reference's actions"));
            }
            Stream { start, slots }
        })
        .collect()
}

fn score(c: &RunConfig, streams: &[Stream]) -> Totals {
    let mut totals = Totals::default();
    for s in streams {
        let mut score = EpisodeScore::new(c, s.start);
        for out in &s.slots {
            score.outcome(out);
        }
        totals.add(&score.totals);
    }
    totals
}

/// `base` with the variant's `[estimator]` keys set.
fn variant(base: &RunConfig, keys: &str) -> Result<RunConfig, Box<dyn std::error::Error>> {
    let mut table = toml::Table::try_from(base)?;
    let estimator = table
        .get_mut("estimator")
        .and_then(|e| e.as_table_mut())
        .ok_or("no [estimator]")?;
    for kv in keys.split(';').filter(|k| !k.trim().is_empty()) {
        let (key, value) = kv.split_once('=').ok_or(format!("{kv}: KEY=VALUE"))?;
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))?
            .remove("v")
            .ok_or("no value")?;
        let mut t = &mut *estimator;
        let mut path: Vec<&str> = key.trim().split('.').collect();
        let last = path.pop().ok_or("an empty key")?;
        for p in path {
            t = t
                .get_mut(p)
                .and_then(|x| x.as_table_mut())
                .ok_or(format!("no table estimator.{p}"))?;
        }
        t.insert(last.to_string(), value);
    }
    Ok(RunConfig::from_table(table)?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut seeds: Vec<u64> = vec![11];
    let mut train = false;
    let mut count: Option<u64> = None;
    let mut policies = vec![Reference::Straight, Reference::Oracle];
    let mut trajectory: Option<String> = None;
    let mut speed: Option<f64> = None;
    let mut variants: Vec<(String, String)> = Vec::new();
    let mut per_slot = false;
    let base = common::config_from_args(|flag, args| {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag {
            "--seeds" => {
                seeds = value()?
                    .split(',')
                    .map(|s| s.parse())
                    .collect::<Result<_, _>>()?
            }
            "--episodes" => train = value()? == "train",
            "--count" => count = Some(value()?.parse()?),
            "--policies" => {
                policies = value()?
                    .split(',')
                    .map(|p| Reference::from_name(p).ok_or(format!("no policy {p}")))
                    .collect::<Result<_, _>>()?
            }
            "--trajectory" => trajectory = Some(value()?),
            "--per-slot" => per_slot = true,
            "--speed" => speed = Some(value()?.parse()?),
            "--variant" => {
                let v = value()?;
                let (name, keys) = v.split_once(':').ok_or("--variant NAME:KEYS")?;
                variants.push((name.to_string(), keys.to_string()));
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    let mut table = toml::Table::try_from(&base)?;
    let target = table
        .get_mut("target")
        .and_then(|t| t.as_table_mut())
        .ok_or("no [target]")?;
    if let Some(t) = &trajectory {
        target.insert("trajectory".into(), toml::Value::String(t.clone()));
    }
    if let Some(v) = speed {
        target.insert("speed_mps".into(), toml::Value::Float(v));
    }
    let base = RunConfig::from_table(table)?;
    if variants.is_empty() {
        variants = vec![
            ("tracker".into(), "method=\"tracker\"".into()),
            ("imm".into(), "method=\"imm\"".into()),
        ];
    }
    let configs: Vec<(String, RunConfig)> = variants
        .iter()
        .map(|(n, k)| variant(&base, k).map(|c| (n.clone(), c)))
        .collect::<Result<_, _>>()?;
    println!(
        "trajectory,speed_mps,episodes,policy,seed,variant,mse_m2,error_median_m,error_p95_m,floor_mse_m2,mse_over_floor,worst5pct_share,turn_probability,deadline_miss_rate"
    );
    let t = &base.target;
    let trajectory = format!("{:?}", t.trajectory);
    for seed in &seeds {
        let mut c = base.clone();
        c.seeds.seed = *seed;
        let ids: Vec<EpisodeId> = if train {
            (0..count.unwrap_or(100)).map(EpisodeId::train).collect()
        } else {
            final_ids(&c)
                .take(count.unwrap_or(u64::MAX) as usize)
                .collect()
        };
        for &policy in &policies {
            let streams = record(&c, policy, &ids);
            let mut slot_mse: Vec<(String, Vec<f64>)> = Vec::new();
            for (name, v) in &configs {
                let mut v = v.clone();
                v.seeds.seed = *seed;
                let totals = score(&v, &streams);
                slot_mse.push((
                    name.clone(),
                    by_slot(&streams, |i, k| {
                        totals.errors_m[i * c.motion.episode_slots + k].powi(2)
                    }),
                ));
                let e = armarl_bs_coordinator::episode::FinalEvaluation::of(&totals);
                let d = e.diagnostics;
                println!(
                    "{trajectory},{},{},{},{seed},{name},{},{},{},{},{},{},{},{}",
                    t.speed_mps,
                    if train { "train" } else { "final" },
                    policy.name(),
                    e.mse_m2,
                    d.error_median_m,
                    d.error_p95_m,
                    d.floor_mse_m2,
                    d.mse_over_floor,
                    d.worst_share,
                    d.turn_probability,
                    e.deadline_miss_rate,
                );
            }
            if per_slot {
                let floor = by_slot(&streams, |i, k| streams[i].slots[k].geometry.floor_mse_m2);
                println!(
                    "# {} seed {seed}: slot, floor_mse_m2, then each variant's MSE",
                    policy.name()
                );
                for k in 0..floor.len() {
                    let row: Vec<String> = slot_mse
                        .iter()
                        .map(|(n, m)| format!("{n}={:.3}", m[k]))
                        .collect();
                    println!("# {k},{:.3},{}", floor[k], row.join(","));
                }
            }
        }
    }
    Ok(())
}

/// The mean over the streams of `value(episode, slot)`, per slot.
fn by_slot(streams: &[Stream], value: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    let slots = streams.first().map_or(0, |s| s.slots.len());
    (0..slots)
        .map(|k| (0..streams.len()).map(|i| value(i, k)).sum::<f64>() / streams.len() as f64)
        .collect()
}
