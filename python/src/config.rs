//! A run config from what a Python caller passes: nothing (the default preset), a TOML
//! file's path, or a dict of keys laid over the preset, resolved and validated by the same
//! code as `armarl train --config` (`RunConfig::from_table`), so that a bad key or value
//! raises `armarl.ConfigError` naming the key.

use armarl_protocol::RunConfig;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::ConfigError;

/// The config `config` names, with `seeds.seed = seed` if one is given (as
/// `armarl train --seed` sets it).
pub fn resolve(config: Option<&Bound<'_, PyAny>>, seed: Option<u64>) -> PyResult<RunConfig> {
    let mut c = match config {
        None => RunConfig::default_preset(),
        Some(v) if v.is_none() => RunConfig::default_preset(),
        Some(v) if v.is_instance_of::<PyDict>() => {
            let table = match value_of(v, "")? {
                toml::Value::Table(t) => t,
                _ => unreachable!("a dict converts to a table"),
            };
            RunConfig::from_table(table).map_err(|e| ConfigError::new_err(e.to_string()))?
        }
        Some(v) => {
            let path: std::path::PathBuf = v.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "config must be None, a path to a TOML file or a dict of keys, not {}",
                    type_name(v)
                ))
            })?;
            RunConfig::load(&path).map_err(|e| ConfigError::new_err(error_chain(&e)))?
        }
    };
    if let Some(s) = seed {
        c.seeds.seed = s;
    }
    Ok(c)
}

/// An error and its sources, one after another (the file's name, then what was wrong).
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The TOML value of the Python value `v` found at `key` (for the error's message).
fn value_of(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    let bad = |what: String| ConfigError::new_err(format!("config key `{key}`: {what}"));
    // A bool is an int to Python: asked first.
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if v.is_instance_of::<PyInt>() {
        return v
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| bad(format!("the integer {v} does not fit in 64 bits")));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract::<f64>()?));
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(toml::Value::String(s.extract::<String>()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, item) in d.iter() {
            let Ok(name) = k.cast::<PyString>() else {
                return Err(bad(format!(
                    "a key must be a string, found the {} {k}",
                    type_name(&k)
                )));
            };
            let name: String = name.extract()?;
            let path = if key.is_empty() {
                name.clone()
            } else {
                format!("{key}.{name}")
            };
            t.insert(name, value_of(&item, &path)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, item) in v.try_iter()?.enumerate() {
            out.push(value_of(&item?, &format!("{key}[{i}]"))?);
        }
        return Ok(toml::Value::Array(out));
    }
    // numpy's scalars: an integer has __index__, a float converts.
    if v.hasattr("__index__")? {
        return v
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| bad(format!("{v} is not a 64-bit integer")));
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    Err(bad(format!(
        "a {} cannot be a config value (use a bool, a number, a string, a list or a dict)",
        type_name(v)
    )))
}
