//! No config text makes loading panic: every input is either a valid config or an error
//! that names what was wrong.

use armarl_protocol::{ConfigLoadError, RunConfig};
use proptest::prelude::*;

/// Every key path of the schema, from the default preset.
fn key_paths() -> Vec<(String, String)> {
    let table: toml::Table = toml::from_str(&RunConfig::default_preset().to_toml_string()).unwrap();
    let mut out = Vec::new();
    for (section, v) in &table {
        match v {
            toml::Value::Table(t) => out.extend(t.keys().map(|k| (section.clone(), k.clone()))),
            _ => out.push((String::new(), section.clone())),
        }
    }
    out
}

/// TOML values of every kind, including the awkward ones.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| if v.is_finite() {
            format!("{v:?}")
        } else {
            "nan".into()
        }),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("-0.0".to_string()),
        any::<bool>().prop_map(|v| v.to_string()),
        "[a-z_\"]{0,12}".prop_map(|s| format!("{s:?}")),
        proptest::collection::vec(-1e4f64..1e4, 0..6).prop_map(|v| format!("{v:?}")),
        proptest::collection::vec(proptest::collection::vec(-10f64..2000.0, 0..4), 0..5)
            .prop_map(|v| format!("{v:?}")),
        Just("{ x = 1 }".to_string()),
    ]
}

fn load(text: &str) -> Result<RunConfig, ConfigLoadError> {
    RunConfig::from_toml_str(text)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_text_never_panics(text in ".{0,200}") {
        let _ = load(&text);
    }

    #[test]
    fn any_value_for_any_key_is_accepted_or_named(
        picks in proptest::collection::vec((any::<prop::sample::Index>(), value()), 1..6)
    ) {
        let keys = key_paths();
        let mut text = String::new();
        for (i, v) in &picks {
            let (section, key) = &keys[i.index(keys.len())];
            if section.is_empty() {
                text.push_str(&format!("{key} = {v}\n"));
            } else {
                text.push_str(&format!("[{section}]\n{key} = {v}\n"));
            }
        }
        match load(&text) {
            Ok(c) => prop_assert!(c.validate().is_ok()),
            Err(ConfigLoadError::Key { key, .. }) => prop_assert!(!key.is_empty()),
            Err(ConfigLoadError::Invalid(v)) => prop_assert!(v.iter().all(|v| !v.key.is_empty() && !v.allowed.is_empty())),
            Err(ConfigLoadError::Syntax(_)) => {}
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}
