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
pub mod names {
    use super::{Endpoint, Shape};
    use crate::ids::RunId;

    /// Room for a replacement subscriber beside the current one.
    const POINT: Shape = Shape {
        subscribers: 2,
        depth: 4,
    };

    fn point(run: RunId, tail: &str) -> Endpoint {
        Endpoint {
            name: format!("armarl/{run}/{tail}"),
            shape: POINT,
        }
    }

    /// To every agent (and a replacement for each).
    fn broadcast(run: RunId, tail: &str, agents: usize) -> Endpoint {
        Endpoint {
            shape: Shape {
                subscribers: 2 * agents,
                depth: 4,
            },
            ..point(run, tail)
        }
    }

    /// A role's hello and acknowledgements to the BS (`world` or `agent/<k>`).
    pub fn status(run: RunId, role: &str) -> Endpoint {
        point(run, &format!("status/{role}"))
    }
    /// The BS's answers and commands to one role.
    pub fn control(run: RunId, role: &str) -> Endpoint {
        point(run, &format!("control/{role}"))
    }
    pub fn obs(run: RunId, k: usize) -> Endpoint {
        point(run, &format!("obs/{k}"))
    }
    pub fn action(run: RunId, k: usize) -> Endpoint {
        point(run, &format!("action/{k}"))
    }
    /// Every slot's reports of an episode may be unread at once.
    pub fn reports(run: RunId, slots: usize) -> Endpoint {
        Endpoint {
            shape: Shape {
                subscribers: 2,
                depth: slots + 2,
            },
            ..point(run, "reports")
        }
    }
    pub fn estimate(run: RunId, agents: usize) -> Endpoint {
        broadcast(run, "estimate", agents)
    }
    pub fn update(run: RunId, agents: usize) -> Endpoint {
        broadcast(run, "update", agents)
    }
    pub fn tensors(run: RunId, k: usize) -> Endpoint {
        point(run, &format!("tensors/{k}"))
    }
    pub fn grads(run: RunId, k: usize) -> Endpoint {
        point(run, &format!("grads/{k}"))
    }
    pub fn progress(run: RunId) -> Endpoint {
        Endpoint {
            shape: Shape {
                subscribers: 2,
                depth: 256,
            },
            ..point(run, "progress")
        }
    }
    /// `armarl swap` → the launcher.
    pub fn swap_request(run: RunId) -> Endpoint {
        point(run, "swap/request")
    }
    /// The launcher → `armarl swap`.
    pub fn swap_reply(run: RunId) -> Endpoint {
        point(run, "swap/reply")
    }
    /// The event service paired with a data service.
    pub fn event(data: &str) -> String {
        format!("{data}/event")
    }
    /// The role name of agent k in status/control names.
    pub fn agent_role(k: usize) -> String {
        format!("agent/{k}")
    }
    pub const WORLD_ROLE: &str = "world";
    /// The BS's iceoryx2 node name: what the other roles watch for its death.
    pub const BS_NODE: &str = "bs";
    /// The node name of an `armarl swap` tool.
    pub const SWAP_NODE: &str = "swap";
}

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
        pub _pad: u32,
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

    /// To agent k: `∂L/∂Q_k` `[B,T]` then `∂L/∂χ_k` `[B,T,H]` (f32).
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
        pub _pad: u32,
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

    /// Payload (f32): `Q_k` `[B,T]`, `χ_k` `[B,T,H]`, the target value at the online argmax
    /// `[B,T]`, `χ^-_k` `[B,T,H]`.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Tensors")]
    pub struct Tensors {
        pub stamp: Stamp,
        pub update: u64,
        pub batch: u32,
        pub slots: u32,
        pub chi: u32,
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

/// The checks a receiver makes before it trusts a message, one function per message it
/// receives: run id, protocol version and sender ([`Stamp::check`]), the numbers the
/// lockstep expects (episode, slot, update), sizes, and finite values. Each error names the
/// service, the field, the value received and the value expected. None of them panics,
/// whatever the header and payload hold (`tests/fuzz_validators.rs`).
pub mod validate {
    use super::agent_to_bs::{Tensors, tensors_len};
    use super::agent_to_world::Action;
    use super::bs_to_agent::{Estimate, Gradients, UpdateRequest, gradients_len};
    use super::membership::{Control, Status};
    use super::world_to_agent::Observation;
    use super::world_to_bs::{Report, SlotReports};
    use super::*;

    fn flag(service: &str, field: &'static str, v: u32) -> Result<(), WireError> {
        if v > 1 {
            return Err(WireError::Field {
                service: service.into(),
                field,
                got: v.to_string(),
                expected: "0 or 1".into(),
            });
        }
        Ok(())
    }

    fn finite3(service: &str, field: &'static str, v: [f64; 3]) -> Result<(), WireError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(WireError::Field {
                service: service.into(),
                field,
                got: format!("{v:?}"),
                expected: "finite coordinates".into(),
            })
        }
    }

    /// BS → a role: a command the receiver knows.
    pub fn control(service: &str, c: &Control, run: RunId) -> Result<Command, WireError> {
        c.stamp.check(service, run, Sender::Bs)?;
        Command::try_from(c.command).map_err(WireError::code(service))
    }

    /// BS → launcher: progress of this run, of a known kind.
    pub fn progress(
        service: &str,
        p: &super::bs_to_launcher::Progress,
        run: RunId,
    ) -> Result<crate::codes::ProgressWhat, WireError> {
        p.stamp.check(service, run, Sender::Bs)?;
        crate::codes::ProgressWhat::try_from(p.what).map_err(WireError::code(service))
    }

    /// A role → BS: a status from `sender` of this run (of any protocol version: a hello of
    /// another version is answered with a refusal that names it) saying a known status. Its
    /// kind is the BS's to judge: a wrong or unknown kind in a hello is answered with a
    /// refusal (reason: agent kind), not dropped.
    pub fn status(
        service: &str,
        st: &Status,
        run: RunId,
        sender: Sender,
    ) -> Result<StatusWhat, WireError> {
        st.stamp.check_origin(service, run, sender)?;
        StatusWhat::try_from(st.what).map_err(WireError::code(service))
    }

    /// World → agent: `obs_len` finite values.
    pub fn observation(
        service: &str,
        o: &Observation,
        payload: &[f32],
        run: RunId,
        obs_len: usize,
    ) -> Result<(), WireError> {
        o.stamp.check(service, run, Sender::World)?;
        flag(service, "last", o.last)?;
        check_payload(service, payload, obs_len)
    }

    /// Agent k → world: the action for `(episode, slot)`, below `actions`.
    pub fn action(
        service: &str,
        a: &Action,
        run: RunId,
        agent: usize,
        (episode, slot): (u64, u32),
        actions: u64,
    ) -> Result<(), WireError> {
        a.stamp.check(service, run, Sender::Agent(agent as u32))?;
        expect_field(service, "episode", a.episode, episode)?;
        expect_field(service, "slot", a.slot, slot)?;
        if a.action >= actions {
            return Err(WireError::Field {
                service: service.into(),
                field: "action",
                got: a.action.to_string(),
                expected: format!("below {actions}"),
            });
        }
        Ok(())
    }

    fn reports_len(service: &str, payload: &[Report], expected: usize) -> Result<(), WireError> {
        if payload.len() != expected {
            return Err(WireError::PayloadLength {
                service: service.into(),
                got: payload.len(),
                expected,
            });
        }
        Ok(())
    }

    /// One report of a slot: from an agent below `agents`, finite, with a positive
    /// ranging deviation.
    fn report(service: &str, v: &Report, agents: usize) -> Result<(), WireError> {
        if v.agent as usize >= agents {
            return Err(WireError::Field {
                service: service.into(),
                field: "report's agent",
                got: v.agent.to_string(),
                expected: format!("an index below {agents}"),
            });
        }
        if !v.range_m.is_finite() {
            return Err(WireError::Field {
                service: service.into(),
                field: "report's range_m",
                got: v.range_m.to_string(),
                expected: "a finite range (m)".into(),
            });
        }
        finite3(service, "report's position", v.position)?;
        if !(v.sigma_m.is_finite() && v.sigma_m > 0.0) {
            return Err(WireError::Field {
                service: service.into(),
                field: "report's sigma",
                got: v.sigma_m.to_string(),
                expected: "a positive ranging deviation (m)".into(),
            });
        }
        Ok(())
    }

    /// World → BS: the begin (slot 0, no reports) or slot `slot` of `episode`, with at most
    /// `agents` reports of finite values from agents `0..agents`.
    pub fn reports(
        service: &str,
        r: &SlotReports,
        payload: &[Report],
        run: RunId,
        (episode, slot): (u64, u32),
        agents: usize,
    ) -> Result<ReportsWhat, WireError> {
        r.stamp.check(service, run, Sender::World)?;
        expect_field(service, "episode", r.episode, episode)?;
        flag(service, "done", r.done)?;
        finite3(service, "active", r.active)?;
        let what = ReportsWhat::try_from(r.what).map_err(WireError::code(service))?;
        match what {
            ReportsWhat::Begin => {
                expect_field(service, "slot", r.slot, 0)?;
                reports_len(service, payload, 0)?;
            }
            ReportsWhat::Slot => {
                expect_field(service, "slot", r.slot, slot)?;
                finite3(service, "truth", r.truth)?;
                if r.delivered as usize > agents {
                    return Err(WireError::Field {
                        service: service.into(),
                        field: "delivered",
                        got: r.delivered.to_string(),
                        expected: format!("at most {agents}"),
                    });
                }
                reports_len(service, payload, r.delivered as usize)?;
                for v in payload {
                    report(service, v, agents)?;
                }
                let p = r.predicted_mse_m2;
                if !(p.is_finite() && (p >= 0.0 || p == -1.0)) {
                    return Err(WireError::Field {
                        service: service.into(),
                        field: "predicted_mse_m2",
                        got: p.to_string(),
                        expected: "a finite MSE ≥ 0, or −1 for none".into(),
                    });
                }
                for (field, d) in [
                    ("active_to_target_m", r.active_to_target_m),
                    ("passive_to_target_m", r.passive_to_target_m),
                    ("passive_to_bs_m", r.passive_to_bs_m),
                ] {
                    if !(d.is_finite() && d >= 0.0) {
                        return Err(WireError::Field {
                            service: service.into(),
                            field,
                            got: d.to_string(),
                            expected: "a finite distance ≥ 0".into(),
                        });
                    }
                }
            }
        }
        Ok(what)
    }

    /// BS → agents: the estimate after `slot` of `episode`.
    pub fn estimate(
        service: &str,
        e: &Estimate,
        run: RunId,
        (episode, slot): (u64, u32),
    ) -> Result<(), WireError> {
        e.stamp.check(service, run, Sender::Bs)?;
        expect_field(service, "episode", e.episode, episode)?;
        expect_field(service, "slot", e.slot, slot)?;
        finite3(service, "position", e.position)
    }

    /// BS → agents: an update over `batch` episode codes, `1..=max_batch`.
    pub fn update_request(
        service: &str,
        u: &UpdateRequest,
        payload: &[u64],
        run: RunId,
        max_batch: usize,
    ) -> Result<(), WireError> {
        u.stamp.check(service, run, Sender::Bs)?;
        let b = u.batch as usize;
        if b == 0 || b > max_batch {
            return Err(WireError::Field {
                service: service.into(),
                field: "batch",
                got: b.to_string(),
                expected: format!("1..={max_batch}"),
            });
        }
        if payload.len() != b {
            return Err(WireError::PayloadLength {
                service: service.into(),
                got: payload.len(),
                expected: b,
            });
        }
        Ok(())
    }

    /// What an update's shape must be: its number and `[batch, slots, chi]`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct UpdateShape {
        pub update: u64,
        pub batch: usize,
        pub slots: usize,
        pub chi: usize,
    }

    fn shape(
        service: &str,
        (update, batch, slots, chi): (u64, u32, u32, u32),
        want: UpdateShape,
    ) -> Result<(), WireError> {
        expect_field(service, "update", update, want.update)?;
        expect_field(service, "batch", batch as usize, want.batch)?;
        expect_field(service, "slots", slots as usize, want.slots)?;
        expect_field(service, "chi", chi as usize, want.chi)
    }

    /// Agent k → BS: its forward tensors. Lengths are checked here; whether every value
    /// is finite is returned, since a non-finite one skips the update instead of failing
    /// the run.
    pub fn tensors(
        service: &str,
        x: &Tensors,
        payload: &[f32],
        run: RunId,
        agent: usize,
        want: UpdateShape,
    ) -> Result<bool, WireError> {
        x.stamp.check(service, run, Sender::Agent(agent as u32))?;
        shape(service, (x.update, x.batch, x.slots, x.chi), want)?;
        let n = tensors_len(want.batch, want.slots, want.chi);
        if payload.len() != n {
            return Err(WireError::PayloadLength {
                service: service.into(),
                got: payload.len(),
                expected: n,
            });
        }
        Ok(payload.iter().all(|v| v.is_finite()))
    }

    /// `armarl swap` → launcher: from the tool, the two paths' lengths adding up to the
    /// payload, each UTF-8. Returns the checkpoint and config paths (None where empty).
    pub fn swap_request<'p>(
        service: &str,
        h: &super::swap::SwapRequest,
        payload: &'p [u8],
        run: RunId,
    ) -> Result<(Option<&'p str>, Option<&'p str>), WireError> {
        h.stamp.check(service, run, Sender::Tool)?;
        let (a, b) = (h.checkpoint_len as usize, h.config_len as usize);
        expect_field(
            service,
            "payload length",
            payload.len(),
            a.saturating_add(b),
        )?;
        let text = |bytes: &'p [u8], field: &'static str| -> Result<Option<&'p str>, WireError> {
            if bytes.is_empty() {
                return Ok(None);
            }
            std::str::from_utf8(bytes)
                .map(Some)
                .map_err(|_| WireError::Field {
                    service: service.into(),
                    field,
                    got: format!("{} bytes that are not UTF-8", bytes.len()),
                    expected: "a UTF-8 path".into(),
                })
        };
        Ok((
            text(&payload[..a], "checkpoint")?,
            text(&payload[a..], "config")?,
        ))
    }

    /// BS → agent: the gradients of the update (none when it was skipped), finite.
    pub fn gradients(
        service: &str,
        g: &Gradients,
        payload: &[f32],
        run: RunId,
        want: UpdateShape,
    ) -> Result<(), WireError> {
        g.stamp.check(service, run, Sender::Bs)?;
        shape(service, (g.update, g.batch, g.slots, g.chi), want)?;
        flag(service, "sync_targets", g.sync_targets)?;
        flag(service, "skipped", g.skipped)?;
        let n = if g.skipped == 1 {
            0
        } else {
            gradients_len(want.batch, want.slots, want.chi)
        };
        check_payload(service, payload, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `type name size align field@offset …` of a header.
    macro_rules! layout {
        ($t:ty; $($f:ident),+) => {{
            // SAFETY: `type_name` only returns the name given by `#[type_name]`.
            let name = unsafe { <$t as ZeroCopySend>::type_name() };
            let mut line = format!(
                "{name} {} {}",
                std::mem::size_of::<$t>(),
                std::mem::align_of::<$t>()
            );
            $(line += &format!(" {}@{}", stringify!($f), std::mem::offset_of!($t, $f));)+
            line
        }};
    }

    /// Every header's layout as built.
    fn layouts() -> Vec<String> {
        use agent_to_bs::Tensors;
        use agent_to_world::Action;
        use bs_to_agent::{Estimate, Gradients, UpdateRequest};
        use bs_to_launcher::Progress;
        use membership::{Control, Status};
        use swap::{SwapReply, SwapRequest};
        use world_to_agent::Observation;
        use world_to_bs::{Report, SlotReports};
        vec![
            layout!(Stamp; run_id, version, sender),
            layout!(Status; stamp, what, kind, actions, chi, obs_len, epoch, steps, epsilon,
                forward_s, backward_s, instance, _pad),
            layout!(Control; stamp, command, reason, expected, got, episode, epoch, instance,
                _pad),
            layout!(Observation; stamp, episode, slot, last, advice),
            layout!(Action; stamp, episode, slot, _pad, action),
            layout!(SlotReports; stamp, episode, slot, what, delivered, missed, violations, done,
                active, truth, predicted_mse_m2, active_to_target_m, passive_to_target_m,
                passive_to_bs_m),
            layout!(Report; agent, _pad, range_m, position, sigma_m),
            layout!(Estimate; stamp, episode, slot, _pad, position),
            layout!(UpdateRequest; stamp, update, batch, _pad),
            layout!(Gradients; stamp, update, batch, slots, chi, sync_targets, skipped, _pad),
            layout!(Tensors; stamp, update, batch, slots, chi, _pad),
            layout!(Progress; stamp, what, agent, epoch, episodes, updates, mean_error, epsilon,
                skipped, reason, _pad, expected, got),
            layout!(SwapRequest; stamp, request, agent, kind, checkpoint_len, config_len),
            layout!(SwapReply; stamp, request, agent, outcome, epoch, reason, _pad, expected,
                got),
        ]
    }

    /// The layouts of protocol version 4. A header whose size, alignment, field order or
    /// type name changes fails here: raise `PROTOCOL_VERSION` (so that old and new
    /// processes refuse each other at the hello) and pin the new layouts with it.
    const PINNED: (u32, &str) = (4, "\
armarl::Stamp 16 8 run_id@0 version@8 sender@12
armarl::Status 88 8 stamp@0 what@16 kind@20 actions@24 chi@32 obs_len@36 epoch@40 steps@48 epsilon@56 forward_s@64 backward_s@72 instance@80 _pad@84
armarl::Control 64 8 stamp@0 command@16 reason@20 expected@24 got@32 episode@40 epoch@48 instance@56 _pad@60
armarl::Observation 40 8 stamp@0 episode@16 slot@24 last@28 advice@32
armarl::Action 40 8 stamp@0 episode@16 slot@24 _pad@28 action@32
armarl::SlotReports 128 8 stamp@0 episode@16 slot@24 what@28 delivered@32 missed@36 violations@40 done@44 active@48 truth@72 predicted_mse_m2@96 active_to_target_m@104 passive_to_target_m@112 passive_to_bs_m@120
armarl::Report 48 8 agent@0 _pad@4 range_m@8 position@16 sigma_m@40
armarl::Estimate 56 8 stamp@0 episode@16 slot@24 _pad@28 position@32
armarl::UpdateRequest 32 8 stamp@0 update@16 batch@24 _pad@28
armarl::Gradients 48 8 stamp@0 update@16 batch@24 slots@28 chi@32 sync_targets@36 skipped@40 _pad@44
armarl::Tensors 40 8 stamp@0 update@16 batch@24 slots@28 chi@32 _pad@36
armarl::Progress 96 8 stamp@0 what@16 agent@20 epoch@24 episodes@32 updates@40 mean_error@48 epsilon@56 skipped@64 reason@72 _pad@76 expected@80 got@88
armarl::SwapRequest 40 8 stamp@0 request@16 agent@24 kind@28 checkpoint_len@32 config_len@36
armarl::SwapReply 64 8 stamp@0 request@16 agent@24 outcome@28 epoch@32 reason@40 _pad@44 expected@48 got@56
");

    #[test]
    fn a_tensor_or_gradient_payload_splits_into_its_parts_in_the_order_the_sender_put_them() {
        use agent_to_bs::{TensorParts, tensors_len};
        use bs_to_agent::{gradients_len, split_gradients};
        let (b, t, h) = (2, 3, 4);
        let payload: Vec<u32> = (0..tensors_len(b, t, h) as u32).collect();
        let parts = TensorParts::split(&payload, b, t, h).unwrap();
        assert_eq!(parts.q_taken, &payload[..6]);
        assert_eq!(parts.chi, &payload[6..30]);
        assert_eq!(parts.q_target, &payload[30..36]);
        assert_eq!(parts.chi_target, &payload[36..]);
        assert_eq!(parts.parts().concat(), payload);
        assert_eq!(TensorParts::split(&payload[1..], b, t, h), None);
        assert_eq!(TensorParts::split(&payload, b, t, h + 1), None);

        let grads = &payload[..gradients_len(b, t, h)];
        let (dq, dchi) = split_gradients(grads, b, t, h).unwrap();
        assert_eq!((dq.len(), dchi.len()), (6, 24));
        assert_eq!([dq, dchi].concat(), grads);
        assert_eq!(split_gradients(&payload, b, t, h), None);
    }

    #[test]
    fn the_header_layouts_are_pinned_to_the_protocol_version() {
        let built = layouts().join("\n") + "\n";
        assert_eq!(
            (PROTOCOL_VERSION, built.as_str()),
            PINNED,
            "a header layout or the version changed: raise PROTOCOL_VERSION and pin:\n{built}"
        );
    }

    #[test]
    fn an_unknown_command_status_kind_or_sender_is_refused_by_name() {
        use crate::codes::{Command, Kind, StatusWhat};
        let run = RunId(7);
        let bs = Stamp::new(run, Sender::Bs);
        let control = |command| membership::Control {
            stamp: bs,
            command,
            ..Default::default()
        };
        assert_eq!(
            validate::control("ctl", &control(Command::Stop.code()), run),
            Ok(Command::Stop)
        );
        let e = validate::control("ctl", &control(99), run).unwrap_err();
        assert_eq!(
            e.to_string(),
            "ctl: command code 99 is not one of accept (1), refuse (2), run episode (3), \
             checkpoint (4), stop (5), activate (6)"
        );

        let agent = Stamp::new(run, Sender::Agent(2));
        let status = |what, kind| membership::Status {
            stamp: agent,
            what,
            kind,
            ..Default::default()
        };
        let check = |st| validate::status("st", &st, run, Sender::Agent(2));
        assert_eq!(check(status(3, 1)), Ok(StatusWhat::Join));
        let e = check(status(9, 1)).unwrap_err().to_string();
        assert!(
            e.starts_with("st: status code 9 is not one of hello (1)"),
            "{e}"
        );
        // The kind is left to the BS's admission, which refuses an unknown one by name.
        assert_eq!(check(status(1, 77)), Ok(StatusWhat::Hello));
        let e = WireError::code("st")(Kind::try_from(77).unwrap_err()).to_string();
        assert!(
            e.starts_with("st: kind code 77 is not one of world (0)"),
            "{e}"
        );
        // An unknown sender code is not taken for an agent.
        let stranger = Stamp {
            sender: 0xFFFF_0009,
            ..agent
        };
        let from_stranger = membership::Status {
            stamp: stranger,
            ..status(1, 1)
        };
        let e = check(from_stranger).unwrap_err().to_string();
        assert!(
            e.starts_with("st: sender code 4294901769 is not one of"),
            "{e}"
        );
        assert_eq!(Sender::try_from(5), Ok(Sender::Agent(5)));

        let reports = world_to_bs::SlotReports {
            stamp: Stamp::new(run, Sender::World),
            what: 7,
            ..Default::default()
        };
        let e = validate::reports("rep", &reports, &[], run, (0, 0), 5).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("rep: reports code 7 is not one of begin (1), slot (2)"),
            "{e}"
        );
    }

    #[test]
    fn episode_codes_round_trip_both_kinds() {
        for id in [
            EpisodeId::train(0),
            EpisodeId::train(123_456),
            EpisodeId::eval(0),
            EpisodeId::eval(9),
        ] {
            assert_eq!(episode_from_code(episode_code(id)), id);
        }
        assert_ne!(
            episode_code(EpisodeId::train(3)),
            episode_code(EpisodeId::eval(3))
        );
    }

    #[test]
    fn a_stamp_is_refused_naming_both_sides() {
        let run = RunId(7);
        let s = Stamp::new(run, Sender::Agent(2));
        assert!(s.check("x", run, Sender::Agent(2)).is_ok());
        let e = s.check("x", RunId(8), Sender::Agent(2)).unwrap_err();
        assert!(matches!(
            e,
            WireError::RunId {
                got: 7,
                expected: 8,
                ..
            }
        ));
        let e = s
            .with_version(PROTOCOL_VERSION + 1)
            .check("x", run, Sender::Agent(2))
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("version {}", PROTOCOL_VERSION + 1)),
            "{msg}"
        );
        assert!(
            msg.contains(&format!("version {PROTOCOL_VERSION}")),
            "{msg}"
        );
        let e = s.check("x", run, Sender::Agent(3)).unwrap_err();
        assert!(e.to_string().contains("agent 2 where agent 3"), "{e}");
        // A hello's origin is checked without its version, which the BS answers itself.
        let newer = s.with_version(PROTOCOL_VERSION + 1);
        assert!(newer.check_origin("x", run, Sender::Agent(2)).is_ok());
        assert!(newer.check_origin("x", RunId(8), Sender::Agent(2)).is_err());
        assert!(newer.check_origin("x", run, Sender::World).is_err());
    }

    #[test]
    fn payload_checks_name_length_and_the_bad_value() {
        assert!(check_payload("s", &[1.0f32, 2.0], 2).is_ok());
        let e = check_payload("s", &[1.0f32], 2).unwrap_err();
        assert!(matches!(
            e,
            WireError::PayloadLength {
                got: 1,
                expected: 2,
                ..
            }
        ));
        let e = check_payload("s", &[1.0f32, f32::NAN], 2).unwrap_err();
        assert!(matches!(e, WireError::NotFinite { index: 1, .. }));
    }

    #[test]
    fn service_names_live_under_the_run_id() {
        let a = names::obs(RunId(1), 3).name;
        let b = names::obs(RunId(2), 3).name;
        assert_ne!(a, b);
        assert!(a.starts_with("armarl/"));
        assert_eq!(names::event(&a), format!("{a}/event"));
    }
}
