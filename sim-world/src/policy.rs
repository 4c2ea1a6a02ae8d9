//! Policies that need no learning: the uniformly random reference, and the classical
//! heuristic every learned scheme must beat.

use crate::Vec3;
use crate::link::LinkModel;
use crate::motion::{Action, ActionSpace, Moves};
use crate::observe::{Features, ObservationLayout};
use crate::streams::stream;
use armarl_protocol::RunConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Domain of the agents' action streams (separate from every world stream).
const ACTION_DOMAIN: u64 = 0x4143_5449_4F4E_0001;

/// Picks every action uniformly from the agent's action set, from a stream seeded by the
/// run seed and the agent's index, so that a run is repeatable and agents do not share
/// draws.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    actions: u64,
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    pub fn new(seed: u64, agent: usize, action_count: usize) -> Self {
        Self {
            actions: action_count.max(1) as u64,
            rng: stream(seed, ACTION_DOMAIN, agent as u64, 0),
        }
    }

    pub fn act(&mut self) -> u64 {
        self.rng.random_range(0..self.actions)
    }
}

/// Domain of the heuristic's port draws (used only when it sees no channel gains).
const HEURISTIC_DOMAIN: u64 = 0x4845_5552_4953_5443;

/// How far from the target the heuristic's formation holds each UAV, in units of `L_min`.
/// Prop. 1 favours `L_min` itself; the margin keeps the UAVs clear of it while the BS's
/// estimate is metres off.
pub const FORMATION_MARGIN: f64 = 3.0;

/// MODEL.md's `heuristic`: every UAV flies toward its place in a formation around the BS's
/// latest estimate of the target, at `FORMATION_MARGIN · L_min` from it on its own bearing
/// — each UAV closes in on its own side, so the formation keeps the angular spread the UAVs
/// start with — choosing each slot the movement that brings it closest; a passive UAV takes
/// its own strongest port. (Places on a tetrahedron's vertices assigned by index sent UAVs
/// across the target's neighbourhood to the far side: 77.6 m² against 49.2 m² on the
/// default config's 100 final evaluation episodes, `armarl train --algo heuristic`.)
#[derive(Debug, Clone)]
pub struct HeuristicPolicy {
    index: usize,
    ports: PortRule,
    actions: ActionSpace,
    layout: ObservationLayout,
    link: LinkModel,
    box_min: Vec3,
    box_max: Vec3,
    speed: f64,
    dt: f64,
    radius: f64,
    rng: ChaCha8Rng,
}

/// How a passive UAV of the heuristic picks its FAS port.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PortRule {
    /// Its own strongest port (MODEL.md's heuristic).
    Strongest,
    /// The port whose received gain is nearest this level (dB): one UAV's strong report
    /// then leaves the others room on the shared band, with no word between them.
    Level(f64),
}

/// The level of the `heuristic_level` reference (dB): the fixed level that served the
/// UAVs best on straight flight (`bs-coordinator/examples/coordination_gap.rs
/// --equilibria`, tuning seed 1), and where the learners' port scorer starts
/// (`learning.port_level_start_db`).
pub const LEVEL_RULE_DB: f64 = -110.0;

impl HeuristicPolicy {
    /// MODEL.md's heuristic: the formation, each passive UAV on its strongest port.
    pub fn new(c: &RunConfig, index: usize) -> Self {
        Self::with_ports(c, index, PortRule::Strongest)
    }

    /// The formation with the port rule `ports` (without per-port gains in the
    /// observation, `csi = "paths"` takes the strongest port and `"aod"` a random one).
    pub fn with_ports(c: &RunConfig, index: usize, ports: PortRule) -> Self {
        Self {
            index,
            ports,
            actions: ActionSpace::new(&c.motion, c.fas.ports),
            layout: ObservationLayout::new(c),
            link: LinkModel::new(&c.report, &c.fas),
            box_min: Vec3::from(c.geometry.box_min),
            box_max: Vec3::from(c.geometry.box_max),
            speed: c.motion.uav_speed_mps,
            dt: c.motion.slot_s,
            radius: FORMATION_MARGIN * c.constraints.l_min_m,
            rng: stream(c.seeds.seed, HEURISTIC_DOMAIN, index as u64, 0),
        }
    }

