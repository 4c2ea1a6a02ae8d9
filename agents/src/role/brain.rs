//! What decides the agent's actions: a learner's networks or a reference policy; built
//! from the options (a resumed learner loads its checkpoint), saved at each epoch boundary.

use std::path::{Path, PathBuf};

use armarl_nn::checkpoint::{CheckpointError, TensorSet};
use armarl_protocol::RunConfig;

use super::{AgentKind, AgentRoleError, AgentRoleOptions, checkpoint_path};
use crate::agent::{Agent, AgentConfig};
use crate::network::NetKind;
use armarl_sim_world::policy::{HeuristicPolicy, LEVEL_RULE_DB, PortRule, StraightPolicy};

pub(super) enum Brain {
    Learner(Box<Agent<f32>>),
    Heuristic(Box<HeuristicPolicy>),
    Straight(Box<StraightPolicy>),
    /// Plays the oracle advice the world sends with each observation.
    Oracle,
}

impl Brain {
    /// The brain `options.kind` names, with the agent's config: a learner resumes from its
    /// checkpoint of `options.resume_epoch` and starts from `options.networks`.
    pub(super) fn new(
        c: &RunConfig,
        options: &AgentRoleOptions,
    ) -> Result<(Self, AgentConfig), AgentRoleError> {
        let index = options.index;
        let config = agent_config(c, index, options.kind);
        let brain =
            match options.kind {
                AgentKind::Heuristic => Brain::Heuristic(Box::new(HeuristicPolicy::new(c, index))),
                AgentKind::HeuristicLevel => Brain::Heuristic(Box::new(
                    HeuristicPolicy::with_ports(c, index, PortRule::Level(LEVEL_RULE_DB)),
                )),
                AgentKind::Straight => Brain::Straight(Box::new(StraightPolicy::new(c, index))),
                AgentKind::Oracle => Brain::Oracle,
                AgentKind::Gru | AgentKind::Mlp => {
                    let mut a = Box::new(Agent::new(config.clone()));
                    if let Some(epoch) = options.resume_epoch {
                        a.load(&own_checkpoint(options, epoch)?)?;
                        tracing::info!(agent = index, epoch, steps = a.steps, "resumed");
                    }
                    if let Some(file) = &options.networks {
                        a.load_networks(file)?;
                        tracing::info!(agent = index, file = %file.display(), "networks loaded");
                    }
                    Brain::Learner(a)
                }
            };
        Ok((brain, config))
    }
}

/// What agent `index` of a run of `c` is built from as a `kind`: a learner's networks
/// are the kind's (GRU or MLP).
pub fn agent_config(c: &RunConfig, index: usize, kind: AgentKind) -> AgentConfig {
    let mut config = AgentConfig::from_run(c, index);
    match kind {
        AgentKind::Gru => config.kind = NetKind::Gru,
        AgentKind::Mlp => config.kind = NetKind::Mlp,
        AgentKind::Heuristic
        | AgentKind::HeuristicLevel
        | AgentKind::Straight
        | AgentKind::Oracle => {}
    }
    config
}

/// This agent's checkpoint of `epoch`; an error without a checkpoint folder.
pub(super) fn own_checkpoint(
    options: &AgentRoleOptions,
    epoch: u64,
) -> Result<PathBuf, AgentRoleError> {
    options
        .checkpoint_dir
        .as_deref()
        .map(|d| checkpoint_path(d, epoch, options.index))
        .ok_or(AgentRoleError::NoCheckpointDir {
            index: options.index,
            what: "resuming",
        })
}

/// Saves what the agent carries over an epoch boundary; a reference policy has no networks
/// and writes its kind only (so that a resumed run restarts the same kind).
pub(super) fn save(brain: &Brain, path: &Path, index: usize) -> Result<(), CheckpointError> {
    let reference = match brain {
        Brain::Learner(a) => return a.save(path),
        Brain::Heuristic(p) => match p.port_rule() {
            PortRule::Strongest => AgentKind::Heuristic,
            PortRule::Level(_) => AgentKind::HeuristicLevel,
        },
        Brain::Straight(_) => AgentKind::Straight,
        Brain::Oracle => AgentKind::Oracle,
    };
    let mut set = TensorSet::new();
    set.add_metadata("kind", reference.name());
    set.add_metadata("agent_index", &index.to_string());
    for (k, v) in armarl_protocol::config::schema::Record::current().metadata() {
        set.add_metadata(k, &v);
    }
    set.save(path)
}

impl Brain {
    /// Training steps acted and ε after them.
    pub(super) fn progress(&self) -> (u64, f64) {
        match self {
            Brain::Learner(a) => (a.steps, a.epsilon()),
            Brain::Heuristic(_) | Brain::Straight(_) | Brain::Oracle => (0, 0.0),
        }
    }
}
