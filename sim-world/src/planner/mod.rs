//! The oracle planner: a reference policy that marks the reachable floor of this world. It
//! is not deployable — it reads the world's true state — but it never reads the world's
//! future random draws.
//!
//! # What it knows
//! The world's true current state: the target's position and its trajectory law (shape,
//! speed, reference heading), every UAV's position, heading and climb, the shadowing `κ_k`
//! of every report link, and the CURRENT slot's channel (which the agents observe too). Of
//! the future it knows only the channel statistics: NLoS AoDs `U[0, π]`, fading
//! `CN(0, 1/I)` on every path. The target's future is its deterministic shape without random
//! turns ([`TargetMotion::step`](crate::trajectory::TargetMotion::step) with a draw that
//! never turns); with the default `uncertainty = 0` that is its true path.
//!
//! # Objective
//! Each slot the planner picks every UAV's movement and every passive UAV's port.
//!
//! *Movement.* A candidate movement `(Δψ, θ)` of UAV k is applied at slot t and its course is
//! then held: slots t+2..t+H fly on with heading change 0 and the same climb θ (repeating a
//! 60° turn H times would fly a circle and score nothing useful). For a joint plan the cost
//! is, summed over the lookahead slots `t+1..t+H`,
//!
//! `J = Σ_h ( E[C(D_h)] + P_h )`, where
//! - `D_h` is the set of reports that meet the deadline at slot t+h: each passive UAV takes
//!   its own strongest port of a sampled channel at its predicted position (path loss with
//!   its current shadowing `κ_k`, LoS AoD from its predicted heading and position, NLoS AoDs
//!   and fading from the planner's samples), and the SINR counts the other passive UAVs'
//!   received powers at their ports as interference, as in the world;
//! - `C(D) = Tr((WᵀΣ⁻¹W)⁻¹)` ([`geometry::predicted_mse`](crate::geometry::predicted_mse)) at
//!   the predicted target position with `σ_k = sensing.sigma(d_0, d_k)`, or the lost-slot
//!   cost [`LOST_SLOT_MSE_M2`] when `D` holds fewer than three reports (or is degenerate);
//!   a set whose predicted MSE exceeds the lost-slot cost is capped at it, so that the joint
//!   port choice never gains by making a report miss on purpose (a bad triple would
//!   otherwise "cost" more than two reports);
//! - `E[·]` is the mean over `samples` channel draws. The draws are made ONCE, when the
//!   planner is built, from its own stream, and reused for every candidate, every slot and
//!   every plan (common random numbers): comparisons between candidates are not noisy and a
//!   plan is a pure function of the world and the planner's seed;
//! - `P_h` is [`VIOLATION_PENALTY_M2`] per constraint violation at slot t+h (a UAV closer
//!   than `L_min` or farther than `L_max` from the target, a pair of UAVs closer than
//!   `L_min` or farther than `L_max`, a UAV outside the box, counted as
//!   [`ConstraintSet::check`] counts them) plus [`VIOLATION_DEPTH_PENALTY_M2_PER_M`] per metre
//!   by which each one is violated, so that a UAV already in violation is steered out of it.
//!
//! The current slot's report does not depend on the movement (the world reports from the
//! current positions and moves afterwards), so it is not part of `J`.
//!
//! *Coordinated* (`coordinated = true`, "oracle"): coordinate descent. Start from the
//! straight plan (every UAV heading change 0, climb 0); for `sweeps` sweeps, for each UAV in
//! turn, take the movement of least `J` with the others at their current choice (the
//! incumbent stays on ties; a sweep that changes nothing ends the descent). Ports of the
//! current slot are chosen jointly on the actual current channel to minimise the current
//! slot's cost `C(D_t)` at the current positions and the true target: coordinate descent
//! over the ports, at most `sweeps` sweeps, run twice — from each UAV's own strongest port
//! and from each UAV's port nearest the level rule's −110 dB
//! ([`crate::policy::LEVEL_RULE_DB`]) — and the end of lower cost taken (the strongest
//! ports' on a tie). One port at a time cannot leave the convention it starts in (a UAV
//! alone at the level drowns in the others' strong reports), so either start alone can stop
//! in the worse one (issue #30: from the strongest ports alone the fixed level beat the
//! oracle's ports on straight flight, 16.40 against 16.56 m²).
//!
//! *Independent* (`coordinated = false`, "oracle_independent"): each UAV minimises `J` with
//! every other UAV assumed to hold its course (heading change 0, its current climb), one
//! pass, and takes its own strongest port.
//!
//! # Penalties
//! - [`LOST_SLOT_MSE_M2`] = 1000 m² (≈ 32 m RMS). With fewer than three reports the BS
//!   extrapolates at constant velocity from its last two estimates; even from exact-σ
//!   estimates of ≈ 5 m that prediction has an error variance ≈ 5σ² ≈ 125 m², a second lost
//!   slot in a row compounds it, and a lost slot also costs the next fix its starting point.
//!   1000 m² makes a lost slot worth some 40 slots of the typical predicted MSE of the
//!   default geometry (≈ 25 m²), so the planner gives up a good deal of geometry to keep
//!   three reports arriving, but a lost slot is still finite: a plan that loses a slot to
//!   win a much better geometry for the rest of the horizon can be taken.
//! - [`VIOLATION_PENALTY_M2`] = 1e6 m² per violation (the paper's own penalty, here in m²):
//!   three orders of magnitude above any lost slot, so no feasible plan is ever traded for
//!   error, and the oracle never flies into the target or another UAV.
//!   [`VIOLATION_DEPTH_PENALTY_M2_PER_M`] = 1e4 m² per metre of depth: when every candidate
//!   violates (a UAV already out of range), the one that violates least wins.
//! - Safety margin against unforeseen turns: with a turn probability `p > 0` the target
//!   can leave its predicted path by up to `2 v_T Δt sin(turn/2)` per slot (≈ 7.1 m for 90°
//!   at 5 m/s). The target-distance constraint at lookahead slot t+h must hold with `h`
//!   such deviations to spare (`L_min + margin ≤ d ≤ L_max − margin`). Without it the
//!   oracle closes in to just beyond `L_min` and a turn toward it is a violation (measured:
//!   16 in a 200-slot episode at p = 0.2); near the target the predicted MSE is far below
//!   1 m², so the margin costs nothing measurable. With `p = 0` the margin is 0.
//!
//! # Defaults, measured
//! Horizon 5, 3 sweeps, 32 samples: 2.8 ms per plan (median, release, default config;
//! `benches/planner.rs`). Over the 20 evaluation episodes of the default config (mean
//! per-slot predicted MSE of the delivered sets, [`delivered_mse`]): horizon 1 / 3 / 5 / 8 /
//! 12 gave 17.5 / 16.6 / 17.0 / 16.2 / 16.5 m²; 1 sweep 18.1 m², 3 and 5 sweeps the same
//! plans (the descent converges within 3); 8 / 16 / 32 / 64 samples 16.1 / 16.1 / 17.0 /
//! 18.0 m². These differences sit within the noise of the rare lost slots and bad triples,
//! so the defaults stay as first set; the cost grows linearly in horizon and samples.
//!
//! A known mismatch: the lookahead models every future slot with each UAV on its own
//! strongest port (≈ 4 % misses per report), while the coordinated oracle then chooses its
//! ports jointly (≈ 0.35 %), so it overweights future misses somewhat.

