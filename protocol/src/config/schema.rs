//! Which schema a config text means, and the record that says so.
//!
//! A config armarl writes (a run folder's `config.toml`, `armarl config`) starts with its
//! record, `armarl_version` and `config_schema`. A key that a config lacks means what it
//! meant in the schema the config was written in:
//!
//! - a config with a record is read in its `config_schema`;
//! - a config without one that holds every key of schema 1 (every key but those of
//!   [`ADDED`]) was written whole by an armarl before the record (or is a whole copy of
//!   one) and is read in schema 1;
//! - any other config is a person's partial config, read in today's schema
//!   ([`SCHEMA`]): what it leaves out takes today's defaults.
//!
//! Read in schema `s`, a key of [`ADDED`] that arrived after `s` and that the text lacks
//! takes its earlier value: the value at which this armarl does what the armarl before
//! the key did.

use super::error::ConfigLoadError;

/// The schema this armarl writes. 1: every config written before the record; 2: the
/// record, and the keys of [`ADDED`] since 2; 3: `estimator.fix_gate_sigma`.
pub const SCHEMA: u32 = 3;

/// This armarl's version, as the record names it.
pub const ARMARL_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The record's keys, at the top of a config and in a checkpoint's metadata.
pub const VERSION_KEY: &str = "armarl_version";
pub const SCHEMA_KEY: &str = "config_schema";

/// What a key arriving in a schema means when a config of an earlier one lacks it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Earlier {
    /// The preset's value: today's default does what the armarl before the key did (or
    /// the key changes no number a run reports: a wait, a final evaluation added after
    /// training, a value only a setting the earlier config cannot hold reads).
    Preset,
    /// This value (TOML) does what the armarl before the key did.
    Value(&'static str),
}

/// A key added to the schema after the first run folders were written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Added {
    /// Dotted, a leaf of the config's table.
    pub key: &'static str,
    /// The first schema that has it.
    pub since: u32,
    pub earlier: Earlier,
}

const fn added(key: &'static str, earlier: Earlier) -> Added {
    added_in(2, key, earlier)
}

const fn added_in(since: u32, key: &'static str, earlier: Earlier) -> Added {
    Added {
        key,
        since,
        earlier,
    }
}

use Earlier::{Preset, Value};

/// Every key the first run folders' configs lack, in the order they arrived (`git log -p
/// protocol/src/config`), with the value that keeps an earlier config's meaning.
pub const ADDED: [Added; 39] = [
    // One output per port before the shared port scorer (5fe0f00).
    added("learning.shared_port_scorer", Value("false")),
    // A process that died ended the run before the restart policy (c7cd36b); a restarted
    // epoch gives the same numbers, so today's policy changes nothing a run reports.
    added("cluster.restart.bs.policy", Preset),
    added("cluster.restart.bs.max_restarts", Preset),
    added("cluster.restart.bs.backoff_s", Preset),
    added("cluster.restart.world.policy", Preset),
    added("cluster.restart.world.max_restarts", Preset),
    added("cluster.restart.world.backoff_s", Preset),
    added("cluster.restart.agents.policy", Preset),
    added("cluster.restart.agents.max_restarts", Preset),
    added("cluster.restart.agents.backoff_s", Preset),
    // The oracle's planner kept the values it was written with (4f2c79d); the final
    // evaluation came with it, after the last epoch: the training is the same.
    added("planner.horizon_slots", Preset),
    added("planner.sweeps", Preset),
    added("planner.samples", Preset),
    added("epochs.final_episodes", Preset),
    // The least squares before the tracker (9f96f1a); the tracker's keys do nothing
    // under it.
    added("estimator.method", Value("\"ls\"")),
    added("estimator.process_noise_mps2", Preset),
    added("estimator.gate_sigma", Preset),
    added("estimator.reset_trace_m2", Preset),
    added("estimator.reset_gated_slots", Preset),
    // The paper's state, without the BS's estimate (c767778, added off).
    added("learning.observe_estimate", Value("false")),
    // No geometry term in the reward, and the movement learned (b19d0c8).
    added("reward.shaping", Value("\"none\"")),
    added("reward.shaping_scale_m2", Preset),
    added("learning.movement", Value("\"learned\"")),
    // f32 on the wire (1db9de4), an update after every episode (9f73060), the exact
    // split (8864fcf): today's defaults.
    added("wire.precision", Value("\"f32\"")),
    added("learning.update_every", Value("1")),
    added("learning.split", Value("\"exact\"")),
    // No level term (cf8b5c3); its start (f7a41f2) does nothing without it.
    added("learning.port_level", Value("false")),
    added("learning.port_level_start_db", Preset),
    added("learning.port_level_start_weight", Preset),
    // The restart waits doubled without a cap (schema 2).
    added("cluster.restart.bs.backoff_max_s", Preset),
    added("cluster.restart.world.backoff_max_s", Preset),
    added("cluster.restart.agents.backoff_max_s", Preset),
    // The IMM's table (schema 2): read only by `estimator.method = "imm"`, which no
    // earlier config can hold.
    added("estimator.imm.transition", Preset),
    added("estimator.imm.start", Preset),
    added("estimator.imm.cv_noise_mps2", Preset),
    added("estimator.imm.ct_noise_mps2", Preset),
    added("estimator.imm.turn_noise_dps2", Preset),
    added("estimator.imm.turn_rate_start_dps", Preset),
    // The loss rule against the slot's own fix (schema 3), off before it existed.
    added_in(3, "estimator.fix_gate_sigma", Value("0.0")),
];

