//! The discrete action sets: what an action index means to the world and to an agent.
//!
//! The heading ψ is carried from slot to slot and an action changes it by one of the
//! allowed heading changes; the climb angle θ is chosen absolutely. A passive UAV's action
//! also selects its FAS port: the joint index is `a = m·N + n` with the movement index
//! `m = i_Δψ · |θ set| + i_θ`. How a movement moves a UAV is the world's
//! (`armarl_sim_world::motion`).

use crate::config::Motion;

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
