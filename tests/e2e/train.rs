//! `armarl train`: the real binaries as a cluster — clean exits, no shared memory left,
//! bit-identical metrics across modes and repetitions, refusals that name both values,
//! communication counts that match the protocol, and clusters that share a machine.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use armarl_protocol::wire::agent_to_bs::{Tensors, tensors_len};
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::bs_to_agent::{Gradients, UpdateRequest, gradients_len};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::world_to_bs::{Report, SlotReports};
use armarl_tests::{SmallConfig, TempDir, armarl_bin};

/// Epochs, training and evaluation episodes, batch of the tiny config.
const EPOCHS: usize = 2;
const TRAIN: usize = 6;
const EVAL: usize = 3;
const BATCH: usize = 4;
const SLOTS: usize = 10;
const HIDDEN: usize = 16;
const PORTS: usize = 4;

pub(crate) fn tiny(ports: usize) -> String {
    SmallConfig {
        ports,
        slots: SLOTS,
        hidden: HIDDEN,
        batch: BATCH,
        epochs: EPOCHS,
        train: TRAIN,
        eval: EVAL,
        ..SmallConfig::default()
    }
    .toml()
}

/// Runs `armarl train` to its end, with a hard deadline.
pub(crate) fn train(dir: &TempDir, name: &str, extra: &[&str]) -> (Output, PathBuf) {
    train_with(dir, name, &tiny(PORTS), extra)
}

/// [`train`] with the config `toml`.
pub(crate) fn train_with(
    dir: &TempDir,
    name: &str,
    toml: &str,
    extra: &[&str],
) -> (Output, PathBuf) {
    let config = dir.write(&format!("{name}.toml"), toml);
    let out = dir.path().join(name);
    let child = spawn_train(&config, &out, extra);
    (wait_with_deadline(child, Duration::from_secs(180)), out)
}

