//! The BS's estimators side by side on the same report streams.
//!
//! Plays reference policies on a run's episodes — those whose actions do not depend on the
//! BS's estimate, `straight` and the oracles, which plan from the truth, and (`heuristic`)
//! those that fly around the estimate of the config's own estimator — records every slot
//! the world produced, and scores each estimator variant on the recorded slots
//! exactly as the BS scores an episode (`episode::EpisodeScore`): so every variant sees the
//! same reports, and an oracle's or straight flight's figures equal `references.csv`'s for
//! the run's estimator. Prints one CSV row per (policy, seed, variant): MSE, median, p95,
//! the world's floor (the posterior Cramér–Rao bound, docs/floor.md), MSE ÷ floor, the
//! share of the squared error in the worst 5 % of the episodes, and the IMM's mean
//! turn-model probability.
//!
//! `cargo run --release -p armarl-bs-coordinator --example estimators -- [CONFIG]
//! [--seeds 11,12] [--episodes final|train] [--count N] [--policies straight,oracle]
//! [--trajectory c_line] [--speed 15] [--per-slot] [--variant NAME:KEY=VALUE;KEY=VALUE]...
//! [--write-streams FILE]`
//!
//! - `--episodes final` (default): the run's final-evaluation episodes, drawn from
//!   `seeds.eval_seed` (the same for every seed; the oracle's channel samples follow the
//!   seed); `train`: the first `--count` training episodes of each seed, a stream of its
//!   own — the tuning seeds' episodes, disjoint from the final ones.
//! - `--per-slot`: after each policy's rows, the MSE of each slot of the episode (over the
//!   episodes) of every variant beside the slot's mean floor.
//! - A variant sets keys of `[estimator]` (TOML values; `imm.KEY` for `[estimator.imm]`),
//!   e.g. `--variant 'imm-slow:method="imm";imm.cv_noise_mps2=0.1'`. Without one, the
//!   variants are `ls`, `tracker` and `imm` at the config's values.
//! - `--write-streams FILE`: also writes every recorded slot — the BS's inputs, the truth
//!   apart, each variant's estimate — as `armarl_bs_coordinator::streams` describes, for
//!   estimators outside armarl (`experiments/stonesoup/`). FILE must not exist yet.

// Of the tests' glue this example takes only the argument reader.
#[allow(dead_code)]
#[path = "../tests/common/mod.rs"]
mod common;

use armarl_bs_coordinator::episode::{
    EpisodeScore, Reference, ReferencePlayers, Totals, final_ids,
};
use armarl_bs_coordinator::streams;
use armarl_protocol::RunConfig;
use armarl_protocol::config::START_STD_M;
use armarl_protocol::ids::{EpisodeId, FINAL_EVAL_FIRST};
use armarl_sim_world::{SlotOutcome, Vec3, World, WorldParams};

/// One episode's recorded slots and the BS's starting guess.
struct Stream {
    start: Vec3,
    slots: Vec<SlotOutcome>,
}

/// The episodes `ids` flown by `reference`, which sees the estimate of `c`'s estimator (only
/// the heuristic reads it).
fn record(c: &RunConfig, reference: Reference, ids: &[EpisodeId]) -> Vec<Stream> {
    let params = WorldParams::new(c).expect("a valid config");
    let mut players = ReferencePlayers::new(c, &params, reference);
    ids.iter()
        .map(|&id| {
            let mut world = World::for_episode(params.clone(), &c.seeds, id);
            let start = world.passive_centroid();
            let mut flown = EpisodeScore::new(c, start);
            let mut slots = Vec::new();
            while !world.is_done() {
                let actions = players.act_all(&world, flown.estimate());
                let out = world.step(&actions).expect("a reference's actions");
                flown.outcome(&out);
                slots.push(out);
            }
            Stream { start, slots }
        })
        .collect()
}

/// The tallies of `c`'s estimator on the streams, and its estimate of every slot.
fn score(c: &RunConfig, streams: &[Stream]) -> (Totals, Vec<Vec<Vec3>>) {
    let mut totals = Totals::default();
    let mut estimates = Vec::with_capacity(streams.len());
    for s in streams {
        let mut score = EpisodeScore::new(c, s.start);
        estimates.push(s.slots.iter().map(|out| score.outcome(out)).collect());
        totals.add(&score.totals);
    }
    (totals, estimates)
}

