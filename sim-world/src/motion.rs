//! Controlled-UAV motion (eq. UAV 3D Motion) and the discrete action set.
//!
//! The heading ψ is carried from slot to slot and an action changes it by one of the
//! allowed heading changes; the climb angle θ is chosen absolutely. A passive UAV's action
//! also selects its FAS port: the joint index is `a = m·N + n` with the movement index
//! `m = i_Δψ · |θ set| + i_θ`.

use armarl_protocol::config::Motion;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::units::wrap_angle;

pub type Vec3 = Vector3<f64>;

/// Position and attitude of one controlled UAV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UavState {
    pub position: Vec3,
    /// Heading ψ (rad), in (-π, π].
    pub heading: f64,
    /// Climb angle θ (rad).
    pub climb: f64,
}

impl UavState {
    /// A UAV at `position` heading horizontally at `toward`, climb 0.
    pub fn facing(position: Vec3, toward: Vec3) -> Self {
        let d = toward - position;
        Self {
            position,
            heading: d.y.atan2(d.x),
            climb: 0.0,
        }
    }

    /// Unit vector of the FAS axis: the horizontal heading.
    pub fn axis(&self) -> Vec3 {
        Vec3::new(self.heading.cos(), self.heading.sin(), 0.0)
    }
}

/// One slot of eq. UAV 3D Motion: `q + vΔt [cosψ cosθ, sinψ cosθ, sinθ]`.
pub fn advance(position: Vec3, heading: f64, climb: f64, speed: f64, dt: f64) -> Vec3 {
    position
        + speed
            * dt
            * Vec3::new(
                heading.cos() * climb.cos(),
                heading.sin() * climb.cos(),
                climb.sin(),
            )
}

/// Index of the value of `v` closest to `x` (the first of equal ones; 0 for an empty `v`).
pub fn nearest(v: &[f64], x: f64) -> usize {
    let mut best = 0;
    for (i, y) in v.iter().enumerate() {
        if (y - x).abs() < (v[best] - x).abs() {
            best = i;
        }
    }
    best
}

/// A decoded action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Action {
    pub heading_change: usize,
    pub climb: usize,
    /// The FAS port of a passive UAV; `None` for the active UAV.
    pub port: Option<usize>,
}

/// An action index outside the agent's action set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("agent {agent}: action {action} is outside its action set 0..{count}")]
pub struct ActionError {
    pub agent: usize,
    pub action: u64,
    pub count: usize,
}

/// The discrete action sets of the active and the passive UAVs.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSpace {
    heading_changes: Vec<f64>,
    climbs: Vec<f64>,
    ports: usize,
}

impl ActionSpace {
    pub fn new(motion: &Motion, ports: usize) -> Self {
        Self {
            heading_changes: motion
                .heading_changes_deg
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            climbs: motion
                .climb_angles_deg
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            ports,
        }
    }

    /// Number of movement choices (heading change × climb).
    pub fn movements(&self) -> usize {
        self.heading_changes.len() * self.climbs.len()
    }

    pub fn ports(&self) -> usize {
        self.ports
    }

    /// Size of agent k's action set: movements for the active UAV, movements × ports for a
    /// passive one.
    pub fn count(&self, agent: usize) -> usize {
        if agent == 0 {
            self.movements()
        } else {
            self.movements() * self.ports
        }
    }

    pub fn decode(&self, agent: usize, action: u64) -> Result<Action, ActionError> {
        let count = self.count(agent);
        if action >= count as u64 {
            return Err(ActionError {
                agent,
                action,
                count,
            });
        }
        let a = action as usize;
        let (movement, port) = if agent == 0 {
            (a, None)
        } else {
            (a / self.ports, Some(a % self.ports))
        };
        Ok(Action {
            heading_change: movement / self.climbs.len(),
            climb: movement % self.climbs.len(),
            port,
        })
    }

    pub fn encode(&self, action: Action) -> u64 {
        let movement = action.heading_change * self.climbs.len() + action.climb;
        match action.port {
            None => movement as u64,
            Some(n) => (movement * self.ports + n) as u64,
        }
    }

