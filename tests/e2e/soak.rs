//! The soak test of faults: one run on a small config in which a seeded schedule SIGKILLs
//! a random role — the world, the BS, any agent, or the launcher (then resumed) — 22
//! times, and damages one checkpoint once (a bit flipped in the latest epoch while the
//! launcher is dead). The run ends with the uninterrupted run's `metrics.csv` byte for
//! byte, every kill accounted for in `events.log`, and no shared memory of any of its
//! clusters left. Ignored in the default suite, so that its kills and its timing run on
//! their own rather than beside the other e2e tests (alone it takes about half a minute on
//! the 2-core machine); `.ci/run` runs it:
//! `cargo test --release -p armarl-tests --test e2e -- --ignored soak`.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use armarl_tests::{SmallConfig, TempDir, armarl_bin};

use crate::damage::flip_a_tensor_bit;
use crate::faults::{Moments, restarts, rows, wait_until};
use crate::train::{ok, read, read_or_empty, wait_with_deadline};

const EPOCHS: usize = 40;
const KILLS: usize = 22;
/// The kill at which the launcher dies and a checkpoint of the latest epoch is damaged.
const DAMAGE_AT: usize = 11;
const SEED: u64 = 0x50A4_0013;

fn config() -> String {
    SmallConfig {
        epochs: EPOCHS,
        train: 20,
        eval: 5,
        restart_backoff_s: Some(0.01),
        // Every kill of a role is a restart; 22 of them must be allowed.
        max_restarts: 100,
        ..SmallConfig::default()
    }
    .toml()
}

