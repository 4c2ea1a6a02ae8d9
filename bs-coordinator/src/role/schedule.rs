//! The schedule of MODEL.md: per epoch, the training episodes with one update after each
//! once the replay holds a batch, then the greedy evaluation episodes, the checkpoints and
//! the hand-over to accepted replacements; after the last epoch, the final evaluation.

use std::time::{Duration, Instant};

use armarl_protocol::codes::{Command, ProgressWhat, StatusWhat};
use armarl_protocol::ids::EpisodeId;
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::expect_field;
use armarl_protocol::wire::membership::{Control, Status};

use super::files::{EpochMetrics, Files, checkpoint_path, finish_epoch};
use super::{BsRoleError, BsRoleOptions, Ctx, RunSummary};
use crate::episode::{Diagnostics, Totals};
use crate::learner::{BsConfig, BsLearner};

/// Wall-clock time of an epoch's parts.
#[derive(Debug, Default)]
pub(super) struct Clock {
    acting: Duration,
    update: Duration,
    pub(super) bs_compute: Duration,
    pub(super) wait_agents: Duration,
    slots: u64,
    updates: u64,
}

impl Clock {
    /// The epoch's row of `timing.csv`; `saved` are the agents' checkpoint statuses, with
    /// their own timings.
    fn row(&self, epoch: u64, elapsed: Duration, saved: &[Status]) -> String {
        let slowest = |f: fn(&Status) -> f64| saved.iter().map(f).fold(0.0, f64::max);
        format!(
            "{epoch},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{:.3},{:.1}",
            elapsed.as_secs_f64(),
            self.acting.as_secs_f64(),
            self.update.as_secs_f64(),
            self.bs_compute.as_secs_f64(),
            self.wait_agents.as_secs_f64(),
            slowest(|s| s.forward_s),
            slowest(|s| s.backward_s),
            self.updates,
            self.slots,
            self.updates as f64 / self.update.as_secs_f64().max(1e-9),
            self.slots as f64 / self.acting.as_secs_f64().max(1e-9),
        )
    }
}

/// The run's counters that carry over from epoch to epoch.
struct Counters {
    /// Training episodes played so far: the index of the next one.
    train_index: u64,
    /// Update rounds so far (applied and skipped): the number the next round goes out with.
    rounds: u64,
}

