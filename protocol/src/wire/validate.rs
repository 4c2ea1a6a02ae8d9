use super::agent_to_bs::{ActingTensors, TensorParts, Tensors, tensors_len};
use super::agent_to_world::Action;
use super::bs_to_agent::{Estimate, Gradients, UpdateRequest, gradients_len};
use super::membership::{Control, Status};
use super::world_to_agent::Observation;
use super::world_to_bs::{Report, SlotReports};
use super::*;
use crate::codes::Precision;

fn flag(service: &str, field: &'static str, v: u32) -> Result<(), WireError> {
    if v > 1 {
        return Err(WireError::Field {
            service: service.into(),
            field,
            got: v.to_string(),
            expected: "0 or 1".into(),
        });
    }
    Ok(())
}

fn finite3(service: &str, field: &'static str, v: [f64; 3]) -> Result<(), WireError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(WireError::Field {
            service: service.into(),
            field,
            got: format!("{v:?}"),
            expected: "finite coordinates".into(),
        })
    }
}

/// BS → a role: a command the receiver knows.
pub fn control(service: &str, c: &Control, run: RunId) -> Result<Command, WireError> {
    c.stamp.check(service, run, Sender::Bs)?;
    Command::try_from(c.command).map_err(WireError::code(service))
}

/// BS → launcher: progress of this run, of a known kind.
pub fn progress(
    service: &str,
    p: &super::bs_to_launcher::Progress,
    run: RunId,
) -> Result<crate::codes::ProgressWhat, WireError> {
    p.stamp.check(service, run, Sender::Bs)?;
    crate::codes::ProgressWhat::try_from(p.what).map_err(WireError::code(service))
}

/// A role → BS: a status from `sender` of this run (of any protocol version: a hello of
/// another version is answered with a refusal that names it) saying a known status. Its
/// kind is the BS's to judge: a wrong or unknown kind in a hello is answered with a
/// refusal (reason: agent kind), not dropped.
pub fn status(
    service: &str,
    st: &Status,
    run: RunId,
    sender: Sender,
) -> Result<StatusWhat, WireError> {
    st.stamp.check_origin(service, run, sender)?;
    StatusWhat::try_from(st.what).map_err(WireError::code(service))
}

/// World → agent: `obs_len` finite values.
pub fn observation(
    service: &str,
    o: &Observation,
    payload: &[f32],
    run: RunId,
    obs_len: usize,
) -> Result<(), WireError> {
    o.stamp.check(service, run, Sender::World)?;
    flag(service, "last", o.last)?;
    check_payload(service, payload, obs_len)
}

/// Agent k → world: the action for `(episode, slot)`, below `actions`.
pub fn action(
    service: &str,
    a: &Action,
    run: RunId,
    agent: usize,
    (episode, slot): (u64, u32),
    actions: u64,
) -> Result<(), WireError> {
    a.stamp.check(service, run, Sender::Agent(agent as u32))?;
    expect_field(service, "episode", a.episode, episode)?;
    expect_field(service, "slot", a.slot, slot)?;
    if a.action >= actions {
        return Err(WireError::Field {
            service: service.into(),
            field: "action",
            got: a.action.to_string(),
            expected: format!("below {actions}"),
        });
    }
    Ok(())
}

fn reports_len(service: &str, payload: &[Report], expected: usize) -> Result<(), WireError> {
    if payload.len() != expected {
        return Err(WireError::PayloadLength {
            service: service.into(),
            got: payload.len(),
            expected,
        });
    }
    Ok(())
}

/// One report of a slot: from an agent below `agents`, finite, with a positive
/// ranging deviation.
fn report(service: &str, v: &Report, agents: usize) -> Result<(), WireError> {
    if v.agent as usize >= agents {
        return Err(WireError::Field {
            service: service.into(),
            field: "report's agent",
            got: v.agent.to_string(),
            expected: format!("an index below {agents}"),
        });
    }
    if !v.range_m.is_finite() {
        return Err(WireError::Field {
            service: service.into(),
            field: "report's range_m",
            got: v.range_m.to_string(),
            expected: "a finite range (m)".into(),
        });
    }
    finite3(service, "report's position", v.position)?;
    if !(v.sigma_m.is_finite() && v.sigma_m > 0.0) {
        return Err(WireError::Field {
            service: service.into(),
            field: "report's sigma",
            got: v.sigma_m.to_string(),
            expected: "a positive ranging deviation (m)".into(),
        });
    }
    Ok(())
}

