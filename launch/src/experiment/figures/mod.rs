//! An experiment's results: the seeds aggregated per point (`aggregate.csv` per epoch for
//! a curve, `final.csv` per series and x, from each run's final evaluation), the figure as
//! PNG and SVG with 95% intervals and the reference policies (random, straight, heuristic,
//! oracle) as lines, the score, and the paper's claims measured (`claims.csv`, `claims.md`).
//! The Theorem-1 floor stays in `final.csv`, off the plot: no policy of this world can
//! reach it within an episode.
//!
//! Here: reading the runs into [`Stats`] and measuring the claims; [`tables`]: the CSV and
//! Markdown files; [`draw`]: the figure.
//!
//! Random, straight and the heuristic are evaluated once per `(series, x)`, with its first
//! seed's config: the episodes are the same for every seed (the final and per-epoch
//! evaluations are seeded by `seeds.eval_seed`), and so are these policies. The oracle is
//! evaluated per seed, because the planner's channel samples are drawn from a stream of the
//! run seed (at the default config its MSE spans 8.92–9.25 m² over seeds 11–20): each
//! seed's score is measured against its own oracle, and the oracle's line and value are the
//! mean over the point's seeds.

mod draw;
mod tables;

pub use tables::write_all;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use crate::plot::metrics_column;
use anyhow::Context;
use armarl_bs_coordinator::episode::{Reference, eval_ids, final_ids, reference_totals, score};
use armarl_bs_coordinator::positioning::floor_mse;

use super::spec::{Kind, Point, Spec, XAxis, show};
use super::stats::{Summary, group};
use super::stop::Stop;

/// Each point's `(seed, final value)`s, keyed by `(series, x)`.
pub type Finals = BTreeMap<(usize, Option<usize>), Vec<(u64, f64)>>;

/// Everything the figure and the tables are drawn from.
#[derive(Debug, Clone, Default)]
pub struct Stats {
    /// `(series, epoch)` → over the seeds (curves).
    pub per_epoch: BTreeMap<(usize, usize), Summary>,
    /// `(series, x)` → the seeds' final values.
    pub finals: Finals,
    /// `(series, x)` → the reference policies' values and the floor.
    pub references: BTreeMap<(usize, Option<usize>), References>,
    /// `(series, x)` → the seeds' scores (0 = straight, 1 = oracle).
    pub scores: Finals,
    /// A curve drawn against the uplink (`x_axis = "uplink_mb"`): each series' busiest
    /// agent's cumulative uplink (MB) by the end of each epoch, from its first finished
    /// run (a config's traffic is the same for every seed).
    pub uplink_mb: BTreeMap<usize, Vec<f64>>,
    /// Runs whose results are missing.
    pub missing: usize,
}

impl Stats {
    /// Series `s`'s cumulative uplink (MB) by the end of epoch `e` (1-based); NaN when the
    /// curve is not drawn against the uplink or the series has no finished run.
    pub fn uplink_at(&self, s: usize, e: usize) -> f64 {
        self.uplink_mb
            .get(&s)
            .zip(e.checked_sub(1))
            .and_then(|(mb, i)| mb.get(i))
            .copied()
            .unwrap_or(f64::NAN)
    }
}

/// The policies drawn as lines, in [`References::values`] order.
pub const LINES: [Reference; 4] = [
    Reference::Random,
    Reference::Straight,
    Reference::Heuristic,
    Reference::Oracle,
];

/// The reference policies of one point on its final evaluation episodes, in the spec's
/// metric, and their MSEs. The oracle's figures are the mean over the point's seeds; each
/// seed's score is measured against its own oracle (see the module's docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct References {
    /// Random, straight, heuristic, oracle ([`LINES`]).
    pub values: [f64; 4],
    /// The same policies on the episodes the figure plots: a curve's points are the
    /// per-epoch evaluations (`epochs.eval_episodes` episodes), a sweep's the final
    /// evaluation's. The MSE is heavy-tailed (a slot with two reports or fewer can cost
    /// thousands of m²), so a few episodes seldom hold one: a line drawn from other
    /// episodes than the curve's would not be level with it.
    pub lines: [f64; 4],
    pub straight_mse: f64,
    /// The mean over the point's seeds.
    pub oracle_mse: f64,
    /// Theorem 1 at Prop. 1's geometry (tables only).
    pub floor: f64,
}

