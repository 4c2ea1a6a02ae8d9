//! The same short training run as a multi-process cluster and as threads of one process,
//! at the default and at the paper preset's model: updates/s and slots/s of each (medians
//! over repetitions, the two modes alternating), their ratio, and where an update's time
//! goes. Run with `cargo bench -p armarl-launch`. In test mode (`cargo test --benches`, or
//! `cargo bench -- --test`) it runs each case once on a tiny run, to show that it works.
//!
//! The figures come from each run's `timing.csv` (the BS's clocks and the agents'
//! forward/backward clocks), so process start-up is not counted.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Repetitions of each mode in a measurement.
const REPS: usize = 3;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

fn armarl() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let ok = Command::new(cargo)
        .current_dir(workspace())
        .args([
            "build",
            "--release",
            "--quiet",
            "-p",
            "armarl-launch",
            "--bin",
            "armarl",
        ])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "building armarl failed");
    workspace().join("target").join("release").join("armarl")
}

/// Sums of `timing.csv`'s columns over the epochs.
#[derive(Debug, Default, Clone, Copy)]
struct Timing {
    acting_s: f64,
    update_s: f64,
    bs_compute_s: f64,
    wait_agents_s: f64,
    agent_forward_s: f64,
    agent_backward_s: f64,
    updates: f64,
    slots: f64,
}

fn read_timing(dir: &Path) -> Timing {
    let text = std::fs::read_to_string(armarl_protocol::run_dir::RunDir::new(dir).timing())
        .expect("timing.csv is written");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let mut t = Timing::default();
    for l in lines {
        let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap_or(0.0)).collect();
        t.acting_s += f[col("acting_s")];
        t.update_s += f[col("update_s")];
        t.bs_compute_s += f[col("bs_compute_s")];
        t.wait_agents_s += f[col("wait_agents_s")];
        t.agent_forward_s += f[col("agent_forward_s")];
        t.agent_backward_s += f[col("agent_backward_s")];
        t.updates += f[col("updates")];
        t.slots += f[col("slots")];
    }
    t
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // `cargo bench` passes --bench; `cargo test --benches` does not.
    let test_mode = args.iter().any(|a| a == "--test") || !args.iter().any(|a| a == "--bench");
    let bin = armarl();
    let dir = std::env::temp_dir().join(format!("armarl-bench-cluster-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp dir");
    for preset in ["default", "paper"] {
        measure(&bin, &dir, preset, test_mode);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// One preset's table: both modes, `REPS` times each (once in test mode).
fn measure(bin: &Path, dir: &Path, preset: &str, test_mode: bool) {
    // The preset's model and learner; a batch of 8 so that most episodes carry an update.
    let (reps, epochs, train, eval, batch) = if test_mode {
        (1, 1, 3, 1, 2)
    } else {
        (REPS, 3, 20, 2, 8)
    };
    let config = dir.join(format!("{preset}.toml"));
    std::fs::write(
        &config,
        format!(
            "preset = \"{preset}\"\n[learning]\nbatch_episodes = {batch}\n[epochs]\ncount = {epochs}\ntrain_episodes = {train}\neval_episodes = {eval}\n"
        ),
    )
    .expect("the config is written");
    let mut runs: [Vec<Timing>; 2] = [Vec::new(), Vec::new()];
    let modes = ["in-process", "multi-process"];
    for rep in 0..reps {
        for (m, mode) in modes.iter().enumerate() {
            let out = dir.join(format!("{preset}-{mode}-{rep}"));
            let mut cmd = Command::new(bin);
            cmd.args(["train", "--quiet", "--config"])
                .arg(&config)
                .arg("--out")
                .arg(&out);
            if m == 0 {
                cmd.arg("--in-process");
            }
            let o = cmd.output().expect("armarl runs");
            assert!(
                o.status.success(),
                "{preset}, {mode}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            runs[m].push(read_timing(&out));
        }
    }
    let per = |m: usize, f: &dyn Fn(&Timing) -> f64| median(runs[m].iter().map(f).collect());
    let test = if test_mode {
        " (test mode: one tiny run each)"
    } else {
        ""
    };
    println!(
        "cluster training, {preset} preset's model, {epochs} epochs × {train} episodes, batch {batch}; medians of {reps}{test}"
    );
    println!("{:<14} {:>10} {:>10}", "mode", "updates/s", "slots/s");
    let mut rates = Vec::new();
    for (m, mode) in modes.iter().enumerate() {
        let u = per(m, &|t| t.updates / t.update_s);
        let s = per(m, &|t| t.slots / t.acting_s);
        rates.push((u, s));
        println!("{mode:<14} {u:>10.2} {s:>10.0}");
    }
    println!(
        "multi-process / in-process: updates/s {:.3}, slots/s {:.3}",
        rates[1].0 / rates[0].0,
        rates[1].1 / rates[0].1
    );
    println!("where an update's time goes (ms per update, medians):");
    for (m, mode) in modes.iter().enumerate() {
        let ms = |f: &dyn Fn(&Timing) -> f64| per(m, &|t| 1e3 * f(t) / t.updates);
        let total = ms(&|t| t.update_s);
        let wait = ms(&|t| t.wait_agents_s);
        let fwd = ms(&|t| t.agent_forward_s);
        let bs = ms(&|t| t.bs_compute_s);
        let bwd = ms(&|t| t.agent_backward_s);
        println!(
            "  {mode:<14} round {total:.2}: agents' forward {fwd:.2} + wire/wait {:.2}, BS {bs:.2}, gradients out {:.2}; agents' backward {bwd:.2} (overlaps the next episode)",
            (wait - fwd).max(0.0),
            (total - wait - bs).max(0.0)
        );
    }
}