/// World → BS: the begin (slot 0, no reports) or slot `slot` of `episode`, with at most
/// `agents` reports of finite values from agents `0..agents`.
pub fn reports(
    service: &str,
    r: &SlotReports,
    payload: &[Report],
    run: RunId,
    (episode, slot): (u64, u32),
    agents: usize,
) -> Result<ReportsWhat, WireError> {
    r.stamp.check(service, run, Sender::World)?;
    expect_field(service, "episode", r.episode, episode)?;
    flag(service, "done", r.done)?;
    finite3(service, "active", r.active)?;
    let what = ReportsWhat::try_from(r.what).map_err(WireError::code(service))?;
    match what {
        ReportsWhat::Begin => {
            expect_field(service, "slot", r.slot, 0)?;
            reports_len(service, payload, 0)?;
        }
        ReportsWhat::Slot => {
            expect_field(service, "slot", r.slot, slot)?;
            finite3(service, "truth", r.truth)?;
            if r.delivered as usize > agents {
                return Err(WireError::Field {
                    service: service.into(),
                    field: "delivered",
                    got: r.delivered.to_string(),
                    expected: format!("at most {agents}"),
                });
            }
            reports_len(service, payload, r.delivered as usize)?;
            for v in payload {
                report(service, v, agents)?;
            }
            let p = r.predicted_mse_m2;
            if !(p.is_finite() && (p >= 0.0 || p == -1.0)) {
                return Err(WireError::Field {
                    service: service.into(),
                    field: "predicted_mse_m2",
                    got: p.to_string(),
                    expected: "a finite MSE ≥ 0, or −1 for none".into(),
                });
            }
            let (distance, efficiency) =
                ("a finite distance ≥ 0", "a finite spectral efficiency ≥ 0");
            for (field, v, expected) in [
                ("active_to_target_m", r.active_to_target_m, distance),
                ("passive_to_target_m", r.passive_to_target_m, distance),
                ("passive_to_bs_m", r.passive_to_bs_m, distance),
                ("shannon_bps_hz", r.shannon_bps_hz, efficiency),
                ("cellular_bps_hz", r.cellular_bps_hz, efficiency),
                ("floor_mse_m2", r.floor_mse_m2, "a finite MSE ≥ 0"),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(WireError::Field {
                        service: service.into(),
                        field,
                        got: v.to_string(),
                        expected: expected.into(),
                    });
                }
            }
        }
    }
    Ok(what)
}

/// BS → agents: the estimate after `slot` of `episode`.
pub fn estimate(
    service: &str,
    e: &Estimate,
    run: RunId,
    (episode, slot): (u64, u32),
) -> Result<(), WireError> {
    e.stamp.check(service, run, Sender::Bs)?;
    expect_field(service, "episode", e.episode, episode)?;
    expect_field(service, "slot", e.slot, slot)?;
    finite3(service, "position", e.position)
}

/// BS → agents: an update over `batch` episode codes, `1..=max_batch`.
pub fn update_request(
    service: &str,
    u: &UpdateRequest,
    payload: &[u64],
    run: RunId,
    max_batch: usize,
) -> Result<(), WireError> {
    u.stamp.check(service, run, Sender::Bs)?;
    let b = u.batch as usize;
    if b == 0 || b > max_batch {
        return Err(WireError::Field {
            service: service.into(),
            field: "batch",
            got: b.to_string(),
            expected: format!("1..={max_batch}"),
        });
    }
    if payload.len() != b {
        return Err(WireError::PayloadLength {
            service: service.into(),
            got: payload.len(),
            expected: b,
        });
    }
    Ok(())
}

/// What an update's shape must be: its number, `[batch, slots, chi]` and the precision
/// its tensors and gradients travel at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UpdateShape {
    pub update: u64,
    pub batch: usize,
    pub slots: usize,
    pub chi: usize,
    pub precision: Precision,
}

