//! Each agent's local observation (§III, "States"), normalised.
//!
//! Layout, in order:
//! - every UAV: position `(q − box_min)/(box_max − box_min)` (3), heading as `cos ψ, sin ψ`
//!   (2, no wrap-around jump), climb `θ/(π/2)` (1);
//! - passive UAVs then: `cos φ_i` of the I angles of departure (I), the previous slot's
//!   ranging estimate `m̂_{k,t−1} / 1000 m` (1), whether the previous report arrived (1),
//!   and the channel knowledge of `fas.csi`:
//!   - `ports`: every port's gain relative to the mean over its ports,
//!     `(|g(n)|²_dB − mean_dB)/6` (N), then the mean level `(mean_dB + 100)/10` (1); gains are
//!     floored at −200 dB. The relative form puts the port choice's contrast on one scale
//!     whatever the UAV's distance and shadowing;
//!   - `paths`: every path's fading `√I·ε_i` as re, im (2I) and `(L^B − 100)/10` (1);
//!   - `aod`: nothing more.
//! - with `learning.observe_estimate`, every UAV then ends with the BS's latest estimate of
//!   the target relative to itself, `(û − q)/(box_max − box_min)` (3). The world cannot know
//!   û and writes zeros there; the agent fills them in from the BS's `Estimate` broadcast
//!   with [`ObservationLayout::write_estimate`] before acting.

use armarl_protocol::RunConfig;
use armarl_protocol::config::Csi;

use crate::link::SlotChannel;
use crate::motion::{UavState, Vec3};
use crate::units::to_db;

/// Offset (dB) and scale (dB) of the gain and loss features.
pub const GAIN_REF_DB: f64 = 100.0;
pub const GAIN_SCALE_DB: f64 = 10.0;
/// Scale (dB) of a port's gain relative to the mean over ports (about one Rayleigh spread).
pub const PORT_CONTRAST_DB: f64 = 6.0;
/// Floor of a port gain in dB, so that a zero gain stays finite.
pub const GAIN_FLOOR_DB: f64 = -200.0;
/// Scale of the ranging estimate feature (m).
pub const RANGE_SCALE_M: f64 = 1000.0;

/// Sizes of the observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObservationLayout {
    pub csi: Csi,
    pub paths: usize,
    pub ports: usize,
    /// Whether every observation ends with the BS's estimate relative to the UAV
    /// (`learning.observe_estimate`).
    pub estimate: bool,
}

impl ObservationLayout {
    const KINEMATICS: usize = 6;
    /// Values of the relative estimate at the end of an observation.
    pub const ESTIMATE: usize = 3;

    /// The layout of a run's observations.
    pub fn new(c: &RunConfig) -> Self {
        Self {
            csi: c.fas.csi,
            paths: c.report.paths,
            ports: c.fas.ports,
            estimate: c.learning.observe_estimate,
        }
    }

    fn estimate_len(&self) -> usize {
        if self.estimate { Self::ESTIMATE } else { 0 }
    }

    pub fn active_len(&self) -> usize {
        Self::KINEMATICS + self.estimate_len()
    }

    pub fn passive_len(&self) -> usize {
        Self::KINEMATICS + self.paths + 2 + self.csi_len() + self.estimate_len()
    }

    pub fn csi_len(&self) -> usize {
        match self.csi {
            Csi::Ports => self.ports + 1,
            Csi::Paths => 2 * self.paths + 1,
            Csi::Aod => 0,
        }
    }

    /// Observation length of agent k.
    pub fn len(&self, agent: usize) -> usize {
        if agent == 0 {
            self.active_len()
        } else {
            self.passive_len()
        }
    }

    /// Where agent k's relative estimate starts in its observation, if it has one.
    pub fn estimate_offset(&self, agent: usize) -> Option<usize> {
        self.estimate.then(|| self.len(agent) - Self::ESTIMATE)
    }