/// One reference policy at one point's config: its final value in the spec's metric, its
/// line (see [`References::lines`]) and its final MSE.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Evaluated {
    value: f64,
    line: f64,
    mse: f64,
}

fn evaluate(spec: &Spec, p: &Point, r: Reference) -> anyhow::Result<Evaluated> {
    let on = |ids: Vec<_>| {
        reference_totals(&p.config, r, ids)
            .with_context(|| format!("evaluating the {} policy", r.name()))
    };
    let t = on(final_ids(&p.config).collect())?;
    let value = in_metric(spec, t.mse_m2(), t.mean_error_m());
    let line = match spec.kind {
        Kind::Sweep | Kind::Traffic => value,
        Kind::Curve => {
            let t = on(eval_ids(&p.config).collect())?;
            in_metric(spec, t.mse_m2(), t.mean_error_m())
        }
    };
    Ok(Evaluated {
        value,
        line,
        mse: t.mse_m2(),
    })
}

/// The references of `p`'s `(series, x)` with `p`'s own oracle; [`aggregate`] replaces the
/// oracle by the mean over the point's seeds.
fn references(spec: &Spec, p: &Point, evaluated: impl Fn(Reference) -> Evaluated) -> References {
    let oracle = evaluated(Reference::Oracle);
    let mut values = [f64::NAN; 4];
    let mut lines = [f64::NAN; 4];
    let mut straight_mse = f64::NAN;
    for ((v, line), r) in values.iter_mut().zip(lines.iter_mut()).zip(LINES) {
        let e = evaluated(r);
        (*v, *line) = (e.value, e.line);
        if r == Reference::Straight {
            straight_mse = e.mse;
        }
    }
    let floor = floor_mse(&p.config).unwrap_or(f64::NAN);
    References {
        values,
        lines,
        straight_mse,
        oracle_mse: oracle.mse,
        // An error in metres: Theorem 1's error, the root of its MSE.
        floor: if spec.metric == "mse_m2" {
            floor
        } else {
            floor.sqrt()
        },
    }
}

/// The busiest agent's cumulative uplink (MB) by the end of each epoch of the finished run
/// in `run`: its link uplink per update (`armarl comm-report`) times the epoch's updates.
fn uplink_mb(run: &Path) -> anyhow::Result<Vec<f64>> {
    let report = crate::comm::CommReport::of_run(run)
        .with_context(|| format!("the traffic of {}", run.display()))?;
    let per_update = report
        .per_agent
        .iter()
        .map(|l| l.up_bytes)
        .fold(0.0, f64::max);
    let updates = metrics_column(&run.join(armarl_protocol::run_dir::METRICS), "updates")?;
    Ok(updates.iter().map(|u| u * per_update / 1e6).collect())
}

/// A run's final value in the spec's metric and its MSE, from its final evaluation
/// (`final_eval.csv`); `None` for a run that has none.
fn final_value(spec: &Spec, run: &Path) -> anyhow::Result<Option<(f64, f64)>> {
    if !run.join(armarl_protocol::run_dir::FINAL_EVAL).exists() {
        return Ok(None);
    }
    let e = crate::references::read_final_evaluation(run)?;
    Ok(Some((in_metric(spec, e.mse_m2, e.mean_error_m), e.mse_m2)))
}

/// A value in the spec's metric from an MSE and a mean error (the spec allows `mse_m2`,
/// `rmse_m` and `mean_error_m`).
fn in_metric(spec: &Spec, mse: f64, mean_error: f64) -> f64 {
    match spec.metric.as_str() {
        "mse_m2" => mse,
        "rmse_m" => mse.sqrt(),
        _ => mean_error,
    }
}