    /// How this UAV picks its port.
    pub fn port_rule(&self) -> PortRule {
        self.ports
    }

    /// Where this UAV's place in the formation around `estimate` is: on its own bearing from
    /// the estimate, seen from `own`.
    pub fn formation_point(&self, estimate: Vec3, own: Vec3) -> Vec3 {
        let dir = {
            let d = own - estimate;
            if d.norm() > 0.0 {
                d.normalize()
            } else {
                Vec3::new(1.0, 0.0, 0.0)
            }
        };
        let margin = Vec3::repeat(1.0);
        (estimate + self.radius * dir)
            .sup(&(self.box_min + margin))
            .inf(&(self.box_max - margin))
    }

    /// The action for this slot's observation, given the BS's latest target estimate.
    pub fn act(&mut self, obs: &[f32], estimate: Vec3) -> u64 {
        let size = self.box_max - self.box_min;
        let me = self.layout.read_kinematics(obs, self.box_min, size);
        let goal = self.formation_point(estimate, me.position);
        let mut best = (f64::INFINITY, 0, 0);
        for h in 0..self.actions.heading_changes().len() {
            for c in 0..self.actions.climbs().len() {
                let a = Action {
                    heading_change: h,
                    climb: c,
                    port: None,
                };
                let next = self.actions.apply(&me, a, self.speed, self.dt);
                let d = (next.position - goal).norm();
                if d < best.0 {
                    best = (d, h, c);
                }
            }
        }
        let port = if self.index == 0 {
            None
        } else {
            let seen = match self.ports {
                PortRule::Level(db) => self.layout.level_port(obs, db),
                PortRule::Strongest => None,
            }
            .or_else(|| self.layout.best_port(obs, &self.link));
            Some(seen.unwrap_or_else(|| self.rng.random_range(0..self.actions.ports())))
        };
        self.actions.encode(Action {
            heading_change: best.1,
            climb: best.2,
            port,
        })
    }
}

/// The `straight` reference: every UAV keeps its heading, flies level and (a passive UAV)
/// takes its own strongest port of the slot — what a scheme gets without learning to move.
/// The same choice as `crate::planner::straight_actions`, made from the agent's
/// own observation.
#[derive(Debug, Clone)]
pub struct StraightPolicy {
    index: usize,
    actions: ActionSpace,
    layout: ObservationLayout,
    link: LinkModel,
    movement: (usize, usize),
    rng: ChaCha8Rng,
}

impl StraightPolicy {
    pub fn new(c: &RunConfig, index: usize) -> Self {
        let actions = ActionSpace::new(&c.motion, c.fas.ports);
        Self {
            index,
            // A movement set without "keep heading, fly level" has no straight flight: the
            // smallest turn and climb the sets hold.
            movement: actions.closest_to_level(),
            actions,
            layout: ObservationLayout::new(c),
            link: LinkModel::new(&c.report, &c.fas),
            rng: stream(c.seeds.seed, HEURISTIC_DOMAIN, index as u64, 1),
        }
    }

