//! Property tests of the config loader: no input makes `RunConfig::from_toml_str` panic, a
//! refusal names the key that was wrong (and the value, for a range check), and whatever is
//! accepted survives `to_toml_string` unchanged.
//!
//! The mutation tests start from a preset's own TOML, which loads to the preset, and change
//! exactly one thing in it. Every error must then be traceable to that one change.

use std::fmt::Write as _;

use armarl_protocol::config::{
    Algo, Csi, EstimatorMethod, PenaltyMode, Preset, QHead, Ranging, Trajectory, Violation,
};
use armarl_protocol::{ConfigLoadError, RunConfig};
use proptest::prelude::*;
use proptest::sample::Index;
use toml::Value;

// ---------------------------------------------------------------------------------------
// Paths into a TOML document, printed the way `serde_path_to_error` prints them
// (`geometry.passive_start[1][2]`).

#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Key(String),
    Index(usize),
}

fn dotted(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => write!(s, "[{i}]").unwrap(),
        }
    }
    s
}

/// Every node below `v` (tables, arrays, array elements and scalars), with its path.
fn nodes(v: &Value, path: &mut Vec<Seg>, out: &mut Vec<(Vec<Seg>, Value)>) {
    match v {
        Value::Table(t) => {
            for (k, child) in t {
                path.push(Seg::Key(k.clone()));
                out.push((path.clone(), child.clone()));
                nodes(child, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                path.push(Seg::Index(i));
                out.push((path.clone(), child.clone()));
                nodes(child, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

/// Every path of a document, dotted.
fn dotted_paths(doc: &Value) -> Vec<String> {
    all_nodes(doc).iter().map(|(p, _)| dotted(p)).collect()
}

fn node_mut<'a>(root: &'a mut Value, path: &[Seg]) -> &'a mut Value {
    path.iter().fold(root, |v, seg| match (seg, v) {
        (Seg::Key(k), Value::Table(t)) => t.get_mut(k).expect("path exists"),
        (Seg::Index(i), Value::Array(a)) => &mut a[*i],
        (seg, _) => panic!("no {seg:?} here"),
    })
}

fn node<'a>(root: &'a Value, path: &[Seg]) -> Option<&'a Value> {
    path.iter().try_fold(root, |v, seg| match (seg, v) {
        (Seg::Key(k), Value::Table(t)) => t.get(k),
        (Seg::Index(i), Value::Array(a)) => a.get(*i),
        _ => None,
    })
}

/// `long` is `short` or a path below it.
fn at_or_below(long: &str, short: &str) -> bool {
    long.strip_prefix(short)
        .is_some_and(|rest| rest.is_empty() || rest.starts_with('.') || rest.starts_with('['))
}

/// One of the two paths contains the other.
fn overlaps(a: &str, b: &str) -> bool {
    at_or_below(a, b) || at_or_below(b, a)
}

/// A preset's resolved config as a TOML document.
fn preset_doc(preset: Preset) -> Value {
    let text = RunConfig::preset(preset).to_toml_string();
    Value::Table(toml::from_str(&text).expect("a preset's TOML parses"))
}

/// The loader's merge rule: tables merge key by key, every other value replaces.
fn merged(base: &Value, over: &Value) -> Value {
    match (base, over) {
        (Value::Table(b), Value::Table(o)) => {
            let mut out = b.clone();
            for (k, v) in o {
                let m = match out.get(k) {
                    Some(old) => merged(old, v),
                    None => v.clone(),
                };
                out.insert(k.clone(), m);
            }
            Value::Table(out)
        }
        _ => over.clone(),
    }
}

/// Equal as config values: an integer written for a float field reads back as a float.
fn same_value(written: &Value, read: &Value) -> bool {
    match (written, read) {
        (Value::Integer(i), Value::Float(f)) => *i as f64 == *f,
        (Value::Float(a), Value::Float(b)) => a == b,
        (Value::Array(a), Value::Array(b)) => {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same_value(x, y))
        }
        (Value::Table(a), Value::Table(b)) => {
            a.len() == b.len()
                && a.iter()
                    .all(|(k, x)| b.get(k).is_some_and(|y| same_value(x, y)))
        }
        _ => written == read,
    }
}

fn same_f64(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

// ---------------------------------------------------------------------------------------
// What the validator may blame for a change.

/// The violation is about the changed key: it is that key (or inside it), or its "allowed"
/// text names that key (every check whose limit is another key's value names that key).
fn explained_by(v: &Violation, changed: &str) -> bool {
    overlaps(&v.key, changed)
        || v.allowed.contains(changed)
        || v.allowed.contains(&format!("{changed}["))
}

/// The violation names the changed key itself, in its key or its "allowed" text.
fn names(v: &Violation, changed: &str) -> bool {
    overlaps(&v.key, changed)
        || v.allowed.contains(changed)
        || v.allowed.contains(&format!("{changed}["))
}

// ---------------------------------------------------------------------------------------
// Generators.

/// Floats of every class, weighted towards the awkward ones.
fn float() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => any::<f64>(),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(-0.0),
        1 => Just(0.0),
        1 => Just(f64::MAX),
        1 => Just(f64::MIN),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(5e-324),
        3 => -1e4..1e4f64,
        3 => 0.0..=1.0f64,
        2 => (-200i32..5000).prop_map(f64::from),
    ]
}