impl UpdateShape {
    /// Update `update` on `batch` episodes of a run on `c`: each episode has
    /// `motion.episode_slots` slots and χ is the GRU's hidden state (`learning.hidden`).
    pub fn new(c: &crate::RunConfig, update: u64, batch: usize) -> Self {
        Self {
            update,
            batch,
            slots: c.motion.episode_slots,
            chi: c.learning.hidden,
            precision: c.wire.precision,
        }
    }

    /// One training episode's acting values (`learning.split = "acting"`): a tensors
    /// payload of one episode.
    pub fn episode(c: &crate::RunConfig) -> Self {
        Self::new(c, 0, 1)
    }

    /// The header of an agent's acting values of the episode `episode` (its code), of this
    /// one-episode shape.
    pub fn acting(&self, stamp: Stamp, episode: u64) -> ActingTensors {
        ActingTensors {
            stamp,
            episode,
            slots: self.slots as u32,
            chi: self.chi as u32,
            precision: self.precision.code(),
            _pad: 0,
        }
    }

    /// The header of an agent's tensors of this update.
    pub fn tensors(&self, stamp: Stamp) -> Tensors {
        Tensors {
            stamp,
            update: self.update,
            batch: self.batch as u32,
            slots: self.slots as u32,
            chi: self.chi as u32,
            precision: self.precision.code(),
        }
    }

    /// The parts of an agent's tensors payload of this shape; None unless it holds exactly
    /// [`tensors_len`] values.
    pub fn split_tensors<'a, T>(&self, payload: &'a [T]) -> Option<TensorParts<'a, T>> {
        TensorParts::split(payload, self.batch, self.slots, self.chi)
    }

    /// `∂L/∂Q` and `∂L/∂χ` of a gradients payload of this shape; None unless it holds
    /// exactly [`gradients_len`] values.
    pub fn split_gradients<'a, T>(&self, payload: &'a [T]) -> Option<(&'a [T], &'a [T])> {
        super::bs_to_agent::split_gradients(payload, self.batch, self.slots, self.chi)
    }

    /// The values in a tensors payload of this shape.
    pub fn tensors_len(&self) -> usize {
        tensors_len(self.batch, self.slots, self.chi)
    }

    /// The values in a gradients payload of this shape.
    pub fn gradients_len(&self) -> usize {
        gradients_len(self.batch, self.slots, self.chi)
    }

    /// The values of each part of a tensors payload, in payload order (`Q_k`, `χ_k`,
    /// `Q⁻_k`, `χ⁻_k`): the parts are encoded one by one.
    pub fn tensor_parts(&self) -> [usize; 4] {
        let (q, x) = (self.batch * self.slots, self.batch * self.slots * self.chi);
        [q, x, q, x]
    }

    /// The values of each part of a gradients payload (`∂L/∂Q_k`, `∂L/∂χ_k`).
    pub fn gradient_parts(&self) -> [usize; 2] {
        let (q, x) = (self.batch * self.slots, self.batch * self.slots * self.chi);
        [q, x]
    }

    /// The bytes of a tensors payload of this shape at its precision.
    pub fn tensors_bytes(&self) -> usize {
        self.precision.payload_bytes(&self.tensor_parts())
    }

    /// The bytes of a gradients payload of this shape at its precision.
    pub fn gradients_bytes(&self) -> usize {
        self.precision.payload_bytes(&self.gradient_parts())
    }

    /// The header of the BS's gradients of this update (a step, no target sync).
    pub fn gradients(&self, stamp: Stamp) -> Gradients {
        Gradients {
            stamp,
            update: self.update,
            batch: self.batch as u32,
            slots: self.slots as u32,
            chi: self.chi as u32,
            precision: self.precision.code(),
            ..Gradients::default()
        }
    }
}

fn shape(
    service: &str,
    (update, batch, slots, chi): (u64, u32, u32, u32),
    want: UpdateShape,
) -> Result<(), WireError> {
    expect_field(service, "update", update, want.update)?;
    expect_field(service, "batch", batch as usize, want.batch)?;
    expect_field(service, "slots", slots as usize, want.slots)?;
    expect_field(service, "chi", chi as usize, want.chi)
}

/// The precision field of an update's header, which must be the run's.
fn precision(service: &str, code: u32, want: Precision) -> Result<(), WireError> {
    let got = Precision::try_from(code).map_err(WireError::code(service))?;
    expect_field(service, "precision", got, want)
}

