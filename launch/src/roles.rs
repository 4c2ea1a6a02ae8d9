//! One entry point for every role, used by the role processes (`armarl world`, `armarl
//! agent`, `armarl bs`) and by the in-process mode's threads alike: open the wire, run the
//! role's library code, write what it sent to `comm/<role>.csv`.

use std::path::{Path, PathBuf};

use armarl_agents::role::{AgentKind, AgentRoleOptions};
use armarl_bs_coordinator::role::BsRoleOptions;
use armarl_protocol::RunConfig;
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::run_dir::RunDir;
use armarl_protocol::transport::{Relay, Shutdown, Transport, Wire};

use crate::comm::write_comm_part;

/// Which role, with its own options.
#[derive(Debug, Clone)]
pub enum Role {
    World,
    Agent(AgentSpec),
    Bs,
}

/// How one agent process is started: the launcher's plan of it and, as `clap::Args`, the
/// `armarl agent` process's own flags ([`AgentSpec::to_args`] writes them back).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct AgentSpec {
    /// Which UAV (0 is the active radar UAV).
    #[arg(long)]
    pub index: usize,
    /// gru | mlp | heuristic | straight | oracle
    #[arg(long, value_parser = parse_kind)]
    pub kind: AgentKind,
    /// Said in the hello: [`armarl_protocol::PROTOCOL_VERSION`] except in refusal tests.
    #[arg(long, default_value_t = armarl_protocol::PROTOCOL_VERSION)]
    pub hello_version: u32,
    /// Its number among the processes started for this index within one cluster.
    #[arg(long, default_value_t = 0)]
    pub instance: u32,
    /// Joins a running cluster to replace the agent of its index (`armarl swap`).
    #[arg(long)]
    pub replace: bool,
    /// Networks to start from (a checkpoint file).
    #[arg(long, value_name = "FILE")]
    pub networks: Option<PathBuf>,
    /// Another config file than the run's (a swapped-in agent built for another setup):
    /// the process is started with it as its `--config`.
    #[arg(skip)]
    pub config: Option<PathBuf>,
    /// Fault injection (tests): a NaN in the forward tensors of this update.
    #[arg(long, value_name = "U")]
    pub poison_update: Option<u64>,
    /// Fault injection (tests): the role panics when asked for this update.
    #[arg(long, value_name = "U")]
    pub panic_update: Option<u64>,
}

/// The agent kind named `s`, or an error listing every kind.
pub(crate) fn parse_kind(s: &str) -> Result<AgentKind, String> {
    AgentKind::parse(s).ok_or_else(|| {
        let kinds: Vec<&str> = AgentKind::ALL.iter().map(|k| k.name()).collect();
        format!("not an agent kind ({})", kinds.join(" | "))
    })
}

impl AgentSpec {
    pub fn new(index: usize, kind: AgentKind) -> Self {
        Self {
            index,
            kind,
            hello_version: armarl_protocol::PROTOCOL_VERSION,
            instance: 0,
            replace: false,
            networks: None,
            config: None,
            poison_update: None,
            panic_update: None,
        }
    }

    /// The `armarl agent` flags that start this agent (all but `config`, which is the
    /// process's `--config`).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--index".to_string(),
            self.index.to_string(),
            "--kind".into(),
            self.kind.name().into(),
            "--instance".into(),
            self.instance.to_string(),
        ];
        if self.hello_version != armarl_protocol::PROTOCOL_VERSION {
            v.extend(["--hello-version".into(), self.hello_version.to_string()]);
        }
        if self.replace {
            v.push("--replace".into());
        }
        if let Some(n) = &self.networks {
            v.extend(["--networks".into(), n.display().to_string()]);
        }
        if let Some(u) = self.poison_update {
            v.extend(["--poison-update".into(), u.to_string()]);
        }
        if let Some(u) = self.panic_update {
            v.extend(["--panic-update".into(), u.to_string()]);
        }
        v
    }

    /// The agent library's options for this agent, with its checkpoints under the run
    /// folder `out` and (unless it is a replacement) resuming after `resume_epoch`.
    pub fn options(&self, out: Option<&Path>, resume_epoch: Option<u64>) -> AgentRoleOptions {
        AgentRoleOptions {
            hello_version: self.hello_version,
            instance: self.instance,
            replace: self.replace,
            networks: self.networks.clone(),
            poison_update: self.poison_update,
            panic_update: self.panic_update,
            resume_epoch: resume_epoch.filter(|_| !self.replace),
            checkpoint_dir: out.map(|o| RunDir::new(o).checkpoints()),
            ..AgentRoleOptions::new(self.index, self.kind)
        }
    }
}

