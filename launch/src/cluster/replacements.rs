//! Swapping an agent: the replacement `armarl swap` asks for is started, the BS accepts or
//! refuses it, and the tool is answered.

use std::path::PathBuf;
use std::time::Duration;

use armarl_agents::role::{AgentKind, checkpoint_kind};
use armarl_protocol::codes::{Kind, Misfit, SwapOutcome};
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::swap::SwapReply;

use super::members::{Cluster, Standing};
use crate::roles::{AgentSpec, Role};

/// A swap request read from the wire.
#[derive(Debug, Clone)]
pub(super) struct SwapAsk {
    pub(super) request: u64,
    pub(super) agent: u32,
    pub(super) kind: u32,
    pub(super) checkpoint: Option<PathBuf>,
    pub(super) config: Option<PathBuf>,
}

/// An answer to `armarl swap`.
#[derive(Debug, Clone)]
pub(super) struct Answer {
    pub(super) header: SwapReply,
    pub(super) text: String,
}

/// How long an answer to `armarl swap` waits, after its replacement ended unanswered, for
/// the BS's word on it. The BS tells the launcher of a refusal before it tells the
/// replacement, but the two arrive by different roads (the progress service, the process's
/// exit), so the exit can be seen first.
pub(super) const REFUSAL_GRACE: Duration = Duration::from_secs(3);

pub(super) fn reply(ask: &SwapAsk, outcome: SwapOutcome) -> SwapReply {
    SwapReply {
        request: ask.request,
        agent: ask.agent,
        outcome: outcome.code(),
        ..SwapReply::default()
    }
}

impl Cluster {
    /// Starts the replacement a swap asks for; it says hello itself and the BS answers.
    pub(super) fn start_swap(&mut self, ask: &SwapAsk) -> Result<String, String> {
        if self.in_process {
            return Err("swapping needs a multi-process run (this one is --in-process)".into());
        }
        let k = self.config.uav_count();
        let index = ask.agent as usize;
        if index >= k {
            return Err(format!(
                "agent {index} is not one of this run's agents (0..{k})"
            ));
        }
        if self.candidate(ask.agent).is_some() {
            return Err(format!("a replacement of agent {index} is already waiting"));
        }
        let kind = match (ask.kind, &ask.checkpoint) {
            (0, Some(file)) => {
                checkpoint_kind(file).map_err(|e| format!("{:#}", anyhow::Error::new(e)))?
            }
            (0, None) => return Err("neither a kind nor a checkpoint was given".into()),
            (code, _) => Kind::try_from(code)
                .ok()
                .and_then(AgentKind::from_wire)
                .ok_or_else(|| {
                    let known: Vec<String> = AgentKind::ALL
                        .iter()
                        .map(|k| format!("{} {}", k.name(), k.code()))
                        .collect();
                    format!(
                        "agent kind code {code} is not an agent's ({})",
                        known.join(", ")
                    )
                })?,
        };
        if let Some(file) = &ask.checkpoint {
            self.networks_fit(index, kind, file, ask.config.as_deref())?;
        }
        let instance = self.next_instance[index];
        self.next_instance[index] += 1;
        let spec = AgentSpec {
            instance,
            replace: true,
            networks: ask.checkpoint.clone(),
            config: ask.config.clone(),
            ..AgentSpec::new(index, kind)
        };
        self.start(
            Role::Agent(spec),
            Standing::Candidate {
                request: ask.request,
                answered: false,
            },
        )
        .map_err(|e| format!("{e:#}"))?;
        Ok(format!(
            "swap: a {} agent {index} (instance {instance}) is starting; it takes over at the next epoch boundary",
            kind.name()
        ))
    }

    /// Whether the networks of `file` load into agent `index` as a `kind` under the config
    /// the replacement would run with (`config`, or the run's): refused, naming the armarl
    /// that wrote them and this one, before any process starts.
    fn networks_fit(
        &self,
        index: usize,
        kind: AgentKind,
        file: &std::path::Path,
        config: Option<&std::path::Path>,
    ) -> Result<(), String> {
        let own;
        let c = match config {
            Some(path) => {
                own = armarl_protocol::RunConfig::load(path).map_err(|e| {
                    format!("loading {}: {:#}", path.display(), anyhow::Error::new(e))
                })?;
                &own
            }
            None => &self.config,
        };
        crate::fit::networks_fit(c, index, kind, file).map_err(|m| {
            format!(
                "{m}; this is {}. Swap it in with the config it was trained with \
                 (--config ITS_RUN/config.toml), or with the armarl that wrote it",
                armarl_protocol::config::schema::this_armarl()
            )
        })
    }

