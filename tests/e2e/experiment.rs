//! `armarl experiment`: a tiny spec through the real command — the aggregated CSV's rows and
//! interval columns, valid PNG and SVG figures, the claims table, kept results without
//! checkpoints, and a second invocation that runs nothing.

use armarl_tests::{TempDir, armarl_bin};

use crate::train::{ok, read};

const SPEC: &str = r#"
title = "tiny sweep"
figure = "Paper Fig. 9"
kind = "sweep"
seeds = 2

[config]
preset = "default"
[config.motion]
episode_slots = 8
heading_changes_deg = [-30.0, 0.0, 30.0]
climb_angles_deg = [0.0]
[config.learning]
hidden = 8
coordinator_dim = 8
mixer_embed = 4
batch_episodes = 2
[config.epochs]
count = 1
train_episodes = 4
eval_episodes = 2
final_episodes = 3

[series]
key = "learning.algo"
values = ["ar", "vd"]
labels = ["AR-MARL", "VD-MARL"]

[sweep]
key = "fas.ports"
values = [4, 8]
label = "Number of antenna ports N"

[[claims]]
what = "AR-MARL vs VD-MARL"
paper_percent = -9.2
series = "ar"
versus = "vd"
at = 8
"#;

fn experiment(dir: &TempDir) -> std::process::Output {
    run_spec(dir, "tiny-sweep.toml", SPEC)
}

fn run_spec(dir: &TempDir, file: &str, text: &str) -> std::process::Output {
    let spec = dir.write(file, text);
    std::process::Command::new(armarl_bin())
        .arg("experiment")
        .arg(&spec)
        .args(["--jobs", "2", "--results"])
        .arg(dir.path().join("results"))
        .arg("--work")
        .arg(dir.path().join("work"))
        .output()
        .expect("armarl runs")
}

/// The tiny spec as a curve (its `[sweep]` and claims left out) whose series are `values`
/// of `learning.algo` (or of the key an edit sets) with their `labels`; then each
/// `(from, to)` of `edits` replaced.
fn tiny_curve(values: &[&str], labels: &[&str], edits: &[(&str, &str)]) -> String {
    let list = |items: &[&str]| {
        let quoted: Vec<String> = items.iter().map(|v| format!("\"{v}\"")).collect();
        quoted.join(", ")
    };
    let mut spec = SPEC
        .replace("kind = \"sweep\"", "kind = \"curve\"")
        .replace(
            "values = [\"ar\", \"vd\"]",
            &format!("values = [{}]", list(values)),
        )
        .replace(
            "labels = [\"AR-MARL\", \"VD-MARL\"]",
            &format!("labels = [{}]", list(labels)),
        );
    for (from, to) in edits {
        assert!(spec.contains(from), "the tiny spec has no {from:?}");
        spec = spec.replace(from, to);
    }
    spec.truncate(spec.find("[sweep]").unwrap());
    spec
}

/// The scores that the kept runs of `(algo, ports)` under `results` print in their
/// `summary.txt`, against their own seed's references.
fn run_scores(results: &std::path::Path, algo: &str, ports: &str) -> Vec<f64> {
    std::fs::read_dir(results)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|run| run.is_dir())
        .filter(|run| {
            let config = read(&run.join("config.toml"));
            config.contains(&format!("algo = \"{algo}\"\n"))
                && config.contains(&format!("\nports = {ports}\n"))
        })
        .map(|run| {
            let summary = read(&run.join("summary.txt"));
            let line = summary.lines().find(|l| l.starts_with("score: ")).unwrap();
            line["score: ".len()..]
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap()
        })
        .collect()
}

