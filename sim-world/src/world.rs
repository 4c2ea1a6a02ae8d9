//! One episode of the world, slot by slot (MODEL.md, "One slot, in order").
//!
//! [`World::step`] is a pure function of the world's state (which holds its random
//! streams) and the agents' actions: a cloned world stepped with the same actions gives the
//! same outcome, and every stream makes the same draws whatever the actions were.

use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::constraints::{ConstraintSet, Violations};
use crate::floor::PositionFloor;
use crate::link::{LinkModel, SlotChannel, shadowing_correlation};
use crate::motion::{Action, ActionError, ActionSpace, Moves, UavState, Vec3};
use crate::observe::{Features, ObservationLayout};
use crate::sensing::SensingModel;
use crate::streams::EpisodeStreams;
use crate::trajectory::{TargetMotion, TargetState};

/// Everything about the world that does not change within a run, derived from the config.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldParams {
    pub actions: ActionSpace,
    pub sensing: SensingModel,
    pub link: LinkModel,
    pub target: TargetMotion,
    pub constraints: ConstraintSet,
    pub layout: ObservationLayout,
    pub bs: Vec3,
    pub active_start: Vec3,
    pub passive_start: Vec<Vec3>,
    pub target_start: Vec3,
    pub init_jitter_m: f64,
    pub slot_s: f64,
    pub uav_speed: f64,
    pub episode_slots: usize,
    /// AR(1) coefficient of the shadowing per slot.
    pub shadowing_a: f64,
}

impl WorldParams {
    /// Derives the world's constants. The config must have passed validation.
    pub fn new(c: &RunConfig) -> Result<Self, WorldConfigError> {
        c.validate()
            .map_err(|v| WorldConfigError(v.iter().map(|v| v.to_string()).collect()))?;
        let g = &c.geometry;
        Ok(Self {
            actions: ActionSpace::new(&c.motion, c.fas.ports),
            sensing: SensingModel::new(&c.sensing),
            link: LinkModel::new(&c.report, &c.fas),
            target: TargetMotion::new(&c.target, c.motion.slot_s),
            constraints: ConstraintSet::new(&c.constraints, g),
            layout: ObservationLayout::new(c),
            bs: Vec3::from(g.bs),
            active_start: Vec3::from(g.active_start),
            passive_start: g.passive_start.iter().map(|p| Vec3::from(*p)).collect(),
            target_start: Vec3::from(g.target_start),
            init_jitter_m: g.init_jitter_m,
            slot_s: c.motion.slot_s,
            uav_speed: c.motion.uav_speed_mps,
            episode_slots: c.motion.episode_slots,
            shadowing_a: shadowing_correlation(
                c.motion.uav_speed_mps * c.motion.slot_s,
                c.report.shadowing_corr_m,
            ),
        })
    }

    /// Number of controlled UAVs.
    pub fn uav_count(&self) -> usize {
        1 + self.passive_start.len()
    }

    pub fn passive_count(&self) -> usize {
        self.passive_start.len()
    }
}

/// The config does not describe a world that can be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid world config:\n  {}", .0.join("\n  "))]
pub struct WorldConfigError(pub Vec<String>);

/// A step that cannot be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("expected {expected} actions (one per controlled UAV), got {got}")]
    ActionCount { expected: usize, got: usize },
    #[error(transparent)]
    Action(#[from] ActionError),
    #[error("the episode is over: all {slots} slots have been stepped")]
    EpisodeOver { slots: usize },
}

/// The mutable state of an episode, random streams included.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    /// The current slot t.
    pub slot: usize,
    /// Controlled UAVs; index 0 is the active UAV.
    pub uavs: Vec<UavState>,
    pub target: TargetState,
    /// Shadowing κ_k of each passive UAV's report link (dB).
    pub shadowing_db: Vec<f64>,
    /// Slot t's report channel of each passive UAV.
    pub channels: Vec<SlotChannel>,
    /// Slot t's standard-normal ranging draws, one per passive UAV.
    pub ranging_z: Vec<f64>,
    /// `m̂_{k,t−1}` and whether that report arrived (0 and false at t = 0).
    pub last_estimate_m: Vec<f64>,
    pub last_delivered: Vec<bool>,
    pub streams: EpisodeStreams,
}

