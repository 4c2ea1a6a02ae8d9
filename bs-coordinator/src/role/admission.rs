//! Who is in the cluster: the first hellos (each checked and answered, the run fails on a
//! refusal), a replacement's hello at any time later (`armarl swap`: refused, and the
//! running agent goes on, or accepted to take over), the hand-over at an epoch boundary,
//! and the statuses kept for whoever waits for them.

use std::collections::VecDeque;

use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::codes::{Command, Kind, Misfit, ProgressWhat, Refusal, StatusWhat};
use armarl_protocol::config::Algo;
use armarl_protocol::contract::actions::ActionSpace;
use armarl_protocol::contract::observation::ObservationLayout;
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::membership::{Control, Status};
use armarl_protocol::wire::validate;
use armarl_protocol::wire::{Sender, expect_field, names};

use super::{BsRoleError, Ctx};

/// A process that asked to replace an agent (`armarl swap`) and was accepted; it takes over
/// at the next epoch boundary.
#[derive(Debug, Clone, Copy)]
pub(super) struct Candidate {
    pub(super) instance: u32,
    kind: Kind,
}

/// One agent index: who runs it and who is to take over.
#[derive(Debug, Default)]
pub(super) struct Member {
    /// The running process (its hello's instance).
    pub(super) current: u32,
    /// Its kind, once its hello is accepted.
    kind: Option<Kind>,
    pub(super) candidate: Option<Candidate>,
    /// Statuses read (while routing replacements' hellos) but not yet consumed.
    stash: VecDeque<Status>,
}