/// Decodes a payload of parts of `lens` values at precision `p` into `out`.
fn decode(
    service: &str,
    p: Precision,
    payload: &[u8],
    lens: &[usize],
    out: &mut Vec<f32>,
) -> Result<(), WireError> {
    p.decode(payload, lens, out)
        .map_err(|source| WireError::Encoding {
            service: service.into(),
            source,
        })
}

/// Agent k → BS: its forward tensors, decoded into `out` (`want.tensors_len()` values).
/// The header and the encoding are checked here; whether every value is finite is
/// returned, since a non-finite one skips the update instead of failing the run.
pub fn tensors(
    service: &str,
    x: &Tensors,
    payload: &[u8],
    run: RunId,
    agent: usize,
    want: UpdateShape,
    out: &mut Vec<f32>,
) -> Result<bool, WireError> {
    x.stamp.check(service, run, Sender::Agent(agent as u32))?;
    shape(service, (x.update, x.batch, x.slots, x.chi), want)?;
    precision(service, x.precision, want.precision)?;
    decode(service, want.precision, payload, &want.tensor_parts(), out)?;
    Ok(out.iter().all(|v| v.is_finite()))
}

/// Agent k → BS: its acting values of the episode `episode` (its code), decoded into
/// `out` (`want.tensors_len()` values of the one-episode shape [`UpdateShape::episode`]).
/// As with [`tensors`], whether every value is finite is returned: an update that samples
/// the episode is then skipped.
pub fn acting_tensors(
    service: &str,
    x: &ActingTensors,
    payload: &[u8],
    run: RunId,
    (agent, episode): (usize, u64),
    want: UpdateShape,
    out: &mut Vec<f32>,
) -> Result<bool, WireError> {
    x.stamp.check(service, run, Sender::Agent(agent as u32))?;
    expect_field(service, "episode", x.episode, episode)?;
    expect_field(service, "slots", x.slots as usize, want.slots)?;
    expect_field(service, "chi", x.chi as usize, want.chi)?;
    expect_field(service, "_pad", x._pad, 0)?;
    precision(service, x.precision, want.precision)?;
    decode(service, want.precision, payload, &want.tensor_parts(), out)?;
    Ok(out.iter().all(|v| v.is_finite()))
}

/// `armarl swap` → launcher: from the tool, the two paths' lengths adding up to the
/// payload, each UTF-8. Returns the checkpoint and config paths (None where empty).
pub fn swap_request<'p>(
    service: &str,
    h: &super::swap::SwapRequest,
    payload: &'p [u8],
    run: RunId,
) -> Result<(Option<&'p str>, Option<&'p str>), WireError> {
    h.stamp.check(service, run, Sender::Tool)?;
    let (a, b) = (h.checkpoint_len as usize, h.config_len as usize);
    expect_field(
        service,
        "payload length",
        payload.len(),
        a.saturating_add(b),
    )?;
    let text = |bytes: &'p [u8], field: &'static str| -> Result<Option<&'p str>, WireError> {
        if bytes.is_empty() {
            return Ok(None);
        }
        std::str::from_utf8(bytes)
            .map(Some)
            .map_err(|_| WireError::Field {
                service: service.into(),
                field,
                got: format!("{} bytes that are not UTF-8", bytes.len()),
                expected: "a UTF-8 path".into(),
            })
    };
    Ok((
        text(&payload[..a], "checkpoint")?,
        text(&payload[a..], "config")?,
    ))
}

/// BS → agent: the gradients of the update, decoded into `out` and finite (none when it
/// was skipped: an empty payload, `out` emptied).
pub fn gradients(
    service: &str,
    g: &Gradients,
    payload: &[u8],
    run: RunId,
    want: UpdateShape,
    out: &mut Vec<f32>,
) -> Result<(), WireError> {
    g.stamp.check(service, run, Sender::Bs)?;
    shape(service, (g.update, g.batch, g.slots, g.chi), want)?;
    flag(service, "sync_targets", g.sync_targets)?;
    flag(service, "skipped", g.skipped)?;
    precision(service, g.precision, want.precision)?;
    if g.skipped == 1 {
        out.clear();
        return check_payload(service, payload, 0);
    }
    decode(
        service,
        want.precision,
        payload,
        &want.gradient_parts(),
        out,
    )?;
    check_payload(service, out, want.gradients_len())
}