/// One passive UAV's report of one slot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Index of the passive UAV (1..).
    pub agent: usize,
    /// Position of the reporting UAV at slot t.
    pub position: Vec3,
    /// The measured bistatic range `m̂_k` (m).
    pub estimate_m: f64,
    /// The true bistatic range `m_k` (m).
    pub true_range_m: f64,
    /// The ranging standard deviation at this geometry (m).
    pub sigma_m: f64,
    pub port: usize,
    pub sinr: f64,
    pub latency_s: f64,
    /// Whether it met the deadline and so reaches the BS this slot.
    pub delivered: bool,
}

/// What one slot produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlotOutcome {
    /// The slot t the reports belong to.
    pub slot: usize,
    /// The active UAV's position at slot t (known to the BS).
    pub active_position: Vec3,
    /// Every passive UAV's report, delivered or not.
    pub reports: Vec<Report>,
    /// The target's true position `u_t` (for training and metrics only).
    pub truth: Vec3,
    /// Violations of the deadline at t and of the geometry at t+1.
    pub violations: Violations,
    /// Whether this was the episode's last slot.
    pub done: bool,
    /// What the slot's geometry allowed, at the true target position.
    pub geometry: SlotGeometry,
}

/// What one slot's geometry (and its report links) allowed the BS, whatever its estimator
/// did: the diagnostics of `metrics.csv`. Computed by the world at the true target position
/// of slot t.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SlotGeometry {
    /// `Tr((WᵀΣ⁻¹W)⁻¹)` over every passive UAV's report with its own σ_k (m²); `None` when
    /// the geometry is degenerate.
    pub predicted_mse_m2: Option<f64>,
    /// Distance of the active UAV to the target (m).
    pub active_to_target_m: f64,
    /// Mean distance of the passive UAVs to the target (m).
    pub passive_to_target_m: f64,
    /// Mean distance of the passive UAVs to the BS (m).
    pub passive_to_bs_m: f64,
    /// Mean spectral efficiency of the passive UAVs' report links at their SINRs, delivered
    /// or not (bit/s/Hz): Shannon's `log2(1 + γ)` and the practical uplink's
    /// ([`crate::link::CELLULAR_UPLINK`]). Times the bandwidth, the rate a UAV's training
    /// traffic would get on the same link (see `armarl comm-report`).
    pub shannon_bps_hz: f64,
    pub cellular_bps_hz: f64,
    /// The floor of any estimator at this slot ([`crate::floor`]): the posterior
    /// Cramér–Rao bound of the target's position given the reports delivered so far, under
    /// the world's motion law, from the estimators' starting guess with the spread of the
    /// world's start about it (m²).
    pub floor_mse_m2: f64,
}

impl SlotOutcome {
    /// The reports that met their deadline.
    pub fn delivered(&self) -> impl Iterator<Item = &Report> {
        self.reports.iter().filter(|r| r.delivered)
    }
}

/// One episode of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    params: WorldParams,
    state: WorldState,
    received_w: Vec<f64>,
    sinr: Vec<f64>,
    floor: PositionFloor,
}

/// The seed an episode's world is drawn from: `seeds.seed` for training episodes,
/// `seeds.eval_seed` for evaluation episodes.
pub fn episode_seed(seeds: &armarl_protocol::config::Seeds, id: EpisodeId) -> u64 {
    match id.kind {
        armarl_protocol::ids::EpisodeKind::Train => seeds.seed,
        armarl_protocol::ids::EpisodeKind::Eval => seeds.eval_seed,
    }
}

impl World {
    /// Episode `id` of the run whose seeds are `seeds`.
    pub fn for_episode(
        params: WorldParams,
        seeds: &armarl_protocol::config::Seeds,
        id: EpisodeId,
    ) -> Self {
        Self::new(params, episode_seed(seeds, id), id)
    }

    /// The BS's starting guess of the target: the centroid of the passive UAVs' current
    /// (at slot 0, start) positions.
    pub fn passive_centroid(&self) -> Vec3 {
        let passive = &self.state.uavs[1..];
        passive.iter().fold(Vec3::zeros(), |s, u| s + u.position) / passive.len() as f64
    }

