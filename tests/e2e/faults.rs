//! Faults: processes killed at random moments, a killed launcher resumed, agents swapped
//! (and a misfit refused), a NaN in an update, a corrupt checkpoint — the real binaries,
//! with the metrics of an uninterrupted run of the same seed as the reference.

use std::path::Path;
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use armarl_tests::{SmallConfig, TempDir, armarl_bin};

use crate::train::{leftovers, ok, read, read_or_empty, spawn_train, wait_with_deadline};

/// Epochs of the fault runs: long enough for three kills and their restarts.
const EPOCHS: usize = 40;

fn config(ports: usize) -> String {
    config_with(ports, 15.0)
}

fn config_with(ports: usize, peer_timeout_s: f64) -> String {
    SmallConfig {
        ports,
        epochs: EPOCHS,
        train: 20,
        eval: 5,
        peer_timeout_s,
        restart_backoff_s: Some(0.1),
        ..SmallConfig::default()
    }
    .toml()
}

/// A seeded stream for the kill moments (splitmix64): "random", and the same each run.
pub(crate) struct Moments(pub(crate) u64);

impl Moments {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn start(dir: &Path, out: &Path, extra: &[&str]) -> Child {
    let file = dir.join("faults.toml");
    if !file.exists() {
        std::fs::write(&file, config(4)).unwrap();
    }
    spawn_train(&file, out, extra)
}

/// The uninterrupted run every fault run is compared with (run once per test binary).
fn reference() -> &'static str {
    static METRICS: OnceLock<String> = OnceLock::new();
    METRICS.get_or_init(|| {
        let dir = TempDir::new("faults-reference");
        let out = dir.path().join("run");
        let child = start(dir.path(), &out, &[]);
        ok(&wait_with_deadline(child, Duration::from_secs(300)));
        read(&out.join("metrics.csv"))
    })
}

/// `armarl train --resume out`, run to its end.
fn resume(out: &Path) -> Output {
    Command::new(armarl_bin())
        .args(["train", "--quiet", "--resume"])
        .arg(out)
        .output()
        .expect("armarl starts")
}

pub(crate) fn rows(out: &Path) -> usize {
    read_or_empty(&out.join("metrics.csv"))
        .lines()
        .count()
        .saturating_sub(1)
}

pub(crate) fn wait_until(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The pid of a running role from `<run>/processes`.
pub(crate) fn pid_of(out: &Path, role: &str) -> Option<i32> {
    read_or_empty(&out.join("processes"))
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f.len() == 4 && f[0] == role && f[3] == "running").then(|| f[2].parse().ok())?
        })
        .next()
}

/// Waits for `role` to be listed as running, and returns its pid.
fn running_pid(out: &Path, role: &str) -> i32 {
    let mut pid = None;
    wait_until(&format!("{role}'s pid"), Duration::from_secs(30), || {
        pid = pid_of(out, role);
        pid.is_some()
    });
    pid.expect("waited for")
}

pub(crate) fn sigkill(pid: i32) {
    let status = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill -KILL {pid}");
}

