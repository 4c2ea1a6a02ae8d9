//! `armarl experiment NAME`: one of the paper's figures as a set of real training runs.
//!
//! A spec (`experiments/NAME.toml`) names a base run config, the series (one line of the
//! figure per value of a config key: the scheme, the trajectory …), for a sweep the x axis
//! (another config key and its values), and the number of seeds. Every (series, x, seed)
//! is one `armarl train` cluster. A finished run's small results — its resolved config,
//! `metrics.csv`, `comm.csv`, `summary.txt` — are kept under
//! `results/NAME/<hash of the resolved config>/`, and a run whose results are there (under
//! any experiment) is not run again: a sweep can be stopped and resumed on any machine.
//! Then the seeds are aggregated (mean, standard deviation, 95% confidence interval by
//! Student's t), plotted (PNG and SVG), and the spec's claims are measured.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, bail};
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::{KEPT, RunDir};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Deserialize;

/// An experiment spec.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// What the figure shows.
    pub title: String,
    /// The paper's figure it regenerates ("Fig. 3").
    pub figure: String,
    /// `curve`: the error per epoch of each series; `sweep`: the final error against x.
    pub kind: Kind,
    /// How many seeds: `first_seed .. first_seed + seeds`.
    pub seeds: u64,
    /// The first seed (default 1). The reported runs take seeds disjoint from the tuning
    /// seeds (`docs/results.md` § the tuning protocol: tuning on 1 and 2, reports from 11).
    #[serde(default = "default_first_seed")]
    pub first_seed: u64,
    /// The column plotted and compared (a run's final value is its final evaluation's, in
    /// `final_eval.csv`; a curve's points are `metrics.csv`'s): `mse_m2` (the paper's "MSE of
    /// positioning"), `mean_error_m` or `rmse_m`.
    #[serde(default = "default_metric")]
    pub metric: String,
    /// The y axis's label.
    #[serde(default = "default_y_label")]
    pub y_label: String,
    /// The base run config: a preset and overrides, as an `armarl train` config file.
    pub config: toml::Table,
    pub series: Axis,
    /// For a sweep: the x axis.
    pub sweep: Option<Axis>,
    /// The paper's claims this experiment measures.
    #[serde(default)]
    pub claims: Vec<Claim>,
}

fn default_first_seed() -> u64 {
    1
}

fn default_metric() -> String {
    "mse_m2".into()
}

fn default_y_label() -> String {
    "MSE of positioning (m²)".into()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Curve,
    Sweep,
}

/// A config key and the values it takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// A dotted config key (`learning.algo`, `target.speed_mps`).
    pub key: String,
    pub values: Vec<toml::Value>,
    /// Legend entries (series) — one per value; default: the values.
    #[serde(default)]
    pub labels: Vec<String>,
    /// The axis title (sweep).
    #[serde(default)]
    pub label: String,
}

/// "`series` has a `paper_percent` lower error than `versus`" (negative: lower), at sweep
/// value `at` if given.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    pub what: String,
    pub paper_percent: f64,
    pub series: toml::Value,
    pub versus: toml::Value,
    /// For a sweep: the x value the claim is read at (one of `sweep.values`).
    #[serde(default)]
    pub at: Option<toml::Value>,
}

