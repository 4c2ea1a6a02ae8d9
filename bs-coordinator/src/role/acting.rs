//! One episode through the world: the BS starts it, positions the target from each slot's
//! reports, scores the slot, and (when some agent steers by it) broadcasts its estimate.

use armarl_protocol::codes::{Command, ReportsWhat};
use armarl_protocol::ids::EpisodeId;
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::bs_to_agent::Estimate;
use armarl_protocol::wire::membership::Control;
use armarl_protocol::wire::validate;
use armarl_protocol::wire::world_to_bs::SlotReports;
use armarl_protocol::wire::{WireError, episode_code};
use armarl_sim_world::{SlotGeometry, Vec3};

use super::{BsRoleError, Ctx};
use crate::episode::{EpisodeScore, SlotFacts};
use crate::positioning::RangeReport;

impl<S: Transport> Ctx<'_, S> {
    /// Runs one episode through the world and the agents; returns its score.
    pub(super) fn play(&mut self, id: EpisodeId) -> Result<EpisodeScore, BsRoleError> {
        let code = episode_code(id);
        self.ports.world_control.send(
            Control {
                episode: code,
                ..self.control(Command::RunEpisode)
            },
            &[],
        )?;
        let mut delivered = Vec::new();
        let begin = self.receive(code, 0, ReportsWhat::Begin, &mut delivered)?;
        let mut score = EpisodeScore::new(self.c, Vec3::from(begin.active));
        self.broadcast(code, u32::MAX, score.estimate())?;
        let passive = self.c.geometry.passive_start.len() as u64;
        for slot in 0.. {
            let r = self.receive(code, slot, ReportsWhat::Slot, &mut delivered)?;
            let position = score.slot(&SlotFacts {
                active: Vec3::from(r.active),
                delivered: &delivered,
                truth: Vec3::from(r.truth),
                sent: passive,
                missed: u64::from(r.missed),
                violations: r.violations,
                geometry: SlotGeometry {
                    predicted_mse_m2: (r.predicted_mse_m2 >= 0.0).then_some(r.predicted_mse_m2),
                    active_to_target_m: r.active_to_target_m,
                    passive_to_target_m: r.passive_to_target_m,
                    passive_to_bs_m: r.passive_to_bs_m,
                    shannon_bps_hz: r.shannon_bps_hz,
                    cellular_bps_hz: r.cellular_bps_hz,
                    floor_mse_m2: r.floor_mse_m2,
                },
            });
            if r.done == 1 {
                break;
            }
            self.broadcast(code, slot, position)?;
        }
        Ok(score)
    }

    /// Waits for the world's next message of episode `code`, which must say `want` (the
    /// begin, or slot `slot`); a slot's reports are decoded into `delivered`.
    fn receive(
        &mut self,
        code: u64,
        slot: u32,
        want: ReportsWhat,
        delivered: &mut Vec<RangeReport>,
    ) -> Result<SlotReports, BsRoleError> {
        let (run, agents) = (self.run, self.c.uav_count());
        let reports = &self.ports.reports;
        self.wait(
            || match want {
                ReportsWhat::Begin => "the world's begin of an episode".to_string(),
                ReportsWhat::Slot => format!("the world's reports of slot {slot}"),
            },
            |_| {
                let Some(s) = reports.try_recv()? else {
                    return Ok(None);
                };
                let r = *s.user_header();
                let name = reports.name();
                let what = validate::reports(name, &r, s.payload(), run, (code, slot), agents)?;
                if what != want {
                    return Err(WireError::Field {
                        service: name.into(),
                        field: "what",
                        got: r.what.to_string(),
                        expected: match want {
                            ReportsWhat::Begin => "the begin",
                            ReportsWhat::Slot => "a slot",
                        }
                        .into(),
                    }
                    .into());
                }
                delivered.clear();
                delivered.extend(s.payload().iter().map(|v| RangeReport {
                    position: Vec3::from(v.position),
                    range_m: v.range_m,
                    sigma_m: v.sigma_m,
                }));
                Ok(Some(r))
            },
        )
    }

    /// Sends the BS's estimate after `slot` (`u32::MAX`: before the first) to the agents,
    /// when some agent steers by it.
    fn broadcast(&self, code: u64, slot: u32, position: Vec3) -> Result<(), BsRoleError> {
        if !self.broadcast_estimate {
            return Ok(());
        }
        self.ports.estimate.send(
            Estimate {
                stamp: self.stamp,
                episode: code,
                slot,
                _pad: 0,
                position: position.into(),
            },
            &[],
        )?;
        Ok(())
    }
}