fn int() -> impl Strategy<Value = i64> {
    prop_oneof![
        3 => any::<i64>(),
        3 => -10i64..100,
        3 => 0i64..20_000,
        1 => Just(i64::MAX),
        1 => Just(i64::MIN),
        1 => Just(0i64),
    ]
}

/// Names that are enum variants or presets somewhere in the schema, and some that are not.
fn word() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "default",
            "paper",
            "ar",
            "vd",
            "iql",
            "no_fas",
            "heuristic",
            "joint",
            "factorised",
            "crlb",
            "ports",
            "paths",
            "aod",
            "add",
            "replace",
            "c_line",
            "uniform_circle",
            "s_line",
            "ls",
            "tracker",
            "",
        ])
        .prop_map(String::from),
        "[a-z_]{1,12}",
        "\\PC{0,8}",
    ]
}

fn scalar() -> impl Strategy<Value = Value> {
    prop_oneof![
        int().prop_map(Value::Integer),
        float().prop_map(Value::Float),
        any::<bool>().prop_map(Value::Boolean),
        word().prop_map(Value::String),
        prop::sample::select(vec![
            "1979-05-27T07:32:00Z",
            "1979-05-27",
            "07:32:00",
            "1979-05-27T00:32:00.999999-07:00",
        ])
        .prop_map(|d| Value::Datetime(d.parse().unwrap())),
    ]
}

/// Any TOML value: scalars, arrays (including 3-vectors of floats) and small tables.
fn value() -> impl Strategy<Value = Value> {
    scalar().prop_recursive(2, 12, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..5).prop_map(Value::Array),
            prop::collection::vec(float().prop_map(Value::Float), 3).prop_map(Value::Array),
            prop::collection::btree_map("[a-z_]{1,8}", inner, 0..3)
                .prop_map(|m| Value::Table(m.into_iter().collect())),
        ]
    })
}

/// Picks one of the nodes a change can apply to: number `.0` modulo their count.
#[derive(Debug, Clone, Copy)]
struct Pick(usize);

impl Pick {
    fn of(self, len: usize) -> usize {
        self.0 % len
    }
}

/// One change to a document; the `Pick`s choose the node it applies to.
#[derive(Debug, Clone)]
enum Change {
    /// A numeric leaf gets this float.
    Float(Pick, f64),
    /// A numeric leaf gets this integer.
    Int(Pick, i64),
    /// A string leaf (an enum or the preset) gets this string.
    Word(Pick, String),
    /// Any node is replaced with this value.
    Replace(Pick, Value),
    /// A table (the top level or any section) gets a key the schema does not have.
    Unknown(Pick, String, Value),
    /// An array loses an element, gains a copy of one, or is emptied.
    Resize(Pick, Resize),
}

#[derive(Debug, Clone)]
enum Resize {
    Drop(Pick),
    Dup(Pick),
    Clear,
}

fn change() -> impl Strategy<Value = Change> {
    let idx = || any::<usize>().prop_map(Pick);
    prop_oneof![
        3 => (idx(), float()).prop_map(|(i, x)| Change::Float(i, x)),
        3 => (idx(), int()).prop_map(|(i, x)| Change::Int(i, x)),
        2 => (idx(), word()).prop_map(|(i, w)| Change::Word(i, w)),
        3 => (idx(), value()).prop_map(|(i, v)| Change::Replace(i, v)),
        2 => (idx(), "[a-z_][a-z0-9_]{0,12}", value()).prop_map(|(i, k, v)| Change::Unknown(i, k, v)),
        1 => (
            idx(),
            prop_oneof![
                idx().prop_map(Resize::Drop),
                idx().prop_map(Resize::Dup),
                Just(Resize::Clear),
            ]
        )
            .prop_map(|(i, r)| Change::Resize(i, r)),
    ]
}

/// What the loader must do with a change, judged from the value types alone.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// The value cannot deserialise into the field: a key error naming the field.
    KeyError,
    /// The value has the field's type: accepted, or refused only by a range check.
    NoKeyError,
    /// Not decidable from the types (a string for an enum, an array for an array, ...).
    Either,
}

/// Every integer in a preset's TOML is an unsigned field; every float an `f64` one; every
/// string an enum (or the preset); every table a struct; every array a `Vec` or `[f64; 3]`.
fn expect_replace(old: &Value, new: &Value) -> Expect {
    use Value::*;
    match (old, new) {
        (Float(_), Float(_) | Integer(_)) => Expect::NoKeyError,
        // The integer fields are unsigned, of several widths.
        (Integer(_), Integer(i)) if *i >= 0 => Expect::Either,
        (Boolean(_), Boolean(_)) => Expect::NoKeyError,
        // Strings may name a variant; a one-key table is serde's other spelling of one.
        (String(_), String(_) | Table(_)) => Expect::Either,
        (Array(_), Array(_)) => Expect::Either,
        // A struct also deserialises from a positional array; a table merges into it.
        (Table(_), Array(_) | Table(_)) => Expect::Either,
        _ => Expect::KeyError,
    }
}