    /// Starts episode `episode` of seed `seed` at slot 0.
    pub fn new(params: WorldParams, seed: u64, episode: EpisodeId) -> Self {
        let mut streams = EpisodeStreams::new(seed, episode);
        let j = params.init_jitter_m;
        let mut jitter = |p: Vec3| -> Vec3 {
            let mut d = [0.0; 3];
            for x in &mut d {
                *x = (2.0 * streams.init.random::<f64>() - 1.0) * j;
            }
            p + Vec3::from(d)
        };
        let target_start = jitter(params.target_start);
        let mut uavs = vec![UavState::facing(jitter(params.active_start), target_start)];
        for p in &params.passive_start {
            uavs.push(UavState::facing(jitter(*p), target_start));
        }
        let n = params.passive_count();
        let shadowing_db = (0..n)
            .map(|_| params.link.initial_shadowing(&mut streams.shadowing))
            .collect();
        let mut state = WorldState {
            slot: 0,
            uavs,
            target: TargetState::start(target_start),
            shadowing_db,
            channels: vec![SlotChannel::new(params.link.paths, params.link.ports); n],
            ranging_z: vec![0.0; n],
            last_estimate_m: vec![0.0; n],
            last_delivered: vec![false; n],
            streams,
        };
        draw_slot(&params, &mut state);
        let mut world = Self {
            floor: PositionFloor::new(params.slot_s, 0.0, 0.0, Vec3::zeros()),
            params,
            state,
            received_w: vec![0.0; n],
            sinr: vec![0.0; n],
        };
        world.floor = PositionFloor::for_start(
            world.params.slot_s,
            world.passive_centroid(),
            target_start,
            world.params.target.speed(),
            world.params.target.start_velocity(),
        );
        world
    }

    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    pub fn state(&self) -> &WorldState {
        &self.state
    }

    pub fn slot(&self) -> usize {
        self.state.slot
    }

    pub fn is_done(&self) -> bool {
        self.state.slot >= self.params.episode_slots
    }

    /// Observation length of agent k.
    pub fn observation_len(&self, agent: usize) -> usize {
        self.params.layout.len(agent)
    }

    /// Writes agent k's observation of the current slot into `out` (of
    /// [`Self::observation_len`]).
    pub fn observe(&self, agent: usize, out: &mut [f32]) {
        let p = &self.params;
        let layout = &p.layout;
        let box_size = p.constraints.box_max - p.constraints.box_min;
        layout.write_kinematics(
            &self.state.uavs[agent],
            p.constraints.box_min,
            box_size,
            out,
        );
        if agent > 0 {
            let i = agent - 1;
            layout.write_passive(
                &self.state.channels[i],
                self.state.last_estimate_m[i],
                self.state.last_delivered[i],
                out,
            );
        }
        layout.clear_estimate(agent, out);
    }

    /// Every agent's observation of the current slot.
    pub fn observations(&self) -> Vec<Vec<f32>> {
        (0..self.params.uav_count())
            .map(|k| {
                let mut o = vec![0.0; self.observation_len(k)];
                self.observe(k, &mut o);
                o
            })
            .collect()
    }

    /// Plays one slot with one action per controlled UAV (index k = agent k).
    pub fn step(&mut self, actions: &[u64]) -> Result<SlotOutcome, StepError> {
        let decoded = self.decode(actions)?;
        let active = self.state.uavs[0].position;
        let truth = self.state.target.position;
        let (reports, mut violations) = self.reports(&decoded);
        let floor_mse_m2 = self.floor.measure(
            active,
            reports
                .iter()
                .filter(|r| r.delivered)
                .map(|r| (r.position, r.sigma_m)),
            truth,
        );
        self.advance(&decoded);
        self.floor.moved(truth, self.state.target.position);
        let p = &self.params;
        let s = &mut self.state;
        // The geometry constraints are checked at t+1.
        let positions: Vec<Vec3> = s.uavs.iter().map(|u| u.position).collect();
        let geometry = p.constraints.check(&positions, s.target.position);
        violations.target_distance = geometry.target_distance;
        violations.separation = geometry.separation;
        violations.out_of_box = geometry.out_of_box;
        let geometry = SlotGeometry {
            floor_mse_m2,
            ..slot_geometry(active, &reports, truth, p.bs)
        };
        let slot = s.slot;
        s.slot += 1;
        draw_slot(p, s);
        Ok(SlotOutcome {
            slot,
            active_position: active,
            reports,
            truth,
            violations,
            done: s.slot >= p.episode_slots,
            geometry,
        })
    }