    pub fn act(&mut self, obs: &[f32]) -> u64 {
        let port = (self.index > 0).then(|| {
            self.layout
                .best_port(obs, &self.link)
                .unwrap_or_else(|| self.rng.random_range(0..self.actions.ports()))
        });
        self.actions.encode(Action {
            heading_change: self.movement.0,
            climb: self.movement.1,
            port,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covers_the_action_set_uniformly_and_repeatably() {
        let mut p = RandomPolicy::new(3, 1, 800);
        let mut counts = vec![0u32; 800];
        let draws: Vec<u64> = (0..80_000).map(|_| p.act()).collect();
        for &a in &draws {
            counts[a as usize] += 1;
        }
        // Expected 100 per action; 6 standard deviations is ±60.
        assert!(
            counts.iter().all(|&c| (40..=160).contains(&c)),
            "{:?}",
            counts.iter().min()
        );
        let mut again = RandomPolicy::new(3, 1, 800);
        assert!(draws.iter().all(|&a| a == again.act()));
        let mut other_agent = RandomPolicy::new(3, 2, 800);
        let other: Vec<u64> = (0..20).map(|_| other_agent.act()).collect();
        assert_ne!(other, draws[..20]);
    }

    #[test]
    fn the_level_rule_takes_the_port_nearest_the_level_and_flies_the_same_formation() {
        use crate::observe::gain_db;
        use crate::{World, WorldParams};
        use armarl_protocol::ids::EpisodeId;
        let c = RunConfig::default_preset();
        let params = WorldParams::new(&c).unwrap();
        let mut levels_differ = false;
        for episode in 0..4 {
            let world = World::new(params.clone(), 1, EpisodeId::train(episode));
            let estimate = Vec3::from(c.geometry.target_start);
            for (k, o) in world.observations().iter().enumerate().skip(1) {
                let space = &world.params().actions;
                let strongest = HeuristicPolicy::new(&c, k).act(o, estimate);
                let level = HeuristicPolicy::with_ports(&c, k, PortRule::Level(LEVEL_RULE_DB))
                    .act(o, estimate);
                let (s, l) = (
                    space.decode(k, strongest).unwrap(),
                    space.decode(k, level).unwrap(),
                );
                assert_eq!((s.heading_change, s.climb), (l.heading_change, l.climb));
                let ch = &world.state().channels[k - 1];
                let off = |n: usize| (gain_db(ch.port_gain[n]) - LEVEL_RULE_DB).abs();
                let chosen = l.port.unwrap();
                // The nearest by the true gains, up to the observation's f32 rounding.
                assert!(
                    (0..c.fas.ports).all(|n| off(chosen) <= off(n) + 1e-3),
                    "agent {k}: port {chosen} is {} dB off",
                    off(chosen)
                );
                levels_differ |= l.port != s.port;
            }
        }
        assert!(levels_differ, "the rule never left the strongest port");
    }

    #[test]
    fn heuristic_flies_toward_its_formation_place_and_takes_its_best_port() {
        use crate::{World, WorldParams};
        use armarl_protocol::ids::EpisodeId;
        let c = RunConfig::default_preset();
        let world = World::new(WorldParams::new(&c).unwrap(), 1, EpisodeId::train(0));
        let obs = world.observations();
        let estimate = Vec3::from(c.geometry.target_start);
        for (k, o) in obs.iter().enumerate() {
            let mut h = HeuristicPolicy::new(&c, k);
            let a = h.act(o, estimate);
            let space = &world.params().actions;
            let decoded = space.decode(k, a).unwrap();
            let me = world.state().uavs[k];
            let next = space.apply(&me, decoded, 5.0, 1.0);
            let goal = h.formation_point(estimate, me.position);
            // No movement of the set gets closer to the goal than the chosen one.
            for m in 0..space.movements() as u64 {
                let other = space.apply(&me, space.decode(0, m).unwrap(), 5.0, 1.0);
                assert!((next.position - goal).norm() <= (other.position - goal).norm() + 1e-9);
            }
            if k > 0 {
                assert_eq!(
                    decoded.port,
                    Some(world.state().channels[k - 1].best_port())
                );
                assert!(((goal - estimate).norm() - 60.0).abs() < 1e-9);
                // On its own side: the place lies on the UAV's bearing from the estimate.
                let own = (me.position - estimate).normalize();
                assert!((goal - estimate).normalize().dot(&own) > 1.0 - 1e-9);
            }
        }
    }
}