/// The `Vec` fields; every other array of the schema is a `[f64; 3]` point.
const VEC_FIELDS: &[&str] = &[
    "geometry.passive_start",
    "motion.heading_changes_deg",
    "motion.climb_angles_deg",
    "estimator.imm.transition",
    "estimator.imm.start",
];

/// Whether the array at `path` is a `Vec`: one of [`VEC_FIELDS`] or a row of the IMM's
/// transition matrix (a `Vec` of `Vec`s).
fn is_vec(path: &str) -> bool {
    VEC_FIELDS.contains(&path)
        || path
            .strip_prefix("estimator.imm.transition[")
            .is_some_and(|rest| !rest.contains('.') && rest.matches('[').count() == 0)
}

struct Applied {
    /// The node the change wrote, dotted.
    path: Vec<Seg>,
    expect: Expect,
    /// The value written at `path`.
    written: Value,
    /// For a float or integer written to a numeric leaf: the number a violation must show.
    number: Option<f64>,
    /// An unknown key's name.
    unknown: Option<String>,
}

/// Applies `change` to `doc`; `None` if the document has no node of the kind it needs.
fn apply(doc: &mut Value, change: &Change) -> Option<Applied> {
    let all = all_nodes(doc);
    let pick = |i: &Pick, keep: &dyn Fn(&Value) -> bool| {
        let fits: Vec<_> = all.iter().filter(|(_, v)| keep(v)).cloned().collect();
        (!fits.is_empty()).then(|| fits[i.of(fits.len())].clone())
    };
    let numeric = |v: &Value| matches!(v, Value::Float(_) | Value::Integer(_));
    match change {
        Change::Float(i, x) => {
            let (path, old) = pick(i, &numeric)?;
            let written = Value::Float(*x);
            *node_mut(doc, &path) = written.clone();
            Some(Applied {
                expect: expect_replace(&old, &written),
                path,
                written,
                number: Some(*x),
                unknown: None,
            })
        }
        Change::Int(i, x) => {
            let (path, old) = pick(i, &numeric)?;
            let written = Value::Integer(*x);
            *node_mut(doc, &path) = written.clone();
            Some(Applied {
                expect: expect_replace(&old, &written),
                path,
                written,
                number: Some(*x as f64),
                unknown: None,
            })
        }
        Change::Word(i, w) => {
            let (path, old) = pick(i, &|v| matches!(v, Value::String(_)))?;
            let written = Value::String(w.clone());
            *node_mut(doc, &path) = written.clone();
            Some(Applied {
                expect: expect_replace(&old, &written),
                path,
                written,
                number: None,
                unknown: None,
            })
        }
        Change::Replace(i, new) => {
            let (path, old) = pick(i, &|_| true)?;
            let written = merged(&old, new);
            *node_mut(doc, &path) = new.clone();
            Some(Applied {
                expect: expect_replace(&old, new),
                path,
                written,
                number: None,
                unknown: None,
            })
        }
        Change::Unknown(i, name, v) => {
            // The top level or a section: the tables whose keys are struct fields.
            let mut tables = vec![Vec::new()];
            tables.extend(
                all.iter()
                    .filter(|(_, v)| matches!(v, Value::Table(_)))
                    .map(|(p, _)| p.clone()),
            );
            let table_path = tables[i.of(tables.len())].clone();
            let Value::Table(t) = node_mut(doc, &table_path) else {
                unreachable!()
            };
            if t.contains_key(name) {
                return None;
            }
            t.insert(name.clone(), v.clone());
            let mut path = table_path;
            path.push(Seg::Key(name.clone()));
            Some(Applied {
                path,
                expect: Expect::KeyError,
                written: v.clone(),
                number: None,
                unknown: Some(name.clone()),
            })
        }
        Change::Resize(i, how) => {
            let (path, _) = pick(i, &|v| matches!(v, Value::Array(_)))?;
            let Value::Array(a) = node_mut(doc, &path) else {
                unreachable!()
            };
            match how {
                Resize::Drop(j) => {
                    a.remove(j.of(a.len()));
                }
                Resize::Dup(j) => {
                    let e = a[j.of(a.len())].clone();
                    a.push(e);
                }
                Resize::Clear => a.clear(),
            }
            let written = Value::Array(a.clone());
            let expect = if is_vec(&dotted(&path)) {
                Expect::NoKeyError
            } else {
                Expect::KeyError
            };
            Some(Applied {
                path,
                expect,
                written,
                number: None,
                unknown: None,
            })
        }
    }
}