#[test]
fn a_tiny_sweep_is_aggregated_plotted_and_not_run_twice() {
    let dir = TempDir::new("experiment");
    let first = experiment(&dir);
    ok(&first);
    let err = String::from_utf8_lossy(&first.stderr);
    assert!(err.contains("8 runs, 0 already done, 8 to run"), "{err}");
    let out = dir.path().join("results").join("tiny-sweep");

    let csv = read(&out.join("final.csv"));
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(
            "series,label,fas.ports,n,mean,std,ci95_low,ci95_high,score,score_ci95_low,score_ci95_high,random,straight,heuristic,oracle,floor"
        )
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4, "2 series × 2 values:\n{csv}");
    for r in &rows {
        assert_eq!(r[3], "2", "two seeds per point: {r:?}");
        let v: Vec<f64> = r[4..].iter().map(|x| x.parse().unwrap()).collect();
        let (mean, std, lo, hi) = (v[0], v[1], v[2], v[3]);
        let (score, random, straight, heuristic, oracle, floor) =
            (v[4], v[7], v[8], v[9], v[10], v[11]);
        assert!(mean > 0.0 && std >= 0.0, "{r:?}");
        // t(1) = 12.706: the interval is mean ± 12.706 · std / √2.
        let half = 12.706 * std / 2f64.sqrt();
        assert!(
            (hi - mean - half).abs() < 1e-3 && (mean - lo - half).abs() < 1e-3,
            "{r:?}"
        );
        assert!(
            [random, straight, heuristic, oracle, floor]
                .iter()
                .all(|x| *x > 0.0),
            "{r:?}"
        );
        // The oracle plans from the truth: no reference beats it, and the floor is below all.
        assert!(
            oracle <= straight && oracle <= heuristic && floor < oracle,
            "{r:?}"
        );
        // The score is the mean of the seeds' own scores, each on its own seed's straight
        // (0) to oracle (1) scale: the scores its runs' summary.txt print (3 decimals).
        let own = run_scores(&out, r[0], r[2]);
        assert_eq!(own.len(), 2, "{r:?}");
        let mean_own = own.iter().sum::<f64>() / own.len() as f64;
        assert!((score - mean_own).abs() < 1e-3, "{r:?} vs {own:?}");
    }
    assert_eq!(
        rows.iter().map(|r| (r[0], r[2])).collect::<Vec<_>>(),
        [("ar", "4"), ("ar", "8"), ("vd", "4"), ("vd", "8")]
    );

    let png = std::fs::read(out.join("tiny-sweep.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = read(&out.join("tiny-sweep.svg"));
    assert!(svg.starts_with("<svg") && svg.contains("AR-MARL") && svg.contains("VD-MARL"));
    assert!(svg.contains("Number of antenna ports N"));

    let claims = read(&out.join("claims.csv"));
    assert!(claims.lines().count() == 2, "{claims}");
    assert!(
        claims
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("AR-MARL vs VD-MARL,8,-9.2,2,")
    );

    // Each run keeps its small results only.
    let runs: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .collect();
    assert_eq!(runs.len(), 8);
    for r in &runs {
        for f in [
            "config.toml",
            "metrics.csv",
            "comm.csv",
            "summary.txt",
            "final_eval.csv",
        ] {
            assert!(
                r.path().join(f).exists(),
                "{} lacks {f}",
                r.path().display()
            );
        }
        assert!(!r.path().join("checkpoints").exists());
    }
    assert!(
        !dir.path()
            .join("work")
            .join("tiny-sweep")
            .read_dir()
            .unwrap()
            .any(|_| true)
    );

    // Again: nothing to run, the same table.
    let second = experiment(&dir);
    ok(&second);
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("8 runs, 8 already done, 0 to run"), "{err}");
    assert!(String::from_utf8_lossy(&second.stdout).contains("0 runs trained"));
    assert_eq!(read(&out.join("final.csv")), csv);
}

/// A curve of the reference policies themselves, each run as a cluster (`learning.algo =
/// "straight"`, `"heuristic"`): its reference columns are the in-memory episode driver's
/// values on the same evaluation episodes, so each policy's curve must lie on its own line.
#[test]
fn a_curves_reference_lines_are_level_with_those_policies_played_through_the_cluster() {
    let dir = TempDir::new("experiment-curve");
    let spec = tiny_curve(
        &["straight", "heuristic"],
        &["straight", "heuristic"],
        &[
            ("seeds = 2", "seeds = 1\nfirst_seed = 5"),
            ("count = 1", "count = 2"),
        ],
    );
    let out = run_spec(&dir, "tiny-curve.toml", &spec);
    ok(&out);
    let csv = read(
        &dir.path()
            .join("results")
            .join("tiny-curve")
            .join("aggregate.csv"),
    );
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("series,label,epoch,n,mean,std,ci95_low,ci95_high,random,straight,heuristic,oracle")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4, "2 series × 2 epochs:\n{csv}");
    for r in &rows {
        let column = match r[0] {
            "straight" => 9,
            "heuristic" => 10,
            other => panic!("series {other}"),
        };
        let (curve, line): (f64, f64) = (r[4].parse().unwrap(), r[column].parse().unwrap());
        assert!(curve > 0.0, "{r:?}");
        // Both printed to 4 decimals.
        assert!(
            (curve - line).abs() <= 1e-4 * (1.0 + line.abs()),
            "{} through the cluster: {curve} m² against {line} m² in memory:\n{csv}",
            r[0]
        );
    }
    // The first seed is the spec's.
    let run = std::fs::read_dir(dir.path().join("results").join("tiny-curve"))
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .unwrap()
        .path();
    assert!(read(&run.join("config.toml")).contains("seed = 5\n"));
}

