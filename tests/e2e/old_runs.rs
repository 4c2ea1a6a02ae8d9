//! Run folders an earlier armarl made (`tests/fixtures/old-runs/`): resumed, they end as
//! their armarl ended them; their config trains afresh what it trained then; checkpoints
//! that do not load are refused before a process starts, naming the armarl that wrote them
//! and this one, for a resume and for a swap.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use armarl_tests::{TempDir, armarl_bin, workspace_root};

use crate::faults::{rows, wait_until};
use crate::train::{ok, read, spawn_train, wait_with_deadline};

/// The fixtures: the last armarl before the config schema record, and the last before
/// `learning.port_level` (its checkpoints have no `agent.port_level` tensor).
const BEFORE_RECORD: &str = "before-record";
const BEFORE_PORT_LEVEL: &str = "before-port-level";

fn fixture(name: &str) -> PathBuf {
    workspace_root().join("tests/fixtures/old-runs").join(name)
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        if src.is_dir() {
            copy_dir(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

/// A copy of fixture `name`'s run folder in `dir`.
fn copy_of(dir: &TempDir, name: &str) -> PathBuf {
    let run = dir.path().join(name);
    copy_dir(&fixture(name).join("run"), &run);
    run
}

fn armarl(args: &[&str], paths: &[&Path]) -> Output {
    let child = Command::new(armarl_bin())
        .args(args)
        .args(paths)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl starts");
    wait_with_deadline(child, Duration::from_secs(300))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// What `o` printed (stdout and stderr) holds every one of `parts`.
fn says_all(o: &Output, parts: &[&str]) {
    let said = text(o);
    for part in parts {
        assert!(said.contains(part), "no `{part}` in:\n{said}");
    }
}

/// The final figures of a run folder equal what fixture `name`'s armarl ended with, in
/// every column that armarl wrote (columns added since are appended at the end of a row).
fn ends_as_its_armarl_did(run: &Path, name: &str) {
    for file in ["metrics.csv", "final_eval.csv"] {
        let expected = read(&fixture(name).join("expected").join(file));
        let columns = expected.lines().next().map_or(0, |h| h.split(',').count());
        let got = read(&run.join(file))
            .lines()
            .map(|l| l.split(',').take(columns).collect::<Vec<_>>().join(",") + "\n")
            .collect::<String>();
        assert_eq!(got, expected, "{name}: {file}");
    }
}

#[test]
fn a_run_folder_an_earlier_armarl_made_resumes_to_the_numbers_it_would_have_ended_with() {
    let dir = TempDir::new("old-runs-resume");
    for name in [BEFORE_RECORD, BEFORE_PORT_LEVEL] {
        let run = copy_of(&dir, name);
        let resumed = armarl(&["train", "--quiet", "--resume"], &[&run]);
        ok(&resumed);
        ends_as_its_armarl_did(&run, name);
        // Its config is read, never rewritten.
        assert_eq!(
            read(&run.join("config.toml")),
            read(&fixture(name).join("run/config.toml"))
        );
        let events = read(&run.join("events.log"));
        assert!(
            events.contains("resumed after epoch 0 by armarl")
                && events.contains("before the version record")
                && events.contains("read in config schema 1"),
            "{events}"
        );
        // The key its armarl did not have means what that armarl did.
        assert_eq!(
            events.contains("learning.port_level = false"),
            name == BEFORE_PORT_LEVEL,
            "{events}"
        );
    }
}

#[test]
fn an_earlier_run_folders_config_trains_afresh_what_it_trained_then() {
    let dir = TempDir::new("old-runs-config");
    for name in [BEFORE_RECORD, BEFORE_PORT_LEVEL] {
        let out = dir.path().join(name);
        let config = fixture(name).join("run/config.toml");
        let fresh = armarl(
            &["train", "--quiet", "--config"],
            &[&config, "--out".as_ref(), &out],
        );
        ok(&fresh);
        ends_as_its_armarl_did(&out, name);
        // The new folder records this armarl, and its config says the earlier meaning.
        let written = read(&out.join("config.toml"));
        assert!(
            written.starts_with("armarl_version = \"")
                && written.contains(&format!(
                    "\nconfig_schema = {}\n",
                    armarl_protocol::config::schema::SCHEMA
                )),
            "{written}"
        );
        let level = if name == BEFORE_PORT_LEVEL {
            "false"
        } else {
            "true"
        };
        assert!(
            written.contains(&format!("\nport_level = {level}\n")),
            "{written}"
        );
    }
}

#[test]
fn checkpoints_that_do_not_load_are_refused_naming_both_armarls_and_nothing_changes() {
    let dir = TempDir::new("old-runs-refused");
    let run = copy_of(&dir, BEFORE_PORT_LEVEL);
    // A record that says today's schema: then its config means the level term, which its
    // checkpoints do not have.
    let config = run.join("config.toml");
    let claimed = format!(
        "armarl_version = \"0.0.9\"\nconfig_schema = 2\n{}",
        read(&config)
    );
    std::fs::write(&config, &claimed).unwrap();
    let before = files(&run);
    let refused = armarl(&["train", "--quiet", "--resume"], &[&run]);
    assert!(!refused.status.success());
    says_all(
        &refused,
        &[
            "cannot be resumed by this armarl",
            "made by armarl 0.0.9, config schema 2",
            "this is armarl ",
            "tensor agent.port_level is missing",
            "written by an armarl before the version record",
            "armarl train --config",
        ],
    );
    // Refused before a process started: the folder is as it was.
    assert_eq!(files(&run), before);
}

/// Every file under `dir` with a hash of its bytes, but the run lock and the logs folder
/// a launcher makes.
fn files(dir: &Path) -> Vec<(PathBuf, u64)> {
    use std::hash::{Hash, Hasher};
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let p = entry.path();
            let name = entry.file_name();
            if p.is_dir() {
                if name != "logs" {
                    todo.push(p);
                }
            } else if name != ".lock" {
                let mut h = std::collections::hash_map::DefaultHasher::new();
                std::fs::read(&p).unwrap().hash(&mut h);
                out.push((p, h.finish()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn an_earlier_armarls_checkpoint_swaps_in_with_the_config_it_was_trained_with() {
    let dir = TempDir::new("old-runs-swap");
    // Today's run of the fixtures' config: the level term on.
    let long = read(&workspace_root().join("tests/fixtures/old-runs/tiny.toml"))
        .replace("count = 2\n", "count = 200\n");
    assert!(long.contains("count = 200\n"));
    let config = dir.write("long.toml", &long);
    let out = dir.path().join("run");
    let child = spawn_train(&config, &out, &[]);
    wait_until("an epoch", Duration::from_secs(120), || rows(&out) >= 1);
    let old = fixture(BEFORE_PORT_LEVEL).join("run");
    let checkpoint = old.join("checkpoints/epoch-0000/agent-1.safetensors");
    let run_swap = |extra: &[&str]| {
        Command::new(armarl_bin())
            .arg("swap")
            .arg(&out)
            .args(["--agent", "1", "--timeout", "120", "--checkpoint"])
            .arg(&checkpoint)
            .args(extra)
            .output()
            .unwrap()
    };
    // Under this run's config its networks lack the level term: refused, naming both.
    let refused = run_swap(&[]);
    assert!(!refused.status.success());
    says_all(
        &refused,
        &[
            "written by an armarl before the version record",
            "tensor agent.port_level is missing",
            "this is armarl ",
            "--config",
        ],
    );
    // With the config it was trained with, it takes over.
    let with_config = run_swap(&["--config", old.join("config.toml").to_str().unwrap()]);
    ok(&with_config);
    assert!(
        text(&with_config).contains("agent 1 is now a gru agent"),
        "{}",
        text(&with_config)
    );
    ok(&wait_with_deadline(child, Duration::from_secs(600)));
}
