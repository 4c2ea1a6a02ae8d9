//! The layout of each agent's local observation (§III, "States"), normalised: the
//! world↔agent contract. The world writes the features (`armarl_sim_world::observe`);
//! an agent reads them and writes the BS's estimate in.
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

use crate::RunConfig;
use crate::config::Csi;

use super::Vec3;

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
    /// Values of the kinematic features at the start of every observation.
    pub const KINEMATICS: usize = 6;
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

    /// The bounds `(low, high)` of agent k's observation, value by value: `[-1, 1]` for a
    /// heading's cosine and sine, the climb and the departure angles' cosines, `[0, 1]` for
    /// whether the previous report arrived, and unbounded (±∞) for the rest — a position
    /// in the box is in `[0, 1]` only while the UAV stays inside it, and the gains, the
    /// ranging estimate and the relative estimate have no bound of their own.
    pub fn bounds(&self, agent: usize) -> (Vec<f32>, Vec<f32>) {
        let n = self.len(agent);
        let mut low = vec![f32::NEG_INFINITY; n];
        let mut high = vec![f32::INFINITY; n];
        let mut unit = |range: std::ops::Range<usize>, lo: f32| {
            for i in range {
                low[i] = lo;
                high[i] = 1.0;
            }
        };
        unit(3..Self::KINEMATICS, -1.0);
        if agent > 0 {
            let k = Self::KINEMATICS;
            unit(k..k + self.paths, -1.0);
            unit(k + self.paths + 1..k + self.paths + 2, 0.0);
        }
        (low, high)
    }

    /// Where a passive UAV's per-port relative gains start in its observation (`ports`
    /// mode only; the other modes carry no per-port feature).
    pub fn port_gains_offset(&self) -> Option<usize> {
        (self.csi == Csi::Ports).then_some(Self::KINEMATICS + self.paths + 2)
    }
}
