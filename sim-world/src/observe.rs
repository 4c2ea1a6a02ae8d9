//! Each agent's local observation, as the world writes it: the layout is the world↔agent
//! contract (`armarl_protocol::contract::observation`, re-exported here); this module
//! writes the features from the world's state and channels and reads an agent's own
//! kinematics back.

use armarl_protocol::config::Csi;
pub use armarl_protocol::contract::observation::*;

use crate::link::SlotChannel;
use crate::motion::{UavState, Vec3};
use crate::units::to_db;

/// The world's side of the observation layout.
pub trait Features {
    /// Writes the kinematic features; returns how many were written.
    fn write_kinematics(
        &self,
        uav: &UavState,
        box_min: Vec3,
        box_size: Vec3,
        out: &mut [f32],
    ) -> usize;
    /// The UAV state written by [`Features::write_kinematics`] (what an agent knows of
    /// itself).
    fn read_kinematics(&self, obs: &[f32], box_min: Vec3, box_size: Vec3) -> UavState;
    /// A passive UAV's strongest port as its observation shows it: the largest relative
    /// gain (`ports`), or the gains recomputed from the per-path fading (`paths`); `None`
    /// when the observation carries no channel gains (`aod`).
    fn best_port(&self, obs: &[f32], link: &crate::link::LinkModel) -> Option<usize>;
    /// A passive UAV's port whose received gain, as its observation shows it, is nearest
    /// `level_db` (the first of equal ones): the level rebuilt from the relative gain and
    /// the mean level (`ports`); `None` in the modes without a per-port gain.
    fn level_port(&self, obs: &[f32], level_db: f64) -> Option<usize>;
    /// Writes a passive UAV's features after its kinematics.
    fn write_passive(
        &self,
        channel: &SlotChannel,
        last_estimate_m: f64,
        last_delivered: bool,
        out: &mut [f32],
    );
}

impl Features for ObservationLayout {
    fn write_kinematics(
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
        ObservationLayout::KINEMATICS
    }

    fn read_kinematics(&self, obs: &[f32], box_min: Vec3, box_size: Vec3) -> UavState {
        let p = Vec3::new(f64::from(obs[0]), f64::from(obs[1]), f64::from(obs[2]));
        UavState {
            position: box_min + p.component_mul(&box_size),
            heading: f64::from(obs[4]).atan2(f64::from(obs[3])),
            climb: f64::from(obs[5]) * std::f64::consts::FRAC_PI_2,
        }
    }

    fn best_port(&self, obs: &[f32], link: &crate::link::LinkModel) -> Option<usize> {
        let start = ObservationLayout::KINEMATICS + self.paths + 2;
        debug_assert!(self.csi != Csi::Ports || self.port_gains_offset() == Some(start));
        match self.csi {
            Csi::Ports => Some(crate::argmax(&obs[start..start + self.ports])),
            Csi::Paths => {
                let scale = 1.0 / (self.paths as f64).sqrt();
                let mut ch = SlotChannel::new(self.paths, self.ports);
                for i in 0..self.paths {
                    ch.cos_aod[i] = f64::from(obs[ObservationLayout::KINEMATICS + i]);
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

    fn level_port(&self, obs: &[f32], level_db: f64) -> Option<usize> {
        let start = self.port_gains_offset()?;
        let mean_db = f64::from(obs[start + self.ports]) * GAIN_SCALE_DB - GAIN_REF_DB;
        let off =
            |n: usize| (f64::from(obs[start + n]) * PORT_CONTRAST_DB + mean_db - level_db).abs();
        (0..self.ports).min_by(|&a, &b| off(a).total_cmp(&off(b)))
    }

    fn write_passive(
        &self,
        channel: &SlotChannel,
        last_estimate_m: f64,
        last_delivered: bool,
        out: &mut [f32],
    ) {
        let mut i = ObservationLayout::KINEMATICS;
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
