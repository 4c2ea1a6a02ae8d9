//! A config's texts: the canonical TOML of a run folder's `config.toml`, the text whose
//! hash names an experiment's kept run, and the text a person reads.

use super::RunConfig;
use super::schema::Record;

/// Keys added to the schema after runs were kept, each as the line the canonical text
/// writes at its default, in its table. At that default a config behaves as one written
/// before the key existed, so the line is left out of [`RunConfig::to_hash_text`]: kept
/// runs keep their hashes, and a kept config of the older format is today's config.
pub const ADDED_AT_DEFAULT: [(&str, &str); 6] = [
    ("wire", "precision = \"f32\""),
    ("learning", "update_every = 1"),
    ("learning", "split = \"exact\""),
    ("cluster.restart.bs", "backoff_max_s = 30.0"),
    ("cluster.restart.world", "backoff_max_s = 30.0"),
    ("cluster.restart.agents", "backoff_max_s = 30.0"),
];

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

/// `text` without the lines of [`ADDED_AT_DEFAULT`] (and a table left empty by that).
fn without_added_defaults(text: &str) -> String {
    let mut out: Vec<&str> = Vec::new();
    let mut table = "";
    for line in text.lines() {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            table = name;
        } else if ADDED_AT_DEFAULT.contains(&(table, line)) {
            continue;
        }
        out.push(line);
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
        let before = text
            .strip_suffix("\n[wire]\nprecision = \"f32\"\n")
            .expect("the wire table is written last")
            .replace("update_every = 1\n", "")
            .replace("split = \"exact\"\n", "")
            .replace("backoff_max_s = 30.0\n", "");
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
    }
}
