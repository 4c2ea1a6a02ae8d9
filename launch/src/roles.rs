//! One entry point for every role, used by the role processes (`armarl world`, `armarl
//! agent`, `armarl bs`) and by the in-process mode's threads alike: open the wire, run the
//! role's library code, write what it sent to `comm/<role>.csv`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use armarl_agents::role::{AgentKind, AgentRoleOptions};
use armarl_bs_coordinator::role::BsRoleOptions;
use armarl_protocol::RunConfig;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{CommRow, Shutdown, Transport, TransportError, Wire};

/// Which role, with its own options.
#[derive(Debug, Clone)]
pub enum Role {
    World,
    Agent {
        index: usize,
        kind: AgentKind,
        hello_version: u32,
    },
    Bs,
}

impl Role {
    /// The role's name in file names and logs.
    pub fn name(&self) -> String {
        match self {
            Role::World => "world".into(),
            Role::Agent { index, .. } => format!("agent-{index}"),
            Role::Bs => "bs".into(),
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

/// Runs `role` of run `run` with results under `out` (if any).
pub fn run_role<S: Transport>(
    role: &Role,
    c: &RunConfig,
    run: RunId,
    out: Option<&Path>,
    shutdown: Shutdown,
) -> anyhow::Result<RoleEnd> {
    let wire = Wire::<S>::open(run, shutdown)?;
    let result: anyhow::Result<()> = match role {
        Role::World => armarl_sim_world::role::run(c, &wire).map_err(anyhow::Error::from),
        Role::Agent {
            index,
            kind,
            hello_version,
        } => {
            let mut options = AgentRoleOptions::new(*index, *kind);
            options.hello_version = *hello_version;
            options.checkpoint_dir = out.map(|o| o.join("checkpoints"));
            armarl_agents::role::run(c, &wire, &options).map_err(anyhow::Error::from)
        }
        Role::Bs => {
            let options = BsRoleOptions {
                run_dir: out.map(Path::to_path_buf),
            };
            armarl_bs_coordinator::role::run(c, &wire, &options)
                .map(|_| ())
                .map_err(anyhow::Error::from)
        }
    };
    if let Some(out) = out {
        write_comm_part(out, &role.name(), &wire.comm().rows())?;
    }
    match result {
        Ok(()) => Ok(RoleEnd::Finished),
        Err(e) if is_stop(&e) => Ok(RoleEnd::Stopped),
        Err(e) => Err(e.context(format!("{} failed", role.name()))),
    }
}

/// Whether a role's error is a requested stop rather than a failure.
fn is_stop(e: &anyhow::Error) -> bool {
    use armarl_agents::role::AgentRoleError;
    use armarl_bs_coordinator::role::BsRoleError;
    use armarl_protocol::join::JoinError;
    use armarl_sim_world::role::WorldRoleError;
    let stopped = |t: &TransportError| matches!(t, TransportError::Stopped);
    let join = |j: &JoinError| matches!(j, JoinError::Transport(t) if stopped(t));
    if let Some(x) = e.downcast_ref::<AgentRoleError>() {
        return match x {
            AgentRoleError::Transport(t) => stopped(t),
            AgentRoleError::Join(j) => join(j),
            _ => false,
        };
    }
    if let Some(x) = e.downcast_ref::<WorldRoleError>() {
        return match x {
            WorldRoleError::Transport(t) => stopped(t),
            WorldRoleError::Join(j) => join(j),
            _ => false,
        };
    }
    if let Some(BsRoleError::Transport(t)) = e.downcast_ref::<BsRoleError>() {
        return stopped(t);
    }
    e.downcast_ref::<TransportError>().is_some_and(stopped)
}

pub fn comm_dir(out: &Path) -> PathBuf {
    out.join("comm")
}

fn write_comm_part(out: &Path, role: &str, rows: &[CommRow]) -> anyhow::Result<()> {
    let dir = comm_dir(out);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!("{role}.csv"));
    let mut text = String::from("service,from,to,messages,header_bytes,payload_bytes\n");
    for r in rows {
        text.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.service, r.from, r.to, r.messages, r.header_bytes, r.payload_bytes
        ));
    }
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}

/// Every role's send counts of a finished run, read back from `comm/`.
pub fn read_comm_parts(out: &Path) -> anyhow::Result<Vec<CommRow>> {
    let dir = comm_dir(out);
    let mut rows = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    for path in files {
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        for (i, line) in text.lines().enumerate().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let bad = || anyhow::anyhow!("{} line {}: `{line}`", path.display(), i + 1);
            if f.len() != 6 {
                return Err(bad());
            }
            let n = |s: &str| s.parse::<u64>().map_err(|_| bad());
            rows.push(CommRow {
                service: f[0].into(),
                from: f[1].into(),
                to: f[2].into(),
                messages: n(f[3])?,
                header_bytes: n(f[4])?,
                payload_bytes: n(f[5])?,
            });
        }
    }
    rows.sort_by(|a, b| a.service.cmp(&b.service));
    Ok(rows)
}