impl Spec {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let spec: Spec = toml::from_str(&text)
            .with_context(|| format!("{}: not an experiment spec", path.display()))?;
        spec.check()
            .with_context(|| format!("{}: not a valid experiment spec", path.display()))?;
        Ok(spec)
    }

    fn check(&self) -> anyhow::Result<()> {
        if self.seeds == 0 {
            bail!("seeds = 0: at least one seed");
        }
        // A seed travels as a TOML integer (i64).
        if self
            .first_seed
            .checked_add(self.seeds - 1)
            .is_none_or(|last| i64::try_from(last).is_err())
        {
            bail!(
                "first_seed = {} with seeds = {}: the last seed is beyond a TOML integer",
                self.first_seed,
                self.seeds
            );
        }
        if !["mse_m2", "mean_error_m", "rmse_m"].contains(&self.metric.as_str()) {
            bail!(
                "metric = {:?}: one of mse_m2, mean_error_m, rmse_m",
                self.metric
            );
        }
        if self.series.values.is_empty() {
            bail!("series.values is empty");
        }
        for axis in std::iter::once(&self.series).chain(&self.sweep) {
            if !axis.labels.is_empty() && axis.labels.len() != axis.values.len() {
                bail!(
                    "{}: {} labels for {} values",
                    axis.key,
                    axis.labels.len(),
                    axis.values.len()
                );
            }
        }
        match (self.kind, &self.sweep) {
            (Kind::Sweep, None) => bail!("kind = \"sweep\" needs a [sweep] table"),
            (Kind::Curve, Some(_)) => bail!("kind = \"curve\" takes no [sweep] table"),
            (Kind::Sweep, Some(s)) if s.values.is_empty() => bail!("sweep.values is empty"),
            _ => {}
        }
        for c in &self.claims {
            for v in [&c.series, &c.versus] {
                if !self.series.values.contains(v) {
                    bail!("claim `{}`: {v} is not one of the series", c.what);
                }
            }
            if let Some(at) = &c.at
                && !self.sweep.as_ref().is_some_and(|s| s.values.contains(at))
            {
                bail!(
                    "claim `{}`: at = {at} is not one of the sweep's values",
                    c.what
                );
            }
        }
        Ok(())
    }

    /// The seeds every point runs.
    pub fn seed_range(&self) -> std::ops::Range<u64> {
        self.first_seed..self.first_seed + self.seeds
    }

    fn xs(&self) -> Vec<Option<toml::Value>> {
        match &self.sweep {
            Some(s) => s.values.iter().cloned().map(Some).collect(),
            None => vec![None],
        }
    }

    /// Legend entry of series value `i`.
    pub fn series_label(&self, i: usize) -> String {
        self.series
            .labels
            .get(i)
            .cloned()
            .unwrap_or_else(|| show(&self.series.values[i]))
    }
}

