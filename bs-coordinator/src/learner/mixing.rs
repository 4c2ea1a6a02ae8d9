//! How a scheme combines the agents' values into `Q_G`.

use armarl_nn::{Module, Param, Real};
use armarl_protocol::config::Algo;
use rand_chacha::ChaCha8Rng;

use super::BsConfig;
use super::coordinator::Coordinator;
use super::mixer::Mixer;

/// How the agents' values are combined into `Q_G`.
#[derive(Debug, Clone, PartialEq)]
pub enum Mixing<T> {
    /// `ar` and its agent ablations: the mixer conditioned on the coordinator's Ω_t.
    Attention {
        coordinator: Box<Coordinator<T>>,
        mixer: Mixer<T>,
    },
    /// `no_transformer`: the mixer conditioned on the concatenated current χ.
    Concat { mixer: Mixer<T> },
    /// `vd`: `Q_G = Σ_k Q_k`.
    Sum,
    /// `iql`: no mixing; each agent's own TD loss on the shared reward.
    Independent,
}

impl<T: Real> Mixing<T> {
    pub fn new(c: &BsConfig, rng: &mut ChaCha8Rng) -> Self {
        match c.algo {
            Algo::Ar
            | Algo::NoRnn
            | Algo::NoFas
            | Algo::Heuristic
            | Algo::HeuristicLevel
            | Algo::Straight
            | Algo::Oracle
            | Algo::OracleIndependent => Self::Attention {
                coordinator: Box::new(Coordinator::new("coordinator", &c.shape, rng)),
                mixer: Mixer::new("mixer", c.shape.agents, c.shape.dim, c.embed, rng),
            },
            Algo::NoTransformer => Self::Concat {
                mixer: Mixer::new(
                    "mixer",
                    c.shape.agents,
                    c.shape.agents * c.shape.chi_dim,
                    c.embed,
                    rng,
                ),
            },
            Algo::Vd => Self::Sum,
            Algo::Iql => Self::Independent,
        }
    }
}

impl<T: Real> Module<T> for Mixing<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        match self {
            Self::Attention { coordinator, mixer } => {
                coordinator.visit(f);
                mixer.visit(f);
            }
            Self::Concat { mixer } => mixer.visit(f),
            Self::Sum | Self::Independent => {}
        }
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        match self {
            Self::Attention { coordinator, mixer } => {
                coordinator.visit_mut(f);
                mixer.visit_mut(f);
            }
            Self::Concat { mixer } => mixer.visit_mut(f),
            Self::Sum | Self::Independent => {}
        }
    }
}
