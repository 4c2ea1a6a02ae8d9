//! A config's texts: the canonical TOML of a run folder's `config.toml`, the text whose
//! hash names an experiment's kept run, and the text a person reads.

use super::RunConfig;
use super::schema::Record;

/// Keys added to the schema after runs were kept, each as the line the canonical text
/// writes at its default, in its table. At that default a config behaves as one written
/// before the key existed, so the line is left out of [`RunConfig::to_hash_text`]: kept
/// runs keep their hashes, and a kept config of the older format is today's config.
pub const ADDED_AT_DEFAULT: [(&str, &str); 7] = [
    ("estimator", "fix_gate_sigma = 0.0"),
    ("wire", "precision = \"f32\""),
    ("learning", "update_every = 1"),
    ("learning", "split = \"exact\""),
    ("cluster.restart.bs", "backoff_max_s = 30.0"),
    ("cluster.restart.world", "backoff_max_s = 30.0"),
    ("cluster.restart.agents", "backoff_max_s = 30.0"),
];

/// Tables added to the schema after runs were kept: a table whose every key is at its
/// default is left out of [`RunConfig::to_hash_text`] with its header, as the keys of
/// [`ADDED_AT_DEFAULT`] are (its values span several lines of the canonical text, so it is
/// compared as a whole). Both presets hold the same values in these tables.
pub const ADDED_TABLES_AT_DEFAULT: [&str; 1] = ["estimator.imm"];

/// The body (the lines under the header, without the blank lines that end it) the
/// canonical text writes for each table of [`ADDED_TABLES_AT_DEFAULT`] at its default, in
/// that order.
fn added_table_bodies() -> &'static [Vec<String>] {
    static BODIES: std::sync::OnceLock<Vec<Vec<String>>> = std::sync::OnceLock::new();
    BODIES.get_or_init(|| {
        let text = RunConfig::default_preset().to_toml_string();
        let tables = split_tables(&text);
        ADDED_TABLES_AT_DEFAULT
            .iter()
            .map(|name| {
                tables
                    .iter()
                    .find(|t| t.name == *name)
                    .map(|t| t.body().iter().map(|l| l.to_string()).collect())
                    .unwrap_or_default()
            })
            .collect()
    })
}

/// One table of a canonical text: its header line (none for the lines before the first)
/// and the lines under it.
struct Section<'a> {
    header: Option<&'a str>,
    name: &'a str,
    lines: Vec<&'a str>,
}

impl Section<'_> {
    /// The lines without the blank lines that end them.
    fn body(&self) -> &[&str] {
        let mut body: &[&str] = &self.lines;
        while let [rest @ .., ""] = body {
            body = rest;
        }
        body
    }
}

/// `text` by table; a header is a line `[name]`.
fn split_tables(text: &str) -> Vec<Section<'_>> {
    let mut out = vec![Section {
        header: None,
        name: "",
        lines: Vec::new(),
    }];
    for line in text.lines() {
        match line
            .strip_prefix('[')
            .and_then(|l| l.strip_suffix(']'))
            .filter(|name| !name.is_empty() && !name.starts_with('['))
        {
            Some(name) => out.push(Section {
                header: Some(line),
                name,
                lines: Vec::new(),
            }),
            None => out
                .last_mut()
                .expect("one section from the start")
                .lines
                .push(line),
        }
    }
    out
}