/// Loads `base` with `change` applied and checks the outcome against the change.
fn check_change(base: &Value, change: &Change) -> Result<(), TestCaseError> {
    let mut doc = base.clone();
    let Some(a) = apply(&mut doc, change) else {
        return Ok(());
    };
    let changed = dotted(&a.path);
    let text = toml::to_string(&doc).expect("a document of TOML values serialises");
    let ctx = || {
        format!(
            "changed `{changed}` to {:?} ({:?})\n{text}",
            a.written, a.expect
        )
    };
    match RunConfig::from_toml_str(&text) {
        Err(ConfigLoadError::Key { key, message }) => {
            prop_assert!(
                a.expect != Expect::NoKeyError,
                "a value of the field's type was refused as key `{key}`: {message}\n{}",
                ctx()
            );
            prop_assert!(
                at_or_below(&key, &changed),
                "the error names `{key}`, not the changed key: {message}\n{}",
                ctx()
            );
            prop_assert!(!message.is_empty());
            // A scalar cannot be wrong anywhere deeper than where it was written.
            if !matches!(a.written, Value::Table(_) | Value::Array(_)) {
                prop_assert_eq!(&key, &changed, "{}", ctx());
            }
            if let Some(name) = &a.unknown {
                prop_assert_eq!(&key, &changed, "{}", ctx());
                prop_assert!(
                    message.contains("unknown field") && message.contains(name.as_str()),
                    "{message}\n{}",
                    ctx()
                );
            }
            // (An integer for an enum is refused as "invalid type: unit variant, expected
            // string only", without the value.)
            if let Value::Integer(i) = &a.written
                && a.unknown.is_none()
                && !matches!(node(base, &a.path), Some(Value::String(_)))
            {
                prop_assert!(
                    message.contains(&i.to_string()),
                    "the bad integer is not shown: {message}\n{}",
                    ctx()
                );
            }
            if let Value::String(s) = &a.written
                && a.unknown.is_none()
                && !s.is_empty()
                && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                prop_assert!(
                    message.contains(s.as_str()),
                    "the bad string is not shown: {message}\n{}",
                    ctx()
                );
            }
        }
        Err(e @ ConfigLoadError::Invalid(_)) => {
            let shown = e.to_string();
            let ConfigLoadError::Invalid(vs) = e else {
                unreachable!()
            };
            prop_assert!(
                a.expect != Expect::KeyError,
                "expected a key error, got {shown}\n{}",
                ctx()
            );
            prop_assert!(!vs.is_empty(), "{}", ctx());
            for v in &vs {
                prop_assert!(
                    explained_by(v, &changed),
                    "`{}` is blamed for a change to `{changed}`: {v}\n{}",
                    v.key,
                    ctx()
                );
                prop_assert!(shown.contains(&format!("{} = ", v.key)), "{shown}");
                prop_assert!(!v.allowed.is_empty(), "{v}");
                if v.key == changed
                    && let Some(x) = a.number
                {
                    prop_assert!(
                        same_f64(v.value, x),
                        "the violation shows {} instead of {x}: {v}\n{}",
                        v.value,
                        ctx()
                    );
                }
            }
            prop_assert!(
                vs.iter().any(|v| names(v, &changed)),
                "no violation names `{changed}`: {shown}\n{}",
                ctx()
            );
        }
        Err(e) => prop_assert!(false, "unexpected error: {e}\n{}", ctx()),
        Ok(c) => {
            prop_assert!(
                a.expect != Expect::KeyError,
                "accepted a value of the wrong type\n{}",
                ctx()
            );
            prop_assert!(c.validate().is_ok(), "{}", ctx());
            let written_back = c.to_toml_string();
            let again = RunConfig::from_toml_str(&written_back);
            prop_assert_eq!(
                again.as_ref().ok(),
                Some(&c),
                "round trip: {:?}",
                again.as_ref().err()
            );
            let mut got = Value::Table(toml::from_str(&written_back).unwrap());
            let read = node(&got, &a.path).cloned();
            // A struct filled from a positional array or an enum from a one-key table is
            // read back in its usual spelling; only the round trip above applies.
            let respelled = !matches!(
                (&a.written, node(base, &a.path)),
                (Value::Array(_), Some(Value::Table(_)))
                    | (Value::Table(_), Some(Value::String(_)))
            );
            if respelled {
                prop_assert!(
                    read.as_ref().is_some_and(|r| same_value(&a.written, r)),
                    "`{changed}` reads back as {read:?}\n{}",
                    ctx()
                );
            }
            // Nothing but the changed node differs from the preset.
            *node_mut(&mut got, &a.path) = node(base, &a.path).cloned().unwrap();
            prop_assert!(&got == base, "other keys changed\n{}", ctx());
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Text that is barely or not at all TOML.

/// Key names of the schema, some near misses and dotted forms.
fn key_name() -> impl Strategy<Value = String> {
    let mut names: Vec<String> = dotted_paths(&preset_doc(Preset::Default))
        .into_iter()
        .filter(|p| !p.contains('['))
        .collect();
    names.extend(
        names
            .clone()
            .iter()
            .filter_map(|p| p.rsplit('.').next().map(String::from)),
    );
    prop_oneof![
        4 => prop::sample::select(names),
        1 => "[a-z_]{1,10}",
        1 => "[a-z_]{1,6}(\\.[a-z_]{1,6}){1,3}",
        1 => "\"\\PC{0,6}\"",
    ]
}

fn raw_value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => value().prop_map(|v| v.to_string()),
        1 => prop::sample::select(vec![
            "nan", "+nan", "-nan", "inf", "+inf", "-inf", "1e999", "-1e999", "0x7fffffffffffffff",
            "0o777", "0b101", "1_000", "9223372036854775808", "-9223372036854775809",
            "1979-05-27", "07:32:00", "'''a\nb'''", "\"\"\"x\"\"\"", "[", "{", "}", "]", "",
            "1.", ".5", "0e", "[1, 2,]", "{ a = 1, }", "\"\\u0000\"",
        ])
        .prop_map(String::from),
        1 => "\\PC{0,10}",
    ]
}

