//! The relay as built without the `zenoh` feature: its types exist so that every caller
//! builds the same, but none can be made — [`Relay::open`] says how to get one.

use super::*;

pub use super::link::{CONNECT_TIMEOUT, Link, RelaySpec};

/// Never made in this build.
#[derive(Debug)]
pub enum Relay {}

impl Relay {
    /// Fails: this build has no cross-host transport.
    pub fn open(spec: &RelaySpec) -> Result<Arc<Self>, TransportError> {
        Err(TransportError::RelaySetup {
            what: format!(
                "{:?} needs the cross-host transport, and this armarl was built without it \
                 (build with `--features zenoh`)",
                spec.link
            ),
        })
    }
}

pub(super) enum Sender {}

impl Sender {
    pub(super) fn send<P, H>(&self, _: &str, _: &H, _: &[&[P]]) -> Result<(), TransportError> {
        match *self {}
    }
    pub(super) fn matched(&self) -> bool {
        match *self {}
    }
}

pub(super) enum Receiver {}

pub(super) enum Remote {}

impl Remote {
    pub(super) fn join(relay: &Arc<Relay>, _: RunId, _: &str) -> Result<Self, TransportError> {
        match **relay {}
    }
    pub(super) fn take_dead(&self, _: impl Fn(&str) -> bool) -> Vec<String> {
        match *self {}
    }
    pub(super) fn sender(&self, _: &str) -> Result<Sender, TransportError> {
        match *self {}
    }
    // The same signature as the relay's, whose type parameters choose the local sender.
    #[allow(clippy::extra_unused_type_parameters)]
    pub(super) fn receiver<P, H>(&self, _: &Endpoint) -> Result<Receiver, TransportError> {
        match *self {}
    }
}