mod cache;
mod search;

use crate::Vec3;
use crate::link::C64;
use crate::motion::Action;
use crate::streams::{StreamPurpose, stream};
use crate::world::{SlotOutcome, World, WorldParams};
use cache::Scratch;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Domain of the planner's channel-sample stream (separate from every episode's streams).
pub const PLANNER_DOMAIN: u64 = 0x504C_414E_4E45_5201;

/// Cost (m²) of a slot with fewer than three delivered reports; see the module doc.
pub const LOST_SLOT_MSE_M2: f64 = 1000.0;

/// Cost (m²) of one constraint violation at one predicted slot.
pub const VIOLATION_PENALTY_M2: f64 = 1e6;

/// Extra cost (m² per m) of the depth of a violation, which steers a UAV out of one.
pub const VIOLATION_DEPTH_PENALTY_M2_PER_M: f64 = 1e4;

/// Largest number of passive UAVs the planner's subset table covers.
pub const MAX_PASSIVE: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerOptions {
    /// Slots ahead over which a candidate movement is held and scored (≥ 1).
    pub horizon_slots: usize,
    /// Coordinate-descent sweeps over the UAVs (≥ 1).
    pub sweeps: usize,
    /// Channel samples of the expected deadline misses (≥ 1).
    pub samples: usize,
    /// true: joint plan (coordinate descent over all UAVs, ports jointly); false: each UAV
    /// plans for itself with the others assumed to hold their course (heading and climb
    /// unchanged) and each takes its own strongest port ("oracle_independent").
    pub coordinated: bool,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        Self {
            horizon_slots: 5,
            sweeps: 3,
            samples: 32,
            coordinated: true,
        }
    }
}

impl PlannerOptions {
    /// The planner of a run whose `learning.algo` is an oracle (`None` for any other): the
    /// config's `[planner]` keys, coordinated for `oracle`, independent for
    /// `oracle_independent`.
    pub fn for_run(c: &armarl_protocol::RunConfig) -> Option<Self> {
        use armarl_protocol::config::Algo;
        let coordinated = match c.learning.algo {
            Algo::Oracle => true,
            Algo::OracleIndependent => false,
            _ => return None,
        };
        Some(Self::new(&c.planner, coordinated))
    }

