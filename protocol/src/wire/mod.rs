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

/// Hellos and acknowledgements (world or agent → BS), and the BS's answers and commands
/// (BS → world or agent).
pub mod membership {
    use super::*;

    /// A role → BS message; payload empty.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Status")]
    pub struct Status {
        pub stamp: Stamp,
        pub what: u32,
        pub kind: u32,
        /// Size of the action set the agent chooses from (the world's joint index).
        pub actions: u64,
        /// Size of the agent's embedding χ.
        pub chi: u32,
        pub obs_len: u32,
        pub epoch: u64,
        /// Training steps acted so far, and ε after them.
        pub steps: u64,
        pub epsilon: f64,
        /// With [`StatusWhat::Saved`]: wall-clock seconds this agent spent in its forward and
        /// backward halves of the epoch's updates (timing only, never in the metrics).
        pub forward_s: f64,
        pub backward_s: f64,
        /// Which process of this role speaks: the launcher numbers the processes it starts
        /// for one index, so that an agent and the one replacing it are told apart.
        pub instance: u32,
        /// A learning agent's `wire.precision` ([`crate::codes::Precision`] code; 0 for
        /// the world and the agents that exchange no tensors).
        pub precision: u32,
    }

    /// A BS → role message; payload empty.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Control")]
    pub struct Control {
        pub stamp: Stamp,
        pub command: u32,
        /// With [`Command::Refuse`](crate::codes::Command::Refuse): which [`Refusal`](crate::codes::Refusal) field, the value the BS expected, the value sent.
        pub reason: u32,
        pub expected: u64,
        pub got: u64,
        pub episode: u64,
        pub epoch: u64,
        /// The process addressed (its hello's `instance`); others of the role ignore it.
        pub instance: u32,
        pub _pad: u32,
    }
}

/// World → agent k: its own observation of slot `slot`.
pub mod world_to_agent {
    use super::*;

    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Observation")]
    pub struct Observation {
        pub stamp: Stamp,
        pub episode: u64,
        pub slot: u32,
        /// 1 on the episode's last slot.
        pub last: u32,
        /// The oracle planner's action for this agent ([`NO_ADVICE`] unless the run's
        /// `learning.algo` is an oracle: only the world knows the truth it plans from).
        pub advice: u64,
    }

    /// [`Observation::advice`] when the world does not plan.
    pub const NO_ADVICE: u64 = u64::MAX;
}

/// Agent k → world: the action for slot `slot`; payload empty.
pub mod agent_to_world {
    use super::*;

    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Action")]
    pub struct Action {
        pub stamp: Stamp,
        pub episode: u64,
        pub slot: u32,
        pub _pad: u32,
        pub action: u64,
    }
}

/// World → BS: what the BS learns of one slot.
pub mod world_to_bs {
    use super::*;

    /// One delivered report, an element of [`SlotReports`]' payload.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Report")]
    pub struct Report {
        /// The reporting agent's index.
        pub agent: u32,
        pub _pad: u32,
        /// The measured bistatic range (m).
        pub range_m: f64,
        /// The reporting UAV's position.
        pub position: [f64; 3],
        /// The ranging standard deviation (m) the UAV derived from its own echo SNR.
        pub sigma_m: f64,
    }

    /// Payload: `delivered` [`Report`]s.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::SlotReports")]
    pub struct SlotReports {
        pub stamp: Stamp,
        pub episode: u64,
        pub slot: u32,
        pub what: u32,
        pub delivered: u32,
        /// Reports that missed their deadline.
        pub missed: u32,
        /// Constraint violations at t+1 (training signal).
        pub violations: u32,
        pub done: u32,
        pub active: [f64; 3],
        /// The target's true position (training and evaluation only; never to agents).
        pub truth: [f64; 3],
        /// Diagnostics the world computes at the truth (metrics only, never to agents): the
        /// predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)` of all the slot's reports (m², −1 when the
        /// geometry has none), and the distances active → target, passive → target and
        /// passive → BS (m, the passive UAVs' means).
        pub predicted_mse_m2: f64,
        pub active_to_target_m: f64,
        pub passive_to_target_m: f64,
        pub passive_to_bs_m: f64,
        /// The passive UAVs' mean spectral efficiency on their report links at this slot's
        /// SINRs (bit/s/Hz): Shannon's bound and the practical uplink's (metrics only).
        pub shannon_bps_hz: f64,
        pub cellular_bps_hz: f64,
    }
}