fn toml_like() -> impl Strategy<Value = String> {
    let line = prop_oneof![
        2 => key_name().prop_map(|k| format!("[{k}]")),
        1 => key_name().prop_map(|k| format!("[[{k}]]")),
        6 => (key_name(), raw_value()).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => "\\PC{0,20}",
        1 => Just(String::new()),
    ];
    prop::collection::vec(line, 0..6).prop_map(|lines| lines.join("\n"))
}

/// Any outcome is acceptable for arbitrary text, but it must be a coherent one.
fn check_text(text: &str) -> Result<(), TestCaseError> {
    let parsed = toml::from_str::<toml::Table>(text);
    let r = RunConfig::from_toml_str(text);
    match r {
        Err(ConfigLoadError::Syntax(m)) => {
            prop_assert!(parsed.is_err(), "valid TOML refused as a syntax error: {m}");
        }
        Err(ConfigLoadError::Io { .. }) => prop_assert!(false, "an I/O error without a file"),
        Err(ConfigLoadError::Key { key, message }) => {
            let user = Value::Table(parsed.expect("a key error comes from valid TOML"));
            prop_assert!(!message.is_empty());
            // Every key the preset brings is valid, so the culprit is in the text. (A
            // top-level key spelt `"."` prints as serde_path_to_error's root path, which the
            // loader reports as "(top level)".)
            let paths = dotted_paths(&user);
            prop_assert!(
                paths.contains(&key) || (key == "(top level)" && paths.iter().any(|p| p == ".")),
                "key error at `{key}`, which the text does not have: {message}"
            );
        }
        Err(ConfigLoadError::Invalid(vs)) => {
            prop_assert!(parsed.is_ok());
            prop_assert!(!vs.is_empty());
            let all = dotted_paths(&preset_doc(Preset::Default));
            for v in &vs {
                // A violation names a key of the schema, or an element / the length of one.
                let base = v.key.split('[').next().unwrap();
                prop_assert!(all.iter().any(|p| p == base), "unknown key in {v}");
            }
        }
        Ok(c) => {
            prop_assert!(parsed.is_ok());
            prop_assert!(c.validate().is_ok());
            prop_assert_eq!(RunConfig::from_toml_str(&c.to_toml_string()).ok(), Some(c));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Configs built in code, for the round trip.

fn positive() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
        Just(f64::MAX),
        f64::MIN_POSITIVE..1.0,
        1.0..1e6f64,
        1e6..f64::MAX,
    ]
}

fn non_negative() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), positive()]
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![non_negative(), non_negative().prop_map(|x| -x)]
}

