//! Every config kept under `results/` was written whole by an armarl, before the version
//! record (schema 1) or with it: each reads as one armarl wrote, with every key it holds
//! at its own value, and a key it lacks, newer than its schema, at the value that does
//! what its armarl did (`config::schema::ADDED`).

use std::path::{Path, PathBuf};

use armarl_protocol::RunConfig;
use armarl_protocol::config::schema::{ADDED, Earlier, SCHEMA_KEY, VERSION_KEY, Written};

fn configs(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            configs(&path, out);
        } else if path.file_name().is_some_and(|n| n == "config.toml") {
            out.push(path);
        }
    }
}

/// Every leaf of a table, dotted, with its value.
fn leaves(t: &toml::Table, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = format!("{prefix}{k}");
        match v {
            toml::Value::Table(inner) => leaves(inner, &format!("{key}."), out),
            _ => out.push((key, v.clone())),
        }
    }
}

#[test]
fn every_kept_config_means_what_it_meant_when_its_run_was_made() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../results");
    let mut found = Vec::new();
    configs(&results, &mut found);
    assert!(
        found.len() > 100,
        "{} configs under {}",
        found.len(),
        results.display()
    );
    for path in &found {
        let text = std::fs::read_to_string(path).unwrap();
        let (c, reading) =
            RunConfig::read(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            matches!(reading.written, Written::Whole | Written::Recorded(_)),
            "{}: {:?}",
            path.display(),
            reading.written
        );
        let mut kept = Vec::new();
        leaves(&toml::from_str(&text).unwrap(), "", &mut kept);
        // The record is who wrote it, not a key of the config.
        kept.retain(|(k, _)| k != VERSION_KEY && k != SCHEMA_KEY);
        let mut read = Vec::new();
        leaves(&toml::Table::try_from(&c).unwrap(), "", &mut read);
        for (key, value) in &kept {
            let got = read.iter().find(|(k, _)| k == key).map(|(_, v)| v);
            assert_eq!(got, Some(value), "{}: {key}", path.display());
        }
        // The keys it lacks: each at its earlier value.
        for a in ADDED.iter().filter(|a| a.since > reading.schema) {
            if kept.iter().any(|(k, _)| k == a.key) {
                continue;
            }
            if let Earlier::Value(v) = a.earlier {
                let want: toml::Value = toml::from_str::<toml::Table>(&format!("v = {v}"))
                    .unwrap()
                    .remove("v")
                    .unwrap();
                let got = read.iter().find(|(k, _)| k == a.key).map(|(_, v)| v);
                assert_eq!(got, Some(&want), "{}: {}", path.display(), a.key);
            }
        }
    }
}
