//! Joining a run: a role's hello to the BS and the BS's answer, the same for the world and
//! every agent.

use std::time::Duration;

use crate::codes::{Command, Misfit, StatusWhat};
use crate::ids::RunId;
use crate::transport::{
    Inbox, Outbox, Transport, TransportError, Wire, await_subscriber, wait_for,
};
use crate::wire::membership::{Control, Status};
use crate::wire::{Sender, Stamp, WireError, names, validate};

#[derive(Debug, thiserror::Error)]
pub enum JoinError {
    #[error("the BS refused this {role}: {misfit}")]
    Refused { role: String, misfit: Misfit },
    #[error("the BS answered the hello with command {0}, neither accept nor refuse")]
    Unexpected(Command),
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// A role's two membership ports: its status messages to the BS and the BS's control
/// messages to it.
pub struct Membership<S: Transport> {
    pub role: String,
    pub sender: Sender,
    /// This process's number among the processes of its role (see [`Status::instance`]).
    pub instance: u32,
    pub status: Outbox<S, u8, Status>,
    pub control: Inbox<S, u8, Control>,
}

impl<S: Transport> Membership<S> {
    pub fn open(
        wire: &crate::transport::Wire<S>,
        role: &str,
        sender: Sender,
        instance: u32,
    ) -> Result<Self, TransportError> {
        let run = wire.run();
        Ok(Self {
            role: role.into(),
            sender,
            instance,
            status: wire.outbox(&names::status(run, role), 0, role, "bs")?,
            control: wire.inbox(&names::control(run, role))?,
        })
    }

    /// The next control message from the BS addressed to this process, checked and its
    /// command decoded; those for another process of the role (an agent and its
    /// replacement share the service) are skipped.
    pub fn poll(&self, run: RunId) -> Result<Option<(Command, Control)>, JoinError> {
        while let Some(sample) = self.control.try_recv()? {
            let c = *sample.user_header();
            let command = validate::control(self.control.name(), &c, run)?;
            if c.instance == self.instance {
                return Ok(Some((command, c)));
            }
        }
        Ok(None)
    }

    pub fn send_status(&self, mut s: Status, run: RunId) -> Result<(), TransportError> {
        if s.stamp == Stamp::default() {
            s.stamp = Stamp::new(run, self.sender);
        }
        s.instance = self.instance;
        self.status.send(s, &[])
    }

    /// Says hello and waits for the answer; `waitset` must have this membership's control
    /// listener attached.
    pub fn hello(
        &self,
        run: RunId,
        hello: Status,
        waitset: &iceoryx2::prelude::WaitSet<S>,
        wire: &Wire<S>,
        timeout: Duration,
    ) -> Result<(), JoinError> {
        debug_assert!(
            hello.what == StatusWhat::Hello.code() || hello.what == StatusWhat::Join.code()
        );
        await_subscriber(&self.status, wire.shutdown(), timeout)?;
        // The BS creates a role's control publisher before its status subscriber: the
        // answer's publisher exists now; connecting maps it, so the answer stays readable
        // even if the BS exits right after sending it.
        self.control.connect()?;
        self.send_status(hello, run)?;
        let answer = wait_for(
            waitset,
            &[self.control.listener()],
            wire,
            timeout,
            || format!("the BS's answer to the hello of {}", self.role),
            || self.poll(run),
        )?;
        match answer {
            (Command::Accept, _) => Ok(()),
            (Command::Refuse, c) => Err(JoinError::Refused {
                role: self.role.clone(),
                misfit: Misfit::from_wire(c.reason, c.expected, c.got)
                    .map_err(WireError::code(self.control.name()))?,
            }),
            (other, _) => Err(JoinError::Unexpected(other)),
        }
    }
}
