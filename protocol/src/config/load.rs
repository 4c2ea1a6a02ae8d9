//! Loading: a file's (or an in-memory table's) keys merged over its preset, deserialised
//! with unknown keys refused and each error at its key, then validated.

use std::path::Path;

use super::error::ConfigLoadError;
use super::schema::{Reading, Record, leaves};
use super::{Preset, RunConfig};

impl RunConfig {
    /// Reads, resolves and validates a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigLoadError> {
        Self::read_file(path).map(|(c, _)| c)
    }

    /// [`Self::load`], and how the file was read (its schema, the keys it lacks that took
    /// an earlier value: `config::schema`).
    pub fn read_file(path: &Path) -> Result<(Self, Reading), ConfigLoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigLoadError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::read(&text)
    }

    /// Resolves a TOML text over its preset and validates the result.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigLoadError> {
        Self::read(text).map(|(c, _)| c)
    }

    /// [`Self::from_toml_str`], and how the text was read.
    pub fn read(text: &str) -> Result<(Self, Reading), ConfigLoadError> {
        let user: toml::Table =
            toml::from_str(text).map_err(|e| ConfigLoadError::Syntax(e.to_string()))?;
        Self::read_table(user)
    }

    /// Resolves a table of keys (a TOML file's, or one built in memory, as the Python
    /// package builds it from a dict) over its preset and validates the result, exactly as
    /// [`Self::from_toml_str`] does with the table of a text.
    pub fn from_table(user: toml::Table) -> Result<Self, ConfigLoadError> {
        Self::read_table(user).map(|(c, _)| c)
    }

    /// [`Self::from_table`], and how the table was read: a key it lacks takes its preset's
    /// value in the schema the table is read in (`config::schema`).
    pub fn read_table(mut user: toml::Table) -> Result<(Self, Reading), ConfigLoadError> {
        let record = Record::take(&mut user)?;
        let preset = match user.get("preset") {
            None => Preset::Default,
            Some(toml::Value::String(s)) => {
                Preset::from_name(s).ok_or_else(|| ConfigLoadError::Key {
                    key: "preset".into(),
                    message: format!("unknown preset {s:?}, allowed: {}", Preset::NAMES),
                })?
            }
            Some(other) => {
                return Err(ConfigLoadError::Key {
                    key: "preset".into(),
                    message: format!(
                        "expected a string ({}), found a {}",
                        Preset::NAMES,
                        other.type_str()
                    ),
                });
            }
        };
        let mut merged = toml::Table::try_from(Self::preset(preset))
            .map_err(|e| ConfigLoadError::Syntax(format!("preset does not serialise: {e}")))?;
        let mut reading = Reading::classify(record, &user, &leaves(&merged));
        reading.lay_earlier(&mut merged, &user)?;
        merge_tables(&mut merged, user);
        let merged = toml::Value::Table(merged);
        let config: Self = deserialize_at(merged.clone()).map_err(|(key, message)| {
            let message = explain_enum(&merged, &key, message);
            ConfigLoadError::Key {
                key: if key == "." {
                    "(top level)".into()
                } else {
                    key
                },
                message,
            }
        })?;
        config.validate().map_err(ConfigLoadError::Invalid)?;
        Ok((config, reading))
    }
}

/// Deserialises a merged config; an error comes with the path of the key it is about.
fn deserialize_at(v: toml::Value) -> Result<RunConfig, (String, String)> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let key = e.path().to_string();
        // The toml reader adds "in `key`" on a line of its own; the key is named already.
        let context = format!("in `{key}`");
        let message = e
            .inner()
            .to_string()
            .lines()
            .filter(|l| l.trim() != context)
            .collect::<Vec<_>>()
            .join(" ");
        (key, message.trim().to_string())
    })
}

/// The toml reader reports a number or a boolean given for a name (`algo = 3`) as "invalid
/// type: unit variant, expected string only", which names neither the value nor the names
/// allowed. This says both: the names are those the reader lists when the key holds a
/// string that is no name.
fn explain_enum(merged: &toml::Value, key: &str, message: String) -> String {
    if !message.contains("unit variant") {
        return message;
    }
    let mut probe = merged.clone();
    let Some(slot) = node_mut(&mut probe, key).filter(|v| !v.is_str()) else {
        return message;
    };
    let found = std::mem::replace(slot, toml::Value::String("\u{1}".into()));
    let names = match deserialize_at(probe) {
        Err((k, m)) if k == key => m
            .split_once("expected ")
            .map(|(_, names)| names.to_string()),
        _ => None,
    };
    match names {
        Some(names) => format!(
            "expected a name, {names}; found the {} {found}",
            found.type_str()
        ),
        None => format!(
            "expected a name (a string); found the {} {found}",
            found.type_str()
        ),
    }
}

