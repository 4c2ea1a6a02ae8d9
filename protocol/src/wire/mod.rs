//! The wire: every message of the acting and learning steps as a fixed-layout header
//! (`#[repr(C)]`, [`ZeroCopySend`], an explicit type name) followed by a slice payload, the
//! service each one travels on, and the checks a receiver makes before it trusts one.
//!
//! One module per direction; the services are named by [`names`], under the run's id, so two
//! clusters on one machine never share one. Every header starts with a [`Stamp`]: run id,
//! protocol version and sender, which [`Stamp::check`] compares with what the receiver
//! expects and refuses with both sides named.

use iceoryx2::prelude::ZeroCopySend;

use crate::PROTOCOL_VERSION;
use crate::codes::{Command, ReportsWhat, StatusWhat, UnknownCode};
use crate::ids::{EpisodeId, EpisodeKind, RunId};

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sender {
    World,
    Bs,
    Agent(u32),
    Launcher,
    /// A command-line tool talking to a running cluster (`armarl swap`).
    Tool,
}

const WORLD_CODE: u32 = 0xFFFF_0001;
const BS_CODE: u32 = 0xFFFF_0002;
const LAUNCHER_CODE: u32 = 0xFFFF_0003;
const TOOL_CODE: u32 = 0xFFFF_0004;

impl Sender {
    pub fn code(self) -> u32 {
        match self {
            Sender::World => WORLD_CODE,
            Sender::Bs => BS_CODE,
            Sender::Agent(k) => k,
            Sender::Launcher => LAUNCHER_CODE,
            Sender::Tool => TOOL_CODE,
        }
    }
}

/// Codes below this are agent indices; the roles' codes are above it.
const FIRST_ROLE_CODE: u32 = 0xFFFF_0000;

impl TryFrom<u32> for Sender {
    type Error = UnknownCode;

    fn try_from(code: u32) -> Result<Self, UnknownCode> {
        match code {
            WORLD_CODE => Ok(Sender::World),
            BS_CODE => Ok(Sender::Bs),
            LAUNCHER_CODE => Ok(Sender::Launcher),
            TOOL_CODE => Ok(Sender::Tool),
            k if k < FIRST_ROLE_CODE => Ok(Sender::Agent(k)),
            _ => Err(UnknownCode {
                field: "sender",
                code,
                known: "an agent index (below 4294901760), world (4294901761), bs (4294901762), \
                        launcher (4294901763), tool (4294901764)",
            }),
        }
    }
}

impl std::fmt::Display for Sender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sender::World => write!(f, "world"),
            Sender::Bs => write!(f, "bs"),
            Sender::Agent(k) => write!(f, "agent {k}"),
            Sender::Launcher => write!(f, "launcher"),
            Sender::Tool => write!(f, "tool"),
        }
    }
}

/// The first field of every header.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("armarl::Stamp")]
pub struct Stamp {
    pub run_id: u64,
    pub version: u32,
    pub sender: u32,
}

/// Why a received message was not accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("{service}: run id {got:016x} is not this run's {expected:016x}")]
    RunId {
        service: String,
        got: u64,
        expected: u64,
    },
    #[error("{service}: protocol version {got} does not match this process's version {expected}")]
    Version {
        service: String,
        got: u32,
        expected: u32,
    },
    #[error("{service}: sender {got} where {expected} was expected")]
    Sender {
        service: String,
        got: Sender,
        expected: Sender,
    },
    #[error("{service}: {field} = {got} where {expected} was expected")]
    Field {
        service: String,
        field: &'static str,
        got: String,
        expected: String,
    },
    #[error("{service}: payload holds {got} values where the header says {expected}")]
    PayloadLength {
        service: String,
        got: usize,
        expected: usize,
    },
    #[error("{service}: payload value {index} is {value}, not a finite number")]
    NotFinite {
        service: String,
        index: usize,
        value: f64,
    },
    #[error("{service}: episode code {code:#x} names no episode")]
    Episode { service: String, code: u64 },
    #[error("{service}: {source}")]
    Code {
        service: String,
        #[source]
        source: UnknownCode,
    },
    #[error("{service}: {source}")]
    Encoding {
        service: String,
        #[source]
        source: precision::PrecisionError,
    },
}

impl WireError {
    /// A code of `service`'s header that no variant has.
    pub fn code(service: &str) -> impl FnOnce(UnknownCode) -> WireError + '_ {
        move |source| WireError::Code {
            service: service.into(),
            source,
        }
    }
}

impl Stamp {
    pub fn new(run: RunId, sender: Sender) -> Self {
        Self {
            run_id: run.0,
            version: PROTOCOL_VERSION,
            sender: sender.code(),
        }
    }

    /// The stamp with another protocol version: what an outdated peer would send (tests).
    pub fn with_version(mut self, version: u32) -> Self {
        self.version = version;
        self
    }