impl RunConfig {
    /// The config as TOML, as written to a run folder.
    pub fn to_toml_string(&self) -> String {
        // Serialising plain data of this schema cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The canonical text without the keys of [`ADDED_AT_DEFAULT`] that are at their
    /// default (and a table left empty by that): what names an experiment's kept run.
    pub fn to_hash_text(&self) -> String {
        without_added_defaults(&self.to_toml_string())
    }

    /// The config as a person reads it (`armarl config`): every array on its key's line,
    /// `passive_start = [[237.0, 890.0, 744.0], ...]`. The same keys and values as
    /// [`Self::to_toml_string`], which stays the canonical text (run folders'
    /// `config.toml`; its hash names an experiment's kept results).
    pub fn to_toml_display(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// [`Self::to_toml_string`] after this armarl's record (`config::schema`): what a run
    /// folder's `config.toml` holds, read back in the schema it was written in.
    pub fn to_recorded_toml(&self) -> String {
        format!("{}{}", Record::current().lines(), self.to_toml_string())
    }

    /// [`Self::to_toml_display`] after this armarl's record: what `armarl config` prints.
    pub fn to_recorded_display(&self) -> String {
        format!("{}{}", Record::current().lines(), self.to_toml_display())
    }
}

/// `text` without the lines of [`ADDED_AT_DEFAULT`] and the tables of
/// [`ADDED_TABLES_AT_DEFAULT`] at their defaults (and a table left empty by that).
fn without_added_defaults(text: &str) -> String {
    let mut out: Vec<&str> = Vec::new();
    let bodies = added_table_bodies();
    for section in split_tables(text) {
        let at_default = ADDED_TABLES_AT_DEFAULT
            .iter()
            .position(|t| *t == section.name)
            .is_some_and(|i| {
                section
                    .body()
                    .iter()
                    .copied()
                    .eq(bodies[i].iter().map(String::as_str))
            });
        if at_default {
            // The table goes with the blank line before its header; the blank lines after
            // its body stay before the next header.
            if out.last().is_some_and(|l| l.is_empty()) {
                out.pop();
            }
            let body = section.body().len();
            out.extend(&section.lines[body..]);
            continue;
        }
        out.extend(section.header);
        out.extend(
            section
                .lines
                .iter()
                .filter(|line| !ADDED_AT_DEFAULT.contains(&(section.name, **line))),
        );
    }
    // Drop the header of an added key's table that no key follows, with the blank line
    // before it.
    let mut kept: Vec<&str> = Vec::new();
    for (i, line) in out.iter().enumerate() {
        let added = line
            .strip_prefix('[')
            .and_then(|l| l.strip_suffix(']'))
            .is_some_and(|name| ADDED_AT_DEFAULT.iter().any(|(t, _)| *t == name));
        let empty = out
            .get(i + 1)
            .is_none_or(|n| n.is_empty() || n.starts_with('['));
        if added && empty {
            if kept.last().is_some_and(|l| l.is_empty()) {
                kept.pop();
            }
            continue;
        }
        kept.push(line);
    }
    let mut t = kept.join("\n");
    t.push('\n');
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Precision;

    #[test]
    fn a_key_added_at_its_default_leaves_the_hash_text_as_it_was_before_the_key() {
        let c = RunConfig::default_preset();
        let text = c.to_toml_string();
        let before = without_added_keys(&text);
        // The IMM's table, added whole, with the blank line before its header.
        let imm = before
            .find("\n\n[estimator.imm]\n")
            .expect("the IMM's table");
        let next = imm + 2 + before[imm + 2..].find("\n\n[").expect("a table follows");
        let before = format!("{}{}", &before[..imm], &before[next..]);
        assert!(!before.contains("imm") && before.contains("\n\n[planner]\n"));
        let before = before.as_str();
        assert_eq!(c.to_hash_text(), before);
        // The text of the older format reads back to the same config and hash text.
        let old = RunConfig::from_toml_str(before).unwrap();
        assert_eq!(old, c);
        assert_eq!(old.to_hash_text(), before);
        // A text of any version reads back to the config: all the added keys, none, or
        // only the older ones (written before `learning.split` existed); another value
        // does not.
        let between = text.replace("split = \"exact\"\n", "");
        assert_ne!(between, text);
        for t in [&text, &between] {
            assert_eq!(RunConfig::from_toml_str(t).unwrap(), c);
        }
        let two = text.replace("update_every = 1\n", "update_every = 2\n");
        assert_ne!(RunConfig::from_toml_str(&two).unwrap(), c);
        // Away from its default the key is part of the hash text.
        let mut bf16 = c.clone();
        bf16.wire.precision = Precision::Bf16;
        assert!(
            bf16.to_hash_text()
                .ends_with("[wire]\nprecision = \"bf16\"\n")
        );
        assert_ne!(bf16.to_hash_text(), c.to_hash_text());
        // So is a table added whole, away from its default; the other keys keep their lines.
        let mut imm = c.clone();
        let (at, away) = (
            c.estimator.imm.cv_noise_mps2,
            c.estimator.imm.cv_noise_mps2 + 0.125,
        );
        imm.estimator.imm.cv_noise_mps2 = away;
        let text = imm.to_hash_text();
        let line = |x: f64| format!("cv_noise_mps2 = {x}\n");
        assert!(text.contains("\n[estimator.imm]\n") && text.contains(&line(away)));
        // (the hash text of `c` with its IMM table kept at the default)
        assert_eq!(
            text.replace(&line(away), &line(at)),
            without_added_keys(&c.to_toml_string())
        );
        assert_ne!(RunConfig::from_toml_str(&c.to_toml_string()).unwrap(), imm);
    }

    /// A canonical text of the default preset without the lines of [`ADDED_AT_DEFAULT`]'s
    /// keys (the `[wire]` table, written last, goes with its only key).
    fn without_added_keys(text: &str) -> String {
        text.strip_suffix("\n[wire]\nprecision = \"f32\"\n")
            .expect("the wire table is written last")
            .replace("update_every = 1\n", "")
            .replace("split = \"exact\"\n", "")
            .replace("backoff_max_s = 30.0\n", "")
            .replace("fix_gate_sigma = 0.0\n", "")
    }
}
