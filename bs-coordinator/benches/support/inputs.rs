//! The inputs of the `bs_update` benchmark, shared with the `bs_update_reference` example
//! (which hands them to the PyTorch comparison): each agent's `[Q_k, χ_k, target value,
//! χ⁻_k]` for `rows` rows (`B·T`) and χ of `chi` values, smooth and different per agent.

use armarl_bs_coordinator::learner::AgentBatch;

/// Each of `agents` agents' four tensors.
pub fn agent_tensors(agents: usize, rows: usize, chi: usize) -> Vec<[Vec<f32>; 4]> {
    (0..agents)
        .map(|k| {
            let f = |n: usize, s: f32| -> Vec<f32> {
                (0..n)
                    .map(|i| ((i + k * 13) as f32 * s).sin() * 0.5)
                    .collect()
            };
            [
                f(rows, 0.11),
                f(rows * chi, 0.07),
                f(rows, 0.13),
                f(rows * chi, 0.05),
            ]
        })
        .collect()
}

/// The tensors as the learner takes them.
pub fn batches(tensors: &[[Vec<f32>; 4]]) -> Vec<AgentBatch<'_, f32>> {
    tensors
        .iter()
        .map(|t| AgentBatch {
            q_taken: &t[0],
            chi: &t[1],
            q_target: &t[2],
            chi_target: &t[3],
        })
        .collect()
}