    /// Writes the zeros the world puts where agent k's relative estimate goes (the world
    /// cannot know the BS's estimate); nothing without `observe_estimate`.
    pub fn clear_estimate(&self, agent: usize, out: &mut [f32]) {
        if let Some(at) = self.estimate_offset(agent) {
            out[at..at + Self::ESTIMATE].fill(0.0);
        }
    }

    /// What an agent does before acting with `observe_estimate`: writes the BS's estimate
    /// `estimate` relative to the UAV, `(û − q)/box_size`, into the last 3 values of its
    /// observation `obs`, with the UAV's own position `q` as the observation shows it
    /// (`(û − box_min)/box_size` minus the normalised position). Nothing else is touched.
    ///
    /// # Panics
    /// Without `observe_estimate`, or when `obs` is not an observation of this layout.
    pub fn write_estimate(&self, obs: &mut [f32], estimate: Vec3, box_min: Vec3, box_size: Vec3) {
        assert!(self.estimate, "the layout has no estimate to write");
        assert!(
            obs.len() == self.active_len() || obs.len() == self.passive_len(),
            "an observation of {} values is not of this layout ({} or {})",
            obs.len(),
            self.active_len(),
            self.passive_len()
        );
        let u = (estimate - box_min).component_div(&box_size);
        let at = obs.len() - Self::ESTIMATE;
        for a in 0..Self::ESTIMATE {
            obs[at + a] = (u[a] - f64::from(obs[a])) as f32;
        }
    }

    /// Writes the kinematic features; returns how many were written.
    pub fn write_kinematics(
        &self,
        uav: &UavState,
        box_min: Vec3,
        box_size: Vec3,
        out: &mut [f32],
    ) -> usize {
        let p = (uav.position - box_min).component_div(&box_size);
        out[0] = p.x as f32;
        out[1] = p.y as f32;
        out[2] = p.z as f32;
        out[3] = uav.heading.cos() as f32;
        out[4] = uav.heading.sin() as f32;
        out[5] = (uav.climb / std::f64::consts::FRAC_PI_2) as f32;
        Self::KINEMATICS
    }

    /// The UAV state written by [`Self::write_kinematics`] (what an agent knows of itself).
    pub fn read_kinematics(&self, obs: &[f32], box_min: Vec3, box_size: Vec3) -> UavState {
        let p = Vec3::new(f64::from(obs[0]), f64::from(obs[1]), f64::from(obs[2]));
        UavState {
            position: box_min + p.component_mul(&box_size),
            heading: f64::from(obs[4]).atan2(f64::from(obs[3])),
            climb: f64::from(obs[5]) * std::f64::consts::FRAC_PI_2,
        }
    }

    /// Where a passive UAV's per-port relative gains start in its observation (`ports`
    /// mode only; the other modes carry no per-port feature).
    pub fn port_gains_offset(&self) -> Option<usize> {
        (self.csi == Csi::Ports).then_some(Self::KINEMATICS + self.paths + 2)
    }

    /// A passive UAV's strongest port as its observation shows it: the largest relative gain
    /// (`ports`), or the gains recomputed from the per-path fading (`paths`); `None` when the
    /// observation carries no channel gains (`aod`).
    pub fn best_port(&self, obs: &[f32], link: &crate::link::LinkModel) -> Option<usize> {
        let start = Self::KINEMATICS + self.paths + 2;
        debug_assert!(self.csi != Csi::Ports || self.port_gains_offset() == Some(start));
        match self.csi {
            Csi::Ports => Some(crate::argmax(&obs[start..start + self.ports])),
            Csi::Paths => {
                let scale = 1.0 / (self.paths as f64).sqrt();
                let mut ch = SlotChannel::new(self.paths, self.ports);
                for i in 0..self.paths {
                    ch.cos_aod[i] = f64::from(obs[Self::KINEMATICS + i]);
                    let (re, im) = (obs[start + 2 * i], obs[start + 2 * i + 1]);
                    ch.fading[i] =
                        crate::link::C64::new(scale * f64::from(re), scale * f64::from(im));
                }
                link.fill_port_gains(&mut ch);
                Some(ch.best_port())
            }
            Csi::Aod => None,
        }
    }