/// The world a reference policy is played in: the point's config but for the scheme that
/// learns in it (`learning.algo`), which no reference policy reads. Points of series that
/// differ only in their scheme (Fig. 8's, Fig. 4's) share their references.
fn world_key(p: &Point) -> String {
    let mut c = p.config.clone();
    c.learning.algo = armarl_protocol::config::Algo::Ar;
    c.to_toml_string()
}

/// Every reference evaluation [`aggregate`] needs, on `jobs` threads: each point's oracle
/// (the score's one is each seed's own), and the other lines at the first point of each
/// `(series, x)` — each once per world ([`world_key`]): a point whose world an earlier
/// point has takes its evaluations. An evaluation draws only from its own config's seeds,
/// so the threads change no number; `evaluated[i]` holds point `i`'s.
fn evaluate_all(
    spec: &Spec,
    points: &[Point],
    jobs: usize,
    stop: &Stop,
) -> anyhow::Result<Vec<HashMap<Reference, Evaluated>>> {
    let mut first = std::collections::BTreeSet::new();
    let wanted: Vec<(usize, Reference)> = points
        .iter()
        .enumerate()
        .flat_map(|(i, p)| {
            let all = first.insert((p.series, p.x));
            LINES
                .into_iter()
                .filter(move |&r| all || r == Reference::Oracle)
                .map(move |r| (i, r))
        })
        .collect();
    let keys: Vec<String> = points.iter().map(world_key).collect();
    // Each wanted evaluation's first point of the same world and reference.
    let mut owner: HashMap<(&str, Reference), usize> = HashMap::new();
    let source: Vec<(usize, Reference)> = wanted
        .iter()
        .map(|&(i, r)| (*owner.entry((keys[i].as_str(), r)).or_insert(i), r))
        .collect();
    let work: Vec<(usize, Reference)> = wanted
        .iter()
        .zip(&source)
        .filter(|(w, s)| w == s)
        .map(|(w, _)| *w)
        .collect();
    eprintln!(
        "evaluating the reference policies at {} points ({} evaluations, {jobs} thread(s))",
        points.len(),
        work.len()
    );
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done: Vec<anyhow::Result<Vec<(usize, Evaluated)>>> = std::thread::scope(|scope| {
        let threads: Vec<_> = (0..jobs.max(1))
            .map(|_| {
                scope.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let w = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&(i, r)) = work.get(w) else {
                            return Ok(out);
                        };
                        if let Some(signal) = stop.asked() {
                            anyhow::bail!(
                                "stopped by {signal} before the reference evaluations ended"
                            );
                        }
                        out.push((w, evaluate(spec, &points[i], r)?));
                    }
                })
            })
            .collect();
        threads
            .into_iter()
            .map(|t| {
                t.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a reference evaluation panicked")))
            })
            .collect()
    });
    let mut evaluated = vec![HashMap::new(); points.len()];
    for part in done {
        for (w, e) in part? {
            let (i, r) = work[w];
            evaluated[i].insert(r, e);
        }
    }
    for (&(i, r), &(from, _)) in wanted.iter().zip(&source) {
        if from != i {
            let e = evaluated[from][&r];
            evaluated[i].insert(r, e);
        }
    }
    Ok(evaluated)
}

