//! What the launcher does about a role that ended with an error. Each role's error type
//! answers it for each of its variants, in a `match` without a catch-all arm, so that a new
//! variant cannot be added without deciding.

use crate::join::JoinError;
use crate::transport::TransportError;
use crate::wire::WireError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Disposition {
    /// A requested stop (a signal, the launcher): not a failure.
    Stopped,
    /// The role failed on its input (a refused hello, a checkpoint or config that does not
    /// fit): starting it again would fail again, so it is not restarted.
    Fatal,
    /// Anything else: the cluster is started again from the last checkpoint, within the
    /// role's restart policy.
    Restart,
}

impl TransportError {
    pub fn disposition(&self) -> Disposition {
        match self {
            TransportError::Stopped => Disposition::Stopped,
            TransportError::Setup { .. }
            | TransportError::Service { .. }
            | TransportError::Timeout { .. }
            | TransportError::PeerDied { .. }
            | TransportError::Relay { .. } => Disposition::Restart,
            TransportError::RelaySetup { .. } => Disposition::Fatal,
        }
    }
}

impl WireError {
    /// A message that failed its checks: a damaged or stray peer, not this role's input.
    pub fn disposition(&self) -> Disposition {
        match self {
            WireError::RunId { .. }
            | WireError::Version { .. }
            | WireError::Sender { .. }
            | WireError::Field { .. }
            | WireError::PayloadLength { .. }
            | WireError::NotFinite { .. }
            | WireError::Episode { .. }
            | WireError::Code { .. }
            | WireError::Encoding { .. } => Disposition::Restart,
        }
    }
}

impl JoinError {
    pub fn disposition(&self) -> Disposition {
        match self {
            JoinError::Refused { .. } => Disposition::Fatal,
            JoinError::Unexpected(_) => Disposition::Restart,
            JoinError::Wire(e) => e.disposition(),
            JoinError::Transport(e) => e.disposition(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codes::{Misfit, Refusal};

    #[test]
    fn a_refusal_is_fatal_a_stop_is_a_stop_and_a_lost_peer_restarts() {
        let refused = JoinError::Refused {
            role: "agent-1".into(),
            misfit: Misfit {
                what: Refusal::Actions,
                expected: 27,
                got: 9,
            },
        };
        assert_eq!(refused.disposition(), Disposition::Fatal);
        assert_eq!(
            JoinError::Transport(TransportError::Stopped).disposition(),
            Disposition::Stopped
        );
        let lost = TransportError::PeerDied { peers: "bs".into() };
        assert_eq!(
            JoinError::Transport(lost).disposition(),
            Disposition::Restart
        );
        let timeout = TransportError::Timeout {
            what: "the BS's answer".into(),
            waited: std::time::Duration::from_secs(1),
        };
        assert_eq!(timeout.disposition(), Disposition::Restart);
    }
}
