//! What an agent is built from: its part of the run config.

use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, MovementMode, QHead, Split};
use armarl_protocol::contract::actions::{Action, ActionSpace};
use armarl_protocol::contract::observation::ObservationLayout;

use crate::network::{Head, LevelStart, NetKind};

/// Everything an agent needs to know, derived from the run config and its index.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentConfig {
    pub index: usize,
    pub kind: NetKind,
    pub obs_dim: usize,
    /// How the network scores the actions it chooses from.
    pub head: Head,
    /// With `no_fas`, a passive agent learns only its movement and its port is drawn
    /// uniformly from this many ports each slot.
    pub random_ports: Option<usize>,
    /// With `learning.movement = "straight"`, the movement every action of this agent
    /// takes (the network then scores its ports only, or nothing for the active UAV), and
    /// the port count that strides the wire's joint index.
    pub fixed_movement: Option<FixedMovement>,
    /// Where the port gains start in the observation, when the factorised head adds each
    /// port's own gain to its value (`learning.shared_port_scorer`).
    pub port_gain: Option<usize>,
    /// With the shared port scorer, also its learned level term (`learning.port_level`),
    /// started as `learning.port_level_start_db` and `_weight` say.
    pub port_level: Option<LevelStart>,
    pub hidden: usize,
    pub slots: usize,
    pub lr: f64,
    pub grad_clip: f64,
    pub eps_start: f64,
    pub eps_end: f64,
    pub eps_anneal_steps: u64,
    pub buffer_episodes: usize,
    pub seed: u64,
    /// With `learning.split = "acting"`: while acting a training episode, the agent also
    /// steps its target network and keeps what both networks gave each slot, the values an
    /// update's tensors hold, for the BS.
    pub acting_split: bool,
}

impl AgentConfig {
    pub fn from_run(c: &RunConfig, index: usize) -> Self {
        let layout = ObservationLayout::new(c);
        let space = ActionSpace::new(&c.motion, c.fas.ports);
        let no_fas = c.learning.algo == Algo::NoFas && index > 0;
        let l = &c.learning;
        let fixed_movement = (l.movement == MovementMode::Straight).then(|| {
            let (heading_change, climb) = space.closest_to_level();
            FixedMovement {
                movement: space.encode(Action {
                    heading_change,
                    climb,
                    port: None,
                }),
                ports: if index == 0 { 1 } else { space.ports() as u64 },
            }
        });
        let movements = if fixed_movement.is_some() {
            1
        } else {
            space.movements()
        };
        let head = if index == 0 || no_fas {
            Head::Joint { actions: movements }
        } else {
            match l.q_head {
                QHead::Joint => Head::Joint {
                    actions: movements * space.ports(),
                },
                QHead::Factorised => Head::Factorised {
                    movements,
                    ports: space.ports(),
                },
            }
        };
        Self {
            index,
            kind: if l.algo == Algo::NoRnn {
                NetKind::Mlp
            } else {
                NetKind::Gru
            },
            obs_dim: layout.len(index),
            head,
            random_ports: no_fas.then_some(c.fas.ports),
            fixed_movement,
            port_gain: match head {
                Head::Factorised { .. } if l.shared_port_scorer => layout.port_gains_offset(),
                _ => None,
            },
            port_level: l.port_level.then_some(LevelStart {
                level_db: l.port_level_start_db,
                weight: l.port_level_start_weight,
            }),
            hidden: l.hidden,
            slots: c.motion.episode_slots,
            lr: l.lr,
            grad_clip: l.grad_clip,
            eps_start: l.eps_start,
            eps_end: l.eps_end,
            eps_anneal_steps: l.eps_anneal_steps,
            buffer_episodes: l.buffer_episodes,
            seed: c.seeds.seed,
            acting_split: l.split == Split::Acting,
        }
    }

    /// ε after `steps` training steps: linear from `eps_start` to `eps_end`.
    pub fn epsilon(&self, steps: u64) -> f64 {
        if self.eps_anneal_steps == 0 || steps >= self.eps_anneal_steps {
            return self.eps_end;
        }
        let f = steps as f64 / self.eps_anneal_steps as f64;
        self.eps_start + (self.eps_end - self.eps_start) * f
    }
}

/// The movement of a learner whose movement is frozen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedMovement {
    pub movement: u64,
    /// The stride of the wire's joint index `m·N + n`: a passive UAV's port count, 1 for
    /// the active UAV (whose network then has the one action 0).
    pub ports: u64,
}