/// Valid configs with every kind of field set, to the extremes of their ranges. Integers
/// stay within `i64`, which is all TOML can write.
fn valid_config() -> impl Strategy<Value = RunConfig> {
    let base = prop_oneof![Just(Preset::Default), Just(Preset::Paper)];
    let geometry = (
        prop::array::uniform3(finite()),
        0.0..=1000.0f64,
        prop::collection::vec(
            (0.0..=1500.0f64, 0.0..=1500.0f64, 20.0..=1200.0f64).prop_map(|(x, y, z)| [x, y, z]),
            3..=16,
        ),
    );
    let motion = (
        0.01..=10.0f64,
        positive(),
        1usize..=100_000,
        prop::collection::vec(-180.0..=180.0f64, 1..=64),
        prop::collection::vec(-90.0..=90.0f64, 1..=64),
    );
    let target = (
        prop::sample::select(vec![
            Trajectory::CLine,
            Trajectory::UniformCircle,
            Trajectory::SLine,
        ]),
        0.0..=1.0f64,
        -180.0..=180.0f64,
        0.0..=180.0f64,
        positive(),
    );
    let sensing = (
        prop::sample::select(vec![Ranging::Crlb, Ranging::Paper]),
        prop::array::uniform6(positive()),
        -300.0..=100.0f64,
    );
    let report = (
        prop::array::uniform7(positive()),
        0.0..=100.0f64,
        non_negative(),
        1usize..=64,
        -300.0..=100.0f64,
    );
    let others = (
        (
            2usize..=1024,
            positive(),
            prop::sample::select(vec![Csi::Ports, Csi::Paths, Csi::Aod]),
        ),
        (0.0..1e6f64, positive()),
        (
            prop::sample::select(vec![PenaltyMode::Add, PenaltyMode::Replace]),
            positive(),
            non_negative(),
            non_negative(),
        ),
        (
            1usize..=1000,
            positive(),
            prop::sample::select(vec![
                EstimatorMethod::Ls,
                EstimatorMethod::Tracker,
                EstimatorMethod::Imm,
            ]),
            positive(),
            1.0..=1000.0f64,
            positive(),
            1usize..=1000,
        ),
        (0u64..=i64::MAX as u64, 0u64..=i64::MAX as u64),
        prop::array::uniform3(1usize..=1_000_000),
        prop::array::uniform2(0.1..=86_400.0f64),
    );
    let learning = (
        prop::sample::select(Algo::ALL.to_vec()),
        prop::sample::select(vec![QHead::Joint, QHead::Factorised]),
        (any::<bool>(), any::<bool>()),
        (1usize..=4096, 1usize..=64, 1usize..=64, any::<Index>()),
        (1usize..=4096, any::<Index>(), 0usize..=10_000_000),
        (
            f64::MIN_POSITIVE..=1.0,
            0.0..=1.0f64,
            positive(),
            positive(),
        ),
        (
            1usize..=i64::MAX as usize,
            0.0..=1.0f64,
            0.0..=1.0f64,
            0u64..=i64::MAX as u64,
        ),
    );
    (
        base, geometry, motion, target, sensing, report, others, learning,
    )
        .prop_map(|(preset, g, m, t, s, r, o, l)| {
            let mut c = RunConfig::preset(preset);
            c.geometry.bs = g.0;
            c.geometry.init_jitter_m = g.1;
            c.geometry.passive_start = g.2;
            c.motion.slot_s = m.0;
            c.motion.uav_speed_mps = m.1;
            c.motion.episode_slots = m.2;
            c.motion.heading_changes_deg = m.3;
            c.motion.climb_angles_deg = m.4;
            // With `slot_s <= 10` the presets' target speed and radii satisfy the chord
            // checks of every trajectory.
            c.target.trajectory = t.0;
            c.target.uncertainty = t.1;
            c.target.turn_deg = t.2;
            c.target.s_line_amplitude_deg = t.3;
            c.target.s_line_period_s = t.4;
            c.sensing.ranging = s.0;
            [
                c.sensing.active_power_w,
                c.sensing.rcs_m2,
                c.sensing.carrier_hz,
                c.sensing.processing_gain,
                c.sensing.radar_bandwidth_hz,
                c.sensing.prop1_b,
            ] = s.1;
            c.sensing.noise_dbm = s.2;
            [
                c.report.carrier_hz,
                c.report.path_loss_exponent,
                c.report.ref_distance_m,
                c.report.passive_power_w,
                c.report.payload_bits,
                c.report.bandwidth_hz,
                c.report.deadline_s,
            ] = r.0;
            c.report.shadowing_std_db = r.1;
            c.report.shadowing_corr_m = r.2;
            c.report.paths = r.3;
            c.report.noise_dbm = r.4;
            let (fas, constraints, reward, estimator, seeds, epochs, cluster) = o;
            (c.fas.ports, c.fas.size_wavelengths, c.fas.csi) = fas;
            c.constraints.l_min_m = constraints.0;
            c.constraints.l_max_m = constraints.0 + 1.0 + constraints.1.min(1e300);
            (
                c.reward.penalty_mode,
                c.reward.xi_scale_m,
                c.reward.penalty,
                c.reward.xi_clip_m,
            ) = reward;
            (
                c.estimator.max_iterations,
                c.estimator.tolerance_m,
                c.estimator.method,
                c.estimator.process_noise_mps2,
                c.estimator.gate_sigma,
                c.estimator.reset_trace_m2,
                c.estimator.reset_gated_slots,
            ) = estimator;
            (c.seeds.seed, c.seeds.eval_seed) = seeds;
            [
                c.epochs.count,
                c.epochs.train_episodes,
                c.epochs.eval_episodes,
            ] = epochs;
            [c.cluster.hello_timeout_s, c.cluster.peer_timeout_s] = cluster;
            let (algo, q_head, shared, sizes, batch, rates, schedule) = l;
            c.learning.algo = algo;
            c.learning.q_head = q_head;
            (c.learning.shared_port_scorer, c.learning.observe_estimate) = shared;
            c.learning.hidden = sizes.0;
            c.learning.coordinator_heads = sizes.1;
            c.learning.coordinator_dim = sizes.1 * sizes.2;
            c.learning.history_slots = 1 + sizes.3.index(c.motion.episode_slots);
            c.learning.mixer_embed = batch.0;
            c.learning.batch_episodes = 1 + batch.1.index(4096);
            c.learning.buffer_episodes = (c.learning.batch_episodes + batch.2).min(10_000_000);
            (
                c.learning.delta,
                c.learning.gamma,
                c.learning.lr,
                c.learning.grad_clip,
            ) = rates;
            c.learning.target_sync_updates = schedule.0;
            c.learning.eps_start = schedule.1;
            c.learning.eps_end = schedule.2 * schedule.1;
            c.learning.eps_anneal_steps = schedule.3;
            c
        })
}