/// `armarl train --quiet --config CONFIG --out OUT EXTRA…`, started with its output piped.
pub(crate) fn spawn_train(config: &Path, out: &Path, extra: &[&str]) -> Child {
    Command::new(armarl_bin())
        .args(["train", "--quiet", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl starts")
}

pub(crate) fn wait_with_deadline(mut child: Child, deadline: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().expect("the child can be polled").is_some() {
            return child.wait_with_output().expect("output is readable");
        }
        if start.elapsed() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output is readable");
            panic!(
                "still running after {deadline:?}:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

pub(crate) fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "armarl failed:\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The fields after the first of the CSV line whose first field is `first`.
fn csv_row<'a>(csv: &'a str, first: &str) -> Vec<&'a str> {
    csv.lines()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|f| f[0] == first)
        .unwrap_or_else(|| panic!("no row {first} in\n{csv}"))
        .split_off(1)
}

/// Every value of `metrics.csv` is finite, but the MSE of a class of slots (4+, 3, 2 or
/// fewer reports) that no slot fell in, which is NaN: an empty class has no mean; and the
/// IMM's turn-model probability, NaN for another estimator.
fn assert_finite_metrics(metrics: &str) {
    let mut lines = metrics.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let classes = [
        ("mse_4plus_m2", "share_4plus"),
        ("mse_3_m2", "share_3"),
        ("mse_2minus_m2", "share_2minus"),
    ];
    for line in lines {
        let v: Vec<&str> = line.split(',').collect();
        for (i, value) in v.iter().enumerate() {
            let x: f64 = value
                .parse()
                .unwrap_or_else(|_| panic!("{value} in\n{metrics}"));
            if x.is_finite() {
                continue;
            }
            let empty = classes
                .iter()
                .any(|(mse, share)| i == column(mse) && x.is_nan() && v[column(share)] == "0");
            // The IMM's turn-model probability: none for the run's tracker.
            let no_turn_model = i == column("turn_probability") && x.is_nan();
            assert!(
                empty || no_turn_model,
                "{} = {value} in\n{metrics}",
                header[i]
            );
        }
    }
}

/// A service's messages and header, payload and total bytes in `comm.csv`.
pub(crate) fn comm_counts(comm: &str, service: &str) -> Vec<u64> {
    csv_row(comm, service)[2..6]
        .iter()
        .map(|v| v.parse().unwrap())
        .collect()
}

pub(crate) fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Files of the run's prefix in the places iceoryx2 writes to.
pub(crate) fn leftovers(run_dir: &Path) -> Vec<PathBuf> {
    let run_id = read(&run_dir.join("run_id")).trim().to_string();
    armarl_tests::shared_memory_files(&run_id)
}

#[test]
fn two_epochs_of_real_processes_exit_cleanly_and_leave_no_shared_memory() {
    let dir = TempDir::new("train-clean");
    let (out, run) = train(&dir, "run", &[]);
    ok(&out);
    let metrics = read(&run.join("metrics.csv"));
    let rows: Vec<&str> = metrics.lines().skip(1).collect();
    assert_eq!(rows.len(), EPOCHS, "{metrics}");
    assert!(rows[0].starts_with("0,6,"), "{metrics}");
    assert!(rows[1].starts_with("1,12,"), "{metrics}");
    for role in ["bs", "world", "agent-0", "agent-4"] {
        let log = read(&run.join("logs").join(format!("{role}.log")));
        assert!(!log.contains("ERROR"), "{role}: {log}");
    }
    for f in [
        "comm.csv",
        "timing.csv",
        "config.toml",
        "error_per_epoch.svg",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let png = std::fs::read(run.join("error_per_epoch.png")).expect("the PNG exists");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let ck = run.join("checkpoints").join("epoch-0001");
    for f in [
        "bs.safetensors",
        "agent-0.safetensors",
        "agent-4.safetensors",
    ] {
        assert!(ck.join(f).is_file(), "{f} missing in {}", ck.display());
    }
    // One summary: the terminal prints summary.txt, score first, then the run folder.
    let summary = read(&run.join("summary.txt"));
    assert!(summary.starts_with("score: "), "{summary}");
    let printed = String::from_utf8_lossy(&out.stdout);
    let rest = printed
        .strip_prefix(summary.as_str())
        .unwrap_or_else(|| panic!("the terminal did not get summary.txt:\n{printed}"));
    assert!(
        rest.starts_with(&format!("the run's files are in {}: ", run.display()))
            && rest.lines().count() == 1,
        "{rest}"
    );
    let left = leftovers(&run);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

#[test]
fn one_seed_gives_identical_metrics_in_processes_threads_and_twice() {
    let dir = TempDir::new("train-same");
    let (a, run_a) = train(&dir, "a", &[]);
    ok(&a);
    let (b, run_b) = train(&dir, "b", &[]);
    ok(&b);
    let (c, run_c) = train(&dir, "c", &["--in-process"]);
    ok(&c);
    let ma = read(&run_a.join("metrics.csv"));
    assert_eq!(ma, read(&run_b.join("metrics.csv")), "processes twice");
    assert_eq!(ma, read(&run_c.join("metrics.csv")), "processes vs threads");
    assert!(leftovers(&run_c).is_empty());
    // and a different seed does differ (the comparison can fail)
    let (d, run_d) = train(&dir, "d", &["--seed", "7"]);
    ok(&d);
    assert_ne!(ma, read(&run_d.join("metrics.csv")));
}

#[test]
fn observing_the_estimate_gives_identical_metrics_in_processes_and_threads() {
    let dir = TempDir::new("train-estimate");
    let toml = tiny(PORTS).replace("[learning]\n", "[learning]\nobserve_estimate = true\n");
    assert_ne!(toml, tiny(PORTS));
    let (a, run_a) = train_with(&dir, "a", &toml, &[]);
    ok(&a);
    let (b, run_b) = train_with(&dir, "b", &toml, &["--in-process"]);
    ok(&b);
    let ma = read(&run_a.join("metrics.csv"));
    assert_eq!(ma, read(&run_b.join("metrics.csv")), "processes vs threads");
    assert!(leftovers(&run_b).is_empty());
    // every agent's observation is 3 values longer than without the option
    let on = armarl_protocol::RunConfig::from_toml_str(&toml).unwrap();
    assert!(on.learning.observe_estimate);
    let off_toml = tiny(PORTS).replace("[learning]\n", "[learning]\nobserve_estimate = false\n");
    let off = armarl_protocol::RunConfig::from_toml_str(&off_toml).unwrap();
    assert!(!off.learning.observe_estimate);
    let (on, off) = (
        armarl_sim_world::observe::ObservationLayout::new(&on),
        armarl_sim_world::observe::ObservationLayout::new(&off),
    );
    let episodes = EPOCHS * (TRAIN + EVAL) + EVAL;
    let slots = (episodes * SLOTS) as u64;
    let size = std::mem::size_of::<Observation>() as u64;
    let comm = read(&run_a.join("comm.csv"));
    let row = |service: &str| comm_counts(&comm, service);
    for k in 0..5 {
        assert_eq!(on.len(k), off.len(k) + 3);
        let len = on.len(k) as u64;
        assert_eq!(
            row(&format!("obs/{k}")),
            vec![
                slots,
                slots * size,
                slots * len * 4,
                slots * (size + len * 4)
            ],
            "obs/{k}"
        );
    }
    // the BS broadcast its estimate before every slot of every episode: its starting guess
    // and after each slot but the last
    assert_eq!(row("estimate")[0], slots, "{comm}");
}

#[test]
fn the_reference_policies_through_the_cluster_equal_the_same_policies_in_memory() {
    // `references.csv` holds the run (played by the cluster: agent processes, the world's
    // planner for the oracles, the BS's estimates for the heuristic) and every reference
    // played in memory on the same final episodes: a reference run's two rows must agree.
    let dir = TempDir::new("train-references");
    for algo in [
        "straight",
        "heuristic",
        "heuristic_level",
        "oracle",
        "oracle_independent",
    ] {
        let (output, out) = train(&dir, algo, &["--algo", algo, "--epochs", "1"]);
        assert!(
            output.status.success(),
            "{algo}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let csv = read(&out.join("references.csv"));
        let row = |name: &str| csv_row(&csv, name);
        assert_eq!(
            row(&format!("{algo} (this run)")),
            row(algo),
            "{algo}: the cluster and the in-memory play differ:\n{csv}"
        );
        let score = csv
            .lines()
            .next()
            .and_then(|h| h.split(',').position(|c| c == "score"))
            .expect("a score column")
            - 1; // a row comes without its policy's name

        if algo == "straight" {
            assert_eq!(row(algo).get(score).copied(), Some("0"));
        }
        if algo == "oracle" {
            assert_eq!(row(algo).get(score).copied(), Some("1"));
        }
    }
}

#[test]
fn two_clusters_at_once_with_different_seeds_do_not_interfere() {
    let dir = TempDir::new("train-two");
    let config = dir.write("tiny.toml", &tiny(PORTS));
    let start = |name: &str, seed: &str| {
        Command::new(armarl_bin())
            .args(["train", "--quiet", "--seed", seed, "--config"])
            .arg(&config)
            .arg("--out")
            .arg(dir.path().join(name))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("armarl starts")
    };
    let x = start("x", "1");
    let y = start("y", "2");
    ok(&wait_with_deadline(x, Duration::from_secs(240)));
    ok(&wait_with_deadline(y, Duration::from_secs(240)));
    let (solo1, s1) = train(&dir, "solo1", &["--seed", "1"]);
    ok(&solo1);
    let (solo2, s2) = train(&dir, "solo2", &["--seed", "2"]);
    ok(&solo2);
    let m = |d: &Path| read(&d.join("metrics.csv"));
    assert_eq!(m(&dir.path().join("x")), m(&s1));
    assert_eq!(m(&dir.path().join("y")), m(&s2));
}

#[test]
fn comm_counts_and_the_comm_report_equal_the_sizes_the_protocol_defines() {
    let dir = TempDir::new("train-comm");
    let (out, run) = train(&dir, "run", &[]);
    ok(&out);
    let comm = read(&run.join("comm.csv"));
    let row = |service: &str| comm_counts(&comm, service);
    // SmallConfig's final evaluation plays as many episodes as each epoch's.
    let episodes = EPOCHS * (TRAIN + EVAL) + EVAL;
    let slots = (episodes * SLOTS) as u64;
    // one update per training episode once the replay holds a batch
    let updates = (EPOCHS * TRAIN - BATCH + 1) as u64;
    let size = std::mem::size_of::<Observation>() as u64;
    // the active UAV's observation; a passive one adds the port gains
    let c = armarl_protocol::RunConfig::from_toml_str(&tiny(PORTS)).unwrap();
    let layout = armarl_sim_world::observe::ObservationLayout::new(&c);
    for k in 0..5 {
        let obs = row(&format!("obs/{k}"));
        let len = layout.len(k) as u64;
        assert_eq!(
            obs,
            vec![
                slots,
                slots * size,
                slots * len * 4,
                slots * (size + len * 4)
            ]
        );
        let a = std::mem::size_of::<Action>() as u64;
        assert_eq!(
            row(&format!("action/{k}")),
            vec![slots, slots * a, 0, slots * a]
        );
        let th = std::mem::size_of::<Tensors>() as u64;
        let tp = (tensors_len(BATCH, SLOTS, HIDDEN) * 4) as u64;
        assert_eq!(
            row(&format!("tensors/{k}")),
            vec![updates, updates * th, updates * tp, updates * (th + tp)]
        );
        let gh = std::mem::size_of::<Gradients>() as u64;
        let gp = (gradients_len(BATCH, SLOTS, HIDDEN) * 4) as u64;
        assert_eq!(
            row(&format!("grads/{k}")),
            vec![updates, updates * gh, updates * gp, updates * (gh + gp)]
        );
    }
    let uh = std::mem::size_of::<UpdateRequest>() as u64;
    assert_eq!(
        row("update"),
        vec![
            updates,
            updates * uh,
            updates * BATCH as u64 * 8,
            updates * (uh + BATCH as u64 * 8)
        ]
    );
    // one begin message per episode, one per slot; payload: the delivered reports
    let reports = row("reports");
    let rh = std::mem::size_of::<SlotReports>() as u64;
    let messages = slots + episodes as u64;
    assert_eq!(reports[0], messages);
    assert_eq!(reports[1], messages * rh);
    let report = std::mem::size_of::<Report>() as u64;
    assert_eq!(report, 48);
    assert_eq!(reports[2] % report, 0);
    assert!(reports[2] <= slots * 4 * report);
    comm_report_per_update(&run, &c, episodes as u64, updates);
}

#[test]
fn the_split_at_bf16_and_int8_sends_the_bytes_of_its_precision_and_learns_on() {
    use armarl_protocol::codes::Precision;
    let dir = TempDir::new("train-precision");
    let (out, f32_run) = train(&dir, "f32", &[]);
    ok(&out);
    let updates = (EPOCHS * TRAIN - BATCH + 1) as u64;
    let metrics = |run: &Path| read(&run.join("metrics.csv"));
    for (p, name) in [(Precision::Bf16, "bf16"), (Precision::Int8, "int8")] {
        let toml = format!("{}\n[wire]\nprecision = \"{name}\"\n", tiny(PORTS));
        let (out, run) = train_with(&dir, name, &toml, &[]);
        ok(&out);
        let comm = read(&run.join("comm.csv"));
        let c = armarl_protocol::RunConfig::from_toml_str(&toml).unwrap();
        let shape = armarl_protocol::wire::validate::UpdateShape::new(&c, 0, BATCH);
        assert_eq!(shape.precision, p);
        for k in 0..5 {
            let t = comm_counts(&comm, &format!("tensors/{k}"));
            assert_eq!(t[2], updates * shape.tensors_bytes() as u64, "{name}");
            let g = comm_counts(&comm, &format!("grads/{k}"));
            assert_eq!(g[2], updates * shape.gradients_bytes() as u64, "{name}");
        }
        // Half the bytes of f32, or about a quarter.
        let f32_bytes = (4 * tensors_len(BATCH, SLOTS, HIDDEN)) as u64;
        let ratio = shape.tensors_bytes() as f64 / f32_bytes as f64;
        let expected = if p == Precision::Bf16 {
            0.5..0.5001
        } else {
            0.25..0.30
        };
        assert!(expected.contains(&ratio), "{name}: {ratio}");
        // The run learns on the rounded values: finite, and not the f32 run's numbers.
        let m = metrics(&run);
        assert_finite_metrics(&m);
        assert_ne!(m, metrics(&f32_run), "{name}");
        // The same episodes and updates.
        assert_eq!(csv_row(&m, "1")[..2], csv_row(&metrics(&f32_run), "1")[..2]);
    }
}

#[test]
fn an_update_after_every_second_episode_halves_the_rounds_and_a_round_carries_two_episodes() {
    let dir = TempDir::new("train-update-every");
    let toml = tiny(PORTS).replace("[learning]\n", "[learning]\nupdate_every = 2\n");
    assert!(toml.contains("update_every = 2"), "{toml}");
    let (out, run) = train_with(&dir, "run", &toml, &[]);
    ok(&out);
    // Training episodes 4, 6, …, 12 of the run (the replay holds a batch from the 4th).
    let updates = ((BATCH..=EPOCHS * TRAIN).filter(|i| i % 2 == 0).count()) as u64;
    let comm = read(&run.join("comm.csv"));
    assert_eq!(comm_counts(&comm, "update")[0], updates);
    assert_eq!(comm_counts(&comm, "tensors/1")[0], updates);
    let metrics = read(&run.join("metrics.csv"));
    assert_eq!(csv_row(&metrics, "1")[1], updates.to_string(), "{metrics}");
    // The report reads the folder and writes nothing into it unless asked: a kept run
    // (no figures) stays as it was.
    let figures = ["comm_per_update.png", "comm_per_update.svg"].map(|f| run.join(f));
    for f in &figures {
        std::fs::remove_file(f).unwrap();
    }
    let listing = |dir: &Path| -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    let before = listing(&run);
    let report = Command::new(armarl_bin())
        .args(["comm-report", "--json"])
        .arg(&run)
        .output()
        .unwrap();
    ok(&report);
    assert_eq!(
        listing(&run),
        before,
        "comm-report --json wrote into the run folder"
    );
    let r: serde_json::Value = serde_json::from_slice(&report.stdout).unwrap();
    let asked = Command::new(armarl_bin())
        .args(["comm-report", "--json", "--figure"])
        .arg(&run)
        .output()
        .unwrap();
    ok(&asked);
    assert_eq!(
        serde_json::from_slice::<serde_json::Value>(&asked.stdout).unwrap(),
        r
    );
    assert!(
        figures.iter().all(|f| f.exists()),
        "--figure drew no figure"
    );
    assert_eq!(r["episodes_per_update"], 2);
    // The air time of an update has the two episodes between updates.
    assert_eq!(
        r["update_interval_s"].as_f64(),
        r["episode_s"].as_f64().map(|s| 2.0 * s)
    );
    // Two episodes' actions per update: one per slot each.
    let action = r["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["service"] == "action")
        .unwrap();
    let a = std::mem::size_of::<Action>() as f64;
    assert_eq!(
        action["header_bytes"].as_f64(),
        Some(2.0 * SLOTS as f64 * a)
    );
}

/// `armarl comm-report --json` on the tiny run: per update, the protocol's sizes; the air
/// time is the band's bits over each rate; the figure and `summary.txt` have it.
fn comm_report_per_update(run: &Path, c: &armarl_protocol::RunConfig, episodes: u64, updates: u64) {
    let out = Command::new(armarl_bin())
        .args(["comm-report", "--json"])
        .arg(run)
        .output()
        .unwrap();
    ok(&out);
    let r: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("comm-report --json is JSON");
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));
    assert_eq!(num(&r["updates"]) as u64, updates);
    assert_eq!(num(&r["episodes"]) as u64, episodes);
    let service = |name: &str| -> (f64, f64) {
        let s = r["services"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["service"] == name)
            .unwrap_or_else(|| panic!("no {name} in {r}"));
        (num(&s["header_bytes"]), num(&s["payload_bytes"]))
    };
    let size = |n: usize| n as f64;
    // The update round's services, per update and agent.
    let tensors = (
        size(std::mem::size_of::<Tensors>()),
        size(tensors_len(BATCH, SLOTS, HIDDEN) * 4),
    );
    assert_eq!(service("tensors"), tensors);
    let grads = (
        size(std::mem::size_of::<Gradients>()),
        size(gradients_len(BATCH, SLOTS, HIDDEN) * 4),
    );
    assert_eq!(service("grads"), grads);
    let update = (size(std::mem::size_of::<UpdateRequest>()), size(BATCH * 8));
    assert_eq!(service("update"), update);
    // The acting services, per episode: one observation and one action per slot, the
    // observation the mean of the five agents' lengths.
    let layout = armarl_sim_world::observe::ObservationLayout::new(c);
    let obs_len = (0..5).map(|k| layout.len(k)).sum::<usize>() as f64 / 5.0;
    let (oh, op) = service("obs");
    assert_eq!(oh, size(SLOTS * std::mem::size_of::<Observation>()));
    assert!((op - SLOTS as f64 * obs_len * 4.0).abs() < 1e-9, "{op}");
    assert_eq!(
        service("action"),
        (size(SLOTS * std::mem::size_of::<Action>()), 0.0)
    );
    // A passive UAV's share of the reports' headers: (T + 1) per episode over 4 UAVs.
    let (rh, _) = service("reports");
    assert_eq!(
        rh,
        size((SLOTS + 1) * std::mem::size_of::<SlotReports>()) / 4.0
    );
    // Agent 0, the active UAV, sends no reports: up, its tensors and statuses only.
    let load = |k: usize, dir: &str| num(&r["per_agent"][k][dir]);
    let (sh, _) = service("status");
    assert!((load(0, "up_bytes") - (tensors.0 + tensors.1 + sh)).abs() < 1e-9);
    assert!(load(1, "up_bytes") > load(0, "up_bytes"));
    // The deadline rate is D/ζ; each model's air time is the band's bits over its rate.
    let band = num(&r["band_bytes"]);
    let rates = r["rates"].as_array().unwrap();
    assert_eq!(rates.len(), 3);
    let deadline = c.report.payload_bits / c.report.deadline_s;
    assert!((num(&rates[0]["rate_bps"]) - deadline).abs() < 1e-9);
    for m in rates {
        let rate = num(&m["rate_bps"]);
        assert!(rate > 0.0, "{m}");
        assert!(
            (num(&m["band_s"]) - band * 8.0 / rate).abs() < 1e-9 * band,
            "{m}"
        );
    }
    // Shannon's bound is above the practical link's and, at SINRs above the deadline's
    // threshold for most reports, above the deadline rate.
    assert!(num(&rates[1]["rate_bps"]) > num(&rates[2]["rate_bps"]));
    assert!(num(&rates[1]["rate_bps"]) > deadline);
    assert_eq!(num(&r["episode_s"]), SLOTS as f64 * c.motion.slot_s);
    for ext in ["png", "svg"] {
        assert!(run.join(format!("comm_per_update.{ext}")).exists());
    }
    assert!(read(&run.join("summary.txt")).contains("air time per update"));
}

#[test]
fn a_wrong_protocol_version_or_action_count_is_refused_naming_both_values() {
    let dir = TempDir::new("train-refuse");
    let good = dir.write("good.toml", &tiny(PORTS));
    let bad = dir.write("bad.toml", &tiny(PORTS * 2));
    let space = |ports: usize| 3 * ports; // 3 movements × ports
    for (case, agent_config, extra, needles) in [
        (
            "version",
            &good,
            vec!["--hello-version", "99"],
            vec![
                "protocol version 99".to_string(),
                format!("expects {}", armarl_protocol::PROTOCOL_VERSION),
            ],
        ),
        (
            "actions",
            &bad,
            vec![],
            vec![
                format!("action count {}", space(PORTS * 2)),
                format!("expects {}", space(PORTS)),
            ],
        ),
    ] {
        let out = dir.path().join(case);
        std::fs::create_dir_all(&out).unwrap();
        let run_id = format!(
            "{:016x}",
            0xabc0_0000_u64 + case.len() as u64 + std::process::id() as u64
        );
        let spawn = |args: Vec<String>, config: &Path| {
            Command::new(armarl_bin())
                .args(&args)
                .args(["--run-id", &run_id, "--out"])
                .arg(&out)
                .arg("--config")
                .arg(config)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("a role starts")
        };
        let bs = spawn(vec!["bs".into()], &good);
        let world = spawn(vec!["world".into()], &good);
        let mut agents = Vec::new();
        for k in 0..5 {
            let mut args: Vec<String> = vec![
                "agent".into(),
                "--index".into(),
                k.to_string(),
                "--kind".into(),
                "gru".into(),
            ];
            let config = if k == 1 {
                args.extend(extra.iter().map(|s| s.to_string()));
                agent_config
            } else {
                &good
            };
            agents.push(spawn(args, config));
        }
        let bs = wait_with_deadline(bs, Duration::from_secs(60));
        let world = wait_with_deadline(world, Duration::from_secs(60));
        let agents: Vec<Output> = agents
            .into_iter()
            .map(|a| wait_with_deadline(a, Duration::from_secs(60)))
            .collect();
        let bs_err = String::from_utf8_lossy(&bs.stderr);
        let refused = String::from_utf8_lossy(&agents[1].stderr);
        assert!(!bs.status.success(), "{case}: the BS must fail the run");
        assert!(
            !agents[1].status.success(),
            "{case}: the refused agent must fail"
        );
        for n in &needles {
            assert!(
                bs_err.contains(n.as_str()),
                "{case}: BS says\n{bs_err}\nmissing `{n}`"
            );
            assert!(
                refused.contains(n.as_str()),
                "{case}: agent says\n{refused}\nmissing `{n}`"
            );
        }
        let _ = world;
        // Started by hand, without the launcher that removes a run's leftover files.
        remove_prefixed(&format!("armarl_{run_id}_"));
    }
}

fn remove_prefixed(prefix: &str) {
    for d in ["/dev/shm", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"] {
        let Ok(entries) = std::fs::read_dir(d) else {
            continue;
        };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) && e.path().is_file() {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

#[test]
fn ctrl_c_stops_every_process_and_leaves_no_shared_memory() {
    let dir = TempDir::new("train-sigint");
    let config = dir.write("tiny.toml", &tiny(PORTS));
    let out = dir.path().join("run");
    let child = spawn_train(&config, &out, &["--epochs", "1000"]);
    // wait for the first epoch, then interrupt as Ctrl-C would
    let start = Instant::now();
    while read_or_empty(&out.join("metrics.csv")).lines().count() < 2 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no epoch finished"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    unsafe_sigint(child.id());
    let output = wait_with_deadline(child, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "exits as stopped: {err}");
    assert!(err.contains("interrupted"), "{err}");
    for role in ["bs", "world", "agent-0", "agent-3"] {
        let log = read(&out.join("logs").join(format!("{role}.log")));
        assert!(
            !log.contains("ERROR"),
            "{role} did not stop cleanly:\n{log}"
        );
    }
    let left = leftovers(&out);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

pub(crate) fn read_or_empty(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

fn unsafe_sigint(pid: u32) {
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
}

/// A bug in an in-process role (a hidden flag makes agent 2's thread panic at update 5)
/// ends that cluster at once, as a crashed process does: the launcher names the panic,
/// restarts the cluster within the restart policy, and at the end fails with a non-zero
/// exit. No peer waits out its timeout for the dead thread, and the launcher does not hang.
#[test]
fn an_in_process_role_that_panics_ends_the_run_with_its_message_and_a_failure() {
    let dir = TempDir::new("train-panic");
    let config = dir.write("tiny.toml", &tiny(PORTS));
    let out = dir.path().join("run");
    let child = Command::new(armarl_bin())
        .args([
            "train",
            "--quiet",
            "--in-process",
            "--panic",
            "2:5",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl starts");
    let output = wait_with_deadline(child, Duration::from_secs(180));
    assert!(
        !output.status.success(),
        "a run with a panicking role succeeded"
    );
    let err = String::from_utf8_lossy(&output.stderr);
    let message = "agent-2 panicked: fault injection: agent 2 panics at update 5";
    assert!(
        err.contains(&format!("the run failed: {message}"))
            && err.contains("restarted 3 times already (max_restarts)"),
        "{err}"
    );
    // Each cluster ended on the panic itself (not on a peer's timeout), and was restarted
    // from the last finished epoch, as after a crashed process.
    let events = read(&out.join("events.log"));
    let restarts: Vec<&str> = events.lines().filter(|l| l.contains(" restart ")).collect();
    assert_eq!(restarts.len(), 3, "{events}");
    for line in &restarts {
        assert!(line.contains(message), "{line}");
    }
    let log = read(&out.join("logs").join("cluster.log"));
    assert!(
        !log.contains("and nothing came"),
        "a peer timed out waiting for the panicked thread:\n{log}"
    );
    assert!(leftovers(&out).is_empty());
}