/// A TOML value as a person reads it (strings without quotes).
pub fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Sets a dotted key in a table, creating tables on the way.
fn set(table: &mut toml::Table, key: &str, value: toml::Value) -> anyhow::Result<()> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts
        .pop()
        .filter(|l| !l.is_empty())
        .context("an empty key")?;
    let mut t = table;
    for p in parts {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .with_context(|| format!("{key}: `{p}` is not a table"))?;
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// One run of an experiment.
#[derive(Debug, Clone)]
pub struct Point {
    pub series: usize,
    pub x: Option<usize>,
    pub seed: u64,
    pub config: RunConfig,
    /// 16 hex digits of the resolved config's hash: the run's folder name.
    pub hash: String,
}

/// FNV-1a, 64 bits: stable across platforms and versions, enough to name a config.
fn fnv1a(text: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Every run of the spec, in order: series, x, seed.
pub fn points(spec: &Spec, epochs: Option<usize>) -> anyhow::Result<Vec<Point>> {
    let mut out = Vec::new();
    for (si, sv) in spec.series.values.iter().enumerate() {
        for (xi, xv) in spec.xs().into_iter().enumerate() {
            for seed in spec.seed_range() {
                let mut t = spec.config.clone();
                set(&mut t, &spec.series.key, sv.clone())?;
                if let (Some(sweep), Some(xv)) = (&spec.sweep, &xv) {
                    set(&mut t, &sweep.key, xv.clone())?;
                }
                set(&mut t, "seeds.seed", toml::Value::Integer(seed as i64))?;
                if let Some(e) = epochs {
                    set(&mut t, "epochs.count", toml::Value::Integer(e as i64))?;
                }
                let text = toml::to_string(&t)?;
                let config = RunConfig::from_toml_str(&text).with_context(|| {
                    format!(
                        "series {} = {}{}, seed {seed}",
                        spec.series.key,
                        show(sv),
                        xv.as_ref()
                            .map(|x| format!(", x = {}", show(x)))
                            .unwrap_or_default()
                    )
                })?;
                let hash = config_hash(&config);
                out.push(Point {
                    series: si,
                    x: xv.is_some().then_some(xi),
                    seed,
                    config,
                    hash,
                });
            }
        }
    }
    Ok(out)
}

/// Whether `dir` holds every file a finished run keeps.
fn complete(dir: &Path) -> bool {
    KEPT.iter().all(|f| dir.join(f).exists())
}

/// The hash of a resolved config: a run's folder name.
fn config_hash(config: &RunConfig) -> String {
    format!("{:016x}", fnv1a(&config.to_toml_string()))
}

/// Every finished run under `results/`, by the hash of the config it kept: the runs of
/// every experiment (`results/NAME/HASH/`) and runs kept by hand one level deeper
/// (`results/STUDY/RUN/`, e.g. `experiments/goal.sh`'s), so that a run made once with the
/// same config is never made again. A kept config must read back to exactly its own text:
/// one written in an older format (a key since added, whose default would fill the gap)
/// is not today's config, and its run is not reused.
fn finished_runs(results: &Path) -> BTreeMap<String, PathBuf> {
    let mut found = BTreeMap::new();
    let subdirs = |d: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d)
            .map(|r| {
                r.flatten()
                    .map(|e| e.path())
                    .filter(|p| p.is_dir())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    for study in subdirs(results) {
        for run in subdirs(&study) {
            if !complete(&run) {
                continue;
            }
            let Ok(text) = std::fs::read_to_string(RunDir::new(&run).config()) else {
                continue;
            };
            if let Ok(config) = RunConfig::from_toml_str(&text)
                && config.to_toml_string() == text
            {
                found.entry(config_hash(&config)).or_insert(run);
            }
        }
    }
    found
}

/// What `armarl experiment` was asked for.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    pub spec_path: PathBuf,
    /// `results/`: one folder per experiment.
    pub results: PathBuf,
    /// Where the runs train (their checkpoints and logs; removed once kept).
    pub work: PathBuf,
    pub seeds: Option<u64>,
    pub epochs: Option<usize>,
    pub jobs: usize,
}

/// What an experiment did.
#[derive(Debug, Clone)]
pub struct ExperimentOutcome {
    pub dir: PathBuf,
    pub ran: usize,
    pub reused: usize,
    pub failed: Vec<String>,
}

/// Runs the missing runs of an experiment, then aggregates, plots and measures claims.
pub fn run(options: &ExperimentOptions) -> anyhow::Result<ExperimentOutcome> {
    let mut spec = Spec::load(&options.spec_path)?;
    if let Some(k) = options.seeds {
        if k == 0 {
            bail!("--seeds 0: at least one seed");
        }
        spec.seeds = k;
        spec.check()
            .with_context(|| format!("--seeds {k} with {}", options.spec_path.display()))?;
    }
    if options.jobs == 0 {
        bail!("--jobs 0: at least one job");
    }
    let name = options
        .spec_path
        .file_stem()
        .and_then(|s| s.to_str())
        .context("the spec file has no name")?
        .to_string();
    let dir = options.results.join(&name);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let points = points(&spec, options.epochs)?;
    let mut todo = Vec::new();
    let mut reused = 0;
    let finished = finished_runs(&options.results);
    for p in &points {
        let own = dir.join(&p.hash);
        let found = if complete(&own) {
            Some(&own)
        } else {
            finished.get(&p.hash)
        };
        match found {
            Some(found) if *found == own => {}
            Some(found) => {
                copy_kept(found, &own)?;
                reused += 1;
            }
            None => todo.push(p.clone()),
        }
    }
    let total = todo.len();
    eprintln!(
        "{name}: {} runs, {} already done{}, {total} to run with {} job(s)",
        points.len(),
        points.len() - total,
        if reused > 0 {
            format!(" ({reused} found under other experiments)")
        } else {
            String::new()
        },
        options.jobs
    );
    let failed = run_all(&spec, &name, options, &dir, todo)?;
    let stats = crate::figures::aggregate(&spec, &points, &dir)?;
    crate::figures::write_all(&spec, &name, &dir, &stats)?;
    Ok(ExperimentOutcome {
        dir,
        ran: total - failed.len(),
        reused,
        failed,
    })
}

fn copy_kept(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for f in KEPT {
        std::fs::copy(from.join(f), to.join(f))
            .with_context(|| format!("copying {} to {}", from.join(f).display(), to.display()))?;
    }
    Ok(())
}

/// Runs `todo` with `jobs` clusters at once; returns the runs that failed.
fn run_all(
    spec: &Spec,
    name: &str,
    options: &ExperimentOptions,
    dir: &Path,
    todo: Vec<Point>,
) -> anyhow::Result<Vec<String>> {
    if todo.is_empty() {
        return Ok(Vec::new());
    }
    let exe = std::env::current_exe().context("finding the armarl binary")?;
    let bar = ProgressBar::new(todo.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:28}] {pos}/{len} runs, {eta} left | {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let queue = Arc::new(Mutex::new(std::collections::VecDeque::from(todo)));
    let failed = Arc::new(Mutex::new(Vec::new()));
    std::thread::scope(|scope| {
        for _ in 0..options.jobs {
            let (queue, failed, bar, exe) = (queue.clone(), failed.clone(), bar.clone(), &exe);
            scope.spawn(move || {
                loop {
                    let Some(p) = queue.lock().ok().and_then(|mut q| q.pop_front()) else {
                        return;
                    };
                    let what = describe(spec, &p);
                    bar.set_message(what.clone());
                    let started = Instant::now();
                    match run_one(exe, name, options, dir, &p) {
                        Ok(final_error) => say(
                            &bar,
                            format!(
                                "{what}: final mean error {final_error:.3} m ({:.0} s)",
                                started.elapsed().as_secs_f64()
                            ),
                        ),
                        Err(e) => {
                            say(&bar, format!("{what}: FAILED: {e:#}"));
                            if let Ok(mut f) = failed.lock() {
                                f.push(format!("{what}: {e:#}"));
                            }
                        }
                    }
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    let failed = failed.lock().map(|f| f.clone()).unwrap_or_default();
    Ok(failed)
}

/// A line above the progress bar, or on stderr when the bar is hidden (not a terminal).
pub fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

fn describe(spec: &Spec, p: &Point) -> String {
    let x = match (&spec.sweep, p.x) {
        (Some(s), Some(i)) => format!(", {} = {}", s.key, show(&s.values[i])),
        _ => String::new(),
    };
    format!("{}{x}, seed {}", spec.series_label(p.series), p.seed)
}

/// One `armarl train` cluster; its small results kept, its folder removed.
fn run_one(
    exe: &Path,
    name: &str,
    options: &ExperimentOptions,
    dir: &Path,
    p: &Point,
) -> anyhow::Result<f64> {
    let work = options.work.join(name).join(&p.hash);
    let config = work.join("run-config.toml");
    let text = p.config.to_toml_string();
    let run = work.join("run");
    // A run interrupted earlier (Ctrl-C, a lost machine) continues from its last epoch.
    let resume = std::fs::read_to_string(&config).ok().as_deref() == Some(text.as_str())
        && RunDir::new(&run).latest().exists();
    if !resume {
        if work.exists() {
            std::fs::remove_dir_all(&work)
                .with_context(|| format!("clearing {}", work.display()))?;
        }
        std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
        std::fs::write(&config, &text)?;
    }
    let log = work.join("train.log");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log)?;
    let mut cmd = Command::new(exe);
    cmd.args(["train", "--quiet"]);
    if resume {
        cmd.arg("--resume").arg(&run);
    } else {
        cmd.arg("--config").arg(&config).arg("--out").arg(&run);
    }
    let status = cmd
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .status()
        .context("starting armarl train")?;
    if !status.success() {
        bail!(
            "armarl train {status}; its output is in {}:\n{}",
            log.display(),
            crate::cluster::last_lines(&log, 10)
        );
    }
    let own = dir.join(&p.hash);
    copy_kept(&run, &own)?;
    let errors = crate::plot::read_errors(&own)?;
    std::fs::remove_dir_all(&work).with_context(|| format!("removing {}", work.display()))?;
    Ok(errors.last().map(|e| e.1).unwrap_or(f64::NAN))
}

/// Student's t quantile for a two-sided 95% interval with `df` degrees of freedom.
pub fn t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d if d <= 30 => T[d - 1],
        _ => 1.96,
    }
}

/// Mean, sample standard deviation and the 95% confidence interval of the mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    pub std: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

impl Summary {
    pub fn of(values: &[f64]) -> Self {
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            f64::NAN
        };
        let half = t95(n.saturating_sub(1)) * std / (n as f64).sqrt();
        Self {
            n,
            mean,
            std,
            ci_low: mean - half,
            ci_high: mean + half,
        }
    }
}

/// Groups values by key, keeping key order.
pub fn group<K: Ord + Clone>(items: impl IntoIterator<Item = (K, f64)>) -> BTreeMap<K, Vec<f64>> {
    let mut m: BTreeMap<K, Vec<f64>> = BTreeMap::new();
    for (k, v) in items {
        m.entry(k).or_default().push(v);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_of_known_samples_matches_students_t() {
        let s = Summary::of(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.n, 5);
        assert!((s.mean - 3.0).abs() < 1e-12);
        assert!((s.std - 2.5f64.sqrt()).abs() < 1e-12);
        // t(4) = 2.776: 3 ± 2.776 · 1.5811 / √5
        assert!((s.ci_high - (3.0 + 2.776 * 2.5f64.sqrt() / 5f64.sqrt())).abs() < 1e-9);
        let one = Summary::of(&[7.0]);
        assert!(one.std.is_nan() && one.ci_low.is_nan());
        assert_eq!(t95(100), 1.96);
    }

    #[test]
    fn a_dotted_key_is_set_through_new_tables() {
        let mut t = toml::Table::new();
        set(&mut t, "target.speed_mps", toml::Value::Float(15.0)).unwrap();
        set(&mut t, "learning.algo", toml::Value::String("vd".into())).unwrap();
        assert_eq!(t["target"]["speed_mps"].as_float(), Some(15.0));
        assert_eq!(t["learning"]["algo"].as_str(), Some("vd"));
        t.insert("x".into(), toml::Value::Integer(1));
        assert!(set(&mut t, "x.y", toml::Value::Integer(2)).is_err());
    }

    #[test]
    fn the_config_hash_is_fnv1a() {
        // Reference values of FNV-1a 64.
        assert_eq!(fnv1a(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a("a"), 0xaf63_dc4c_8601_ec8c);
    }

    const SPEC: &str = r#"
title = "t"
figure = "f"
kind = "curve"
seeds = 3
first_seed = 11
[config]
preset = "default"
[series]
key = "learning.algo"
values = ["ar"]
"#;

    #[test]
    fn the_seeds_start_at_first_seed() {
        let spec: Spec = toml::from_str(SPEC).unwrap();
        spec.check().unwrap();
        let seeds: Vec<u64> = points(&spec, None)
            .unwrap()
            .iter()
            .map(|p| p.seed)
            .collect();
        assert_eq!(seeds, [11, 12, 13]);
        let seed_of = |p: &Point| p.config.seeds.seed;
        assert_eq!(
            points(&spec, None)
                .unwrap()
                .iter()
                .map(seed_of)
                .collect::<Vec<_>>(),
            [11, 12, 13]
        );
        let plain: Spec = toml::from_str(&SPEC.replace("first_seed = 11\n", "")).unwrap();
        assert_eq!(plain.seed_range(), 1..4);
        let over: Spec =
            toml::from_str(&SPEC.replace("first_seed = 11", "first_seed = 9223372036854775806"))
                .unwrap();
        let e = over.check().unwrap_err().to_string();
        assert!(e.contains("first_seed = 9223372036854775806"), "{e}");
    }

    #[test]
    fn a_run_kept_anywhere_under_results_is_found_by_its_config_unless_its_format_is_old() {
        let root = std::env::temp_dir().join(format!("armarl-finished-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let keep = |dir: &Path, config: &str| {
            std::fs::create_dir_all(dir).unwrap();
            for f in KEPT {
                std::fs::write(dir.join(f), "").unwrap();
            }
            std::fs::write(dir.join("config.toml"), config).unwrap();
        };
        let mut c = RunConfig::default_preset();
        c.seeds.seed = 11;
        let text = c.to_toml_string();
        keep(&root.join("goal-default").join("ar-s11"), &text);
        c.seeds.seed = 12;
        let twelve = c.to_toml_string();
        // The same config without its last key: what an older format wrote.
        let old = twelve.trim_end().rsplit_once('\n').unwrap().0.to_string();
        assert!(RunConfig::from_toml_str(&old).is_ok(), "still parses");
        keep(&root.join("goal-default").join("ar-s12"), &old);
        // Unfinished: no summary.
        c.seeds.seed = 13;
        let unfinished = root.join("fig").join(config_hash(&c));
        keep(&unfinished, &c.to_toml_string());
        std::fs::remove_file(unfinished.join("summary.txt")).unwrap();

        let found = finished_runs(&root);
        let eleven = config_hash(&RunConfig::from_toml_str(&text).unwrap());
        assert_eq!(
            found.get(&eleven),
            Some(&root.join("goal-default").join("ar-s11"))
        );
        assert_eq!(found.len(), 1, "{found:?}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