    /// The running replacement of `agent`.
    fn candidate(&self, agent: u32) -> Option<usize> {
        self.members.iter().position(|m| {
            !m.ended
                && matches!(m.standing, Standing::Candidate { .. })
                && matches!(&m.role, Role::Agent(a) if a.index == agent as usize)
        })
    }

    /// The replacement of `agent` whose tool has not been answered, running or ended.
    fn unanswered(&self, agent: u32) -> Option<usize> {
        self.members.iter().position(|m| {
            matches!(
                m.standing,
                Standing::Candidate {
                    answered: false,
                    ..
                }
            ) && matches!(&m.role, Role::Agent(a) if a.index == agent as usize)
        })
    }

    /// Tells the tool that started replacement `member` that it failed, unless the tool was
    /// answered already; the line to log, if it was told.
    pub(super) fn replacement_failed(
        &mut self,
        member: usize,
        why: &str,
        answers: &std::sync::mpsc::Sender<Answer>,
    ) -> Option<String> {
        let request = self.mark_answered(member)?;
        let _ = answers.send(Answer {
            header: SwapReply {
                request,
                outcome: SwapOutcome::Failed.code(),
                ..SwapReply::default()
            },
            text: why.to_string(),
        });
        Some(format!(
            "swap: the replacement of {} failed: {why}",
            self.members[member].role.name()
        ))
    }

    /// Marks replacement `member`'s tool as answered; its request, if it was not yet.
    fn mark_answered(&mut self, member: usize) -> Option<u64> {
        let m = &mut self.members[member];
        let Standing::Candidate {
            request,
            answered: false,
        } = m.standing
        else {
            return None;
        };
        m.standing = Standing::Candidate {
            request,
            answered: true,
        };
        Some(request)
    }

    /// The BS says the replacement of `p.agent` took over.
    pub(super) fn swapped(
        &mut self,
        p: Progress,
        agents: &mut [AgentSpec],
        answers: &std::sync::mpsc::Sender<Answer>,
    ) -> String {
        let index = p.agent as usize;
        let Some(new) = self.candidate(p.agent) else {
            return format!("the BS swapped agent {index}, but no replacement of it is known");
        };
        for m in self.members.iter_mut() {
            if m.standing == Standing::Current
                && matches!(&m.role, Role::Agent(a) if a.index == index)
            {
                m.standing = Standing::Retiring;
            }
        }
        let request = match self.members[new].standing {
            Standing::Candidate { request, .. } => request,
            _ => 0,
        };
        self.members[new].standing = Standing::Current;
        if let (Role::Agent(spec), Some(slot)) = (&self.members[new].role, agents.get_mut(index)) {
            // A later cluster starts this agent from its checkpoints, as itself.
            *slot = AgentSpec {
                replace: false,
                networks: None,
                instance: 0,
                ..spec.clone()
            };
        }
        let kind_name = Kind::describe(p.got);
        let text = format!(
            "agent {index} is now a {kind_name} agent, from epoch {} on",
            p.epoch + 1
        );
        let _ = answers.send(Answer {
            header: SwapReply {
                request,
                agent: p.agent,
                outcome: SwapOutcome::Swapped.code(),
                epoch: p.epoch,
                ..SwapReply::default()
            },
            text: text.clone(),
        });
        self.write_processes();
        format!("swap: {text}")
    }

    /// The BS refused the replacement of `p.agent`; the running agent goes on.
    pub(super) fn swap_refused(
        &mut self,
        p: Progress,
        answers: &std::sync::mpsc::Sender<Answer>,
    ) -> String {
        let text = match Misfit::from_wire(p.reason, p.expected, p.got) {
            Ok(misfit) => format!(
                "the BS refused the replacement of agent {}: {misfit}; agent {} goes on unchanged",
                p.agent, p.agent
            ),
            Err(e) => format!(
                "the BS refused the replacement of agent {} ({e}); agent {} goes on unchanged",
                p.agent, p.agent
            ),
        };
        let request = self
            .unanswered(p.agent)
            .and_then(|m| self.mark_answered(m))
            .unwrap_or(0);
        let _ = answers.send(Answer {
            header: SwapReply {
                request,
                agent: p.agent,
                outcome: SwapOutcome::Refused.code(),
                reason: p.reason,
                expected: p.expected,
                got: p.got,
                ..SwapReply::default()
            },
            text: text.clone(),
        });
        format!("swap: {text}")
    }
}