impl Role {
    /// The role's name in file names and logs.
    pub fn name(&self) -> String {
        match self {
            Role::World => "world".into(),
            Role::Agent(a) => format!("agent-{}", a.index),
            Role::Bs => armarl_protocol::wire::names::BS_NODE.into(),
        }
    }
}

/// How a role ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoleEnd {
    Finished,
    /// Stopped by a signal or the launcher before the run was done.
    Stopped,
}

/// A role that failed: its error, and whether the launcher starts it again.
#[derive(Debug)]
pub struct RoleFailure {
    pub error: anyhow::Error,
    /// [`Disposition::Fatal`] or [`Disposition::Restart`] (a stop is not a failure).
    pub disposition: Disposition,
}

/// Runs `role` of run `run` with results under `out` (if any), continuing after epoch
/// `resume_epoch`'s checkpoints if given; with `relay`, its services cross hosts.
pub fn run_role<S: Transport>(
    role: &Role,
    c: &RunConfig,
    run: RunId,
    out: Option<&Path>,
    resume_epoch: Option<u64>,
    shutdown: Shutdown,
    relay: Option<&std::sync::Arc<Relay>>,
) -> Result<RoleEnd, RoleFailure> {
    let failed = |error: anyhow::Error, disposition| RoleFailure {
        error: error.context(format!("{} failed", role.name())),
        disposition,
    };
    let wire = Wire::<S>::open_relayed(run, &role.name(), shutdown, relay).map_err(|e| {
        let d = e.disposition();
        failed(e.into(), d)
    })?;
    // Each role's error says what becomes of it, before it is only a message.
    fn typed<E: std::error::Error + Send + Sync + 'static>(
        r: Result<(), E>,
        disposition: impl Fn(&E) -> Disposition,
    ) -> Result<(), (anyhow::Error, Disposition)> {
        r.map_err(|e| {
            let d = disposition(&e);
            (anyhow::Error::from(e), d)
        })
    }
    let result = match role {
        Role::World => typed(armarl_sim_world::role::run(c, &wire), |e| e.disposition()),
        Role::Agent(a) => typed(
            armarl_agents::role::run(c, &wire, &a.options(out, resume_epoch)),
            |e| e.disposition(),
        ),
        Role::Bs => {
            let options = BsRoleOptions {
                run_dir: out.map(Path::to_path_buf),
                resume_epoch,
            };
            typed(
                armarl_bs_coordinator::role::run(c, &wire, &options).map(|_| ()),
                |e| e.disposition(),
            )
        }
    };
    if let Some(out) = out {
        write_comm_part(out, &role.name(), &wire.comm().rows())
            .map_err(|e| failed(e, Disposition::Restart))?;
    }
    match result {
        Ok(()) => Ok(RoleEnd::Finished),
        Err((_, Disposition::Stopped)) => Ok(RoleEnd::Stopped),
        Err((e, d)) => Err(failed(e, d)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Agent {
        #[command(flatten)]
        spec: AgentSpec,
    }

    #[test]
    fn an_agent_spec_starts_a_process_that_parses_back_to_the_same_spec() {
        let every_flag = AgentSpec {
            hello_version: 2,
            instance: 3,
            replace: true,
            networks: Some("a b/agent-1.safetensors".into()),
            poison_update: Some(7),
            panic_update: Some(9),
            ..AgentSpec::new(4, AgentKind::Mlp)
        };
        for spec in [AgentSpec::new(0, AgentKind::Gru), every_flag] {
            let args = std::iter::once("agent".to_string()).chain(spec.to_args());
            let parsed = Agent::try_parse_from(args).unwrap().spec;
            assert_eq!(parsed, spec);
        }
        for kind in AgentKind::ALL {
            let spec = AgentSpec::new(1, kind);
            let args = std::iter::once("agent".to_string()).chain(spec.to_args());
            assert_eq!(Agent::try_parse_from(args).unwrap().spec, spec);
        }
        let e = Agent::try_parse_from(["agent", "--index", "1", "--kind", "lstm"])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("lstm") && e.contains("gru | mlp"), "{e}");
    }
}