/// BS → agents.
pub mod bs_to_agent {
    use super::*;

    /// Broadcast: the BS's estimate after slot `slot` (`u32::MAX`: before the first slot).
    /// Sent only when a heuristic agent has joined. Payload empty.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Estimate")]
    pub struct Estimate {
        pub stamp: Stamp,
        pub episode: u64,
        pub slot: u32,
        pub _pad: u32,
        pub position: [f64; 3],
    }

    /// Broadcast: run update `update` over the episodes in the payload (episode codes, u64).
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::UpdateRequest")]
    pub struct UpdateRequest {
        pub stamp: Stamp,
        pub update: u64,
        pub batch: u32,
        pub _pad: u32,
    }

    /// To agent k: `∂L/∂Q_k` `[B,T]` then `∂L/∂χ_k` `[B,T,H]`, each encoded at `precision`
    /// ([`crate::wire::precision`]).
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Gradients")]
    pub struct Gradients {
        pub stamp: Stamp,
        pub update: u64,
        pub batch: u32,
        pub slots: u32,
        pub chi: u32,
        /// 1: sync the target network after this step.
        pub sync_targets: u32,
        /// 1: a tensor, the loss or a gradient of this update was not finite; nobody
        /// steps, the payload is empty.
        pub skipped: u32,
        /// The payload's [`crate::codes::Precision`] code.
        pub precision: u32,
    }

    pub fn gradients_len(batch: usize, slots: usize, chi: usize) -> usize {
        batch * slots * (1 + chi)
    }

    /// A [`Gradients`] payload's two parts, batch-major (`b·T + t`): `∂L/∂Q_k` `[B,T]`,
    /// then `∂L/∂χ_k` `[B,T,H]`. None unless it holds exactly [`gradients_len`] values.
    pub fn split_gradients<T>(
        payload: &[T],
        batch: usize,
        slots: usize,
        chi: usize,
    ) -> Option<(&[T], &[T])> {
        (payload.len() == gradients_len(batch, slots, chi)).then(|| payload.split_at(batch * slots))
    }
}

/// Agent k → BS: its half of an update's forward pass.
pub mod agent_to_bs {
    use super::*;

    /// Payload: `Q_k` `[B,T]`, `χ_k` `[B,T,H]`, the target value at the online argmax
    /// `[B,T]`, `χ^-_k` `[B,T,H]`, each encoded at `precision` ([`crate::wire::precision`]).
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Tensors")]
    pub struct Tensors {
        pub stamp: Stamp,
        pub update: u64,
        pub batch: u32,
        pub slots: u32,
        pub chi: u32,
        /// The payload's [`crate::codes::Precision`] code.
        pub precision: u32,
    }

    /// With `learning.split = "acting"`: the values agent k's networks gave one training
    /// episode while it was acting, sent once when the episode ends, for the BS to keep with
    /// its replay. Payload: a [`Tensors`] payload of one episode (`batch` 1), encoded at
    /// `precision`.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::ActingTensors")]
    pub struct ActingTensors {
        pub stamp: Stamp,
        /// The episode's code ([`crate::wire::episode_code`]).
        pub episode: u64,
        pub slots: u32,
        pub chi: u32,
        /// The payload's [`crate::codes::Precision`] code.
        pub precision: u32,
        pub _pad: u32,
    }

    pub fn tensors_len(batch: usize, slots: usize, chi: usize) -> usize {
        2 * batch * slots * (1 + chi)
    }