impl<S: Transport> Ctx<'_, S> {
    /// Waits for every hello and answers each; fails on the first refusal.
    pub(super) fn admit(&mut self) -> Result<(), BsRoleError> {
        let k = self.c.uav_count();
        let ports = self.ports;
        let mut joined = vec![false; k + 1];
        while joined.iter().any(|j| !j) {
            let (slot, hello) = self.wait(
                || {
                    let missing: Vec<String> = joined
                        .iter()
                        .enumerate()
                        .filter(|(_, j)| !**j)
                        .map(|(i, _)| {
                            if i == k {
                                "the world".to_string()
                            } else {
                                format!("agent {i}")
                            }
                        })
                        .collect();
                    format!("hellos from {}", missing.join(", "))
                },
                |_| {
                    for (i, inbox) in ports
                        .agents
                        .iter()
                        .map(|a| &a.status)
                        .chain(std::iter::once(&ports.world_status))
                        .enumerate()
                    {
                        if joined[i] {
                            continue;
                        }
                        if let Some(s) = inbox.try_recv()? {
                            return Ok(Some((i, *s.user_header())));
                        }
                    }
                    Ok(None)
                },
            )?;
            if self.first_hello(slot, &hello)? {
                joined[slot] = true;
            }
        }
        self.broadcast_estimate = self.broadcasts_estimate();
        self.progress(Progress {
            what: ProgressWhat::Ready.code(),
            ..Progress::default()
        })?;
        Ok(())
    }

    /// Answers the first hello of agent `slot` (or the world, `slot` = agent count): true
    /// once it is accepted, false for a hello from elsewhere (ignored).
    fn first_hello(&mut self, slot: usize, hello: &Status) -> Result<bool, BsRoleError> {
        let ports = self.ports;
        let (role, sender, control) = if slot == self.c.uav_count() {
            (
                names::WORLD_ROLE.to_string(),
                Sender::World,
                &ports.world_control,
            )
        } else {
            (
                names::agent_role(slot),
                Sender::Agent(slot as u32),
                &ports.agents[slot].control,
            )
        };
        if let Err(e) = hello.stamp.check_origin(&role, self.run, sender) {
            tracing::warn!("ignored a hello: {e}");
            return Ok(false);
        }
        if hello.what != StatusWhat::Hello.code() {
            return Err(BsRoleError::NotHello {
                role,
                what: hello.what,
            });
        }
        if let Some(misfit) = self.misfit(slot, hello) {
            control.send(self.refusal(hello, misfit), &[])?;
            tracing::error!("refused {role}: {misfit}");
            return Err(BsRoleError::Refused { role, misfit });
        }
        control.send(self.addressed(hello, Command::Accept), &[])?;
        tracing::info!("{role} joined ({})", Kind::describe(u64::from(hello.kind)));
        if let Some(m) = self.members.get_mut(slot) {
            m.current = hello.instance;
            m.kind = Kind::try_from(hello.kind).ok();
        }
        Ok(true)
    }

    /// `command` to the process that sent `hello`.
    fn addressed(&self, hello: &Status, command: Command) -> Control {
        Control {
            instance: hello.instance,
            ..self.control(command)
        }
    }

    /// The refusal of `hello`, naming why.
    fn refusal(&self, hello: &Status, misfit: Misfit) -> Control {
        Control {
            reason: misfit.what.code(),
            expected: misfit.expected,
            got: misfit.got,
            ..self.addressed(hello, Command::Refuse)
        }
    }

    /// Why the hello of agent `k` (or the world, `k` = agent count) does not fit.
    fn misfit(&self, k: usize, hello: &Status) -> Option<Misfit> {
        let c = self.c;
        let mut checks = vec![Misfit::new(
            Refusal::Version,
            u64::from(PROTOCOL_VERSION),
            u64::from(hello.stamp.version),
        )];
        if k < c.uav_count() {
            let space = ActionSpace::new(&c.motion, c.fas.ports);
            let layout = ObservationLayout::new(c);
            let expect_kind = match c.learning.algo {
                Algo::Heuristic => Some(Kind::Heuristic),
                Algo::HeuristicLevel => Some(Kind::HeuristicLevel),
                Algo::Straight => Some(Kind::Straight),
                // Only a world that plans sends advice: an oracle agent elsewhere is refused.
                Algo::Oracle | Algo::OracleIndependent => Some(Kind::Oracle),
                _ => None,
            };
            // An unknown kind code is refused like a wrong one, naming the code.
            let kind_ok = match (expect_kind, Kind::try_from(hello.kind)) {
                (_, Err(_)) => false,
                (Some(want), Ok(got)) => got == want,
                (None, Ok(got)) => matches!(got, Kind::Gru | Kind::Mlp),
            };
            if !kind_ok {
                checks.push(Misfit::new(
                    Refusal::Kind,
                    u64::from(expect_kind.unwrap_or(Kind::Gru).code()),
                    u64::from(hello.kind),
                ));
            }
            checks.push(Misfit::new(
                Refusal::Actions,
                space.count(k) as u64,
                hello.actions,
            ));
            if expect_kind.is_none() {
                checks.push(Misfit::new(
                    Refusal::Chi,
                    c.learning.hidden as u64,
                    u64::from(hello.chi),
                ));
                checks.push(Misfit::new(
                    Refusal::Precision,
                    u64::from(c.wire.precision.code()),
                    u64::from(hello.precision),
                ));
            }
            checks.push(Misfit::new(
                Refusal::Observation,
                layout.len(k) as u64,
                u64::from(hello.obs_len),
            ));
        }
        checks.into_iter().find(|m| !m.fits())
    }

    /// Reads every agent's status inbox: a replacement's hello is answered, statuses of
    /// the running processes and accepted replacements are kept for whoever waits for
    /// them, anything else is logged and dropped.
    pub(super) fn route_statuses(&mut self) -> Result<(), BsRoleError> {
        if !self.routing {
            return Ok(());
        }
        let ports = self.ports;
        for (i, a) in ports.agents.iter().enumerate() {
            while let Some(sample) = a.status.try_recv()? {
                let st = *sample.user_header();
                let name = a.status.name();
                match validate::status(name, &st, self.run, Sender::Agent(i as u32)) {
                    Ok(StatusWhat::Join) => self.consider_join(i, &st)?,
                    Ok(_) => self.keep(i, st, name),
                    Err(e) => tracing::warn!("dropped a status: {e}"),
                }
            }
        }
        Ok(())
    }

    /// Keeps a status of agent `k`'s running process or accepted replacement.
    fn keep(&mut self, k: usize, st: Status, service: &str) {
        let m = &mut self.members[k];
        let known =
            st.instance == m.current || m.candidate.is_some_and(|c| c.instance == st.instance);
        if known && st.stamp.version == PROTOCOL_VERSION {
            m.stash.push_back(st);
        } else {
            tracing::warn!(
                "{service}: dropped status {} of instance {} (running: {})",
                st.what,
                st.instance,
                m.current
            );
        }
    }

    /// Answers a replacement's hello: refused (the running agent goes on) or accepted to
    /// take over at the next epoch boundary.
    fn consider_join(&mut self, k: usize, hello: &Status) -> Result<(), BsRoleError> {
        let role = names::agent_role(k);
        let ports = self.ports;
        let control = &ports.agents[k].control;
        let m = &self.members[k];
        let pending = (hello.instance == m.current || m.candidate.is_some())
            .then(|| Misfit::new(Refusal::Pending, 0, 1));
        if let Some(misfit) = pending.or_else(|| self.misfit(k, hello)) {
            tracing::warn!("refused a replacement of {role}: {misfit}; {role} goes on");
            // The launcher hears of the refusal before the replacement does, so that it
            // answers `armarl swap` with the refusal rather than with the exit that follows.
            self.progress(Progress {
                what: ProgressWhat::SwapRefused.code(),
                agent: k as u32,
                reason: misfit.what.code(),
                expected: misfit.expected,
                got: misfit.got,
                ..Progress::default()
            })?;
            control.send(self.refusal(hello, misfit), &[])?;
            return Ok(());
        }
        control.send(self.addressed(hello, Command::Accept), &[])?;
        tracing::info!(
            "{role}: a {} replacement (instance {}) takes over at the next epoch boundary",
            Kind::describe(u64::from(hello.kind)),
            hello.instance
        );
        self.members[k].candidate = Some(Candidate {
            instance: hello.instance,
            // The hello fitted: its kind is an agent's.
            kind: Kind::try_from(hello.kind).unwrap_or(Kind::Gru),
        });
        Ok(())
    }

    /// A kept status of agent `k`'s process `instance` saying `what`, if one arrived.
    pub(super) fn take_status(
        &mut self,
        k: usize,
        instance: u32,
        what: StatusWhat,
    ) -> Option<Status> {
        let q = &mut self.members[k].stash;
        let at = q
            .iter()
            .position(|s| s.instance == instance && s.what == what.code())?;
        q.remove(at)
    }

    /// The agents accepted as replacements take over: each loads the UAV's state of
    /// `epoch` (just saved by the agent it replaces) and saves itself as that epoch's
    /// checkpoint; then the replaced agent is stopped.
    pub(super) fn swap_in(&mut self, epoch: u64) -> Result<(), BsRoleError> {
        self.route_statuses()?;
        let ports = self.ports;
        for i in 0..self.members.len() {
            let Some(cand) = self.members[i].candidate else {
                continue;
            };
            let control = &ports.agents[i].control;
            control.send(
                Control {
                    epoch,
                    instance: cand.instance,
                    ..self.control(Command::Activate)
                },
                &[],
            )?;
            // Until it says ACTIVE its statuses are still kept as a candidate's.
            let st = self.wait(
                || format!("agent {i}'s replacement taking over at epoch {epoch}"),
                |cx| Ok(cx.take_status(i, cand.instance, StatusWhat::Active)),
            )?;
            expect_field(ports.agents[i].status.name(), "epoch", st.epoch, epoch)?;
            control.send(self.agent_control(i, Command::Stop), &[])?;
            let m = &mut self.members[i];
            m.candidate = None;
            m.current = cand.instance;
            m.kind = Some(cand.kind);
            tracing::info!(
                "agent {i} is now a {} (instance {}) from epoch {}",
                cand.kind,
                cand.instance,
                epoch + 1
            );
            self.progress(Progress {
                what: ProgressWhat::Swapped.code(),
                agent: i as u32,
                epoch,
                got: u64::from(cand.kind.code()),
                ..Progress::default()
            })?;
        }
        self.broadcast_estimate = self.broadcasts_estimate();
        Ok(())
    }

    /// Whether the agents are sent the BS's estimate after each slot: a heuristic agent
    /// steers by it, and with `learning.observe_estimate` every learner sees it.
    fn broadcasts_estimate(&self) -> bool {
        self.c.learning.observe_estimate
            || self
                .members
                .iter()
                .any(|m| matches!(m.kind, Some(Kind::Heuristic | Kind::HeuristicLevel)))
    }
}