/// The record at the top of a config armarl wrote: which armarl, which schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    /// `None` when a person wrote `config_schema` alone.
    pub armarl_version: Option<String>,
    pub config_schema: u32,
}

impl Record {
    /// This armarl's record.
    pub fn current() -> Self {
        Self {
            armarl_version: Some(ARMARL_VERSION.to_string()),
            config_schema: SCHEMA,
        }
    }

    /// The record's lines, as a config's text starts with them.
    pub fn lines(&self) -> String {
        let version = self
            .armarl_version
            .as_deref()
            .map(|v| format!("{VERSION_KEY} = {}\n", toml::Value::from(v)))
            .unwrap_or_default();
        format!("{version}{SCHEMA_KEY} = {}\n", self.config_schema)
    }

    /// The record as metadata entries (a checkpoint's).
    pub fn metadata(&self) -> Vec<(&'static str, String)> {
        let mut m = vec![(SCHEMA_KEY, self.config_schema.to_string())];
        if let Some(v) = &self.armarl_version {
            m.push((VERSION_KEY, v.clone()));
        }
        m
    }

    /// The record in metadata that [`Self::metadata`] wrote; `None` without one (written
    /// before the record) or when it does not parse.
    pub fn from_metadata(get: impl Fn(&str) -> Option<String>) -> Option<Self> {
        Some(Self {
            config_schema: get(SCHEMA_KEY)?.parse().ok()?,
            armarl_version: get(VERSION_KEY),
        })
    }

    /// "armarl 0.1.0, config schema 2"
    pub fn describe(&self) -> String {
        match &self.armarl_version {
            Some(v) => format!("armarl {v}, config schema {}", self.config_schema),
            None => format!("config schema {}", self.config_schema),
        }
    }

    /// Takes the record's keys out of a config's top-level table; each error names its
    /// key.
    pub(super) fn take(user: &mut toml::Table) -> Result<Option<Self>, ConfigLoadError> {
        let version = match user.remove(VERSION_KEY) {
            None => None,
            Some(toml::Value::String(s)) => Some(s),
            Some(other) => {
                return Err(key_error(
                    VERSION_KEY,
                    format!("expected a string, found a {}", other.type_str()),
                ));
            }
        };
        let schema = match user.remove(SCHEMA_KEY) {
            None if version.is_none() => return Ok(None),
            None => {
                return Err(key_error(
                    SCHEMA_KEY,
                    format!("missing beside {VERSION_KEY}: the record names the schema"),
                ));
            }
            Some(toml::Value::Integer(i)) if (1..=i64::from(SCHEMA)).contains(&i) => i as u32,
            Some(toml::Value::Integer(i)) if i > i64::from(SCHEMA) => {
                let by = version
                    .as_deref()
                    .map_or("a newer armarl".into(), |v| format!("armarl {v}"));
                return Err(key_error(
                    SCHEMA_KEY,
                    format!(
                        "{i}: written by {by} in config schema {i}; this is armarl \
                         {ARMARL_VERSION}, which reads config schemas 1 to {SCHEMA}: use \
                         that armarl (or a newer one than this)"
                    ),
                ));
            }
            Some(other) => {
                return Err(key_error(
                    SCHEMA_KEY,
                    format!("expected a schema number from 1 to {SCHEMA}, found {other}"),
                ));
            }
        };
        Ok(Some(Self {
            armarl_version: version,
            config_schema: schema,
        }))
    }
}

