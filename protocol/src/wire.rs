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
use crate::ids::{EpisodeId, EpisodeKind, RunId};

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sender {
    World,
    Bs,
    Agent(u32),
}

const WORLD_CODE: u32 = 0xFFFF_0001;
const BS_CODE: u32 = 0xFFFF_0002;

impl Sender {
    pub fn code(self) -> u32 {
        match self {
            Sender::World => WORLD_CODE,
            Sender::Bs => BS_CODE,
            Sender::Agent(k) => k,
        }
    }

    pub fn from_code(code: u32) -> Self {
        match code {
            WORLD_CODE => Sender::World,
            BS_CODE => Sender::Bs,
            k => Sender::Agent(k),
        }
    }
}

impl std::fmt::Display for Sender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sender::World => write!(f, "world"),
            Sender::Bs => write!(f, "bs"),
            Sender::Agent(k) => write!(f, "agent {k}"),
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
        let got = Sender::from_code(self.sender);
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
    /// The event service paired with a data service.
    pub fn event(data: &str) -> String {
        format!("{data}/event")
    }
    /// The role name of agent k in status/control names.
    pub fn agent_role(k: usize) -> String {
        format!("agent/{k}")
    }
    pub const WORLD_ROLE: &str = "world";
}

/// Hellos and acknowledgements (world or agent → BS), and the BS's answers and commands
/// (BS → world or agent).
pub mod membership {
    use super::*;

    /// What a status message says.
    pub mod status {
        pub const HELLO: u32 = 1;
        /// A checkpoint for the epoch in `epoch` is on disk.
        pub const SAVED: u32 = 2;
    }

    /// The kinds an agent process can be; the world says [`kind::WORLD`].
    pub mod kind {
        pub const WORLD: u32 = 0;
        pub const GRU: u32 = 1;
        pub const MLP: u32 = 2;
        pub const HEURISTIC: u32 = 3;

        pub fn name(k: u32) -> &'static str {
            match k {
                WORLD => "world",
                GRU => "gru",
                MLP => "mlp",
                HEURISTIC => "heuristic",
                _ => "unknown",
            }
        }
    }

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
        /// With [`status::SAVED`]: wall-clock seconds this agent spent in its forward and
        /// backward halves of the epoch's updates (timing only, never in the metrics).
        pub forward_s: f64,
        pub backward_s: f64,
    }

    /// What a control message says.
    pub mod command {
        pub const ACCEPT: u32 = 1;
        pub const REFUSE: u32 = 2;
        /// World: run the episode in `episode`.
        pub const RUN_EPISODE: u32 = 3;
        /// Save a checkpoint for `epoch` and say [`super::status::SAVED`].
        pub const CHECKPOINT: u32 = 4;
        pub const STOP: u32 = 5;
    }

    /// Why the BS refused a hello.
    pub mod refusal {
        pub const VERSION: u32 = 1;
        pub const ACTIONS: u32 = 2;
        pub const CHI: u32 = 3;
        pub const KIND: u32 = 4;
        pub const OBSERVATION: u32 = 5;

        pub fn what(code: u32) -> &'static str {
            match code {
                VERSION => "protocol version",
                ACTIONS => "action count",
                CHI => "χ size",
                KIND => "agent kind",
                OBSERVATION => "observation length",
                _ => "unknown field",
            }
        }
    }

    /// A BS → role message; payload empty.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Control")]
    pub struct Control {
        pub stamp: Stamp,
        pub command: u32,
        /// With [`command::REFUSE`]: which field, the value the BS expected, the value sent.
        pub reason: u32,
        pub expected: u64,
        pub got: u64,
        pub episode: u64,
        pub epoch: u64,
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
    }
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

    /// Values per delivered report in the payload: agent index, measured range (m), the
    /// reporting UAV's position (x, y, z).
    pub const REPORT_VALUES: usize = 5;

    pub mod what {
        /// The episode begins; `active` holds the BS's starting guess of the target.
        pub const BEGIN: u32 = 1;
        pub const SLOT: u32 = 2;
    }

    /// Payload: `delivered × REPORT_VALUES` f64.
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
    }

    pub fn gradients_len(batch: usize, slots: usize, chi: usize) -> usize {
        batch * slots * (1 + chi)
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
}

/// BS → launcher: progress of the run.
pub mod bs_to_launcher {
    use super::*;

    pub mod what {
        /// Every hello was accepted; training starts.
        pub const READY: u32 = 1;
        /// A training episode (and its update) finished.
        pub const EPISODE: u32 = 2;
        /// An epoch finished; `mean_error` is its evaluation's.
        pub const EPOCH: u32 = 3;
        /// Every epoch is done and written.
        pub const DONE: u32 = 4;
    }

    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("armarl::Progress")]
    pub struct Progress {
        pub stamp: Stamp,
        pub what: u32,
        pub _pad: u32,
        pub epoch: u64,
        pub episodes: u64,
        pub updates: u64,
        pub mean_error: f64,
        pub epsilon: f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_protocol_version_is_pinned() {
        // Changing a header's layout or meaning means raising this, on purpose.
        assert_eq!(PROTOCOL_VERSION, 1);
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
