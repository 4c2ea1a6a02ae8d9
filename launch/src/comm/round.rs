//! An update round's bytes on the band by the protocol's sizes, and as a run's report
//! counted them: the growth law of the traffic experiments (`experiment::traffic`).

use armarl_protocol::RunConfig;
use armarl_protocol::config::Split;
use armarl_protocol::wire::agent_to_bs::{ActingTensors, Tensors};
use armarl_protocol::wire::bs_to_agent::{Gradients, UpdateRequest};
use armarl_protocol::wire::validate::UpdateShape;

use super::report::CommReport;

/// The protocol's bytes of one update round on the band for config `c`: each of the N
/// agents' tensors (or, with the acting split, the acting values of the `update_every`
/// episodes before the round) and gradients, headers included, and the update request,
/// which every agent reads from one broadcast.
pub fn update_round_bytes(c: &RunConfig) -> f64 {
    let n = c.uav_count() as f64;
    let b = c.learning.batch_episodes;
    let shape = UpdateShape::new(c, 0, b);
    let up = match c.learning.split {
        Split::Exact => size_of::<Tensors>() + shape.tensors_bytes(),
        Split::Acting => {
            c.learning.update_every
                * (size_of::<ActingTensors>() + UpdateShape::episode(c).tensors_bytes())
        }
    };
    let down = size_of::<Gradients>() + shape.gradients_bytes();
    let request = size_of::<UpdateRequest>() + 8 * b;
    n * (up + down) as f64 + request as f64
}

impl CommReport {
    /// The update round's bytes on the band as this report counted them (see
    /// [`update_round_bytes`]).
    pub fn update_round_bytes(&self) -> f64 {
        let per_agent = |name: &str| {
            self.services
                .iter()
                .filter(|s| s.service == name)
                .map(|s| s.bytes())
                .sum::<f64>()
        };
        let agents = self.agents as f64;
        agents * (per_agent("tensors") + per_agent("acting") + per_agent("grads"))
            + per_agent("update")
    }
}
