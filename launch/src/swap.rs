//! `armarl swap RUN_DIR --agent K (--kind K | --checkpoint FILE)`: asks the launcher of a
//! running multi-process run to replace one agent. The launcher starts the new process;
//! it says hello to the BS, which checks it like any agent and, if it fits, hands it the
//! UAV's state at the next epoch boundary and only then stops the old one. The answer
//! comes back here: swapped (at which epoch), refused (which field, both values), or failed.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use armarl_agents::role::AgentKind;
use armarl_protocol::codes;
use armarl_protocol::ids::RunId;
use armarl_protocol::run_dir::RunDir;
use armarl_protocol::transport::{
    Ipc, Local, Relay, RelaySpec, Shutdown, Transport, TransportError, Watch, Wire, attach,
    await_subscriber, wait_for,
};
use armarl_protocol::wire::swap::{MAX_TEXT, SwapReply, SwapRequest};
use armarl_protocol::wire::{Sender, Stamp, names};

/// What a swap asks for.
#[derive(Debug, Clone)]
pub struct SwapAsk {
    pub run_dir: PathBuf,
    pub agent: usize,
    pub kind: Option<AgentKind>,
    pub checkpoint: Option<PathBuf>,
    pub config: Option<PathBuf>,
    /// How long to wait for the answer: the swap happens at the next epoch boundary.
    pub timeout: Duration,
    /// Across hosts: how to reach the launcher of a run started with `--hosts`.
    pub link: Option<RelaySpec>,
}

/// How a swap ended.
#[derive(Debug, Clone, PartialEq)]
pub struct SwapOutcome {
    pub swapped: bool,
    pub text: String,
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::fs::canonicalize(p).with_context(|| format!("{} cannot be read", p.display()))
}

/// Sends the request to the run's launcher and waits for its answer.
pub fn swap(ask: &SwapAsk) -> anyhow::Result<SwapOutcome> {
    let id_path = RunDir::new(&ask.run_dir).run_id();
    let text = std::fs::read_to_string(&id_path).with_context(|| {
        format!(
            "{} is not a run folder of a running run (no run_id)",
            ask.run_dir.display()
        )
    })?;
    let run = RunId::parse(text.trim())
        .with_context(|| format!("{}: `{}` is not a run id", id_path.display(), text.trim()))?;
    if ask.kind.is_none() && ask.checkpoint.is_none() {
        bail!(
            "say what replaces agent {}: --kind or --checkpoint",
            ask.agent
        );
    }
    // The launcher runs elsewhere: it gets absolute paths.
    let checkpoint = ask.checkpoint.as_deref().map(absolute).transpose()?;
    let config = ask.config.as_deref().map(absolute).transpose()?;
    let bytes = |p: &Option<PathBuf>| {
        p.as_ref()
            .map(|p| p.display().to_string().into_bytes())
            .unwrap_or_default()
    };
    let (a, b) = (bytes(&checkpoint), bytes(&config));
    if a.len() + b.len() > MAX_TEXT {
        bail!("the paths are longer than {MAX_TEXT} bytes");
    }
    match &ask.link {
        Some(spec) => {
            let relay = Relay::open(spec).context("reaching the launcher across hosts")?;
            ask_launcher::<Local>(ask, run, (&a, &b), Some(&relay))
        }
        None => ask_launcher::<Ipc>(ask, run, (&a, &b), None),
    }
}

/// Sends the swap request (its payload: the checkpoint's and the config's paths) to run
/// `run`'s launcher, over `relay` if given, and waits for the answer.
fn ask_launcher<S: Transport>(
    ask: &SwapAsk,
    run: RunId,
    (a, b): (&[u8], &[u8]),
    relay: Option<&std::sync::Arc<Relay>>,
) -> anyhow::Result<SwapOutcome> {
    let shutdown = Shutdown::new();
    let wire = Wire::<S>::open_relayed(run, names::SWAP_NODE, shutdown.clone(), relay)?;
    // A launcher killed while the swap is in flight fails the wait at once.
    wire.watch(Watch::Named(vec!["launcher".into()]));
    let requests =
        wire.outbox::<u8, SwapRequest>(&names::swap_request(run), MAX_TEXT, "tool", "launcher")?;
    let replies = wire.inbox::<u8, SwapReply>(&names::swap_reply(run))?;
    let waitset = wire.waitset()?;
    let _guards = attach(&waitset, &[replies.listener()])?;
    await_subscriber(&requests, &shutdown, Duration::from_secs(10)).map_err(|e| match e {
        TransportError::Timeout { .. } => anyhow::anyhow!(
            "no launcher is running {} (run {run}): nobody listens for swaps",
            ask.run_dir.display()
        ),
        e => e.into(),
    })?;
    replies.connect()?;
    let request = RunId::fresh().0;
    requests.send(
        SwapRequest {
            stamp: Stamp::new(run, Sender::Tool),
            request,
            agent: ask.agent as u32,
            kind: ask.kind.map_or(0, AgentKind::code),
            checkpoint_len: a.len() as u32,
            config_len: b.len() as u32,
        },
        &[&[a, b].concat()],
    )?;
    let (header, text) = wait_for(
        &waitset,
        &[replies.listener()],
        &wire,
        ask.timeout,
        || format!("the launcher's answer to the swap of agent {}", ask.agent),
        || -> Result<_, TransportError> {
            while let Some(s) = replies.try_recv()? {
                let h = *s.user_header();
                if h.request != request {
                    continue;
                }
                if let Err(e) = h.stamp.check(replies.name(), run, Sender::Launcher) {
                    tracing::warn!("dropped an answer: {e}");
                    continue;
                }
                let text = String::from_utf8_lossy(s.payload()).into_owned();
                return Ok(Some((h, text)));
            }
            Ok(None)
        },
    )?;
    let outcome = codes::SwapOutcome::try_from(header.outcome)
        .with_context(|| format!("the launcher's answer ({text})"))?;
    let swapped = outcome == codes::SwapOutcome::Swapped;
    Ok(SwapOutcome { swapped, text })
}