/// `flag`'s value parsed, or an error naming the flag and the value.
fn parsed<T: std::str::FromStr>(flag: &str, value: &str) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    value.parse().map_err(|e| format!("{flag} {value:?}: {e}"))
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
    let mut write_streams: Option<std::path::PathBuf> = None;
    let base = common::config_from_args(|flag, args| {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag {
            "--seeds" => {
                seeds = value()?
                    .split(',')
                    .map(|s| parsed(flag, s))
                    .collect::<Result<_, _>>()?
            }
            "--episodes" => {
                train = match value()?.as_str() {
                    "final" => false,
                    "train" => true,
                    v => return Err(format!("--episodes {v:?}: final or train").into()),
                }
            }
            "--count" => {
                let v = value()?;
                count = Some(parsed(flag, &v)?).filter(|&n: &u64| n > 0);
                if count.is_none() {
                    return Err(format!("--count {v:?}: at least 1").into());
                }
            }
            "--policies" => {
                policies = value()?
                    .split(',')
                    .map(|p| Reference::from_name(p).ok_or(format!("--policies: no policy {p:?}")))
                    .collect::<Result<_, _>>()?
            }
            "--trajectory" => trajectory = Some(value()?),
            "--per-slot" => per_slot = true,
            "--speed" => speed = Some(parsed(flag, &value()?)?),
            "--variant" => {
                let v = value()?;
                let (name, keys) = v
                    .split_once(':')
                    .ok_or(format!("--variant {v:?}: NAME:KEY=VALUE;..."))?;
                variants.push((name.to_string(), keys.to_string()));
            }
            "--write-streams" => write_streams = Some(value()?.into()),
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
        variants = ["ls", "tracker", "imm"]
            .map(|m| (m.to_string(), format!("method=\"{m}\"")))
            .into();
    }
    let configs: Vec<(String, RunConfig)> = variants
        .iter()
        .map(|(n, k)| {
            variant(&base, k)
                .map(|c| (n.clone(), c))
                .map_err(|e| format!("--variant {n}:{k}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    let t = &base.target;
    let trajectory = toml::Value::try_from(t.trajectory)?
        .as_str()
        .unwrap_or("?")
        .to_string();
    let names: Vec<String> = variants.iter().map(|(n, _)| n.clone()).collect();
    let mut writer = match &write_streams {
        Some(path) => {
            streams::check_names(&names).map_err(|e| format!("--variant: {e}"))?;
            let file = std::fs::File::options()
                .write(true)
                .create_new(true)
                .open(path)
                .map_err(|e| {
                    format!(
                        "--write-streams {}: {e} (it is not overwritten)",
                        path.display()
                    )
                })?;
            let passive = base.uav_count() - 1;
            Some(streams::Writer::new(
                std::io::BufWriter::new(file),
                passive,
                &names,
            )?)
        }
        None => None,
    };
    println!(
        "trajectory,speed_mps,episodes,policy,seed,variant,mse_m2,error_median_m,error_p95_m,floor_mse_m2,mse_over_floor,worst5pct_share,turn_probability,deadline_miss_rate"
    );
    let episodes = if train { "train" } else { "final" };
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
            let mut estimates = Vec::new();
            for (name, v) in &configs {
                let mut v = v.clone();
                v.seeds.seed = *seed;
                let (totals, estimated) = score(&v, &streams);
                estimates.push(estimated);
                slot_mse.push((
                    name.clone(),
                    by_slot(&streams, |i, k| {
                        totals.errors_m[i * c.motion.episode_slots + k].powi(2)
                    }),
                ));
                let e = armarl_bs_coordinator::episode::FinalEvaluation::of(&totals);
                let d = e.diagnostics;
                println!(
                    "{trajectory},{},{episodes},{},{seed},{name},{},{},{},{},{},{},{},{}",
                    t.speed_mps,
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
            if let Some(w) = writer.as_mut() {
                for (i, (s, id)) in streams.iter().zip(&ids).enumerate() {
                    let by_variant: Vec<Vec<Vec3>> =
                        estimates.iter().map(|e| e[i].clone()).collect();
                    let episode = streams::Episode {
                        trajectory: &trajectory,
                        speed_mps: t.speed_mps,
                        policy: policy.name(),
                        seed: *seed,
                        episodes,
                        episode: id.index - if train { 0 } else { FINAL_EVAL_FIRST },
                        slot_s: c.motion.slot_s,
                        prior: s.start,
                        prior_position_std_m: START_STD_M,
                        prior_velocity_std_mps: t.speed_mps,
                        slots: &s.slots,
                    };
                    w.episode(&episode, &by_variant)?;
                }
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
    if let Some(w) = writer {
        w.finish()?;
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