    /// The config's `[planner]` keys, coordinated (`oracle`) or not (`oracle_independent`).
    pub fn new(p: &armarl_protocol::config::Planner, coordinated: bool) -> Self {
        Self {
            horizon_slots: p.horizon_slots,
            sweeps: p.sweeps,
            samples: p.samples,
            coordinated,
        }
    }
}

/// A run's oracle planner, seeded by the run seed; `None` unless its algo is an oracle.
pub fn for_run(c: &armarl_protocol::RunConfig, params: &WorldParams) -> Option<Planner> {
    PlannerOptions::for_run(c).map(|o| Planner::new(params, o, c.seeds.seed))
}

/// The `straight` reference policy: every UAV keeps its heading and flies level, each
/// passive UAV takes its own strongest port of the current slot.
pub fn straight_actions(world: &World) -> Vec<u64> {
    let p = world.params();
    let (h, c) = p.actions.closest_to_level();
    let ch = &world.state().channels;
    (0..p.uav_count())
        .map(|k| {
            p.actions.encode(Action {
                heading_change: h,
                climb: c,
                port: (k > 0).then(|| ch[k - 1].best_port()),
            })
        })
        .collect()
}

/// The predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)` (m²) at the truth of a slot's delivered reports, or
/// [`LOST_SLOT_MSE_M2`] with fewer than three (or a degenerate set): the figure the
/// planner minimises, measured on what the world actually delivered.
pub fn delivered_mse(outcome: &SlotOutcome) -> f64 {
    reports_mse(
        outcome.active_position,
        outcome.delivered().map(|r| (r.position, r.sigma_m)),
        outcome.truth,
    )
}

/// The predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)` (m²) at `target` of the reports `(q_k, σ_k)` that
/// arrived, or [`LOST_SLOT_MSE_M2`] with fewer than three (or a degenerate set).
pub fn reports_mse(
    active: Vec3,
    reports: impl IntoIterator<Item = (Vec3, f64)>,
    target: Vec3,
) -> f64 {
    crate::geometry::predicted_mse(active, reports, target).unwrap_or(LOST_SLOT_MSE_M2)
}

/// The oracle planner; see the module doc.
#[derive(Debug, Clone)]
pub struct Planner {
    options: PlannerOptions,
    passive: usize,
    ports: usize,
    /// LoS fading sample ε_0, index `(i·H + h)·S + s`.
    eps0: Vec<C64>,
    /// NLoS part of each port's amplitude, `Σ_{p≥1} ε_p e^{j n Δ_p}`, index
    /// `((i·H + h)·S + s)·N + n`.
    nlos: Vec<C64>,
    scratch: Scratch,
}

impl Planner {
    /// `seed` seeds the planner's own channel-sample stream, so plans are repeatable.
    pub fn new(params: &WorldParams, options: PlannerOptions, seed: u64) -> Self {
        let options = PlannerOptions {
            horizon_slots: options.horizon_slots.max(1),
            sweeps: options.sweeps.max(1),
            samples: options.samples.max(1),
            ..options
        };
        let passive = params.passive_count();
        assert!(
            passive <= MAX_PASSIVE,
            "the planner handles at most {MAX_PASSIVE} passive UAVs"
        );
        let link = &params.link;
        let (h, s, n, paths) = (
            options.horizon_slots,
            options.samples,
            link.ports,
            link.paths,
        );
        let mut rng = stream(seed, PLANNER_DOMAIN, 0, StreamPurpose::Fading as u64);
        let std = (0.5 / paths as f64).sqrt();
        let mut eps0 = Vec::with_capacity(passive * h * s);
        let mut nlos = Vec::with_capacity(passive * h * s * n);
        let mut fading = vec![C64::new(0.0, 0.0); paths];
        let mut rot = vec![C64::new(0.0, 0.0); paths];
        for _ in 0..passive * h * s {
            // The order of draw_channel: fading of every path, then the NLoS AoDs.
            for f in fading.iter_mut() {
                let re: f64 = StandardNormal.sample(&mut rng);
                let im: f64 = StandardNormal.sample(&mut rng);
                *f = C64::new(std * re, std * im);
            }
            for r in rot.iter_mut().skip(1) {
                let cos = (rng.random::<f64>() * std::f64::consts::PI).cos();
                let step = link.port_phase_step(cos);
                *r = C64::new(step.cos(), step.sin());
            }
            eps0.push(fading[0]);
            let mut cur: Vec<C64> = fading.clone();
            for _ in 0..n {
                let mut sum = C64::new(0.0, 0.0);
                for p in 1..paths {
                    sum += cur[p];
                    cur[p] *= rot[p];
                }
                nlos.push(sum);
            }
        }
        Self {
            options,
            passive,
            ports: n,
            eps0,
            nlos,
            scratch: Scratch::new(passive, n),
        }
    }

    pub fn options(&self) -> PlannerOptions {
        self.options
    }
}
