//! Glue shared by the learner's integration tests: the agents' tensors as the BS reads them
//! (the cluster's wire does this between processes).

use armarl_agents::{Agent, AgentTensors};
use armarl_bs_coordinator::learner::AgentBatch;
use armarl_nn::Real;
use armarl_protocol::ids::EpisodeId;

pub fn batches<T: Real>(tensors: &[AgentTensors<T>]) -> Vec<AgentBatch<'_, T>> {
    tensors
        .iter()
        .map(|t| AgentBatch {
            q_taken: &t.q_taken,
            chi: &t.chi,
            q_target: &t.q_target,
            chi_target: &t.chi_target,
        })
        .collect()
}

/// Every agent's forward half of an update over `ids`.
pub fn forward_all<T: Real>(agents: &mut [Agent<T>], ids: &[EpisodeId]) -> Vec<AgentTensors<T>> {
    agents
        .iter_mut()
        .map(|a| a.update_forward(ids).expect("the agents hold the batch"))
        .collect()
}