pub(crate) fn restarts(out: &Path) -> Vec<String> {
    read_or_empty(&out.join("events.log"))
        .lines()
        .filter(|l| {
            l.split_once(' ')
                .is_some_and(|(_, e)| e.starts_with("restart "))
        })
        .map(str::to_string)
        .collect()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The last metrics row's column `name`.
fn last(metrics: &str, name: &str) -> String {
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let at = header.iter().position(|h| *h == name).unwrap();
    metrics
        .lines()
        .last()
        .unwrap()
        .split(',')
        .nth(at)
        .unwrap()
        .to_string()
}

#[test]
fn an_agent_the_world_and_the_bs_killed_at_random_moments_leave_identical_metrics() {
    let reference = reference();
    let dir = TempDir::new("faults-kills");
    let out = dir.path().join("run");
    let seed = 0x5EED_0005;
    let mut moments = Moments(seed);
    let agent = format!("agent-{}", moments.below(5));
    let child = start(dir.path(), &out, &[]);
    let victims = [agent.as_str(), "world", "bs"];
    let mut kill_after = Vec::new();
    for (i, victim) in victims.iter().enumerate() {
        // Somewhere in the next few epochs, at a random point within one.
        let after = 3 + 10 * i + moments.below(5) as usize;
        kill_after.push(after);
        wait_until(
            &format!("{after} epochs before killing {victim}"),
            Duration::from_secs(120),
            || rows(&out) >= after,
        );
        std::thread::sleep(Duration::from_millis(moments.below(150)));
        sigkill(running_pid(&out, victim));
        wait_until(
            &format!("the restart after killing {victim}"),
            Duration::from_secs(60),
            || restarts(&out).len() > i,
        );
    }
    let output = wait_with_deadline(child, Duration::from_secs(300));
    ok(&output);
    // The traffic report counts the work played again after the restarts too.
    let summary = std::fs::read_to_string(out.join("summary.txt")).unwrap();
    assert!(summary.contains("air time per update"), "{summary}");
    let events = restarts(&out);
    assert_eq!(events.len(), 3, "kill seed {seed:#x}: {events:?}");
    // The launcher noticed each exit (the signal it died of) and restarted after an epoch
    // finished before the kill.
    for ((e, victim), after) in events.iter().zip(victims).zip(&kill_after) {
        assert!(e.contains(victim) && e.contains("SIGKILL"), "{e}");
        let epoch = restarted_after(e).unwrap_or_else(|| panic!("no epoch in `{e}`"));
        assert!(
            epoch + 1 >= *after as u64,
            "{e}: killed after {after} epochs"
        );
    }
    let metrics = read(&out.join("metrics.csv"));
    assert_eq!(
        metrics, reference,
        "kill seed {seed:#x}: the metrics differ from the uninterrupted run's"
    );
    assert_eq!(last(&metrics, "skipped_updates"), "0");
    let summary = read(&out.join("summary.txt"));
    assert!(
        summary.contains("clusters restarted after a process died: 3"),
        "{summary}"
    );
    // The terminal gets the summary itself, score first, then the run folder's line.
    assert!(summary.starts_with("score: "), "{summary}");
    assert!(stdout(&output).starts_with(&summary), "{}", stdout(&output));
    let left = leftovers(&out);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

#[test]
fn a_killed_launcher_is_resumed_to_identical_metrics() {
    let reference = reference();
    let dir = TempDir::new("faults-launcher");
    let out = dir.path().join("run");
    let mut child = start(dir.path(), &out, &[]);
    let after = 8 + Moments(0x1A_0C4E).below(10) as usize;
    wait_until(
        "epochs before killing the launcher",
        Duration::from_secs(120),
        || rows(&out) >= after,
    );
    let old_run = read(&out.join("run_id")).trim().to_string();
    child.kill().expect("SIGKILL the launcher");
    let _ = child.wait();
    // Its roles stop on their parent-death signal; the resume checks they are gone.
    let resumed = resume(&out);
    ok(&resumed);
    assert_eq!(
        read(&out.join("metrics.csv")),
        reference,
        "the resumed run's metrics differ from the uninterrupted run's"
    );
    let events = read(&out.join("events.log"));
    assert!(events.contains("resumed after epoch"), "{events}");
    // Nothing of the killed launcher's cluster is left in shared memory.
    let prefix = format!("armarl_{old_run}_");
    let stale: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(stale.is_empty(), "{stale:?}");
    assert!(leftovers(&out).is_empty());
    // Resuming a finished run runs nothing more.
    let again = resume(&out);
    ok(&again);
    assert_eq!(read(&out.join("metrics.csv")), reference);
}

#[test]
fn a_reference_policy_run_whose_launcher_is_killed_resumes_from_its_last_epoch() {
    // A reference policy has no BS learner, so its epochs have no BS checkpoint; the
    // resume must find them complete all the same.
    const REF_EPOCHS: usize = 6;
    let dir = TempDir::new("faults-reference-resume");
    let file = dir.write(
        "straight.toml",
        &SmallConfig {
            epochs: REF_EPOCHS,
            train: 20,
            eval: 5,
            ..SmallConfig::default()
        }
        .toml(),
    );
    let run = |out: &Path| {
        Command::new(armarl_bin())
            .args(["train", "--quiet", "--algo", "straight", "--config"])
            .arg(&file)
            .arg("--out")
            .arg(out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("armarl starts")
    };
    let whole = dir.path().join("whole");
    ok(&wait_with_deadline(run(&whole), Duration::from_secs(300)));
    let out = dir.path().join("killed");
    let mut child = run(&out);
    wait_until(
        "an epoch of the straight policy",
        Duration::from_secs(120),
        || rows(&out) >= 1,
    );
    child.kill().expect("SIGKILL the launcher");
    let _ = child.wait();
    let kept = rows(&out);
    assert!(kept < REF_EPOCHS, "the run had ended before the kill");
    let resumed = resume(&out);
    ok(&resumed);
    assert_eq!(
        read(&out.join("metrics.csv")),
        read(&whole.join("metrics.csv"))
    );
    assert!(read(&out.join("events.log")).contains("resumed after epoch"));
}

#[test]
fn swapping_agent_2_to_mlp_continues_the_run_and_a_misfit_changes_nothing() {
    let reference = reference();
    let dir = TempDir::new("faults-swap");
    let out = dir.path().join("run");
    let eight = dir.path().join("eight-ports.toml");
    std::fs::write(&eight, config(8)).unwrap();
    let child = start(dir.path(), &out, &[]);
    wait_until("two epochs", Duration::from_secs(120), || rows(&out) >= 2);
    let swap = |extra: &[&str]| {
        Command::new(armarl_bin())
            .arg("swap")
            .arg(&out)
            .args(["--agent", "2", "--timeout", "120"])
            .args(extra)
            .output()
            .expect("armarl swap starts")
    };
    let refused = |extra: &[&str], why: &str| {
        let out = swap(extra);
        assert!(!out.status.success());
        let text = stdout(&out);
        assert!(
            text.contains(why) && text.contains("goes on"),
            "{text}\n{}",
            stderr(&out)
        );
    };
    // 8 ports: 24 actions where the run's agent 2 has 12. Refused; agent 2 goes on.
    refused(
        &["--kind", "gru", "--config", eight.to_str().unwrap()],
        "action count 24 where the BS expects 12",
    );
    // Tensors at bf16 where the run's travel at f32: refused by precision; agent 2 goes on.
    let bf16 = dir.path().join("bf16.toml");
    let text = format!("{}\n[wire]\nprecision = \"bf16\"\n", config(4));
    std::fs::write(&bf16, text).unwrap();
    refused(
        &["--kind", "gru", "--config", bf16.to_str().unwrap()],
        "wire precision bf16 where the BS expects f32",
    );
    // An oracle plays the world's plan, and only a world whose algo is an oracle plans:
    // refused by kind, and agent 2 goes on.
    refused(
        &["--kind", "oracle"],
        "agent kind oracle where the BS expects gru",
    );
    // Agent 0's checkpoint does not fit agent 2 (another observation): the new process
    // fails on it, naming the file, and agent 2 goes on.
    let ck0 = std::fs::read_dir(out.join("checkpoints"))
        .unwrap()
        .flatten()
        .map(|e| e.path().join("agent-0.safetensors"))
        .find_map(|p| {
            // Copied: the run keeps only its last two epochs' checkpoints.
            let copy = dir.path().join("agent-0.safetensors");
            std::fs::copy(&p, &copy).ok().map(|_| copy)
        })
        .expect("an epoch checkpoint of agent 0");
    let failed = swap(&["--checkpoint", ck0.to_str().unwrap()]);
    assert!(!failed.status.success());
    let text = stdout(&failed);
    assert!(
        text.contains("agent-0.safetensors") && text.contains("agent.fc1.weight"),
        "{text}\n{}",
        stderr(&failed)
    );
    // An MLP in its place: it takes over at the next boundary.
    let swapped = swap(&["--kind", "mlp"]);
    ok(&swapped);
    let text = stdout(&swapped);
    let from: usize = text
        .split("from epoch ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no epoch in `{text}`"));
    assert!(text.contains("agent 2 is now a mlp agent"), "{text}");
    let output = wait_with_deadline(child, Duration::from_secs(300));
    ok(&output);
    let metrics = read(&out.join("metrics.csv"));
    let got: Vec<&str> = metrics.lines().collect();
    let want: Vec<&str> = reference.lines().collect();
    assert_eq!(got.len(), EPOCHS + 1, "every epoch has its row:\n{metrics}");
    // Up to the swap the run is the reference: the refusal and the failure changed nothing.
    assert_eq!(got[..=from], want[..=from], "before epoch {from}");
    assert_ne!(
        got[from + 1..],
        want[from + 1..],
        "agent 2 is another network"
    );
    for row in &got[1..] {
        let error: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        assert!(error.is_finite() && error > 0.0, "{row}");
    }
    // The last checkpoint of agent 2 is an MLP's.
    let last = out
        .join("checkpoints")
        .join(format!("epoch-{:04}", EPOCHS - 1))
        .join("agent-2.safetensors");
    let bytes = std::fs::read(&last).unwrap();
    let header = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    assert!(header.contains(r#""kind":"mlp""#), "{header}");
    assert!(leftovers(&out).is_empty());
}

#[test]
fn a_nan_in_an_agents_tensors_skips_that_update_everywhere_and_is_counted() {
    let reference = reference();
    let dir = TempDir::new("faults-nan");
    let out = dir.path().join("run");
    let child = start(dir.path(), &out, &["--poison", "2:30"]);
    ok(&wait_with_deadline(child, Duration::from_secs(300)));
    let metrics = read(&out.join("metrics.csv"));
    assert_eq!(last(&metrics, "skipped_updates"), "1");
    let applied: u64 = last(&metrics, "updates").parse().unwrap();
    let want: u64 = last(reference, "updates").parse().unwrap();
    assert_eq!(applied + 1, want, "one round skipped, none lost");
    for k in 0..5 {
        let log = read(&out.join("logs").join(format!("agent-{k}.log")));
        assert!(
            log.contains("the BS skipped this update") && log.contains("update=30"),
            "agent {k}:\n{log}"
        );
    }
    let bs = read(&out.join("logs").join("bs.log"));
    assert!(bs.contains("tensors/2: a value is not finite"), "{bs}");
    // Before update 30 the run is the reference.
    assert_eq!(metrics.lines().nth(1), reference.lines().nth(1));

    // A corrupt latest checkpoint is refused naming the file and why; the run goes on
    // from the epoch before, and its last epoch run again gives the same row.
    let finished = metrics.clone();
    let bs_ck = out
        .join("checkpoints")
        .join(format!("epoch-{:04}", EPOCHS - 1))
        .join("bs.safetensors");
    std::fs::write(&bs_ck, b"not a checkpoint").unwrap();
    let resumed = resume(&out);
    ok(&resumed);
    let events = read(&out.join("events.log"));
    assert!(
        events.contains(&format!(
            "the checkpoints of epoch {} are damaged (checkpoint {}: not a safetensors file",
            EPOCHS - 1,
            bs_ck.display()
        )) && events.contains(&format!("resumed after epoch {}", EPOCHS - 2)),
        "{events}"
    );
    assert_eq!(read(&out.join("metrics.csv")), finished);
}

fn signal(pid: i32, sig: &str) {
    let status = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill {sig} {pid}");
}

/// The epoch named by a restart line of `events.log` ("after epoch N's checkpoints"),
/// None for a restart from the start.
pub(crate) fn restarted_after(line: &str) -> Option<u64> {
    line.split("after epoch ")
        .nth(1)?
        .split('\'')
        .next()?
        .parse()
        .ok()
}

#[test]
fn a_hung_agent_is_noticed_by_a_peers_timeout_and_the_run_still_ends_identically() {
    let reference = reference();
    let dir = TempDir::new("faults-hung");
    let out = dir.path().join("run");
    // Only the waiting differs from the reference's config; the metrics do not depend on it.
    std::fs::write(dir.path().join("faults.toml"), config_with(4, 2.0)).unwrap();
    let child = start(dir.path(), &out, &[]);
    wait_until("five epochs", Duration::from_secs(120), || rows(&out) >= 5);
    let pid = running_pid(&out, "agent-1");
    signal(pid, "-STOP");
    // A stopped agent acknowledges no checkpoint: at most the epoch being saved finishes.
    let finished = rows(&out) as u64;
    wait_until("the restart", Duration::from_secs(60), || {
        !restarts(&out).is_empty()
    });
    let output = wait_with_deadline(child, Duration::from_secs(300));
    ok(&output);
    let events = restarts(&out);
    assert_eq!(events.len(), 1, "{events:?}");
    // Noticed by a peer that waited its 2 s peer timeout for the stopped agent (not by the
    // launcher: the process did not exit), and the cluster restarted after the last
    // finished epoch.
    let line = &events[0];
    // Any peer may be the first to give up (the BS, the world, or an agent waiting on them).
    let noticer = line
        .split("restart 1: ")
        .nth(1)
        .and_then(|t| t.split(" exited with").next())
        .unwrap_or_else(|| panic!("no exited role in `{line}`"));
    assert_ne!(
        noticer, "agent-1",
        "the stopped agent itself did not exit: {line}"
    );
    let log = read(&out.join("logs").join(format!("{noticer}.log")));
    assert!(
        log.lines()
            .any(|l| l.contains("waited 2.") && l.contains("and nothing came")),
        "{noticer} did not time out waiting:\n{log}"
    );
    let after = restarted_after(line).unwrap_or_else(|| panic!("no epoch in `{line}`"));
    assert!(
        after + 1 == finished || after == finished,
        "restarted after epoch {after}, with {finished} epochs finished when agent 1 stopped: {line}"
    );
    assert_eq!(read(&out.join("metrics.csv")), reference);
}

/// Starts one role process by hand (no launcher), its output into `<dir>/<name>.log`.
fn role(dir: &Path, run: &str, name: &str, args: &[&str]) -> Child {
    let log = std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
    Command::new(armarl_bin())
        .args(args)
        .args(["--run-id", run, "--config"])
        .arg(dir.join("faults.toml"))
        .arg("--out")
        .arg(dir)
        .stdin(Stdio::null())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .expect("a role starts")
}

fn shm_files(run: &str) -> Vec<std::path::PathBuf> {
    armarl_tests::shared_memory_files(run)
}

/// A cluster started role by role, without a launcher, under run id `tag | pid`: the BS,
/// the world and five GRU agents, by name.
fn start_by_hand(dir: &Path, tag: u64) -> (String, Vec<(String, Child)>) {
    std::fs::write(dir.join("faults.toml"), config(4)).unwrap();
    let run = format!("{:016x}", tag | u64::from(std::process::id()));
    let mut roles = vec![
        ("bs".to_string(), role(dir, &run, "bs", &["bs"])),
        ("world".to_string(), role(dir, &run, "world", &["world"])),
    ];
    for k in 0..5 {
        let name = format!("agent-{k}");
        let k = k.to_string();
        let child = role(dir, &run, &name, &["agent", "--index", &k, "--kind", "gru"]);
        roles.push((name, child));
    }
    (run, roles)
}

/// Takes the role called `name` out of `roles`.
fn take(roles: &mut Vec<(String, Child)>, name: &str) -> Child {
    let i = roles
        .iter()
        .position(|(n, _)| n == name)
        .expect("a role of that name");
    roles.remove(i).1
}

/// Waits for `child` to exit; a hang guard (failing with `what`), not a measure of speed.
fn exit_of(child: &mut Child, what: &str) -> ExitStatus {
    let since = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(since.elapsed() < Duration::from_secs(120), "{what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The roles started by hand, without a launcher: the BS notices a SIGKILLed agent by the
/// node census of its waits (it names the dead peer), not by waiting out its peer timeout.
#[test]
fn the_bs_notices_a_killed_peer_by_the_node_census_without_a_launcher() {
    let dir = TempDir::new("faults-bs-liveness");
    let (run, mut others) = start_by_hand(dir.path(), 0xB5_0000_0000_0000);
    let mut bs = take(&mut others, "bs");
    wait_until("an epoch", Duration::from_secs(120), || {
        rows(dir.path()) >= 1
    });
    let mut victim = take(&mut others, "agent-2");
    signal(victim.id() as i32, "-KILL");
    let status = exit_of(&mut bs, "the BS did not notice the dead agent");
    assert!(!status.success());
    let log = read(&dir.path().join("bs.log"));
    assert!(
        log.contains("peers died without closing their connection: agent-2"),
        "{log}"
    );
    assert!(
        !log.contains("and nothing came"),
        "the BS waited out its peer timeout instead:\n{log}"
    );
    for (_, mut c) in others {
        let _ = c.kill();
        let _ = c.wait();
    }
    let _ = victim.wait();
    // What the killed processes left is a dead run's: the next run's launcher removes it.
    assert!(
        !shm_files(&run).is_empty(),
        "the killed run left nothing to clean"
    );
    sweep_with_a_short_run(dir.path());
    assert!(shm_files(&run).is_empty(), "{:?}", shm_files(&run));
}

/// Runs one short `armarl train`, which removes every dead run's shared memory as it starts.
fn sweep_with_a_short_run(dir: &Path) {
    let out = dir.join("next");
    let tiny = dir.join("tiny.toml");
    std::fs::write(&tiny, config(4).replace("count = 40", "count = 1")).unwrap();
    let next = Command::new(armarl_bin())
        .args(["train", "--quiet", "--config"])
        .arg(&tiny)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    ok(&next);
}

/// The roles started by hand, without a launcher: a SIGKILLed BS is noticed by the world
/// and every agent by the node census of their waits, not by their peer timeout, and each
/// says which peer died.
#[test]
fn the_world_and_the_agents_notice_a_killed_bs_by_the_node_census_without_a_launcher() {
    let dir = TempDir::new("faults-bs-killed");
    let (run, mut others) = start_by_hand(dir.path(), 0xB6_0000_0000_0000);
    let mut bs = take(&mut others, "bs");
    wait_until("an epoch", Duration::from_secs(120), || {
        rows(dir.path()) >= 1
    });
    signal(bs.id() as i32, "-KILL");
    let _ = bs.wait();
    for (name, child) in &mut others {
        let status = exit_of(child, &format!("{name} did not notice the dead BS"));
        assert!(!status.success(), "{name} exited 0 after the BS was killed");
        let log = read(&dir.path().join(format!("{name}.log")));
        assert!(
            log.contains("peers died without closing their connection: bs (pid")
                && !log.contains("and nothing came"),
            "{name}: {log}"
        );
    }
    sweep_with_a_short_run(dir.path());
    assert!(shm_files(&run).is_empty(), "{:?}", shm_files(&run));
}

#[test]
fn a_process_whose_policy_is_never_fails_the_run_saying_so() {
    let dir = TempDir::new("faults-never");
    let out = dir.path().join("run");
    let text = config(4).replace(
        "[cluster.restart.agents]\npolicy = \"on-failure\"",
        "[cluster.restart.agents]\npolicy = \"never\"",
    );
    assert!(text.contains("policy = \"never\""));
    std::fs::write(dir.path().join("faults.toml"), text).unwrap();
    let child = start(dir.path(), &out, &[]);
    wait_until("two epochs", Duration::from_secs(120), || rows(&out) >= 2);
    sigkill(running_pid(&out, "agent-4"));
    let output = wait_with_deadline(child, Duration::from_secs(120));
    assert!(!output.status.success());
    let err = stderr(&output);
    assert!(
        err.contains("agent-4 exited with signal: 9") && err.contains("restart policy is never"),
        "{err}"
    );
    assert!(restarts(&out).is_empty());
    // The finished epochs are kept: the run can be resumed.
    assert!(rows(&out) >= 2);
    assert!(leftovers(&out).is_empty());
}

/// The acting split through the cluster: each agent sends its values once per training
/// episode (the sizes the protocol defines, in `comm.csv` and the report) and no tensors at
/// update time; processes and threads give the same metrics; and the BS killed mid-run
/// restarts from a checkpoint that holds the values with its replay, to identical metrics.
#[test]
fn the_acting_split_sends_each_episodes_values_once_and_survives_a_killed_bs_identically() {
    use armarl_protocol::wire::agent_to_bs::ActingTensors;
    use armarl_protocol::wire::validate::UpdateShape;
    let (epochs, train) = (12, 6);
    let toml = SmallConfig {
        epochs,
        train,
        restart_backoff_s: Some(0.1),
        ..SmallConfig::default()
    }
    .toml()
    .replace(
        "[learning]\n",
        "[learning]\nsplit = \"acting\"\nupdate_every = 2\n",
    );
    assert!(toml.contains("split = \"acting\""), "{toml}");
    let dir = TempDir::new("faults-acting");
    let file = dir.write("acting.toml", &toml);
    let run = |name: &str, extra: &[&str]| -> (Child, std::path::PathBuf) {
        let out = dir.path().join(name);
        let child = Command::new(armarl_bin())
            .args(["train", "--quiet", "--config"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("armarl starts");
        (child, out)
    };
    let (child, reference) = run("reference", &[]);
    ok(&wait_with_deadline(child, Duration::from_secs(300)));
    let metrics = read(&reference.join("metrics.csv"));
    let (child, threads) = run("threads", &["--in-process"]);
    ok(&wait_with_deadline(child, Duration::from_secs(300)));
    assert_eq!(
        read(&threads.join("metrics.csv")),
        metrics,
        "processes vs threads"
    );

    // comm.csv: one message per training episode from each agent, of the one-episode shape.
    let c = armarl_protocol::RunConfig::from_toml_str(&toml).unwrap();
    let one = UpdateShape::episode(&c).tensors_bytes() as u64;
    let header = std::mem::size_of::<ActingTensors>() as u64;
    let comm = read(&reference.join("comm.csv"));
    let episodes = (epochs * train) as u64;
    for k in 0..5 {
        assert_eq!(
            crate::train::comm_counts(&comm, &format!("acting/{k}")),
            vec![
                episodes,
                episodes * header,
                episodes * one,
                episodes * (header + one)
            ]
        );
        assert!(
            !comm.contains(&format!("tensors/{k},")),
            "no tensors at update time: {comm}"
        );
    }
    // The report: two episodes' values per update (an update every 2nd episode).
    let out = Command::new(armarl_bin())
        .args(["comm-report", "--json"])
        .arg(&reference)
        .output()
        .unwrap();
    ok(&out);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let acting = r["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["service"] == "acting")
        .unwrap_or_else(|| panic!("no acting service in {r}"));
    assert_eq!(acting["header_bytes"].as_f64(), Some(2.0 * header as f64));
    assert_eq!(acting["payload_bytes"].as_f64(), Some(2.0 * one as f64));
    assert_eq!(acting["link"], true);

    // The BS killed after a few epochs: restarted from the last checkpoint, same numbers.
    let (child, killed) = run("killed", &[]);
    wait_until(
        "3 epochs before killing the BS",
        Duration::from_secs(120),
        || rows(&killed) >= 3,
    );
    sigkill(running_pid(&killed, "bs"));
    let output = wait_with_deadline(child, Duration::from_secs(300));
    ok(&output);
    assert_eq!(restarts(&killed).len(), 1, "{:?}", restarts(&killed));
    assert_eq!(read(&killed.join("metrics.csv")), metrics);
    assert!(leftovers(&killed).is_empty());
}
