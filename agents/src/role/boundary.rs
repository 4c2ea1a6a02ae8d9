//! The epoch boundary: the BS asks the running agent for its checkpoint, and a replacement
//! it accepted takes over the UAV's state when the BS activates it.

use armarl_protocol::codes::{Command, StatusWhat};
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::membership::{Control, Status};

use super::brain::{Brain, own_checkpoint, save};
use super::ports::drain;
use super::{AgentRoleError, Session, checkpoint_path};

impl<S: Transport> Session<'_, S> {
    /// A command of the BS other than stop.
    pub(super) fn on_control(
        &mut self,
        command: Command,
        ctl: &Control,
    ) -> Result<(), AgentRoleError> {
        match command {
            Command::Activate if !self.active => self.activate(ctl.epoch),
            Command::Checkpoint if self.active => self.checkpoint(ctl.epoch),
            other => Err(AgentRoleError::Command(other)),
        }
    }

    /// Takes over the UAV's experience from the agent being replaced (its checkpoint of
    /// `epoch`), then is this epoch's checkpoint of the index.
    fn activate(&mut self, epoch: u64) -> Result<(), AgentRoleError> {
        let path = own_checkpoint(self.options, epoch)?;
        if let Brain::Learner(a) = &mut self.brain {
            a.load_state(&path)?;
        }
        save(&self.brain, &path, self.index)?;
        drain(self.ports)?;
        self.active = true;
        let st = self.status(StatusWhat::Active, epoch);
        self.ports.membership.send_status(st, self.run)?;
        tracing::info!(agent = self.index, epoch, steps = st.steps, "took over");
        Ok(())
    }

    /// Saves the agent's checkpoint of `epoch` (when it has a folder) and says so, with the
    /// epoch's update timings.
    fn checkpoint(&mut self, epoch: u64) -> Result<(), AgentRoleError> {
        if let Some(dir) = &self.options.checkpoint_dir {
            save(
                &self.brain,
                &checkpoint_path(dir, epoch, self.index),
                self.index,
            )?;
        }
        let st = Status {
            forward_s: self.forward_s,
            backward_s: self.backward_s,
            ..self.status(StatusWhat::Saved, epoch)
        };
        self.ports.membership.send_status(st, self.run)?;
        (self.forward_s, self.backward_s) = (0.0, 0.0);
        Ok(())
    }

    /// A status of this agent at the boundary of `epoch`, with its training steps and ε.
    fn status(&self, what: StatusWhat, epoch: u64) -> Status {
        let (steps, epsilon) = self.brain.progress();
        Status {
            what: what.code(),
            kind: self.options.kind.code(),
            epoch,
            steps,
            epsilon,
            ..Status::default()
        }
    }
}