#[test]
fn a_curve_against_the_uplink_puts_each_precision_at_its_own_megabytes() {
    let dir = TempDir::new("experiment-uplink");
    let spec = tiny_curve(
        &["f32", "int8"],
        &["f32", "int8"],
        &[
            (
                "kind = \"curve\"",
                "kind = \"curve\"\nx_axis = \"uplink_mb\"",
            ),
            ("seeds = 2", "seeds = 1"),
            ("count = 1", "count = 2"),
            ("key = \"learning.algo\"", "key = \"wire.precision\""),
        ],
    );
    let out = run_spec(&dir, "tiny-uplink.toml", &spec);
    ok(&out);
    let results = dir.path().join("results").join("tiny-uplink");
    let csv = read(&results.join("aggregate.csv"));
    let mut lines = csv.lines();
    assert!(
        lines.next().unwrap().ends_with(",oracle,uplink_mb"),
        "{csv}"
    );
    // (series, epoch) → cumulative MB: rising with the epochs, int8's about a quarter of f32's.
    let mb: std::collections::BTreeMap<(String, String), f64> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            ((f[0].to_string(), f[2].to_string()), f[12].parse().unwrap())
        })
        .collect();
    let at = |p: &str, e: &str| mb[&(p.to_string(), e.to_string())];
    assert!(
        0.0 < at("f32", "1") && at("f32", "1") < at("f32", "2"),
        "{csv}"
    );
    // The two differ by the tensors' bytes saved per update, times the updates so far: 3
    // by epoch 1 (training episodes 2-4, a batch of 2), 7 by epoch 2.
    use armarl_protocol::codes::Precision;
    use armarl_protocol::wire::validate::UpdateShape;
    let shape = |precision| UpdateShape {
        update: 0,
        batch: 2,
        slots: 8,
        chi: 8,
        precision,
    };
    let saved = (shape(Precision::F32).tensors_bytes() - shape(Precision::Int8).tensors_bytes())
        as f64
        / 1e6;
    for (e, updates) in [("1", 3.0), ("2", 7.0)] {
        let diff = at("f32", e) - at("int8", e);
        // Printed to 4 decimals.
        assert!(
            (diff - updates * saved).abs() < 1.5e-4,
            "epoch {e}: {diff}\n{csv}"
        );
    }
    let svg = read(&results.join("tiny-uplink.svg"));
    assert!(
        svg.contains("Cumulative uplink of the busiest agent"),
        "the x axis's label"
    );
}

/// A traffic experiment: each run's update round on the band, measured from its
/// `comm.csv`, equals the protocol's sizes for both splits, and grows with B as they do.
#[test]
fn a_traffic_experiment_measures_each_update_round_at_the_protocols_sizes() {
    let dir = TempDir::new("experiment-traffic");
    let spec = SPEC
        .replace("kind = \"sweep\"", "kind = \"traffic\"")
        .replace("seeds = 2", "seeds = 1")
        .replace("train_episodes = 4", "train_episodes = 6")
        .replace(
            "key = \"learning.algo\"\nvalues = [\"ar\", \"vd\"]\nlabels = [\"AR-MARL\", \"VD-MARL\"]",
            "key = \"learning.split\"\nvalues = [\"exact\", \"acting\"]",
        )
        .replace(
            "key = \"fas.ports\"\nvalues = [4, 8]",
            "key = \"learning.batch_episodes\"\nvalues = [2, 4]",
        );
    let spec = spec[..spec.find("[[claims]]").unwrap()].to_string();
    let out = run_spec(&dir, "tiny-traffic.toml", &spec);
    ok(&out);
    let results = dir.path().join("results").join("tiny-traffic");
    let csv = read(&results.join("growth.csv"));
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4, "{csv}");
    for r in &rows {
        assert_eq!(r[2], r[3], "measured against the protocol: {csv}");
    }
    let round = |split: &str, b: &str| -> f64 {
        rows.iter()
            .find(|r| r[0] == split && r[1] == b)
            .unwrap_or_else(|| panic!("no {split} B = {b} in {csv}"))[2]
            .parse()
            .unwrap()
    };
    // The exact split's round carries the batch's tensors; the acting split's only its
    // gradients grow with B.
    assert!(round("exact", "4") > round("acting", "4"));
    assert!(
        round("exact", "4") - round("exact", "2") > round("acting", "4") - round("acting", "2")
    );
    assert!(read(&results.join("growth.md")).contains("4 of 4 runs' update rounds equal"));
    for ext in ["png", "svg"] {
        assert!(results.join(format!("tiny-traffic.{ext}")).exists());
    }
}

