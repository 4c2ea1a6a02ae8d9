//! Whether checkpoints load into this armarl under a run's config, as its roles would load
//! them: a resumed run folder's, an unfinished run of an experiment's, a swap's. What does
//! not load is refused before a process starts, naming the armarl that wrote it and this
//! one.

use std::path::{Path, PathBuf};

use armarl_agents::agent::Agent;
use armarl_agents::role::{AgentKind, agent_config, checkpoint_kind, checkpoint_path};
use armarl_bs_coordinator::learner::{BsConfig, BsLearner};
use armarl_bs_coordinator::role::checkpoint_path as bs_checkpoint_path;
use armarl_nn::checkpoint::Checkpoint;
use armarl_protocol::RunConfig;
use armarl_protocol::config::schema::{Reading, Record, this_armarl};
use armarl_protocol::run_dir::RunDir;

/// A checkpoint that does not load, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Misfit {
    pub path: PathBuf,
    pub why: String,
}

impl std::fmt::Display for Misfit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} (the file was written by {})",
            self.why,
            written_by(&self.path)
        )
    }
}

/// Who wrote a checkpoint, as its metadata says.
pub fn written_by(path: &Path) -> String {
    Checkpoint::open(path)
        .ok()
        .and_then(|ck| Record::from_metadata(|k| ck.metadata(k)))
        .map_or_else(
            || "an armarl before the version record".into(),
            |r| r.describe(),
        )
}

fn misfit(path: &Path, e: impl Into<anyhow::Error>) -> Misfit {
    Misfit {
        path: path.to_path_buf(),
        why: format!("{:#}", e.into()),
    }
}

/// Loads every checkpoint of `epoch` in run folder `dir` as the roles of a run of `c`
/// would: each learning agent's whole state and, when the scheme learns, the BS's.
pub fn epoch_fits(c: &RunConfig, dir: &Path, epoch: u64) -> Result<(), Misfit> {
    let checkpoints = RunDir::new(dir).checkpoints();
    for index in 0..c.uav_count() {
        let path = checkpoint_path(&checkpoints, epoch, index);
        let kind = checkpoint_kind(&path).map_err(|e| misfit(&path, e))?;
        if kind.learns() {
            let mut agent = Agent::<f32>::new(agent_config(c, index, kind));
            agent.load(&path).map_err(|e| misfit(&path, e))?;
        }
    }
    if c.learning.algo.learns() {
        let path = bs_checkpoint_path(&checkpoints, epoch);
        let mut learner = BsLearner::<f32>::new(BsConfig::from_run(c));
        learner.load(&path).map_err(|e| misfit(&path, e))?;
    }
    Ok(())
}

/// Loads the networks of `file` into agent `index` of a run of `c` as a `kind`, as a
/// replacement swapped in with them would.
pub fn networks_fit(
    c: &RunConfig,
    index: usize,
    kind: AgentKind,
    file: &Path,
) -> Result<(), Misfit> {
    if kind.learns() {
        let mut agent = Agent::<f32>::new(agent_config(c, index, kind));
        agent.load_networks(file).map_err(|e| misfit(file, e))?;
    }
    Ok(())
}

/// Why run folder `dir`, written as `reading` says, cannot be resumed here, and what to do.
pub fn resume_refusal(dir: &Path, reading: &Reading, why: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{} cannot be resumed by this armarl: it was made by {}, and this is {}; {why}\n\
         Nothing was changed. Resume it with the armarl that made it, or train it afresh \
         from its config, which means here what it meant when it was written: \
         `armarl train --config {} --out NEW_DIR`",
        dir.display(),
        reading.describe(),
        this_armarl(),
        RunDir::new(dir).config().display()
    )
}