    /// A [`Tensors`] payload's four parts, each batch-major (`b·T + t`), in payload order:
    /// `Q_k` `[B,T]`, `χ_k` `[B,T,H]`, the target value at the online argmax `[B,T]`,
    /// `χ^-_k` `[B,T,H]`.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct TensorParts<'a, T> {
        pub q_taken: &'a [T],
        pub chi: &'a [T],
        pub q_target: &'a [T],
        pub chi_target: &'a [T],
    }

    impl<'a, T> TensorParts<'a, T> {
        /// The parts of a payload of `batch` episodes of `slots` slots with χ of `chi`
        /// values; None unless it holds exactly [`tensors_len`] values.
        pub fn split(payload: &'a [T], batch: usize, slots: usize, chi: usize) -> Option<Self> {
            if payload.len() != tensors_len(batch, slots, chi) {
                return None;
            }
            let (q, x) = (batch * slots, batch * slots * chi);
            let (q_taken, rest) = payload.split_at(q);
            let (chi, rest) = rest.split_at(x);
            let (q_target, chi_target) = rest.split_at(q);
            Some(Self {
                q_taken,
                chi,
                q_target,
                chi_target,
            })
        }

        /// The parts in payload order, for the sender.
        pub fn parts(&self) -> [&'a [T]; 4] {
            [self.q_taken, self.chi, self.q_target, self.chi_target]
        }
    }
}

/// BS → launcher: progress of the run.
pub mod bs_to_launcher {
    use super::*;

    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Progress")]
    pub struct Progress {
        pub stamp: Stamp,
        pub what: u32,
        pub agent: u32,
        pub epoch: u64,
        pub episodes: u64,
        pub updates: u64,
        pub mean_error: f64,
        pub epsilon: f64,
        pub skipped: u64,
        pub reason: u32,
        pub _pad: u32,
        pub expected: u64,
        pub got: u64,
    }
}

/// `armarl swap` → launcher, and the launcher's answer.
pub mod swap {
    use super::*;

    /// Replace agent `agent` by a process of `kind`; payload (UTF-8): the checkpoint file
    /// to start from (`checkpoint_len` bytes, none: fresh networks) then the config file
    /// of the new agent (`config_len` bytes, none: the run's).
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::SwapRequest")]
    pub struct SwapRequest {
        pub stamp: Stamp,
        pub request: u64,
        pub agent: u32,
        pub kind: u32,
        pub checkpoint_len: u32,
        pub config_len: u32,
    }

    /// Payload (UTF-8): a human-readable account.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::SwapReply")]
    pub struct SwapReply {
        pub stamp: Stamp,
        pub request: u64,
        pub agent: u32,
        pub outcome: u32,
        pub epoch: u64,
        pub reason: u32,
        pub _pad: u32,
        pub expected: u64,
        pub got: u64,
    }

    /// Longest payload of either message.
    pub const MAX_TEXT: usize = 8192;
}

/// Every header is its bytes (`repr(C)`, integers and floats only, explicit `_pad` fields,
/// checked by the layout test), so the relay can carry it between hosts as bytes.
macro_rules! plain {
    ($($t:ty),+ $(,)?) => {
        // SAFETY: see the macro's comment; `tests::layouts` fails if a header's fields do
        // not fill its size (implicit padding).
        $(unsafe impl crate::transport::envelope::Plain for $t {})+
    };
}
plain!(
    Stamp,
    membership::Status,
    membership::Control,
    world_to_agent::Observation,
    agent_to_world::Action,
    world_to_bs::SlotReports,
    world_to_bs::Report,
    bs_to_agent::Estimate,
    bs_to_agent::UpdateRequest,
    bs_to_agent::Gradients,
    agent_to_bs::Tensors,
    agent_to_bs::ActingTensors,
    bs_to_launcher::Progress,
    swap::SwapRequest,
    swap::SwapReply,
);

/// The checks a receiver makes before it trusts a message, one function per message it
/// receives: run id, protocol version and sender ([`Stamp::check`]), the numbers the
/// lockstep expects (episode, slot, update), sizes, and finite values. Each error names the
/// service, the field, the value received and the value expected. None of them panics,
/// whatever the header and payload hold (`tests/fuzz_validators.rs`).
pub mod validate;

#[cfg(test)]
mod tests;