/// The steps of a key path as serde_path_to_error writes it: `a.b`, `a.b[2]`, `a[0].b`.
fn steps(path: &str) -> Vec<Result<&str, usize>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = part.split_once('[').map_or((part, ""), |(n, r)| (n, r));
        if !name.is_empty() {
            out.push(Ok(name));
        }
        while let Some((index, after)) = rest.split_once(']') {
            match index.parse() {
                Ok(i) => out.push(Err(i)),
                Err(_) => return Vec::new(),
            }
            rest = after.strip_prefix('[').unwrap_or(after);
        }
    }
    out
}

fn node_mut<'a>(v: &'a mut toml::Value, path: &str) -> Option<&'a mut toml::Value> {
    steps(path).into_iter().try_fold(v, |v, step| match step {
        Ok(name) => v.get_mut(name),
        Err(i) => v.get_mut(i),
    })
}

/// Recursively lays `over`'s keys onto `base`: tables merge, every other value replaces.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::*;

    #[test]
    fn restart_backoff_doubles_up_to_the_limit_and_never_means_never() {
        let p = RestartPolicy {
            policy: Restart::OnFailure,
            max_restarts: 3,
            backoff_s: 0.5,
            backoff_max_s: 30.0,
        };
        let waits: Vec<Option<f64>> = (0..4)
            .map(|n| p.backoff(n).map(|d| d.as_secs_f64()))
            .collect();
        assert_eq!(waits, [Some(0.5), Some(1.0), Some(2.0), None]);
        let never = RestartPolicy {
            policy: Restart::Never,
            ..p
        };
        assert_eq!(never.backoff(0), None);
        let text = "preset = \"default\"\n[cluster.restart.world]\npolicy = \"never\"\nmax_restarts = 0\nbackoff_s = 0.0\n";
        let c = RunConfig::from_toml_str(text).unwrap();
        assert_eq!(c.cluster.restart.world.policy, Restart::Never);
        assert_eq!(c.cluster.restart.bs, RestartPolicy::ON_FAILURE);
        let (key, _) =
            key_error("preset = \"default\"\n[cluster.restart.bs]\npolicy = \"always\"\n");
        assert_eq!(key, "cluster.restart.bs.policy");
    }

    #[test]
    fn restart_backoff_stops_doubling_at_its_cap() {
        let p = RestartPolicy {
            policy: Restart::OnFailure,
            max_restarts: 1000,
            backoff_s: 1.0,
            backoff_max_s: 5.0,
        };
        let waits: Vec<f64> = (0..6)
            .map(|n| p.backoff(n).unwrap().as_secs_f64())
            .collect();
        assert_eq!(waits, [1.0, 2.0, 4.0, 5.0, 5.0, 5.0]);
        assert_eq!(p.backoff(999).unwrap().as_secs_f64(), 5.0);
        // The default caps at 30 s, however many restarts are allowed.
        let c = RunConfig::from_toml_str("[cluster.restart.agents]\nmax_restarts = 100\n").unwrap();
        let agents = &c.cluster.restart.agents;
        assert_eq!(agents.backoff_max_s, 30.0);
        assert_eq!(agents.backoff(99).unwrap().as_secs_f64(), 30.0);
        let c = RunConfig::from_toml_str("[cluster.restart.world]\nbackoff_max_s = 1.5\n").unwrap();
        let waits: Vec<Option<f64>> = (0..4)
            .map(|n| c.cluster.restart.world.backoff(n).map(|d| d.as_secs_f64()))
            .collect();
        assert_eq!(waits, [Some(0.5), Some(1.0), Some(1.5), None]);
        // Below the first wait, or beyond an hour, the cap is refused by name.
        let v = violations("[cluster.restart.bs]\nbackoff_s = 2.0\nbackoff_max_s = 1.0\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "cluster.restart.bs.backoff_max_s");
        assert!(
            v[0].allowed.contains("cluster.restart.bs.backoff_s = 2"),
            "{}",
            v[0]
        );
        let v = violations("[cluster.restart.agents]\nbackoff_max_s = 7200.0\n");
        assert_eq!(v[0].key, "cluster.restart.agents.backoff_max_s");
        assert_eq!(v[0].allowed, "[0, 3600]");
    }

    fn key_error(text: &str) -> (String, String) {
        match RunConfig::from_toml_str(text) {
            Err(ConfigLoadError::Key { key, message }) => (key, message),
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    fn violations(text: &str) -> Vec<Violation> {
        match RunConfig::from_toml_str(text) {
            Err(ConfigLoadError::Invalid(v)) => v,
            other => panic!("expected invalid values, got {other:?}"),
        }
    }

    #[test]
    fn empty_file_is_the_default_preset() {
        assert_eq!(
            RunConfig::from_toml_str("").unwrap(),
            RunConfig::default_preset()
        );
    }

    #[test]
    fn both_presets_are_valid() {
        RunConfig::default_preset().validate().unwrap();
        RunConfig::paper_preset().validate().unwrap();
    }

    #[test]
    fn paper_preset_holds_the_papers_literal_choices() {
        let c = RunConfig::from_toml_str("preset = \"paper\"").unwrap();
        assert_eq!(c.sensing.ranging, Ranging::Paper);
        assert_eq!(c.fas.csi, Csi::Aod);
        assert_eq!(c.reward.penalty, 1e6);
        assert_eq!(c.reward.xi_scale_m, 1.0);
        assert_eq!(c.reward.penalty_mode, PenaltyMode::Replace);
        assert_eq!(c.sensing.processing_gain, 1.0);
    }

    #[test]
    fn file_overrides_only_the_keys_it_names() {
        let c = RunConfig::from_toml_str("preset = \"paper\"\n[fas]\nports = 8\n").unwrap();
        assert_eq!(c.fas.ports, 8);
        assert_eq!(
            c.fas.csi,
            Csi::Aod,
            "untouched key keeps the preset's value"
        );
        assert_eq!(c.sensing.ranging, Ranging::Paper);
    }

    #[test]
    fn round_trips_through_toml() {
        let c = RunConfig::paper_preset();
        assert_eq!(RunConfig::from_toml_str(&c.to_toml_string()).unwrap(), c);
    }

    #[test]
    fn unknown_key_is_named() {
        let (key, message) = key_error("[fas]\nportz = 3\n");
        assert_eq!(key, "fas.portz");
        assert!(message.contains("portz"), "{message}");
        let (key, message) = key_error("colour = 3\n");
        assert!(message.contains("colour"), "{key}: {message}");
    }

    #[test]
    fn wrong_type_is_named() {
        let (key, message) = key_error("[sensing]\nactive_power_w = \"five\"\n");
        assert_eq!(key, "sensing.active_power_w");
        assert!(message.contains("invalid type"), "{message}");
        let (key, _) = key_error("[learning]\nalgo = \"qmix\"\n");
        assert_eq!(key, "learning.algo");
    }

    #[test]
    fn a_number_given_for_a_name_shows_the_value_and_the_names() {
        let (key, message) = key_error("[learning]\nalgo = 3\n");
        assert_eq!(key, "learning.algo");
        assert!(message.contains("found the integer 3"), "{message}");
        assert!(
            message.contains("`ar`") && message.contains("`heuristic`"),
            "{message}"
        );
        assert!(!message.contains("unit variant"), "{message}");
        let (key, message) = key_error("[cluster.restart.world]\npolicy = true\n");
        assert_eq!(key, "cluster.restart.world.policy");
        assert!(message.contains("`on-failure`"), "{message}");
        assert!(message.contains("found the boolean true"), "{message}");
    }

    #[test]
    fn the_reward_geometry_term_and_the_frozen_movement_are_checked_by_name() {
        let (key, message) = key_error("[reward]\nshaping = \"potentials\"\n");
        assert_eq!(key, "reward.shaping");
        assert!(message.contains("`geometry`"), "{message}");
        let v = violations("[reward]\nshaping_scale_m2 = 0.0\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "reward.shaping_scale_m2");
        let (key, message) = key_error("[learning]\nmovement = \"frozen\"\n");
        assert_eq!(key, "learning.movement");
        assert!(message.contains("`straight`"), "{message}");
        let c = RunConfig::from_toml_str("[learning]\nmovement = \"straight\"\n").unwrap();
        assert_eq!(c.learning.movement, MovementMode::Straight);
        let c = RunConfig::from_toml_str("[reward]\nshaping = \"delivered\"\n").unwrap();
        assert_eq!(c.reward.shaping, Shaping::Delivered);
        let v = violations("[learning]\nport_level_start_weight = -1.0\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "learning.port_level_start_weight");
        let v = violations("[learning]\nport_level_start_db = nan\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "learning.port_level_start_db");
        // The paper's reward and state: no geometry term, no estimate.
        let p = RunConfig::paper_preset();
        assert_eq!(p.reward.shaping, Shaping::None);
        assert!(!p.learning.observe_estimate);
        assert!(!p.learning.port_level);
    }

    #[test]
    fn a_limit_set_by_another_key_names_that_key() {
        let text = "[motion]\nepisode_slots = 5\n[learning]\nhistory_slots = 8\n";
        let Err(ConfigLoadError::Invalid(v)) = RunConfig::from_toml_str(text) else {
            panic!("history_slots above episode_slots was accepted");
        };
        let shown: Vec<String> = v.iter().map(ToString::to_string).collect();
        assert!(
            shown
                .iter()
                .any(|s| s.contains("learning.history_slots = 8")
                    && s.contains("motion.episode_slots = 5")),
            "{shown:?}"
        );
    }

    #[test]
    fn bad_preset_is_named() {
        let (key, message) = key_error("preset = \"fancy\"");
        assert_eq!(key, "preset");
        assert!(message.contains("fancy") && message.contains("paper"));
    }

    #[test]
    fn out_of_range_values_name_key_and_range() {
        let v = violations("[fas]\nports = 1\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "fas.ports");
        assert_eq!(v[0].allowed, "2 to 1024");

        let v = violations("[sensing]\nactive_power_w = -5.0\n");
        assert_eq!(v[0].key, "sensing.active_power_w");
        assert!(v[0].allowed.contains("> 0"));

        let v = violations("[constraints]\nl_min_m = 1000.0\nl_max_m = 1000.0\n");
        assert_eq!(v[0].key, "constraints.l_max_m");
        assert!(v[0].allowed.contains("l_min_m"));

        let v = violations("[target]\nuncertainty = 1.5\n");
        assert_eq!(v[0].key, "target.uncertainty");

        let v = violations("[geometry]\npassive_start = [[1.0, 1.0, 100.0], [2.0, 2.0, 100.0]]\n");
        assert_eq!(v[0].key, "geometry.passive_start");

        let v = violations("[geometry]\nactive_start = [300.0, 300.0, 5.0]\n");
        assert_eq!(v[0].key, "geometry.active_start[2]");
    }

    #[test]
    fn all_problems_are_reported_together() {
        let v = violations("[fas]\nports = 0\n[report]\nbandwidth_hz = 0.0\n");
        let keys: Vec<_> = v.iter().map(|v| v.key.as_str()).collect();
        assert_eq!(keys, ["report.bandwidth_hz", "fas.ports"]);
        let text = ConfigLoadError::Invalid(v).to_string();
        assert!(text.contains("report.bandwidth_hz") && text.contains("fas.ports"));
    }

    #[test]
    fn nan_is_refused() {
        let v = violations("[sensing]\nrcs_m2 = nan\n");
        assert_eq!(v[0].key, "sensing.rcs_m2");
    }

    #[test]
    fn helix_faster_than_its_climb_rate_is_required() {
        let v = violations("[target]\ntrajectory = \"uniform_circle\"\nspeed_mps = 0.4\n");
        assert_eq!(v[0].key, "target.speed_mps");
    }

    #[test]
    fn a_planner_without_a_horizon_or_samples_and_no_final_evaluation_are_refused() {
        let v =
            violations("[planner]\nhorizon_slots = 0\nsamples = 0\n[epochs]\nfinal_episodes = 0\n");
        let keys: Vec<_> = v.iter().map(|v| v.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "planner.horizon_slots",
                "planner.samples",
                "epochs.final_episodes"
            ]
        );
        let text = ConfigLoadError::Invalid(v).to_string();
        assert!(
            text.contains("planner.horizon_slots = 0 is out of range (allowed: 1 to 100)"),
            "{text}"
        );
    }
}