/// A signal to `armarl experiment` — here SIGTERM, as a script or a job scheduler sends it,
/// to a sweep started with SIGINT ignored as a script's background job is — stops it with
/// nothing lost: the running cluster is interrupted (no `armarl train` is left training,
/// orphaned), it keeps its finished epochs, no run starts after the signal, no table is made,
/// and the exit code says "stopped". The same command then continues the interrupted run
/// from its last epoch, runs the one that did not start, and makes the tables.
#[test]
fn a_stopped_sweep_leaves_no_cluster_running_and_continues_where_it_stopped() {
    let dir = TempDir::new("experiment-stop");
    let spec = tiny_curve(
        &["ar"],
        &["AR-MARL"],
        &[
            ("count = 1", "count = 100"),
            ("train_episodes = 4", "train_episodes = 16"),
        ],
    );
    let spec = dir.write("tiny-stop.toml", &spec);
    let work = dir.path().join("work");
    let command = || {
        let mut c = std::process::Command::new("sh");
        // `trap '' INT`: SIGINT ignored, as a background job of a script inherits it.
        c.arg("-c")
            .arg("trap '' INT; exec \"$0\" \"$@\"")
            .arg(armarl_bin())
            .arg("experiment")
            .arg(&spec)
            .args(["--jobs", "1", "--results"])
            .arg(dir.path().join("results"))
            .arg("--work")
            .arg(&work);
        c
    };
    let child = command()
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("armarl runs");
    let experiment_pid = child.id();
    // The first run's first epoch has its checkpoint: stop there.
    let start = std::time::Instant::now();
    let first_epoch = || {
        std::fs::read_dir(work.join("tiny-stop"))
            .into_iter()
            .flatten()
            .flatten()
            .any(|run| {
                crate::train::read_or_empty(&run.path().join("run").join("metrics.csv"))
                    .lines()
                    .count()
                    >= 2
            })
    };
    while !first_epoch() {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(120),
            "no epoch finished"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let trains = trains_under(&work);
    assert_eq!(trains.len(), 1, "one job, one cluster: {trains:?}");
    let status = std::process::Command::new("kill")
        .args(["-TERM", &experiment_pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let stopped = crate::train::wait_with_deadline(child, std::time::Duration::from_secs(60));
    let err = String::from_utf8_lossy(&stopped.stderr);
    assert_eq!(stopped.status.code(), Some(130), "{err}");
    assert!(
        err.contains(
            "stopped by SIGTERM: 0 runs trained and kept, 0 reused, 1 not started; 1 interrupted"
        ),
        "{err}"
    );
    assert!(
        err.contains("AR-MARL, seed 1"),
        "names the interrupted run: {err}"
    );
    assert!(
        trains_under(&work).is_empty(),
        "an armarl train outlived the experiment"
    );
    let results = dir.path().join("results").join("tiny-stop");
    assert!(
        !results.join("aggregate.csv").exists(),
        "no table on a stop"
    );

    let again = command().output().expect("armarl runs");
    ok(&again);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("2 runs, 0 already done, 2 to run (1 continue from their last epoch)"),
        "{err}"
    );
    assert!(results.join("aggregate.csv").exists());
    let kept: Vec<_> = std::fs::read_dir(&results)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| read(&e.path().join("metrics.csv")).lines().count())
        .collect();
    assert_eq!(
        kept,
        vec![101, 101],
        "a header and 100 epochs in each kept run"
    );
    let left = std::fs::read_dir(&work).map(|d| d.count()).unwrap_or(0);
    assert_eq!(
        left, 1,
        "only the experiment's folder is left under the work folder"
    );
}

/// The pids of the `armarl train` processes whose command line names a path under `work`.
fn trains_under(work: &std::path::Path) -> Vec<u32> {
    let work = work.to_string_lossy().into_owned();
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args: Vec<String> = cmdline
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            args.iter().any(|a| a == "train") && args.iter().any(|a| a.starts_with(&work))
        })
        .collect()
}
