//! `armarl train --hosts FILE`: where each role of the cluster runs, and how its traffic
//! crosses hosts (the `zenoh` feature).
//!
//! ```toml
//! # The launcher listens here; every role process connects (to this, or its host's own
//! # `connect`). `credentials` is a file of `user:password` lines, the same on every host:
//! # the launcher admits those, each role proves the first.
//! listen = "tcp/10.0.0.1:7447"
//! credentials = "cluster.credentials"
//!
//! [[host]]
//! name = "ground"
//! roles = ["bs", "world"]
//!
//! [[host]]
//! name = "uav-1"
//! roles = ["agent-0", "agent-1"]
//! # How a process is started there: this prefix, then the armarl binary and its flags.
//! command = ["ssh", "uav-1"]
//! # The armarl binary on that host (default: this launcher's own path).
//! armarl = "/usr/local/bin/armarl"
//! # Where that host reaches the launcher (default: `listen`).
//! connect = "tcp/10.0.0.1:7447"
//!
//! [[host]]
//! name = "uav-2"
//! roles = ["agents"]    # every agent not placed on another host
//! command = ["ssh", "uav-2"]
//! ```
//!
//! Each role is placed exactly once. Relative paths are relative to the hosts file. The run
//! folder is given to every role by the same path: each host needs it there (a shared
//! folder, or the run's `config.toml` copied to that path). The BS's host keeps
//! `metrics.csv`; each role's checkpoints go where it runs.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use armarl_protocol::transport::{Link, RelaySpec, relay::CONNECT_TIMEOUT};
use serde::Deserialize;