/// Reads every finished run of the spec; evaluates the references on `jobs` threads, until
/// `stop` is asked.
pub fn aggregate(
    spec: &Spec,
    points: &[Point],
    dir: &Path,
    jobs: usize,
    stop: &Stop,
) -> anyhow::Result<Stats> {
    let mut stats = Stats::default();
    let mut curves: Vec<((usize, usize), f64)> = Vec::new();
    let mut oracles: BTreeMap<(usize, Option<usize>), Vec<Evaluated>> = BTreeMap::new();
    let evaluated = evaluate_all(spec, points, jobs, stop)?;
    for (p, at) in points.iter().zip(&evaluated) {
        let key = (p.series, p.x);
        let oracle = at[&Reference::Oracle];
        oracles.entry(key).or_default().push(oracle);
        if let std::collections::btree_map::Entry::Vacant(e) = stats.references.entry(key) {
            e.insert(references(spec, p, |r| at[&r]));
        }
        let run = dir.join(&p.hash);
        let metrics = run.join(armarl_protocol::run_dir::METRICS);
        if !metrics.exists() {
            stats.missing += 1;
            continue;
        }
        let Some((fin, mse)) = final_value(spec, &run)? else {
            stats.missing += 1;
            continue;
        };
        let values = metrics_column(&metrics, &spec.metric)?;
        if spec.x_axis == XAxis::UplinkMb && !stats.uplink_mb.contains_key(&p.series) {
            stats.uplink_mb.insert(p.series, uplink_mb(&run)?);
        }
        stats.finals.entry(key).or_default().push((p.seed, fin));
        let r = &stats.references[&key];
        stats
            .scores
            .entry(key)
            .or_default()
            .push((p.seed, score(mse, r.straight_mse, oracle.mse)));
        if spec.kind == Kind::Curve {
            curves.extend(
                values
                    .iter()
                    .enumerate()
                    .map(|(e, &v)| ((p.series, e + 1), v)),
            );
        }
    }
    let oracle_at = LINES
        .iter()
        .position(|&r| r == Reference::Oracle)
        .expect("the oracle is drawn");
    for (key, seeds) in oracles {
        let mean = |f: fn(&Evaluated) -> f64| seeds.iter().map(f).sum::<f64>() / seeds.len() as f64;
        if let Some(r) = stats.references.get_mut(&key) {
            r.values[oracle_at] = mean(|e| e.value);
            r.lines[oracle_at] = mean(|e| e.line);
            r.oracle_mse = mean(|e| e.mse);
        }
    }
    stats.per_epoch = group(curves)
        .into_iter()
        .map(|(k, v)| (k, Summary::of(&v)))
        .collect();
    Ok(stats)
}

fn x_value(spec: &Spec, x: Option<usize>) -> String {
    match (&spec.sweep, x) {
        (Some(s), Some(i)) => show(&s.values[i]),
        _ => String::new(),
    }
}

fn x_number(spec: &Spec, x: Option<usize>) -> f64 {
    match (&spec.sweep, x) {
        (Some(s), Some(i)) => match &s.values[i] {
            toml::Value::Integer(v) => *v as f64,
            toml::Value::Float(v) => *v,
            _ => i as f64,
        },
        _ => 0.0,
    }
}

/// One measured claim.
#[derive(Debug, Clone)]
pub struct Measured {
    pub what: String,
    pub at: String,
    pub paper_percent: f64,
    /// `100 (a − b) / b` per seed, over the seeds both have.
    pub ours: Option<Summary>,
}

impl Measured {
    pub fn same_direction(&self) -> Option<bool> {
        self.ours
            .map(|s| s.mean.signum() == self.paper_percent.signum())
    }

    /// Whether the 95% interval excludes no difference.
    pub fn confident(&self) -> Option<bool> {
        self.ours
            .filter(|s| s.n > 1)
            .map(|s| s.ci_low > 0.0 || s.ci_high < 0.0)
    }
}

pub fn claims(spec: &Spec, stats: &Stats) -> Vec<Measured> {
    spec.claims
        .iter()
        .map(|c| {
            let index = |v: &toml::Value| spec.series_index(v);
            let x =
                c.at.as_ref()
                    .and_then(|at| spec.sweep.as_ref()?.values.iter().position(|v| v == at));
            let seeds = |s: Option<usize>| -> BTreeMap<u64, f64> {
                s.and_then(|s| stats.finals.get(&(s, x)))
                    .map(|v| v.iter().copied().collect())
                    .unwrap_or_default()
            };
            let (a, b) = (seeds(index(&c.series)), seeds(index(&c.versus)));
            let diffs: Vec<f64> = a
                .iter()
                .filter_map(|(seed, va)| b.get(seed).map(|vb| 100.0 * (va - vb) / vb))
                .collect();
            Measured {
                what: c.what.clone(),
                at: c.at.as_ref().map(show).unwrap_or_default(),
                paper_percent: c.paper_percent,
                ours: (!diffs.is_empty()).then(|| Summary::of(&diffs)),
            }
        })
        .collect()
}
