//! Glue shared by the learner's integration tests: the agents' tensors as the BS reads them
//! (the cluster's wire does this between processes).

use armarl_agents::AgentTensors;
use armarl_bs_coordinator::learner::AgentBatch;
use armarl_nn::Real;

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