impl<S: Transport> Ctx<'_, S> {
    /// Runs every epoch (from the one after `options.resume_epoch`) and the final
    /// evaluation, writing the run's files when `options.run_dir` is set.
    pub(super) fn schedule(&mut self, options: &BsRoleOptions) -> Result<RunSummary, BsRoleError> {
        let c = self.c;
        let mut learner = c
            .learning
            .algo
            .learns()
            .then(|| BsLearner::<f32>::new(BsConfig::from_run(c)));
        let mut files = match &options.run_dir {
            Some(dir) => Some(Files::open(dir, options.resume_epoch)?),
            None => None,
        };
        let first = resume(options.resume_epoch, learner.as_mut(), files.as_ref())?;
        let mut counters = Counters {
            train_index: first * c.epochs.train_episodes as u64,
            rounds: learner.as_ref().map_or(0, |l| l.updates + l.skipped),
        };
        let mut summary = RunSummary {
            epochs: Vec::new(),
            final_eval: Totals::default(),
        };
        for epoch in first..c.epochs.count as u64 {
            let started = Instant::now();
            let (metrics, clock, saved) =
                self.epoch(epoch, learner.as_mut(), files.as_ref(), &mut counters)?;
            if let Some(f) = files.as_mut() {
                f.row(&metrics, &clock.row(epoch, started.elapsed(), &saved))?;
                finish_epoch(&f.checkpoints, epoch)?;
            }
            tracing::info!(
                epoch,
                mean_error_m = metrics.mean_error_m,
                epsilon = metrics.epsilon,
                updates = metrics.updates,
                "epoch done"
            );
            self.progress(Progress {
                what: ProgressWhat::Epoch.code(),
                epoch,
                episodes: counters.train_index,
                updates: metrics.updates,
                mean_error: metrics.mean_error_m,
                epsilon: metrics.epsilon,
                skipped: metrics.skipped_updates,
                ..Progress::default()
            })?;
            summary.epochs.push(metrics);
        }
        summary.final_eval = self.final_evaluation(files.as_ref())?;
        self.progress(Progress {
            what: ProgressWhat::Done.code(),
            epoch: c.epochs.count as u64,
            episodes: counters.train_index,
            updates: counters.rounds,
            ..Progress::default()
        })?;
        Ok(summary)
    }

    /// The final evaluation: the greedy policy on the run's own fixed stream of episodes,
    /// written to `final_eval.csv`. A cluster restarted during it starts again after the
    /// last epoch and plays it anew.
    fn final_evaluation(&mut self, files: Option<&Files>) -> Result<Totals, BsRoleError> {
        let mut final_eval = Totals::default();
        for id in crate::episode::final_ids(self.c) {
            final_eval.add(&self.play(id)?.totals);
        }
        if let Some(f) = files {
            f.final_eval(&final_eval)?;
        }
        tracing::info!(
            episodes = final_eval.episodes,
            mse_m2 = final_eval.mse_m2(),
            "final evaluation done"
        );
        Ok(final_eval)
    }

    /// Stores a played training episode's rewards in the replay, with the agents' acting
    /// values of it when the split is `acting`.
    fn store(
        &mut self,
        learner: &mut BsLearner<f32>,
        id: EpisodeId,
        rewards: Vec<f32>,
    ) -> Result<(), BsRoleError> {
        match self.acting_split() {
            true => {
                let acted = self.acted(id)?;
                learner.store_acted_episode(id, rewards, acted);
            }
            false => learner.store_episode(id, rewards),
        }
        Ok(())
    }

    /// One epoch: its training episodes and updates, its evaluation, the checkpoints and
    /// the hand-over. Returns its metrics, its clock and the agents' checkpoint statuses.
    fn epoch(
        &mut self,
        epoch: u64,
        mut learner: Option<&mut BsLearner<f32>>,
        files: Option<&Files>,
        counters: &mut Counters,
    ) -> Result<(EpochMetrics, Clock, Vec<Status>), BsRoleError> {
        let c = self.c;
        let mut clock = Clock::default();
        let mut train = Totals::default();
        let mut losses = Vec::new();
        for _ in 0..c.epochs.train_episodes {
            let id = EpisodeId::train(counters.train_index);
            counters.train_index += 1;
            let t0 = Instant::now();
            let score = self.play(id)?;
            clock.acting += t0.elapsed();
            clock.slots += score.totals.slots;
            train.add(&score.totals);
            if let Some(learner) = learner.as_deref_mut() {
                self.store(learner, id, score.rewards)?;
                // Every `update_every`-th training episode (counted over the run) is
                // followed by an update round, once the replay holds a batch.
                let due = counters.train_index % c.learning.update_every as u64 == 0;
                if let Some(ids) = due.then(|| learner.sample_batch()).flatten() {
                    let t1 = Instant::now();
                    let loss = self.update(learner, &ids, counters.rounds, &mut clock)?;
                    clock.update += t1.elapsed();
                    clock.updates += 1;
                    losses.extend(loss);
                    counters.rounds += 1;
                }
            }
            self.progress(Progress {
                what: ProgressWhat::Episode.code(),
                epoch,
                episodes: counters.train_index,
                updates: counters.rounds,
                ..Progress::default()
            })?;
        }
        let mut eval = Totals::default();
        for e in 0..c.epochs.eval_episodes as u64 {
            let t0 = Instant::now();
            let score = self.play(EpisodeId::eval(e))?;
            clock.acting += t0.elapsed();
            clock.slots += score.totals.slots;
            eval.add(&score.totals);
        }
        let learner = learner.as_deref();
        let saved = self.checkpoint(learner, files, epoch)?;
        self.swap_in(epoch)?;
        let (updates, skipped_updates) = learner.map_or((0, 0), |l| (l.updates, l.skipped));
        let mse = eval.mse_m2();
        let metrics = EpochMetrics {
            epoch,
            train_episodes: counters.train_index,
            updates,
            mean_error_m: eval.mean_error_m(),
            mse_m2: mse,
            rmse_m: mse.sqrt(),
            mean_reward: eval.mean_reward(),
            loss: if losses.is_empty() {
                f64::NAN
            } else {
                losses.iter().sum::<f64>() / losses.len() as f64
            },
            epsilon: saved.first().map(|s| s.epsilon).unwrap_or(0.0),
            deadline_miss_rate: eval.miss_rate(),
            violations_per_episode: eval.violations_per_episode(),
            train_mean_error_m: train.mean_error_m(),
            skipped_updates,
            diagnostics: Diagnostics::of(&eval),
        };
        Ok((metrics, clock, saved))
    }

    /// Every learner saves what it carries into the next epoch; returns the agents'
    /// acknowledgements (with their ε: all agents act the same number of training steps).
    /// The epoch counts as done only once [`finish_epoch`] has run.
    fn checkpoint(
        &mut self,
        learner: Option<&BsLearner<f32>>,
        files: Option<&Files>,
        epoch: u64,
    ) -> Result<Vec<Status>, BsRoleError> {
        let ports = self.ports;
        for (i, a) in ports.agents.iter().enumerate() {
            a.control.send(
                Control {
                    epoch,
                    ..self.agent_control(i, Command::Checkpoint)
                },
                &[],
            )?;
        }
        if let (Some(learner), Some(files)) = (learner, files) {
            learner.save(&checkpoint_path(&files.checkpoints, epoch), epoch)?;
        }
        let mut saved: Vec<Option<Status>> = vec![None; ports.agents.len()];
        self.wait(
            || format!("the agents' checkpoints of epoch {epoch}"),
            |cx| {
                for (i, slot) in saved.iter_mut().enumerate() {
                    if slot.is_some() {
                        continue;
                    }
                    let current = cx.members[i].current;
                    if let Some(st) = cx.take_status(i, current, StatusWhat::Saved) {
                        expect_field(ports.agents[i].status.name(), "epoch", st.epoch, epoch)?;
                        *slot = Some(st);
                    }
                }
                Ok(saved.iter().all(Option::is_some).then_some(()))
            },
        )?;
        Ok(saved.into_iter().flatten().collect())
    }
}

/// The first epoch to play: 0, or the one after `resume_epoch`, whose checkpoint the
/// learner is restored from (it must hold that epoch).
fn resume(
    resume_epoch: Option<u64>,
    learner: Option<&mut BsLearner<f32>>,
    files: Option<&Files>,
) -> Result<u64, BsRoleError> {
    let Some(done) = resume_epoch else {
        return Ok(0);
    };
    if let (Some(learner), Some(files)) = (learner, files) {
        let path = checkpoint_path(&files.checkpoints, done);
        let saved = learner.load(&path)?;
        if saved != done {
            return Err(BsRoleError::Resume {
                path: path.display().to_string(),
                why: format!("it holds epoch {saved}, not {done}"),
            });
        }
    }
    tracing::info!(after_epoch = done, "resuming");
    Ok(done + 1)
}