fn key_error(key: &str, message: String) -> ConfigLoadError {
    ConfigLoadError::Key {
        key: key.into(),
        message,
    }
}

/// Who wrote a config, as far as its text says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Written {
    /// It carries armarl's record.
    Recorded(Record),
    /// No record, every key of schema 1: written whole by an armarl before the record.
    Whole,
    /// Neither: a person's config, read in today's schema.
    Partial,
}

/// How a config text was read: who wrote it, in which schema it is read, and the keys it
/// lacks that took an earlier value than today's default.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    pub written: Written,
    pub schema: u32,
    /// `(key, value)` as TOML.
    pub earlier: Vec<(&'static str, String)>,
}

impl Reading {
    /// Whether armarl wrote the text (with or without its record).
    pub fn by_armarl(&self) -> bool {
        self.written != Written::Partial
    }

    /// Who wrote the config, as a message names it.
    pub fn describe(&self) -> String {
        match &self.written {
            Written::Recorded(r) => r.describe(),
            Written::Whole => {
                "an armarl before the version record (config schema 1: no record)".into()
            }
            Written::Partial => format!("a person (a partial config, read in schema {SCHEMA})"),
        }
    }

    /// The keys read at an earlier value, `key = value, ...`; empty when none.
    pub fn earlier_text(&self) -> String {
        let shown: Vec<String> = self
            .earlier
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        shown.join(", ")
    }

    /// Reads `user` (a config's table without its record) against the schema's key set:
    /// who wrote it and in which schema it is read.
    pub(super) fn classify(record: Option<Record>, user: &toml::Table, keys: &[String]) -> Self {
        let (written, schema) = match record {
            Some(r) => {
                let s = r.config_schema;
                (Written::Recorded(r), s)
            }
            None => {
                let whole = keys
                    .iter()
                    .filter(|k| !ADDED.iter().any(|a| a.key == k.as_str()))
                    .all(|k| leaf(user, k).is_some());
                if whole {
                    (Written::Whole, 1)
                } else {
                    (Written::Partial, SCHEMA)
                }
            }
        };
        Self {
            written,
            schema,
            earlier: Vec::new(),
        }
    }

    /// Lays the earlier value of every key of [`ADDED`] newer than the schema read, that
    /// `user` lacks, onto `base` (the preset's table), and lists those that differ from
    /// the preset's. A config of an earlier schema whose meaning this armarl cannot give
    /// is refused, naming its key.
    pub(super) fn lay_earlier(
        &mut self,
        base: &mut toml::Table,
        user: &toml::Table,
    ) -> Result<(), ConfigLoadError> {
        self.refuse_unreproducible(user)?;
        for a in ADDED.iter().filter(|a| a.since > self.schema) {
            let Earlier::Value(text) = a.earlier else {
                continue;
            };
            if leaf(user, a.key).is_some() {
                continue;
            }
            let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {text}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .ok_or_else(|| key_error(a.key, format!("earlier value {text} is not TOML")))?;
            if let Some(slot) = leaf_mut(base, a.key)
                && *slot != value
            {
                *slot = value;
                self.earlier.push((a.key, text.to_string()));
            }
        }
        Ok(())
    }

