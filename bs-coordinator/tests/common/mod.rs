//! Glue shared by the learner's integration tests: the agents' tensors as the BS reads them
//! (the cluster's wire does this between processes).

use armarl_agents::{Agent, AgentTensors};
use armarl_bs_coordinator::learner::AgentBatch;
use armarl_nn::Real;
use armarl_protocol::ids::EpisodeId;

pub fn batches<T: Real>(tensors: &[AgentTensors<T>]) -> Vec<AgentBatch<'_, T>> {
    tensors.iter().map(AgentTensors::parts).collect()
}

/// Every agent's forward half of an update over `ids`.
pub fn forward_all<T: Real>(agents: &mut [Agent<T>], ids: &[EpisodeId]) -> Vec<AgentTensors<T>> {
    agents
        .iter_mut()
        .map(|a| a.update_forward(ids).expect("the agents hold the batch"))
        .collect()
}

/// The observation an agent sees: `o` with the BS's latest estimate `u` of the target
/// written in, as the agent role writes it, with `learning.observe_estimate`; `o` as it is
/// otherwise.
// The learner's tests do not observe; the training tests and examples/split_distance do.
#[allow(dead_code)]
pub fn observe(
    c: &armarl_protocol::RunConfig,
) -> impl Fn(&[f32], armarl_sim_world::Vec3) -> Vec<f32> + '_ {
    let layout = armarl_sim_world::observe::ObservationLayout::new(c);
    let box_min = armarl_sim_world::Vec3::from(c.geometry.box_min);
    let box_size = armarl_sim_world::Vec3::from(c.geometry.box_max) - box_min;
    move |o, u| {
        let mut o = o.to_vec();
        if c.learning.observe_estimate {
            layout.write_estimate(&mut o, u, box_min, box_size);
        }
        o
    }
}

/// An example's config from its arguments: `[CONFIG] [--seed S]`, the default preset
/// without a file; `flag` takes every other `--` argument (and any value after it from the
/// iterator) and says whether it knew it.
// Only the examples read arguments.
#[allow(dead_code)]
pub fn config_from_args(
    mut flag: impl FnMut(
        &str,
        &mut dyn Iterator<Item = String>,
    ) -> Result<bool, Box<dyn std::error::Error>>,
) -> Result<armarl_protocol::RunConfig, Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut file, mut seed) = (None, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seed" => seed = Some(args.next().ok_or("--seed needs a value")?.parse()?),
            _ if a.starts_with("--") => {
                if !flag(&a, &mut args)? {
                    return Err(format!("unknown option {a}").into());
                }
            }
            _ => file = Some(a),
        }
    }
    let mut c = match file {
        Some(f) => armarl_protocol::RunConfig::load(std::path::Path::new(&f))?,
        None => armarl_protocol::RunConfig::default_preset(),
    };
    if let Some(s) = seed {
        c.seeds.seed = s;
    }
    Ok(c)
}