    /// Each UAV's action, checked against the slot and the action space.
    fn decode(&self, actions: &[u64]) -> Result<Vec<Action>, StepError> {
        let p = &self.params;
        if self.state.slot >= p.episode_slots {
            return Err(StepError::EpisodeOver {
                slots: p.episode_slots,
            });
        }
        if actions.len() != p.uav_count() {
            return Err(StepError::ActionCount {
                expected: p.uav_count(),
                got: actions.len(),
            });
        }
        let mut decoded = Vec::with_capacity(actions.len());
        for (k, &a) in actions.iter().enumerate() {
            decoded.push(p.actions.decode(k, a)?);
        }
        Ok(decoded)
    }

    /// The reports of this slot on the chosen ports over this slot's channel, and the
    /// deadlines they miss.
    fn reports(&mut self, decoded: &[Action]) -> (Vec<Report>, Violations) {
        let p = &self.params;
        let s = &mut self.state;
        let active = s.uavs[0].position;
        let truth = s.target.position;
        let d0 = (active - truth).norm();
        for (i, ch) in s.channels.iter().enumerate() {
            let port = decoded[i + 1].port.unwrap_or(0);
            self.received_w[i] = p.link.power_w * ch.port_gain[port];
        }
        p.link.sinr(&self.received_w, &mut self.sinr);
        let mut violations = Violations::default();
        let mut reports = Vec::with_capacity(s.channels.len());
        for i in 0..s.channels.len() {
            let q = s.uavs[i + 1].position;
            let dk = (truth - q).norm();
            let sigma = p.sensing.sigma(d0, dk);
            let true_range = d0 + dk;
            let estimate = true_range + sigma * s.ranging_z[i];
            let sinr = self.sinr[i];
            let delivered = p.link.meets_deadline(sinr);
            if !delivered {
                violations.deadline += 1;
            }
            reports.push(Report {
                agent: i + 1,
                position: q,
                estimate_m: estimate,
                true_range_m: true_range,
                sigma_m: sigma,
                port: decoded[i + 1].port.unwrap_or(0),
                sinr,
                latency_s: p.link.latency(sinr),
                delivered,
            });
            s.last_estimate_m[i] = estimate;
            s.last_delivered[i] = delivered;
        }
        (reports, violations)
    }

    /// Everything moves: the UAVs by their actions, the target on its path, the shadowing
    /// by its AR(1) step.
    fn advance(&mut self, decoded: &[Action]) {
        let p = &self.params;
        let s = &mut self.state;
        for (uav, action) in s.uavs.iter_mut().zip(decoded) {
            *uav = p.actions.apply(uav, *action, p.uav_speed, p.slot_s);
        }
        let u: f64 = s.streams.target.random();
        s.target = p.target.step(&s.target, u);
        let innovation = (1.0 - p.shadowing_a * p.shadowing_a).sqrt() * p.link.shadowing_std_db;
        for k in s.shadowing_db.iter_mut() {
            let w: f64 = StandardNormal.sample(&mut s.streams.shadowing);
            *k = p.shadowing_a * *k + innovation * w;
        }
    }
}

/// The slot's geometry at the positions the reports were made from.
fn slot_geometry(active: Vec3, reports: &[Report], truth: Vec3, bs: Vec3) -> SlotGeometry {
    let n = reports.len().max(1) as f64;
    let mean = |d: &dyn Fn(&Report) -> f64| reports.iter().map(d).sum::<f64>() / n;
    SlotGeometry {
        predicted_mse_m2: crate::geometry::predicted_mse(
            active,
            reports.iter().map(|r| (r.position, r.sigma_m)),
            truth,
        ),
        active_to_target_m: (active - truth).norm(),
        passive_to_target_m: mean(&|r| (r.position - truth).norm()),
        passive_to_bs_m: mean(&|r| (r.position - bs).norm()),
        shannon_bps_hz: mean(&|r| crate::link::shannon_efficiency(r.sinr)),
        cellular_bps_hz: mean(&|r| crate::link::CELLULAR_UPLINK.efficiency(r.sinr)),
        floor_mse_m2: f64::NAN,
    }
}

/// Draws the current slot's channels and ranging noise. The number of draws is fixed by
/// the config alone.
fn draw_slot(p: &WorldParams, s: &mut WorldState) {
    for (i, ch) in s.channels.iter_mut().enumerate() {
        p.link.draw_channel(
            &mut s.streams.fading,
            &s.uavs[i + 1],
            p.bs,
            s.shadowing_db[i],
            ch,
        );
    }
    for z in s.ranging_z.iter_mut() {
        *z = StandardNormal.sample(&mut s.streams.ranging);
    }
}
