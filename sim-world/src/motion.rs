//! Controlled-UAV motion (eq. UAV 3D Motion): how an action of the action set (the
//! world↔agent contract, `armarl_protocol::contract::actions`, re-exported here) moves a
//! UAV.

pub use armarl_protocol::contract::Vec3;
pub use armarl_protocol::contract::actions::{Action, ActionError, ActionSpace, nearest};
use serde::{Deserialize, Serialize};

use crate::units::wrap_angle;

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

/// A movement applied to a UAV: the world's side of the action set.
pub trait Moves {
    /// Applies an action's movement to a UAV for one slot.
    fn apply(&self, uav: &UavState, action: Action, speed: f64, dt: f64) -> UavState;
}

impl Moves for ActionSpace {
    fn apply(&self, uav: &UavState, action: Action, speed: f64, dt: f64) -> UavState {
        let heading = wrap_angle(uav.heading + self.heading_changes()[action.heading_change]);
        let climb = self.climbs()[action.climb];
        UavState {
            position: advance(uav.position, heading, climb, speed, dt),
            heading,
            climb,
        }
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
