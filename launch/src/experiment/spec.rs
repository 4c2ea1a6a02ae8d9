//! An experiment spec (`experiments/NAME.toml`) and the points it names: one resolved run
//! config per (series, x, seed), each with the hash that names its folder.

use std::path::Path;

use anyhow::{Context, bail};
use armarl_protocol::RunConfig;
use serde::Deserialize;

/// An experiment spec.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// What the figure shows.
    pub title: String,
    /// The paper's figure it regenerates ("Fig. 3").
    pub figure: String,
    /// `curve`: the error per epoch of each series; `sweep`: the final error against x;
    /// `traffic`: an update's bytes against x.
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
    /// A curve's x axis: `epochs` (the default), or `uplink_mb` — the busiest agent's
    /// cumulative bytes on the UAV–BS uplink by the end of each epoch, so that schemes
    /// that send less are compared at the same traffic.
    #[serde(default)]
    pub x_axis: XAxis,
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

/// A curve's x axis.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum XAxis {
    #[default]
    Epochs,
    UplinkMb,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Curve,
    Sweep,
    /// The bytes of an update against the `[sweep]` key, from the runs' `comm.csv`, with
    /// the protocol's sizes ([`super::traffic`]); no errors, no claims.
    Traffic,
}

/// A config key and the values it takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// A dotted config key (`learning.algo`, `target.speed_mps`); for the series, `""`
    /// makes each value a table of dotted keys (`{ "wire.precision" = "int8",
    /// "learning.update_every" = 5 }`), a series that differs in several keys, each with a
    /// label (claims may name a series by its label).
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

    pub fn check(&self) -> anyhow::Result<()> {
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
        if self.series.key.is_empty() {
            // Each value is a table of dotted keys: a series that differs in several keys.
            if let Some(v) = self.series.values.iter().find(|v| !v.is_table()) {
                bail!("series.key = \"\" takes tables of dotted keys as values, not {v}");
            }
            if self.series.labels.len() != self.series.values.len() {
                bail!("series.key = \"\" needs a label for each of its values");
            }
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
            (Kind::Traffic, None) => bail!("kind = \"traffic\" needs a [sweep] table"),
            (Kind::Curve, Some(_)) => bail!("kind = \"curve\" takes no [sweep] table"),
            (Kind::Sweep | Kind::Traffic, Some(s)) if s.values.is_empty() => {
                bail!("sweep.values is empty")
            }
            _ => {}
        }
        if self.kind == Kind::Traffic && !self.claims.is_empty() {
            bail!("kind = \"traffic\" measures bytes, not the claims of errors: no [[claims]]");
        }
        if self.kind != Kind::Curve && self.x_axis != XAxis::Epochs {
            bail!("x_axis = \"uplink_mb\" is a curve's: a sweep's x axis is its [sweep] key");
        }
        for c in &self.claims {
            for v in [&c.series, &c.versus] {
                if self.series_index(v).is_none() {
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

    /// The series a claim names: by its value, or by its label.
    pub fn series_index(&self, v: &toml::Value) -> Option<usize> {
        self.series.values.iter().position(|s| s == v).or_else(|| {
            let label = v.as_str()?;
            self.series.labels.iter().position(|l| l == label)
        })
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
        // A series of several keys, without the commas a CSV field cannot hold.
        toml::Value::Table(t) => t
            .iter()
            .map(|(k, v)| format!("{k}={}", show(v)))
            .collect::<Vec<_>>()
            .join("; "),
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
                match (spec.series.key.as_str(), sv) {
                    ("", toml::Value::Table(keys)) => {
                        for (k, v) in keys {
                            set(&mut t, k, v.clone())?;
                        }
                    }
                    (key, v) => set(&mut t, key, v.clone())?,
                }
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

/// The hash of a resolved config: a run's folder name.
pub fn config_hash(config: &RunConfig) -> String {
    format!("{:016x}", fnv1a(&config.to_hash_text()))
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn a_series_of_several_keys_sets_each_and_is_named_by_its_label() {
        let spec = SPEC.replace(
            "key = \"learning.algo\"\nvalues = [\"ar\"]",
            "key = \"\"\nvalues = [{ \"wire.precision\" = \"int8\", \"learning.update_every\" = 5 }, { \"wire.precision\" = \"f32\" }]\nlabels = [\"int8, every 5th\", \"f32\"]",
        );
        let spec: Spec = toml::from_str(&spec).unwrap();
        spec.check().unwrap();
        let p = points(&spec, None).unwrap();
        let first = &p[0].config;
        assert_eq!(
            first.wire.precision,
            armarl_protocol::config::Precision::Int8
        );
        assert_eq!(first.learning.update_every, 5);
        let last = &p[p.len() - 1].config;
        assert_eq!(last.learning.update_every, 1);
        assert_eq!(
            spec.series_index(&toml::Value::String("f32".into())),
            Some(1)
        );
        assert_eq!(
            show(&spec.series.values[0]),
            "learning.update_every=5; wire.precision=int8"
        );
        // Without labels, or with a value that is not a table, it is refused by name.
        let mut bare = spec.clone();
        bare.series.labels.clear();
        assert!(bare.check().unwrap_err().to_string().contains("label"));
        let mut odd = spec.clone();
        odd.series.values.push(toml::Value::Integer(3));
        odd.series.labels.push("3".into());
        assert!(
            odd.check()
                .unwrap_err()
                .to_string()
                .contains("tables of dotted keys")
        );
    }

    #[test]
    fn a_traffic_experiment_needs_a_sweep_and_takes_no_claims() {
        let traffic = SPEC.replace("kind = \"curve\"", "kind = \"traffic\"");
        let e = toml::from_str::<Spec>(&traffic)
            .unwrap()
            .check()
            .unwrap_err();
        assert!(e.to_string().contains("needs a [sweep] table"), "{e}");
        let swept = traffic + "[sweep]\nkey = \"learning.batch_episodes\"\nvalues = [2, 4]\n";
        let spec: Spec = toml::from_str(&swept).unwrap();
        spec.check().unwrap();
        let claimed = swept
            + "[[claims]]\nwhat = \"x\"\npaper_percent = 1.0\nseries = \"ar\"\nversus = \"ar\"\n";
        let e = toml::from_str::<Spec>(&claimed)
            .unwrap()
            .check()
            .unwrap_err();
        assert!(e.to_string().contains("no [[claims]]"), "{e}");
    }

    #[test]
    fn only_a_curve_is_drawn_against_the_uplink() {
        let curve: Spec =
            toml::from_str(&SPEC.replace("seeds = 3", "seeds = 3\nx_axis = \"uplink_mb\""))
                .unwrap();
        assert_eq!(curve.x_axis, XAxis::UplinkMb);
        curve.check().unwrap();
        let plain: Spec = toml::from_str(SPEC).unwrap();
        assert_eq!(plain.x_axis, XAxis::Epochs);
        let sweep = SPEC.replace(
            "kind = \"curve\"",
            "kind = \"sweep\"\nx_axis = \"uplink_mb\"",
        ) + "[sweep]\nkey = \"fas.ports\"\nvalues = [4]\n";
        let e = toml::from_str::<Spec>(&sweep).unwrap().check().unwrap_err();
        assert!(e.to_string().contains("x_axis"), "{e}");
        assert!(
            toml::from_str::<Spec>(&SPEC.replace("seeds = 3", "seeds = 3\nx_axis = \"bytes\""))
                .is_err()
        );
    }
}
