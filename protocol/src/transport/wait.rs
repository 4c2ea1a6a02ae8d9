//! Waiting in a WaitSet with a deadline, a stop flag and the census of dead peers.

use super::*;

/// What a role waits with: its waitset and attached listeners, its wire (for the
/// shutdown flag and the census) and how long a peer may be silent.
pub struct Waiter<'w, S: Service> {
    pub waitset: &'w WaitSet<S>,
    pub listeners: &'w [&'w Listener<S>],
    pub wire: &'w Wire<S>,
    pub timeout: Duration,
}

// By hand: a derive would ask `S: Copy`, but only references are copied.
impl<S: Service> Clone for Waiter<'_, S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S: Service> Copy for Waiter<'_, S> {}

impl<S: Service> Waiter<'_, S> {
    /// [`wait_for`] with this waiter's waitset, listeners, wire and timeout.
    pub fn wait<T, E: From<TransportError>>(
        &self,
        what: impl Fn() -> String,
        poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<T, E> {
        wait_for(
            self.waitset,
            self.listeners,
            self.wire,
            self.timeout,
            what,
            poll,
        )
    }
}

/// Waits in `waitset` (with `listeners` attached) until `poll` yields something, the
/// deadline passes, or a stop is requested. `poll` runs first and after every wake-up; every
/// listener is drained on each wake-up, so a message sent while `poll` ran wakes the next
/// wait at once. The stop request and the peers watched are `wire`'s ([`Wire::watch`]).
/// `poll` fails with the caller's own error type; the wait's own failures (timeout, stop, a
/// dead watched peer, the WaitSet) become that type too.
pub fn wait_for<S: Service, T, E: From<TransportError>>(
    waitset: &WaitSet<S>,
    listeners: &[&Listener<S>],
    wire: &Wire<S>,
    timeout: Duration,
    what: impl Fn() -> String,
    mut poll: impl FnMut() -> Result<Option<T>, E>,
) -> Result<T, E> {
    let start = Instant::now();
    let shutdown = wire.shutdown();
    loop {
        if let Some(v) = poll()? {
            return Ok(v);
        }
        wire.check_peers()?;
        if shutdown.requested() {
            return Err(TransportError::Stopped.into());
        }
        let waited = start.elapsed();
        if waited >= timeout {
            return Err(TransportError::Timeout {
                what: what(),
                waited,
            }
            .into());
        }
        let slice = (timeout - waited).min(WAIT_SLICE);
        let result = waitset
            .wait_and_process_once_with_timeout(
                |_| {
                    for l in listeners {
                        // Drain: the data is in the subscribers, the events only wake us.
                        let _ = l.try_wait(|_| {});
                    }
                    CallbackProgression::Stop
                },
                slice,
            )
            .map_err(|e| {
                E::from(service_error(
                    &format!("waitset, waiting for {}", what()),
                    e,
                ))
            })?;
        match result {
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => {
                shutdown.request();
                return Err(TransportError::Stopped.into());
            }
            WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => {}
        }
    }
}

/// Attaches every listener to the waitset; keep the guards alive while waiting.
pub fn attach<'w, 'a, S: Transport>(
    waitset: &'w WaitSet<S>,
    listeners: &[&'a Listener<S>],
) -> Result<Vec<WaitSetGuard<'w, 'a, S>>, TransportError> {
    listeners
        .iter()
        .map(|l| S::attach_one(waitset, l).map_err(|e| service_error("waitset, attaching", e)))
        .collect()
}

/// Waits (checking every few milliseconds; only while a cluster starts) until `outbox` has a
/// subscriber, so that a hello is not sent into the void.
pub fn await_subscriber<S: Service, P, H>(
    outbox: &Outbox<S, P, H>,
    shutdown: &Shutdown,
    timeout: Duration,
) -> Result<(), TransportError>
where
    P: Debug + Plain + ZeroCopySend,
    H: Debug + Plain + ZeroCopySend,
{
    let start = Instant::now();
    while outbox.subscribers() == 0 {
        if shutdown.requested() {
            return Err(TransportError::Stopped);
        }
        if start.elapsed() >= timeout {
            return Err(TransportError::Timeout {
                what: format!("a subscriber on `{}`", outbox.name()),
                waited: start.elapsed(),
            });
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}