    /// Writes a passive UAV's features after its kinematics.
    pub fn write_passive(
        &self,
        channel: &SlotChannel,
        last_estimate_m: f64,
        last_delivered: bool,
        out: &mut [f32],
    ) {
        let mut i = Self::KINEMATICS;
        for &c in &channel.cos_aod {
            out[i] = c as f32;
            i += 1;
        }
        out[i] = (last_estimate_m / RANGE_SCALE_M) as f32;
        out[i + 1] = if last_delivered { 1.0 } else { 0.0 };
        i += 2;
        match self.csi {
            Csi::Ports => {
                let n = channel.port_gain.len() as f64;
                let mean_db = channel.port_gain.iter().map(|&g| gain_db(g)).sum::<f64>() / n;
                for &g in &channel.port_gain {
                    out[i] = ((gain_db(g) - mean_db) / PORT_CONTRAST_DB) as f32;
                    i += 1;
                }
                out[i] = ((mean_db + GAIN_REF_DB) / GAIN_SCALE_DB) as f32;
            }
            Csi::Paths => {
                let scale = (self.paths as f64).sqrt();
                for e in &channel.fading {
                    out[i] = (scale * e.re) as f32;
                    out[i + 1] = (scale * e.im) as f32;
                    i += 2;
                }
                out[i] = ((channel.path_loss_db - GAIN_REF_DB) / GAIN_SCALE_DB) as f32;
            }
            Csi::Aod => {}
        }
    }
}

/// A linear power gain in dB, floored so that a zero gain stays finite.
pub fn gain_db(gain: f64) -> f64 {
    to_db(gain).max(GAIN_FLOOR_DB)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(estimate: bool) -> ObservationLayout {
        ObservationLayout {
            csi: Csi::Ports,
            paths: 3,
            ports: 4,
            estimate,
        }
    }

    #[test]
    fn the_estimate_adds_three_values_to_every_observation() {
        let (off, on) = (layout(false), layout(true));
        for k in 0..3 {
            assert_eq!(on.len(k), off.len(k) + 3);
            assert_eq!(on.estimate_offset(k), Some(off.len(k)));
            assert_eq!(off.estimate_offset(k), None);
        }
        // what comes before the estimate does not move
        assert_eq!(on.port_gains_offset(), off.port_gains_offset());
    }

    #[test]
    fn write_estimate_fills_the_last_three_values_with_the_relative_estimate() {
        let l = layout(true);
        let box_min = Vec3::new(-100.0, 50.0, 0.0);
        let box_size = Vec3::new(1000.0, 800.0, 200.0);
        let uav = UavState {
            position: Vec3::new(250.0, 410.0, 120.0),
            heading: 0.7,
            climb: 0.1,
        };
        let estimate = Vec3::new(-20.0, 700.0, 5.0);
        for k in 0..2 {
            let mut obs: Vec<f32> = (0..l.len(k)).map(|i| 0.25 + i as f32).collect();
            l.write_kinematics(&uav, box_min, box_size, &mut obs);
            l.clear_estimate(k, &mut obs);
            let before = obs.clone();
            let at = obs.len() - 3;
            assert_eq!(&before[at..], &[0.0; 3]);
            l.write_estimate(&mut obs, estimate, box_min, box_size);
            assert_eq!(
                &obs[..at],
                &before[..at],
                "agent {k}: nothing else is touched"
            );
            let want = (estimate - uav.position).component_div(&box_size);
            for a in 0..3 {
                assert!(
                    (f64::from(obs[at + a]) - want[a]).abs() < 1e-6,
                    "agent {k} axis {a}: {} vs {}",
                    obs[at + a],
                    want[a]
                );
            }
        }
    }

    #[test]
    #[should_panic(expected = "no estimate")]
    fn write_estimate_refuses_a_layout_without_one() {
        let l = layout(false);
        let mut obs = vec![0.0; l.len(0)];
        l.write_estimate(&mut obs, Vec3::zeros(), Vec3::zeros(), Vec3::repeat(1.0));
    }
}