fn train(config: &Path, out: &Path) -> Child {
    Command::new(armarl_bin())
        .args(["train", "--quiet", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl starts")
}

fn resume(out: &Path) -> Child {
    Command::new(armarl_bin())
        .args(["train", "--quiet", "--resume"])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl starts")
}

/// The run id of the cluster now running, once `processes` lists it (the id the launcher
/// wrote to `run_id` before starting it) and it is none of the clusters in `ended` (a
/// killed launcher's, whose file a resumed launcher has not replaced yet, or one a kill
/// already ended).
fn current_run(out: &Path, ended: &BTreeSet<String>) -> Option<String> {
    let run = read_or_empty(&out.join("run_id")).trim().to_string();
    let listed = read_or_empty(&out.join("processes"));
    (!run.is_empty() && !ended.contains(&run) && listed.starts_with(&format!("# run {run}\n")))
        .then_some(run)
}

/// SIGKILLs `role` of the cluster now running: waits until `processes` lists it for a
/// cluster not yet ended, and tries again if the pid read had already exited. Returns the
/// run id of the cluster it was in.
fn kill_role(out: &Path, role: &str, ended: &BTreeSet<String>) -> String {
    let mut killed = None;
    wait_until(
        &format!("a live {role} to kill"),
        Duration::from_secs(60),
        || {
            let Some(run) = current_run(out, ended) else {
                return false;
            };
            let Some(pid) = crate::faults::pid_of(out, role) else {
                return false;
            };
            let sent = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if sent {
                killed = Some(run);
            }
            sent
        },
    );
    killed.expect("waited for")
}

/// The pids `processes` lists for the running cluster.
fn role_pids(out: &Path) -> Vec<u32> {
    read_or_empty(&out.join("processes"))
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("role,"))
        .filter_map(|l| l.split(',').nth(2)?.trim().parse().ok())
        .collect()
}

/// Whether process `pid` still runs (a zombie does not).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        // The state follows the parenthesised command name.
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

fn count(events: &str, needle: &str) -> usize {
    events.lines().filter(|l| l.contains(needle)).count()
}

#[test]
#[ignore = "the soak test runs on its own: .ci/run runs it with --ignored soak"]
fn soak_22_seeded_kills_of_any_role_and_a_damaged_checkpoint_leave_identical_metrics() {
    let dir = TempDir::new("soak");
    let config = dir.write("soak.toml", &config());
    let reference_dir = dir.path().join("reference");
    ok(&wait_with_deadline(
        train(&config, &reference_dir),
        Duration::from_secs(300),
    ));
    let reference = read(&reference_dir.join("metrics.csv"));

    let out = dir.path().join("run");
    let mut moments = Moments(SEED);
    let mut child = train(&config, &out);
    let roles = [
        "world", "bs", "agent-0", "agent-1", "agent-2", "agent-3", "agent-4", "launcher",
    ];
    // The clusters a kill ended.
    let mut runs = BTreeSet::new();
    let (mut role_kills, mut launcher_kills) = (0, 0);
    let mut damaged = None;
    let mut schedule = Vec::new();
    for i in 0..KILLS {
        let victim = if i == DAMAGE_AT {
            "launcher"
        } else {
            roles[moments.below(roles.len() as u64) as usize]
        };
        // Spread over the run: at least this many epochs done, then a random moment.
        let after = 2 + i * (EPOCHS - 6) / KILLS;
        wait_until(
            &format!("{after} epochs before kill {i} ({victim}), seed {SEED:#x}"),
            Duration::from_secs(120),
            || rows(&out) >= after,
        );
        std::thread::sleep(Duration::from_millis(moments.below(200)));
        schedule.push(format!("{i}: {victim} after {after} epochs"));
        if victim == "launcher" {
            // A launcher that has resumed (said so) and started a cluster of its own.
            let mut run = None;
            wait_until("a running cluster", Duration::from_secs(60), || {
                run = current_run(&out, &runs);
                run.is_some()
                    && count(&read_or_empty(&out.join("events.log")), " resumed after ")
                        == launcher_kills
            });
            runs.extend(run);
            let pids = role_pids(&out);
            child.kill().expect("SIGKILL the launcher");
            let _ = child.wait();
            launcher_kills += 1;
            if i == DAMAGE_AT {
                // The roles stop on their parent's death, but one may still finish its
                // epoch and name it in `latest`: damage what the resume will load, once
                // every role of the dead launcher is gone.
                wait_until(
                    "the dead launcher's roles to exit",
                    Duration::from_secs(60),
                    || pids.iter().all(|&p| !alive(p)),
                );
                let latest: u64 = read(&out.join("checkpoints").join("latest"))
                    .trim()
                    .parse()
                    .expect("an epoch number");
                assert!(latest >= 1, "the epoch before the latest is kept");
                let files = ["bs", "agent-0", "agent-1", "agent-2", "agent-3", "agent-4"];
                let file = files[moments.below(files.len() as u64) as usize];
                let path = out
                    .join("checkpoints")
                    .join(format!("epoch-{latest:04}"))
                    .join(format!("{file}.safetensors"));
                flip_a_tensor_bit(&path);
                damaged = Some((latest, path));
            }
            child = resume(&out);
        } else {
            let before = restarts(&out).len();
            let run = kill_role(&out, victim, &runs);
            runs.insert(run);
            role_kills += 1;
            wait_until(
                &format!("the restart after kill {i} ({victim})"),
                Duration::from_secs(60),
                || restarts(&out).len() > before,
            );
        }
    }
    let output = wait_with_deadline(child, Duration::from_secs(300));
    ok(&output);
    runs.insert(read(&out.join("run_id")).trim().to_string());

    let events = read(&out.join("events.log"));
    let schedule = schedule.join("\n");
    assert_eq!(
        read(&out.join("metrics.csv")),
        reference,
        "seed {SEED:#x}: the metrics differ from the uninterrupted run's\nkills:\n{schedule}\nevents:\n{events}"
    );
    // Every kill of a role was noticed (the launcher saw it die of SIGKILL) and restarted;
    // every killed launcher was resumed.
    let restart_lines = restarts(&out);
    assert_eq!(
        restart_lines.len(),
        role_kills,
        "kills:\n{schedule}\nevents:\n{events}"
    );
    for line in &restart_lines {
        assert!(line.contains("SIGKILL"), "{line}");
    }
    assert_eq!(
        count(&events, " resumed after "),
        launcher_kills,
        "{events}"
    );
    assert!(role_kills + launcher_kills >= 20);
    // The damaged checkpoint was refused and the run went on from the epoch before it.
    let (epoch, path) = damaged.expect("a checkpoint was damaged");
    let line = events
        .lines()
        .find(|l| l.contains(&format!("the checkpoints of epoch {epoch} are damaged")))
        .unwrap_or_else(|| panic!("events.log does not say epoch {epoch} is damaged:\n{events}"));
    assert!(
        line.contains(&path.display().to_string())
            && line.contains(&format!("continuing after epoch {} instead", epoch - 1)),
        "{line}"
    );
    // Until epoch `epoch` has run again, a restart in between finds the same damage.
    for l in events.lines().filter(|l| l.contains("are damaged")) {
        assert!(
            l.contains(&format!("epoch {epoch} are damaged"))
                && l.contains(&path.display().to_string()),
            "{l}"
        );
    }
    eprintln!(
        "soak, seed {SEED:#x}: {role_kills} roles and {launcher_kills} launchers killed, {} clusters; kills:\n{schedule}\nevents.log:\n{events}",
        runs.len()
    );
    // No cluster of the run left shared memory behind.
    let left: Vec<_> = runs
        .iter()
        .flat_map(|r| armarl_tests::shared_memory_files(r))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}
