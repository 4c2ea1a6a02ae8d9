//! How a process reaches roles on other hosts: the `--listen`, `--connect` and
//! `--credentials` flags of a role process and of `armarl swap`, and the relay they ask for.

use std::path::PathBuf;

use armarl_protocol::transport::{Link, RelaySpec};

/// How a role process reaches roles on other hosts (built with the `zenoh` feature).
/// Without either flag, its peers are on this host, over shared memory.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LinkArgs {
    /// Listen for the cluster's other processes on this Zenoh endpoint
    /// (`tcp/ADDRESS:PORT`); every other process of the run connects to it.
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "connect")]
    pub listen: Option<String>,
    /// Reach the cluster's other processes through the process listening at this Zenoh
    /// endpoint (`tcp/ADDRESS:PORT`).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// A file of `user:password` lines: a listener admits only those, a connecting process
    /// proves the first. Required with --listen or --connect: anyone who can reach the
    /// address could otherwise send to the cluster (a run id is no secret).
    #[arg(long, value_name = "FILE")]
    pub credentials: Option<PathBuf>,
    /// Seconds a connecting process keeps trying to reach the listener.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub connect_timeout: f64,
}

impl LinkArgs {
    /// The relay these flags ask for, if any; refuses a link without credentials and a bad
    /// timeout.
    pub fn spec(&self) -> anyhow::Result<Option<RelaySpec>> {
        let link = match (&self.listen, &self.connect) {
            (Some(e), _) => Link::Listen(e.clone()),
            (None, Some(e)) => Link::Connect(e.clone()),
            (None, None) => return Ok(None),
        };
        if !(self.connect_timeout.is_finite() && self.connect_timeout > 0.0) {
            anyhow::bail!(
                "--connect-timeout {}: not a positive number of seconds",
                self.connect_timeout
            );
        }
        if self.credentials.is_none() {
            anyhow::bail!(
                "{link:?} without --credentials: a cluster across hosts admits only processes \
                 that prove a user and password of the listener's credentials file"
            );
        }
        Ok(Some(RelaySpec {
            link,
            credentials: self.credentials.clone(),
            connect_timeout: std::time::Duration::from_secs_f64(self.connect_timeout),
        }))
    }

    /// The flags that give this link to a role process.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(e) = &self.listen {
            v.extend(["--listen".to_string(), e.clone()]);
        }
        if let Some(e) = &self.connect {
            v.extend(["--connect".to_string(), e.clone()]);
        }
        if let Some(c) = &self.credentials {
            v.extend(["--credentials".to_string(), c.display().to_string()]);
        }
        v.extend([
            "--connect-timeout".to_string(),
            self.connect_timeout.to_string(),
        ]);
        v
    }
}
