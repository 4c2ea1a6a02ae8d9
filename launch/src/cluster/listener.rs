//! The launcher's listener thread: the BS's progress and `armarl swap`'s requests in, as
//! [`Event`]s, and the answers to the tool out.

use std::path::PathBuf;
use std::time::Duration;

use armarl_protocol::codes::SwapOutcome;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{
    Relay, Shutdown, Transport, TransportError, Wire, attach, wait_for,
};
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::swap::{MAX_TEXT, SwapReply, SwapRequest};
use armarl_protocol::wire::{Sender, Stamp, WireError, names, validate};
use tokio::sync::mpsc;

use super::Event;
use super::replacements::{Answer, SwapAsk};

/// The launcher's ears: the BS's progress and `armarl swap`'s requests in, the answers to
/// those out.
pub(super) fn listen<S: Transport>(
    run: RunId,
    shutdown: &Shutdown,
    tx: &mpsc::UnboundedSender<Event>,
    ready: &std::sync::mpsc::Sender<()>,
    answers: &std::sync::mpsc::Receiver<Answer>,
    relay: Option<std::sync::Arc<Relay>>,
) -> anyhow::Result<()> {
    let wire = Wire::<S>::open_relayed(run, "launcher", shutdown.clone(), relay.as_ref())?;
    let progress = wire.inbox::<u8, Progress>(&names::progress(run))?;
    let requests = wire.inbox::<u8, SwapRequest>(&names::swap_request(run))?;
    let replies =
        wire.outbox::<u8, SwapReply>(&names::swap_reply(run), MAX_TEXT, "launcher", "tool")?;
    let waitset = wire.waitset()?;
    let listeners = [progress.listener(), requests.listener()];
    let _guards = attach(&waitset, &listeners)?;
    let _ = ready.send(());
    let stamp = Stamp::new(run, Sender::Launcher);
    loop {
        let got = wait_for(
            &waitset,
            &listeners,
            &wire,
            Duration::from_secs(3600),
            || "the BS's progress".into(),
            || -> Result<Option<Event>, TransportError> {
                while let Ok(a) = answers.try_recv() {
                    let text = a.text.as_bytes();
                    let text = &text[..text.len().min(MAX_TEXT)];
                    replies.send(SwapReply { stamp, ..a.header }, &[text])?;
                }
                if let Some(s) = progress.try_recv()? {
                    let p = *s.user_header();
                    match validate::progress(progress.name(), &p, run) {
                        Ok(what) => return Ok(Some(Event::Progress(what, p))),
                        Err(e) => tracing::warn!("dropped a progress message: {e}"),
                    }
                }
                if let Some(s) = requests.try_recv()? {
                    match read_swap(requests.name(), s.user_header(), s.payload(), run) {
                        Ok(ask) => return Ok(Some(Event::Swap(ask))),
                        Err(e) => {
                            tracing::warn!("dropped a swap request: {e}");
                            let h = s.user_header();
                            replies.send(
                                SwapReply {
                                    stamp,
                                    request: h.request,
                                    agent: h.agent,
                                    outcome: SwapOutcome::Rejected.code(),
                                    ..SwapReply::default()
                                },
                                &[e.to_string().as_bytes()],
                            )?;
                        }
                    }
                }
                Ok(None)
            },
        );
        match got {
            Ok(e) => {
                let _ = tx.send(e);
            }
            Err(TransportError::Stopped) => return Ok(()),
            Err(TransportError::Timeout { .. }) => continue,
            Err(e) => return Err(e.into()),
        }
    }
}

/// A swap request, checked ([`validate::swap_request`]).
fn read_swap(
    service: &str,
    h: &SwapRequest,
    payload: &[u8],
    run: RunId,
) -> Result<SwapAsk, WireError> {
    let (checkpoint, config) = validate::swap_request(service, h, payload, run)?;
    Ok(SwapAsk {
        request: h.request,
        agent: h.agent,
        kind: h.kind,
        checkpoint: checkpoint.map(PathBuf::from),
        config: config.map(PathBuf::from),
    })
}
