//! What every armarl process shares: the run config schema and its validation, the ids that
//! name runs and episodes, the wire and its codes, the run folder, and the protocol version.
//!
//! Modules:
//! - [`codes`]: every code a header carries, as an enum that refuses unknown values.
//! - [`config`]: the TOML run config, its `default` and `paper` presets, and validation.
//! - [`disposition`]: whether the launcher restarts a role that failed, or not.
//! - [`ids`]: newtypes for run ids and episode ids.
//! - [`episodes`]: per-episode data keyed by episode id, with a capacity.
//! - [`wire`]: every message header, the service names and the receiver's checks.
//! - [`join`]: a role's hello to the BS and the answer.
//! - [`run_dir`]: the run folder: every file a run writes, named once.
//! - [`transport`]: iceoryx2 services, WaitSet waiting and send counts, over any service type.

pub mod codes;
pub mod config;
pub mod contract;
pub mod disposition;
pub mod episodes;
pub mod ids;
pub mod join;
pub mod run_dir;
pub mod transport;
pub mod wire;

pub use config::{ConfigLoadError, RunConfig};

/// Version of the wire protocol; a peer with another version is refused at its hello.
pub const PROTOCOL_VERSION: u32 = 7;