// ---------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        // Shrunk failures are reported in the test output; nothing is written to disk.
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn arbitrary_text_is_loaded_or_refused_coherently(text in "\\PC{0,300}") {
        check_text(&text)?;
    }

    #[test]
    fn arbitrary_bytes_are_loaded_or_refused_coherently(
        bytes in prop::collection::vec(any::<u8>(), 0..300)
    ) {
        check_text(&String::from_utf8_lossy(&bytes))?;
    }

    #[test]
    fn toml_like_text_is_loaded_or_refused_coherently(text in toml_like()) {
        check_text(&text)?;
    }

    #[test]
    fn one_change_to_the_default_preset_is_named_or_round_trips(c in change()) {
        check_change(&preset_doc(Preset::Default), &c)?;
    }

    #[test]
    fn one_change_to_the_paper_preset_is_named_or_round_trips(c in change()) {
        check_change(&preset_doc(Preset::Paper), &c)?;
    }

    #[test]
    fn valid_configs_round_trip_through_toml(c in valid_config()) {
        prop_assert_eq!(c.validate(), Ok(()));
        let text = c.to_toml_string();
        prop_assert!(!text.is_empty());
        let again = RunConfig::from_toml_str(&text);
        prop_assert_eq!(again.as_ref().ok(), Some(&c), "{:?}\n{}", again.as_ref().err(), text);
    }
}

fn all_nodes(doc: &Value) -> Vec<(Vec<Seg>, Value)> {
    let mut all = Vec::new();
    nodes(doc, &mut Vec::new(), &mut all);
    all
}

fn count_nodes(doc: &Value, keep: impl Fn(&Value) -> bool) -> usize {
    all_nodes(doc).iter().filter(|(_, v)| keep(v)).count()
}

fn run(base: &Value, change: Change) {
    if let Err(e) = check_change(base, &change) {
        panic!("{change:?}: {e}");
    }
}

/// Every node of the default preset with values on and around the schema's bounds, specials
/// and values of every other type: the checks of the random changes, exhaustively.
#[test]
fn every_node_with_boundary_special_and_mistyped_values() {
    let floats = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MAX,
        f64::MIN_POSITIVE,
        -0.0,
        -1.0,
        0.05,
        0.5,
        1.0,
        1.5,
        180.5,
        -180.5,
        86_400.5,
    ];
    let ints = [
        i64::MIN,
        -1,
        0,
        1,
        2,
        7,
        17,
        65,
        1001,
        1025,
        4097,
        100_001,
        10_000_001,
        1 << 32,
        i64::MAX,
    ];
    let words = ["default", "paper", "ar", "ports", "aod", "never", "x", ""];
    let others = [
        Value::Boolean(true),
        Value::String("x".into()),
        Value::Array(vec![]),
        Value::Table(toml::Table::new()),
        Value::Datetime("1979-05-27T07:32:00Z".parse().unwrap()),
    ];
    let base = preset_doc(Preset::Default);
    let mut numeric = 0;
    for (_, v) in all_nodes(&base) {
        let pick = Pick(numeric);
        match v {
            Value::Float(_) => {
                numeric += 1;
                for x in floats {
                    run(&base, Change::Float(pick, x));
                }
                for n in [-1, 0, 3] {
                    run(&base, Change::Int(pick, n));
                }
            }
            Value::Integer(_) => {
                numeric += 1;
                for n in ints {
                    run(&base, Change::Int(pick, n));
                }
                for x in [f64::NAN, 0.0, 1.5] {
                    run(&base, Change::Float(pick, x));
                }
            }
            _ => {}
        }
    }
    for i in 0..count_nodes(&base, |v| matches!(v, Value::String(_))) {
        for w in words {
            run(&base, Change::Word(Pick(i), w.into()));
        }
    }
    for i in 0..count_nodes(&base, |_| true) {
        for v in &others {
            run(&base, Change::Replace(Pick(i), v.clone()));
        }
    }
    for i in 0..=count_nodes(&base, |v| matches!(v, Value::Table(_))) {
        run(
            &base,
            Change::Unknown(Pick(i), "colour".into(), Value::Integer(1)),
        );
    }
    for i in 0..count_nodes(&base, |v| matches!(v, Value::Array(_))) {
        run(&base, Change::Resize(Pick(i), Resize::Drop(Pick(0))));
        run(&base, Change::Resize(Pick(i), Resize::Dup(Pick(0))));
        run(&base, Change::Resize(Pick(i), Resize::Clear));
    }
}

/// Every float of the schema is range-checked, and every range check refuses NaN and the
/// infinities, naming the key and showing the value.
#[test]
fn every_float_refuses_nan_and_infinity() {
    for preset in [Preset::Default, Preset::Paper] {
        let base = preset_doc(preset);
        for (path, old) in &all_nodes(&base) {
            if !matches!(old, Value::Float(_)) {
                continue;
            }
            let key = dotted(path);
            for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut doc = base.clone();
                *node_mut(&mut doc, path) = Value::Float(x);
                let text = toml::to_string(&doc).unwrap();
                match RunConfig::from_toml_str(&text) {
                    Err(ConfigLoadError::Invalid(vs)) => assert!(
                        vs.iter().any(|v| v.key == key && same_f64(v.value, x)),
                        "{key} = {x}: {vs:?}"
                    ),
                    other => panic!("{key} = {x}: expected a violation, got {other:?}"),
                }
            }
        }
    }
}