use crate::link::LinkArgs;
use crate::roles::Role;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HostsFile {
    listen: String,
    credentials: PathBuf,
    #[serde(default)]
    connect_timeout_s: Option<f64>,
    #[serde(rename = "host")]
    hosts: Vec<HostEntry>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct HostEntry {
    name: String,
    roles: Vec<String>,
    #[serde(default)]
    command: Vec<String>,
    #[serde(default)]
    armarl: Option<PathBuf>,
    #[serde(default)]
    connect: Option<String>,
}

/// A validated hosts file.
#[derive(Debug, Clone, PartialEq)]
pub struct Hosts {
    listen: String,
    credentials: PathBuf,
    connect_timeout: Duration,
    hosts: Vec<Host>,
    /// The host of the BS, the world and each agent.
    bs: usize,
    world: usize,
    agents: Vec<usize>,
}

/// One host: how a process is started there and where it connects.
#[derive(Debug, Clone, PartialEq)]
pub struct Host {
    pub name: String,
    pub command: Vec<String>,
    pub armarl: Option<PathBuf>,
    pub connect: String,
}

impl Hosts {
    /// Reads and checks `path` for a cluster of `agents` UAVs: every role placed once,
    /// every name known, the credentials file readable.
    pub fn load(path: &Path, agents: usize) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the hosts file {}", path.display()))?;
        let file: HostsFile = toml::from_str(&text)
            .with_context(|| format!("parsing the hosts file {}", path.display()))?;
        Self::from_file(file, path.parent().unwrap_or(Path::new(".")), agents)
            .with_context(|| format!("hosts file {}", path.display()))
    }

    fn from_file(file: HostsFile, base: &Path, agents: usize) -> anyhow::Result<Self> {
        let resolve = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        let credentials = resolve(&file.credentials);
        std::fs::metadata(&credentials)
            .with_context(|| format!("credentials = {}", credentials.display()))?;
        let connect_timeout = match file.connect_timeout_s {
            None => CONNECT_TIMEOUT,
            Some(s) if s.is_finite() && s > 0.0 => Duration::from_secs_f64(s),
            Some(s) => bail!("connect_timeout_s = {s}: not a positive number of seconds"),
        };
        if file.hosts.is_empty() {
            bail!("no [[host]]: every role needs a host");
        }
        let (mut bs, mut world) = (None, None);
        let mut placed: Vec<Option<usize>> = vec![None; agents];
        let mut rest = None;
        let mut hosts = Vec::new();
        let place = |slot: &mut Option<usize>, role: &str, h: usize, names: &[String]| match slot
            .replace(h)
        {
            Some(other) => bail!(
                "role {role} is placed on host {} and on host {}",
                names[other],
                names[h]
            ),
            None => Ok(()),
        };
        let names: Vec<String> = file.hosts.iter().map(|h| h.name.clone()).collect();
        for (h, entry) in file.hosts.iter().enumerate() {
            if entry.name.is_empty() {
                bail!("host {}: an empty name", h + 1);
            }
            if names[..h].contains(&entry.name) {
                bail!("host name {} is used twice", entry.name);
            }
            if entry.roles.is_empty() {
                bail!("host {}: no roles", entry.name);
            }
            for role in &entry.roles {
                match role.as_str() {
                    "bs" => place(&mut bs, role, h, &names)?,
                    "world" => place(&mut world, role, h, &names)?,
                    "agents" => place(&mut rest, role, h, &names)?,
                    other => {
                        let k = other
                            .strip_prefix("agent-")
                            .and_then(|k| k.parse::<usize>().ok())
                            .ok_or_else(|| {
                                anyhow::anyhow!(
                                    "host {}: role {other:?} is none of bs, world, agent-K, agents",
                                    entry.name
                                )
                            })?;
                        if k >= agents {
                            bail!(
                                "host {}: agent-{k}, but the run has agents 0..{}",
                                entry.name,
                                agents - 1
                            );
                        }
                        place(&mut placed[k], role, h, &names)?;
                    }
                }
            }
            if let Some(a) = &entry.armarl
                && !a.is_absolute()
            {
                bail!(
                    "host {}: armarl = {}: give the binary's absolute path on that host",
                    entry.name,
                    a.display()
                );
            }
            hosts.push(Host {
                name: entry.name.clone(),
                command: entry.command.clone(),
                armarl: entry.armarl.clone(),
                connect: entry.connect.clone().unwrap_or_else(|| file.listen.clone()),
            });
        }
        let missing = |what: &str| anyhow::anyhow!("no host runs the {what}");
        let agents = placed
            .iter()
            .enumerate()
            .map(|(k, h)| h.or(rest).ok_or_else(|| missing(&format!("agent-{k}"))))
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Self {
            listen: file.listen,
            credentials,
            connect_timeout,
            bs: bs.ok_or_else(|| missing("bs"))?,
            world: world.ok_or_else(|| missing("world"))?,
            agents,
            hosts,
        })
    }

    /// The launcher's own side of the link: it listens.
    pub fn listener(&self) -> RelaySpec {
        RelaySpec {
            link: Link::Listen(self.listen.clone()),
            credentials: Some(self.credentials.clone()),
            connect_timeout: self.connect_timeout,
        }
    }

    /// The host `role` runs on.
    pub fn host_of(&self, role: &Role) -> &Host {
        let h = match role {
            Role::Bs => self.bs,
            Role::World => self.world,
            Role::Agent(a) => self.agents[a.index],
        };
        &self.hosts[h]
    }

    /// The flags that connect a process on `host` to the launcher.
    pub fn link_args(&self, host: &Host) -> LinkArgs {
        LinkArgs {
            listen: None,
            connect: Some(host.connect.clone()),
            credentials: Some(self.credentials.clone()),
            connect_timeout: self.connect_timeout.as_secs_f64(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> anyhow::Result<Hosts> {
        let dir = std::env::temp_dir().join(format!("armarl-hosts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("c.credentials"), "u:p\n").unwrap();
        let file: HostsFile = toml::from_str(text)?;
        Hosts::from_file(file, &dir, 5)
    }

    const HEAD: &str = "listen = \"tcp/10.0.0.1:7447\"\ncredentials = \"c.credentials\"\n";

    #[test]
    fn every_role_is_placed_once_and_agents_takes_the_rest() {
        let h = load(&format!(
            "{HEAD}[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\"]\n\
             [[host]]\nname = \"u\"\nroles = [\"agent-2\"]\ncommand = [\"ssh\", \"u\"]\nconnect = \"tcp/10.0.0.1:9\"\n\
             [[host]]\nname = \"v\"\nroles = [\"agents\"]\n"
        ))
        .unwrap();
        let agent = |k| {
            Role::Agent(crate::roles::AgentSpec::new(
                k,
                armarl_agents::role::AgentKind::Gru,
            ))
        };
        assert_eq!(h.host_of(&Role::Bs).name, "g");
        assert_eq!(h.host_of(&agent(2)).name, "u");
        assert_eq!(h.host_of(&agent(2)).connect, "tcp/10.0.0.1:9");
        assert_eq!(h.host_of(&agent(4)).name, "v");
        assert_eq!(h.host_of(&agent(4)).connect, "tcp/10.0.0.1:7447");
        assert!(h.credentials.is_absolute() || h.credentials.starts_with(std::env::temp_dir()));
    }

    #[test]
    fn a_hosts_file_that_leaves_a_role_out_or_places_it_twice_is_refused_by_name() {
        let err = |body: &str| format!("{:#}", load(&format!("{HEAD}{body}")).unwrap_err());
        let e = err("[[host]]\nname = \"g\"\nroles = [\"bs\", \"agents\"]\n");
        assert!(e.contains("no host runs the world"), "{e}");
        let e = err("[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\", \"agent-1\"]\n");
        assert!(e.contains("no host runs the agent-0"), "{e}");
        let e = err(
            "[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\", \"agents\"]\n\
             [[host]]\nname = \"h\"\nroles = [\"bs\"]\n",
        );
        assert!(
            e.contains("role bs is placed on host g and on host h"),
            "{e}"
        );
        let e =
            err("[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\", \"agents\", \"agent-7\"]\n");
        assert!(e.contains("agent-7, but the run has agents 0..4"), "{e}");
        let e = err("[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\", \"uav\"]\n");
        assert!(e.contains("role \"uav\" is none of"), "{e}");
        let e = err(
            "[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\", \"agents\"]\narmarl = \"bin/armarl\"\n",
        );
        assert!(e.contains("absolute path"), "{e}");
        let missing = "listen = \"tcp/1.2.3.4:5\"\ncredentials = \"nope\"\n[[host]]\nname = \"g\"\nroles = [\"bs\", \"world\", \"agents\"]\n";
        let e = format!("{:#}", load(missing).unwrap_err());
        assert!(e.contains("credentials = ") && e.contains("nope"), "{e}");
    }
}