    /// Checks run id, version and sender, in that order.
    pub fn check(&self, service: &str, run: RunId, sender: Sender) -> Result<(), WireError> {
        self.check_run(service, run)?;
        if self.version != PROTOCOL_VERSION {
            return Err(WireError::Version {
                service: service.into(),
                got: self.version,
                expected: PROTOCOL_VERSION,
            });
        }
        self.check_sender(service, sender)
    }

    /// Checks run id and sender but not the version: what a hello is checked with, whose
    /// version the BS answers with a refusal rather than drops.
    pub fn check_origin(&self, service: &str, run: RunId, sender: Sender) -> Result<(), WireError> {
        self.check_run(service, run)?;
        self.check_sender(service, sender)
    }

    fn check_run(&self, service: &str, run: RunId) -> Result<(), WireError> {
        if self.run_id != run.0 {
            return Err(WireError::RunId {
                service: service.into(),
                got: self.run_id,
                expected: run.0,
            });
        }
        Ok(())
    }

    fn check_sender(&self, service: &str, sender: Sender) -> Result<(), WireError> {
        let got = Sender::try_from(self.sender).map_err(WireError::code(service))?;
        if got != sender {
            return Err(WireError::Sender {
                service: service.into(),
                got,
                expected: sender,
            });
        }
        Ok(())
    }
}

/// An episode id as one integer: the top bit says evaluation.
pub fn episode_code(id: EpisodeId) -> u64 {
    match id.kind {
        EpisodeKind::Train => id.index,
        EpisodeKind::Eval => id.index | EVAL_BIT,
    }
}

const EVAL_BIT: u64 = 1 << 63;

/// The episode an integer names.
pub fn episode_from_code(code: u64) -> EpisodeId {
    if code & EVAL_BIT != 0 {
        EpisodeId::eval(code & !EVAL_BIT)
    } else {
        EpisodeId::train(code)
    }
}

/// Checks that a header field has the value the receiver expects.
pub fn expect_field<V: PartialEq + std::fmt::Display>(
    service: &str,
    field: &'static str,
    got: V,
    expected: V,
) -> Result<(), WireError> {
    if got == expected {
        Ok(())
    } else {
        Err(WireError::Field {
            service: service.into(),
            field,
            got: got.to_string(),
            expected: expected.to_string(),
        })
    }
}

/// Checks a payload's length and that every value is finite.
pub fn check_payload<P: Copy + Into<f64>>(
    service: &str,
    payload: &[P],
    expected: usize,
) -> Result<(), WireError> {
    if payload.len() != expected {
        return Err(WireError::PayloadLength {
            service: service.into(),
            got: payload.len(),
            expected,
        });
    }
    if let Some((index, v)) = payload
        .iter()
        .map(|&v| v.into())
        .enumerate()
        .find(|(_, v): &(usize, f64)| !v.is_finite())
    {
        return Err(WireError::NotFinite {
            service: service.into(),
            index,
            value: v,
        });
    }
    Ok(())
}

/// How many subscribers a service admits and how many unread messages each may hold. Both
/// ends open a service with the same shape, whichever comes first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    pub subscribers: usize,
    pub depth: usize,
}

/// A service: its name and its shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    pub name: String,
    pub shape: Shape,
}

/// Service names, all under `armarl/<run id>/`, with their shapes. The lockstep bounds
/// what can be unread: one message per point-to-point service, except the world's reports
/// (an episode's worth: the world does not wait for the BS within an episode) and progress
/// (the launcher only displays it).
pub mod names;
pub mod precision;

/// Every header is its bytes (`repr(C)`, integers and floats only, explicit `_pad` fields,
/// checked by the layout test), so the relay can carry it between hosts as bytes. Each
/// direction's module below says so of its own headers.
macro_rules! plain {
    ($($t:ty),+ $(,)?) => {
        // SAFETY: see the macro's comment; `tests::layouts` fails if a header's fields do
        // not fill its size (implicit padding).
        $(unsafe impl crate::transport::envelope::Plain for $t {})+
    };
}
plain!(Stamp);

pub mod agent_to_bs;
pub mod agent_to_world;
pub mod bs_to_agent;
pub mod bs_to_launcher;
pub mod membership;
pub mod swap;
pub mod world_to_agent;
pub mod world_to_bs;

/// The checks a receiver makes before it trusts a message, one function per message it
/// receives: run id, protocol version and sender ([`Stamp::check`]), the numbers the
/// lockstep expects (episode, slot, update), sizes, and finite values. Each error names the
/// service, the field, the value received and the value expected. None of them panics,
/// whatever the header and payload hold (`tests/fuzz_validators.rs`).
pub mod validate;

#[cfg(test)]
mod tests;