#[test]
fn presets_round_trip_through_toml() {
    for preset in [Preset::Default, Preset::Paper] {
        let c = RunConfig::preset(preset);
        assert_eq!(c.preset, preset);
        let text = c.to_toml_string();
        assert!(text.contains("[sensing]"), "{text}");
        assert_eq!(RunConfig::from_toml_str(&text).unwrap(), c, "{preset:?}");
    }
}

#[test]
fn deep_nesting_is_refused_without_overflowing_the_stack() {
    for depth in [100, 10_000, 200_000] {
        let texts = [
            format!("a = {}1{}", "[".repeat(depth), "]".repeat(depth)),
            format!("a = {}1{}", "{ b = ".repeat(depth), " }".repeat(depth)),
            format!("{}a = 1", "a.".repeat(depth)),
            format!("[{}a]\nb = 1", "a.".repeat(depth)),
            format!("[fas]\nports = {}1{}", "[".repeat(depth), "]".repeat(depth)),
        ];
        for text in &texts {
            assert!(RunConfig::from_toml_str(text).is_err(), "depth {depth}");
        }
    }
}

/// TOML integers are `i64`: a seed above `i64::MAX` (which `armarl train --seed` can set)
/// is refused by name, since it could not be written to the run's config.toml; the largest
/// one TOML holds round-trips.
#[test]
fn seeds_above_i64_max_are_refused_and_i64_max_round_trips() {
    let mut c = RunConfig::default_preset();
    c.seeds.seed = u64::MAX;
    let v = c.validate().unwrap_err();
    assert!(v.iter().any(|x| x.key == "seeds.seed"), "{v:?}");
    c.seeds.seed = i64::MAX as u64;
    c.validate().unwrap();
    let text = c.to_toml_string();
    assert_eq!(RunConfig::from_toml_str(&text).unwrap(), c, "{text:?}");
}

/// The table of bounds that `validate` checks, walked key by key: at each edge of its
/// bound a key is not refused by its bound, just outside it the refusal names the key, the
/// value and the bound. (A bound relating two keys may refuse an edge value too, e.g.
/// `learning.coordinator_heads = 64` that does not divide `learning.coordinator_dim`; only
/// the table's own refusals count here.)
#[test]
fn every_limit_refuses_just_outside_its_bound_and_allows_its_edges() {
    use armarl_protocol::config::{Bound, LIMITS};
    let base = preset_doc(Preset::Default);
    for limit in LIMITS {
        let path: Vec<Seg> = limit.key.split('.').map(|k| Seg::Key(k.into())).collect();
        let old = node_mut(&mut base.clone(), &path).clone();
        // (value, whether this key may refuse it)
        let probes: Vec<(f64, bool)> = match limit.bound {
            Bound::Positive => vec![(f64::MIN_POSITIVE, false), (0.0, true), (-1.0, true)],
            Bound::Range(lo, hi) => {
                let mut p = vec![(lo, false), (lo - lo.abs().max(1.0), true)];
                if hi < f64::MAX {
                    p.extend([(hi, false), (hi + hi.abs().max(1.0), true)]);
                }
                p
            }
            Bound::OffOrRange(lo, hi) => vec![
                (0.0, false),
                (lo, false),
                (lo / 2.0, true),
                (-1.0, true),
                (hi, false),
                (hi + hi.abs().max(1.0), true),
            ],
            Bound::Count(lo, hi) => {
                let mut p = vec![(lo as f64, false)];
                if lo > 0 {
                    p.push((lo as f64 - 1.0, true));
                }
                if hi <= 1_000_000 {
                    p.extend([(hi as f64, false), (hi as f64 + 1.0, true)]);
                }
                p
            }
        };
        for (x, refused) in probes {
            let value = match &old {
                Value::Float(_) => Value::Float(x),
                Value::Integer(_) => Value::Integer(x as i64),
                // A list's length: that many copies of its first element.
                Value::Array(a) => Value::Array(vec![a[0].clone(); x as usize]),
                other => panic!("{}: a bound on {other:?}", limit.key),
            };
            let mut doc = base.clone();
            *node_mut(&mut doc, &path) = value;
            let text = toml::to_string(&doc).unwrap();
            let named = match RunConfig::from_toml_str(&text) {
                Ok(c) => {
                    assert!(same_f64((limit.get)(&c), x), "{}: read {}", limit.key, x);
                    false
                }
                Err(ConfigLoadError::Invalid(vs)) => vs.iter().any(|v| {
                    v.key == limit.key && same_f64(v.value, x) && v.allowed == limit.bound.allowed()
                }),
                Err(e) => panic!("{} = {x}: {e}", limit.key),
            };
            assert_eq!(named, refused, "{} = {x} ({limit:?})", limit.key);
        }
    }
    // Every bound the table holds is a key of the schema.
    assert!(LIMITS.len() > 60, "{}", LIMITS.len());
}