    /// Between `learning.port_level` (cf8b5c3) and its start (f7a41f2) the level term
    /// started from the network's random weights, which no start of today's reproduces.
    fn refuse_unreproducible(&self, user: &toml::Table) -> Result<(), ConfigLoadError> {
        let level_on = leaf(user, "learning.port_level") == Some(&toml::Value::Boolean(true));
        let start_missing = [
            "learning.port_level_start_db",
            "learning.port_level_start_weight",
        ]
        .iter()
        .any(|k| leaf(user, k).is_none());
        if self.schema < 2 && level_on && start_missing {
            return Err(key_error(
                "learning.port_level",
                format!(
                    "true in a config written by {} without learning.port_level_start_db \
                     and _weight: the armarl that wrote it (2026-12-19, between commits \
                     cf8b5c3 and f7a41f2) started the level term from random weights, which \
                     this armarl ({ARMARL_VERSION}, config schema {SCHEMA}) cannot do. Train \
                     it with that armarl, or add both keys (a weight of 0 starts neutral) \
                     to train a run of today's",
                    self.describe()
                ),
            ));
        }
        Ok(())
    }
}

/// This armarl, as a message names it: "armarl 0.1.0, config schema 2".
pub fn this_armarl() -> String {
    Record::current().describe()
}

/// The leaf at dotted `key` of a table.
fn leaf<'a>(t: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let (head, rest) = key.split_once('.').unwrap_or((key, ""));
    match (t.get(head)?, rest) {
        (v, "") => Some(v),
        (toml::Value::Table(inner), rest) => leaf(inner, rest),
        _ => None,
    }
}

fn leaf_mut<'a>(t: &'a mut toml::Table, key: &str) -> Option<&'a mut toml::Value> {
    let (head, rest) = key.split_once('.').unwrap_or((key, ""));
    match (t.get_mut(head)?, rest) {
        (v, "") => Some(v),
        (toml::Value::Table(inner), rest) => leaf_mut(inner, rest),
        _ => None,
    }
}

