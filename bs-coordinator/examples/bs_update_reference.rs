//! Writes what the PyTorch comparison of one BS update needs (`experiments/bench/
//! bs_update_torch.py`): the default preset's fresh `ar` learner (`bs.safetensors`), the
//! inputs of the `bs_update` benchmark (`benches/support/inputs.rs`) as `inputs.bin`
//! (little-endian f32: the rewards `[B·T]`, then per agent `Q_k [B·T]`, `χ_k [B·T·H]`, the
//! target value `[B·T]` and `χ⁻_k [B·T·H]`), and this learner's loss and gradients on them
//! (`reference.json`), so that the comparison first checks it computes the same update.
//!
//! With `--time N` it then times N whole updates (the benchmark's `bs.update`: loss,
//! gradients, clipping, Adam) after 5 unmeasured ones and prints their median in seconds,
//! so that the comparison can alternate the two implementations in one run.
//!
//! `cargo run --release -p armarl-bs-coordinator --example bs_update_reference -- DIR [--time N]`

use std::io::Write;

use armarl_bs_coordinator::learner::{BsConfig, BsLearner};
use armarl_protocol::RunConfig;
use armarl_protocol::config::Algo;
use armarl_protocol::ids::EpisodeId;

#[path = "../benches/support/inputs.rs"]
mod inputs;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(args.get(1).ok_or("usage: bs_update_reference DIR")?);
    std::fs::create_dir_all(&dir)?;
    let mut c = RunConfig::default_preset();
    c.learning.algo = Algo::Ar;
    let bc = BsConfig::from_run(&c);
    let (b, t, h, k) = (bc.batch, bc.shape.slots, bc.shape.chi_dim, bc.shape.agents);
    let mut bs = BsLearner::<f32>::new(bc.clone());
    let ids: Vec<EpisodeId> = (0..b as u64).map(EpisodeId::train).collect();
    let episode_rewards: Vec<f32> = (0..t).map(|s| -(s as f32) * 0.01).collect();
    for id in &ids {
        bs.store_episode(*id, episode_rewards.clone());
    }
    bs.save(&dir.join("bs.safetensors"), 0)?;
    // The benchmark's inputs (benches/bs_update.rs).
    let rows = b * t;
    let tensors = inputs::agent_tensors(k, rows, h);
    let rewards: Vec<f32> = (0..b).flat_map(|_| episode_rewards.clone()).collect();
    let mut inputs = std::fs::File::create(dir.join("inputs.bin"))?;
    for v in std::iter::once(&rewards).chain(tensors.iter().flatten()) {
        for x in v {
            inputs.write_all(&x.to_le_bytes())?;
        }
    }
    let batches = inputs::batches(&tensors);
    let out = bs.loss_and_grads(&rewards, &batches)?;
    let reference = serde_json::json!({
        "batch": b,
        "slots": t,
        "agents": k,
        "chi": h,
        "dim": bc.shape.dim,
        "heads": bc.shape.heads,
        "band": bc.shape.band,
        "embed": bc.embed,
        "gamma": bc.gamma,
        "delta": bc.delta,
        "lr": bc.lr,
        "grad_clip": bc.grad_clip,
        "loss": out.loss,
        "mean_q": out.mean_q,
        "dq": out.dq,
        "dchi": out.dchi,
    });
    std::fs::write(
        dir.join("reference.json"),
        serde_json::to_string(&reference)?,
    )?;
    println!(
        "wrote {}: loss {:.6}, mean Q_G {:.6}",
        dir.display(),
        out.loss,
        out.mean_q
    );
    if let Some(at) = args.iter().position(|a| a == "--time") {
        let n: usize = args
            .get(at + 1)
            .and_then(|v| v.parse().ok())
            .ok_or("--time N: N is a number of updates")?;
        for _ in 0..5 {
            bs.update(&ids, &batches)?;
        }
        let mut seconds: Vec<f64> = (0..n)
            .map(|_| {
                let t0 = std::time::Instant::now();
                let _ = bs.update(&ids, &batches);
                t0.elapsed().as_secs_f64()
            })
            .collect();
        seconds.sort_by(f64::total_cmp);
        println!("median_s {}", seconds[n / 2]);
    }
    Ok(())
}