    /// Applies an action's movement to a UAV for one slot.
    pub fn apply(&self, uav: &UavState, action: Action, speed: f64, dt: f64) -> UavState {
        let heading = wrap_angle(uav.heading + self.heading_changes[action.heading_change]);
        let climb = self.climbs[action.climb];
        UavState {
            position: advance(uav.position, heading, climb, speed, dt),
            heading,
            climb,
        }
    }

    /// The movement index that keeps the heading and flies level, if the sets hold one.
    pub fn straight_level(&self) -> Option<(usize, usize)> {
        let h = self.heading_changes.iter().position(|&x| x == 0.0)?;
        let c = self.climbs.iter().position(|&x| x == 0.0)?;
        Some((h, c))
    }

    /// The movement closest to straight and level: [`Self::straight_level`] where the sets
    /// hold it, else the smallest heading change and climb (the first of equal ones).
    pub fn closest_to_level(&self) -> (usize, usize) {
        self.straight_level().unwrap_or_else(|| {
            (
                nearest(&self.heading_changes, 0.0),
                nearest(&self.climbs, 0.0),
            )
        })
    }

    pub fn heading_changes(&self) -> &[f64] {
        &self.heading_changes
    }

    pub fn climbs(&self) -> &[f64] {
        &self.climbs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_protocol::RunConfig;

    fn space() -> ActionSpace {
        let c = RunConfig::default_preset();
        ActionSpace::new(&c.motion, c.fas.ports)
    }

    #[test]
    fn motion_step_matches_hand_values() {
        // ψ = 30°, θ = 30°, v = 5 m/s, Δt = 1 s:
        // Δq = 5·[cos30·cos30, sin30·cos30, sin30] = [3.75, 2.1650635, 2.5].
        let q = advance(
            Vec3::new(100.0, 200.0, 300.0),
            30f64.to_radians(),
            30f64.to_radians(),
            5.0,
            1.0,
        );
        assert!((q - Vec3::new(103.75, 202.165_063_509_461_1, 302.5)).norm() < 1e-9);
    }

    #[test]
    fn action_counts_follow_the_model() {
        let s = space();
        assert_eq!(s.movements(), 25);
        assert_eq!(s.count(0), 25);
        assert_eq!(s.count(3), 25 * 32);
    }

    #[test]
    fn decode_inverts_encode() {
        let s = space();
        for agent in [0usize, 1] {
            for a in 0..s.count(agent) as u64 {
                assert_eq!(s.encode(s.decode(agent, a).unwrap()), a);
            }
        }
        // m = 5·i_Δψ + i_θ, a = m·N + n.
        let a = s.decode(2, (5 * 3 + 1) * 32 + 7).unwrap();
        assert_eq!(
            a,
            Action {
                heading_change: 3,
                climb: 1,
                port: Some(7)
            }
        );
    }

    #[test]
    fn out_of_range_action_is_refused() {
        let s = space();
        let e = s.decode(0, 25).unwrap_err();
        assert_eq!(e.count, 25);
        assert!(e.to_string().contains("0..25"));
        assert!(s.decode(1, 800).is_err());
    }

    #[test]
    fn heading_change_accumulates_and_climb_is_absolute() {
        let s = space();
        let uav = UavState {
            position: Vec3::zeros(),
            heading: 170f64.to_radians(),
            climb: 0.5,
        };
        // Δψ = +30° (index 3), θ = -60° (index 0).
        let next = s.apply(
            &uav,
            Action {
                heading_change: 3,
                climb: 0,
                port: None,
            },
            5.0,
            1.0,
        );
        assert!((next.heading - (-160f64).to_radians()).abs() < 1e-12);
        assert!((next.climb - (-60f64).to_radians()).abs() < 1e-12);
        assert!(((next.position - uav.position).norm() - 5.0).abs() < 1e-12);
        assert!((next.position.z + 5.0 * 60f64.to_radians().sin()).abs() < 1e-12);
    }
}