/// Every leaf of a table (arrays are leaves), dotted.
pub(super) fn leaves(t: &toml::Table) -> Vec<String> {
    let mut out = Vec::new();
    for (k, v) in t {
        match v {
            toml::Value::Table(inner) => {
                out.extend(leaves(inner).into_iter().map(|l| format!("{k}.{l}")));
            }
            _ => out.push(k.clone()),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RunConfig;
    use crate::config::{EstimatorMethod, Shaping};

    /// The default preset's table without `keys` (and a table they leave empty).
    fn without(keys: &[&str]) -> toml::Table {
        fn remove(t: &mut toml::Table, key: &str) {
            match key.split_once('.') {
                None => {
                    t.remove(key);
                }
                Some((head, rest)) => {
                    if let Some(toml::Value::Table(inner)) = t.get_mut(head) {
                        remove(inner, rest);
                        if inner.is_empty() {
                            t.remove(head);
                        }
                    }
                }
            }
        }
        let mut t = toml::Table::try_from(RunConfig::default_preset()).unwrap();
        for k in keys {
            remove(&mut t, k);
        }
        t
    }

    #[test]
    fn a_whole_config_without_the_added_keys_reads_each_at_its_earlier_value() {
        let all: Vec<&str> = ADDED.iter().map(|a| a.key).collect();
        let keys = leaves(&toml::Table::try_from(RunConfig::default_preset()).unwrap());
        for a in &ADDED {
            assert!(keys.iter().any(|k| k == a.key), "{} is no key", a.key);
        }
        let (c, r) = RunConfig::read_table(without(&all)).unwrap();
        assert_eq!(r.written, Written::Whole);
        assert_eq!(r.schema, 1);
        assert!(!c.learning.shared_port_scorer && !c.learning.port_level);
        assert!(!c.learning.observe_estimate);
        assert_eq!(c.reward.shaping, Shaping::None);
        assert_eq!(c.estimator.method, EstimatorMethod::Ls);
        let listed: Vec<&str> = r.earlier.iter().map(|(k, _)| *k).collect();
        assert_eq!(
            listed,
            [
                "learning.shared_port_scorer",
                "estimator.method",
                "learning.observe_estimate",
                "reward.shaping",
                "learning.port_level"
            ]
        );
        // Every other key is the preset's.
        let mut back = c.clone();
        let d = RunConfig::default_preset();
        back.learning.shared_port_scorer = d.learning.shared_port_scorer;
        back.learning.port_level = d.learning.port_level;
        back.learning.observe_estimate = d.learning.observe_estimate;
        back.reward.shaping = d.reward.shaping;
        back.estimator.method = d.estimator.method;
        assert_eq!(back, d);
    }

    #[test]
    fn a_config_written_before_the_level_term_keeps_its_meaning_and_a_partial_one_takes_todays() {
        // What the kept runs of results/fig4-fas before the level term wrote.
        let old = without(&[
            "learning.port_level",
            "learning.port_level_start_db",
            "learning.port_level_start_weight",
            "learning.split",
            "learning.update_every",
            "wire.precision",
            "cluster.restart.bs.backoff_max_s",
            "cluster.restart.world.backoff_max_s",
            "cluster.restart.agents.backoff_max_s",
        ]);
        let (c, r) = RunConfig::read_table(old.clone()).unwrap();
        assert!(r.by_armarl());
        assert!(!c.learning.port_level);
        assert_eq!(r.earlier_text(), "learning.port_level = false");
        // Without one key of schema 1 it is a person's config: today's defaults.
        let mut partial = old.clone();
        partial["learning"].as_table_mut().unwrap().remove("gamma");
        let (c, r) = RunConfig::read_table(partial.clone()).unwrap();
        assert_eq!(r.written, Written::Partial);
        assert!(c.learning.port_level && r.earlier.is_empty());
        // A person may say which schema a config means.
        partial.insert(SCHEMA_KEY.into(), toml::Value::Integer(1));
        let (c, r) = RunConfig::read_table(partial).unwrap();
        assert_eq!(r.schema, 1);
        assert!(!c.learning.port_level);
        // With today's record it means today's schema.
        let mut recorded = old;
        recorded.insert(SCHEMA_KEY.into(), toml::Value::Integer(i64::from(SCHEMA)));
        let (c, r) = RunConfig::read_table(recorded).unwrap();
        assert_eq!(
            r.written,
            Written::Recorded(Record {
                armarl_version: None,
                config_schema: SCHEMA
            })
        );
        assert!(c.learning.port_level);
        // The level term on, without its start: what no armarl of today can train.
        let mut between = without(&[
            "learning.port_level_start_db",
            "learning.port_level_start_weight",
        ]);
        assert!(RunConfig::read_table(between.clone()).is_err());
        between["learning"]["port_level"] = toml::Value::Boolean(false);
        assert!(RunConfig::read_table(between).is_ok());
    }

    #[test]
    fn the_record_reads_back_and_a_newer_or_broken_one_is_refused_by_its_key() {
        let mut c = RunConfig::paper_preset();
        c.seeds.seed = 7;
        for text in [c.to_recorded_toml(), c.to_recorded_display()] {
            assert!(text.starts_with("armarl_version = \""), "{text}");
            let (back, r) = RunConfig::read(&text).unwrap();
            assert_eq!(back, c);
            assert_eq!(r.written, Written::Recorded(Record::current()));
            assert_eq!(
                r.describe(),
                format!("armarl {ARMARL_VERSION}, config schema {SCHEMA}")
            );
        }
        let refused = |text: &str| match RunConfig::read(text) {
            Err(ConfigLoadError::Key { key, message }) => (key, message),
            other => panic!("{text}: {other:?}"),
        };
        let newer = format!(
            "armarl_version = \"9.0.0\"\nconfig_schema = {}\n",
            SCHEMA + 1
        );
        let (key, message) = refused(&newer);
        assert_eq!(key, SCHEMA_KEY);
        assert!(
            message.contains("armarl 9.0.0")
                && message.contains(&format!("this is armarl {ARMARL_VERSION}"))
                && message.contains(&format!("schemas 1 to {SCHEMA}")),
            "{message}"
        );
        for text in [
            "config_schema = 0\n",
            "config_schema = \"2\"\n",
            "armarl_version = \"0.1.0\"\n",
        ] {
            assert_eq!(refused(text).0, SCHEMA_KEY, "{text}");
        }
        assert_eq!(
            refused("armarl_version = 1\nconfig_schema = 2\n").0,
            VERSION_KEY
        );
        // In a checkpoint's metadata.
        let m = Record::current().metadata();
        let got =
            Record::from_metadata(|k| m.iter().find(|(n, _)| *n == k).map(|(_, v)| v.clone()));
        assert_eq!(got, Some(Record::current()));
        assert_eq!(Record::from_metadata(|_| None), None);
    }
}
