//! How a process joins the cross-host link: what the flags and the hosts file give the
//! relay (`relay.rs`, or `relay_off.rs` in a build without the `zenoh` feature).

use std::path::PathBuf;
use std::time::Duration;

/// How long a connecting process keeps trying to reach the listener before it fails (a
/// cut link may come back; a refused handshake is retried too, then reported).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// Which side of the cross-host link a process is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Link {
    /// A Zenoh router listening on this endpoint (`tcp/ADDRESS:PORT`).
    Listen(String),
    /// A Zenoh client of the router at this endpoint.
    Connect(String),
}

/// How a process joins the cross-host link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RelaySpec {
    pub link: Link,
    /// A file of `user:password` lines: the listener admits those; a connecting process
    /// proves the first. Without it the link is open to anyone who can reach it.
    pub credentials: Option<PathBuf>,
    /// How long a connecting process tries to reach the listener.
    pub connect_timeout: Duration,
}
