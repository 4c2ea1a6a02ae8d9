//! One service seen from one side: an [`Outbox`] publishes and notifies, an [`Inbox`]
//! receives and checks.

use super::*;

/// Sends on one service and notifies its event.
pub struct Outbox<S: Service, P, H>
where
    P: Debug + Plain + ZeroCopySend,
    H: Debug + Plain + ZeroCopySend,
{
    pub(super) name: String,
    pub(super) from: String,
    pub(super) to: String,
    pub(super) factory: PubSubFactory<S, [P], H>,
    pub(super) publisher: Publisher<S, [P], H>,
    pub(super) notifier: Notifier<S>,
    pub(super) comm: CommLog,
    /// With a relay: the cross-host publisher every message goes to instead.
    pub(super) remote: Option<relay::Sender>,
}

impl<S: Service, P, H> Outbox<S, P, H>
where
    P: Debug + Plain + ZeroCopySend,
    H: Debug + Plain + ZeroCopySend,
{
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Sends `header` with the concatenation of `parts` as payload, written straight into
    /// the loaned shared memory.
    pub fn send(&self, header: H, parts: &[&[P]]) -> Result<(), TransportError> {
        let len: usize = parts.iter().map(|p| p.len()).sum();
        if let Some(remote) = &self.remote {
            remote.send(&self.name, &header, parts)?;
            self.count(len);
            return Ok(());
        }
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(|e| service_error(&self.name, e))?;
        *sample.user_header_mut() = header;
        let payload = sample.payload_mut();
        let mut at = 0;
        for part in parts {
            payload[at..at + part.len()].copy_from_slice(part);
            at += part.len();
        }
        sample.send().map_err(|e| service_error(&self.name, e))?;
        self.notifier
            .notify()
            .map_err(|e| service_error(&self.name, e))?;
        self.count(len);
        Ok(())
    }

    /// One message of `len` payload values sent: the protocol's bytes, on one host or across.
    fn count(&self, len: usize) {
        self.comm.add(
            &self.name,
            &self.from,
            &self.to,
            std::mem::size_of::<H>(),
            len * std::mem::size_of::<P>(),
        );
    }

    /// Subscribers connected to this service now (across hosts: 1 once any matches).
    pub fn subscribers(&self) -> usize {
        match &self.remote {
            Some(r) => usize::from(r.matched()),
            None => self.factory.dynamic_config().number_of_subscribers(),
        }
    }
}

/// Receives from one service; its listener is what a WaitSet waits on.
pub struct Inbox<S: Service, P, H>
where
    P: Debug + Plain + ZeroCopySend,
    H: Debug + Plain + ZeroCopySend,
{
    pub(super) name: String,
    pub(super) subscriber: Subscriber<S, [P], H>,
    pub(super) listener: Listener<S>,
    /// With a relay: the cross-host subscriber that feeds this inbox.
    pub(super) _remote: Option<relay::Receiver>,
}

impl<S: Service, P, H> Inbox<S, P, H>
where
    P: Debug + Plain + ZeroCopySend,
    H: Debug + Plain + ZeroCopySend,
{
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn listener(&self) -> &Listener<S> {
        &self.listener
    }

    /// Connects to the service's current publishers now (mapping their memory), so that a
    /// message they send is readable even if they exit before it is read.
    pub fn connect(&self) -> Result<(), TransportError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.subscriber
            .update_connections()
            .map_err(|e| service_error(&self.name, e))
    }

    /// The oldest unread message, if any.
    pub fn try_recv(&self) -> Result<Option<Sample<S, [P], H>>, TransportError> {
        self.subscriber
            .receive()
            .map_err(|e| service_error(&self.name, e))
    }
}
