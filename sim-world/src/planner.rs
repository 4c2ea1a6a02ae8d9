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
//! over the ports, starting from each UAV's own strongest port, at most `sweeps` sweeps.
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

use crate::Vec3;
use crate::constraints::ConstraintSet;
use crate::geometry::{jacobian_row, trace_of_inverse};
use crate::link::C64;
use crate::motion::{Action, Moves, UavState, nearest};
use crate::streams::{StreamPurpose, stream};
use crate::world::{SlotOutcome, World, WorldParams};
use nalgebra::Matrix3;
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

/// Per-plan tables, kept between plans to avoid allocation.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// UAV state of UAV k under movement m at lookahead slot h: `(k·M + m)·H + h`.
    traj: Vec<UavState>,
    /// Strongest-port power gain of passive i under movement m, slot h, sample s:
    /// `((i·M + m)·H + h)·S + s`.
    gain: Vec<f64>,
    /// Predicted target position at each lookahead slot.
    targets: Vec<Vec3>,
    /// How far unforeseen turns can have moved the target by each lookahead slot (one
    /// turn per slot; 0 when the target never turns).
    target_margin: Vec<f64>,
    /// LoS phasors of the ports.
    los: Vec<C64>,
    /// Per-passive information contribution and received power of one slot.
    info: Vec<Matrix3<f64>>,
    usable: Vec<bool>,
    received: Vec<f64>,
    positions: Vec<Vec3>,
    /// Cost of each delivered set of one slot, NaN until computed.
    memo: Vec<f64>,
}

/// The constants of one plan that [`Scratch`]'s evaluation reads.
struct Ctx<'a> {
    params: &'a WorldParams,
    movements: usize,
    horizon: usize,
    samples: usize,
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
            scratch: Scratch {
                memo: vec![f64::NAN; 1 << passive],
                info: vec![Matrix3::zeros(); passive],
                usable: vec![false; passive],
                received: vec![0.0; passive],
                los: vec![C64::new(0.0, 0.0); n],
                ..Scratch::default()
            },
        }
    }

    pub fn options(&self) -> PlannerOptions {
        self.options
    }

    /// The joint action of the world's current slot: one action per controlled UAV in the
    /// world's encoding (active UAV k = 0 has movements only, passive UAVs movement × port).
    pub fn plan(&mut self, world: &World) -> Vec<u64> {
        let params = world.params();
        let state = world.state();
        assert_eq!(
            params.passive_count(),
            self.passive,
            "planner built for another world"
        );
        let space = &params.actions;
        let climbs = space.climbs().len();
        let ctx = Ctx {
            params,
            movements: space.movements(),
            horizon: self.options.horizon_slots,
            samples: self.options.samples,
        };
        self.prepare(&ctx, world);

        let uavs = params.uav_count();
        let (level_h, level_c) = space.closest_to_level();
        let straight = level_h * climbs + level_c;
        let mut choice = vec![straight; uavs];
        if self.options.coordinated {
            for _ in 0..self.options.sweeps {
                let mut changed = false;
                for k in 0..uavs {
                    let best = self.best_movement(&ctx, &mut choice, k);
                    changed |= best != choice[k];
                    choice[k] = best;
                }
                if !changed {
                    break;
                }
            }
        } else {
            let hold: Vec<usize> = state
                .uavs
                .iter()
                .map(|u| level_h * climbs + nearest(space.climbs(), u.climb))
                .collect();
            for (k, c) in choice.iter_mut().enumerate() {
                *c = self.best_movement(&ctx, &mut hold.clone(), k);
            }
        }
        let ports = if self.options.coordinated {
            self.joint_ports(world)
        } else {
            state.channels.iter().map(|c| c.best_port()).collect()
        };
        (0..uavs)
            .map(|k| {
                space.encode(Action {
                    heading_change: choice[k] / climbs,
                    climb: choice[k] % climbs,
                    port: (k > 0).then(|| ports[k - 1]),
                })
            })
            .collect()
    }

    /// Fills the trajectories, target path and sampled strongest-port gains of this slot.
    fn prepare(&mut self, ctx: &Ctx, world: &World) {
        let p = ctx.params;
        let state = world.state();
        let (m, h_n, s_n, n) = (ctx.movements, ctx.horizon, ctx.samples, self.ports);
        let space = &p.actions;
        let climbs = space.climbs().len();
        let (level_h, _) = space.closest_to_level();
        let sc = &mut self.scratch;

        sc.targets.clear();
        sc.target_margin.clear();
        let mut target = state.target;
        let mut margin = 0.0;
        for _ in 0..h_n {
            // A draw of 1.0 lies above every turn probability: the shape without turns.
            let straight = p.target.step(&target, 1.0);
            // How far one unforeseen turn (draw 0: left; 3p/4: right) moves it off that.
            let u = p.target.uncertainty();
            let left = p.target.step(&target, 0.0).position;
            let right = p.target.step(&target, 0.75 * u).position;
            margin += (left - straight.position)
                .norm()
                .max((right - straight.position).norm());
            target = straight;
            sc.targets.push(target.position);
            sc.target_margin.push(margin);
        }

        sc.traj.clear();
        for uav in &state.uavs {
            for mv in 0..m {
                let first = Action {
                    heading_change: mv / climbs,
                    climb: mv % climbs,
                    port: None,
                };
                let hold = Action {
                    heading_change: level_h,
                    ..first
                };
                let mut u = space.apply(uav, first, p.uav_speed, p.slot_s);
                sc.traj.push(u);
                for _ in 1..h_n {
                    u = space.apply(&u, hold, p.uav_speed, p.slot_s);
                    sc.traj.push(u);
                }
            }
        }

        sc.gain.clear();
        let link = &p.link;
        for i in 0..self.passive {
            let kappa = state.shadowing_db[i];
            for mv in 0..m {
                for h in 0..h_n {
                    let u = sc.traj[((i + 1) * m + mv) * h_n + h];
                    let to_bs = p.bs - u.position;
                    let distance = to_bs.norm();
                    let cos = if distance > 0.0 {
                        (u.axis().dot(&to_bs) / distance).clamp(-1.0, 1.0)
                    } else {
                        1.0
                    };
                    let amplitude_sq = 10f64.powf(-link.path_loss_db(distance, kappa) / 10.0);
                    let step = link.port_phase_step(cos);
                    let rot = C64::new(step.cos(), step.sin());
                    let mut cur = C64::new(1.0, 0.0);
                    for l in sc.los.iter_mut() {
                        *l = cur;
                        cur *= rot;
                    }
                    for s in 0..s_n {
                        let idx = (i * h_n + h) * s_n + s;
                        let e0 = self.eps0[idx];
                        let nl = &self.nlos[idx * n..(idx + 1) * n];
                        let mut best = 0.0f64;
                        for (a, l) in nl.iter().zip(&sc.los) {
                            best = best.max((a + e0 * l).norm_sqr());
                        }
                        sc.gain.push(amplitude_sq * best);
                    }
                }
            }
        }
    }

    /// The movement of UAV k of least lookahead cost with the others at `choice`; the
    /// incumbent `choice[k]` wins ties. Leaves `choice[k]` at the incumbent.
    fn best_movement(&mut self, ctx: &Ctx, choice: &mut [usize], k: usize) -> usize {
        let incumbent = choice[k];
        let mut best = incumbent;
        let mut best_cost = self.scratch.lookahead_cost(ctx, self.passive, choice);
        for mv in 0..ctx.movements {
            if mv == incumbent {
                continue;
            }
            choice[k] = mv;
            let c = self.scratch.lookahead_cost(ctx, self.passive, choice);
            if c < best_cost {
                best_cost = c;
                best = mv;
            }
        }
        choice[k] = incumbent;
        best
    }

    /// Ports of the current slot chosen jointly on the actual channel: coordinate descent
    /// on the current slot's cost from each UAV's own strongest port.
    fn joint_ports(&mut self, world: &World) -> Vec<usize> {
        let p = world.params();
        let st = world.state();
        let sc = &mut self.scratch;
        let active = st.uavs[0].position;
        let target = st.target.position;
        sc.positions.clear();
        sc.positions.extend(st.uavs[1..].iter().map(|u| u.position));
        sc.slot_information(p, active, target);
        let mut ports: Vec<usize> = st.channels.iter().map(|c| c.best_port()).collect();
        for (r, (c, &n)) in sc.received.iter_mut().zip(st.channels.iter().zip(&ports)) {
            *r = p.link.power_w * c.port_gain[n];
        }
        let mut cost = sc.set_cost(delivered_mask(p, &sc.received));
        for _ in 0..self.options.sweeps {
            let mut changed = false;
            for (i, port) in ports.iter_mut().enumerate() {
                let mut best = *port;
                let mut best_power = sc.received[i];
                for n in 0..self.ports {
                    if n == *port {
                        continue;
                    }
                    sc.received[i] = p.link.power_w * st.channels[i].port_gain[n];
                    let c = sc.set_cost(delivered_mask(p, &sc.received));
                    if c < cost {
                        cost = c;
                        best = n;
                        best_power = sc.received[i];
                    }
                }
                sc.received[i] = best_power;
                changed |= best != *port;
                *port = best;
            }
            if !changed {
                break;
            }
        }
        ports
    }
}

/// Bit i set: passive i's report meets the deadline at the received powers.
fn delivered_mask(p: &WorldParams, received: &[f64]) -> usize {
    let total: f64 = received.iter().sum();
    let mut mask = 0;
    for (i, &r) in received.iter().enumerate() {
        let sinr = r / ((total - r).max(0.0) + p.link.noise_w);
        if p.link.meets_deadline(sinr) {
            mask |= 1 << i;
        }
    }
    mask
}

impl Scratch {
    /// `J` of the joint movement `choice` (module doc).
    fn lookahead_cost(&mut self, ctx: &Ctx, passive: usize, choice: &[usize]) -> f64 {
        let p = ctx.params;
        let (m, h_n, s_n) = (ctx.movements, ctx.horizon, ctx.samples);
        let mut total = 0.0;
        for h in 0..h_n {
            let target = self.targets[h];
            let active = self.traj[choice[0] * h_n + h].position;
            self.positions.clear();
            for (k, &mv) in choice.iter().enumerate().skip(1) {
                self.positions
                    .push(self.traj[(k * m + mv) * h_n + h].position);
            }
            self.slot_information(p, active, target);
            let mut expected = 0.0;
            for s in 0..s_n {
                for i in 0..passive {
                    self.received[i] =
                        p.link.power_w * self.gain[((i * m + choice[i + 1]) * h_n + h) * s_n + s];
                }
                expected += self.set_cost(delivered_mask(p, &self.received));
            }
            total += expected / s_n as f64;
            total += violation_cost(
                &p.constraints,
                active,
                &self.positions,
                target,
                self.target_margin[h],
            );
        }
        total
    }

    /// Each passive UAV's information `row rowᵀ / σ²` at `self.positions`; clears the memo.
    fn slot_information(&mut self, p: &WorldParams, active: Vec3, target: Vec3) {
        let d0 = (active - target).norm();
        for (i, q) in self.positions.iter().enumerate() {
            let dk = (target - q).norm();
            let sigma = p.sensing.sigma(d0, dk);
            let row = jacobian_row(active, *q, target);
            let ok = sigma > 0.0 && sigma.is_finite() && row.iter().all(|x| x.is_finite());
            self.usable[i] = ok;
            self.info[i] = if ok {
                row * row.transpose() / (sigma * sigma)
            } else {
                Matrix3::zeros()
            };
        }
        self.memo.fill(f64::NAN);
    }

    /// `C(D)` of the delivered set `mask` (memoised per slot).
    fn set_cost(&mut self, mask: usize) -> f64 {
        let c = self.memo[mask];
        if !c.is_nan() {
            return c;
        }
        let mut info = Matrix3::zeros();
        let mut count = 0;
        for i in 0..self.info.len() {
            if mask & (1 << i) != 0 && self.usable[i] {
                info += self.info[i];
                count += 1;
            }
        }
        let c = if count >= 3 {
            trace_of_inverse(&info).map_or(LOST_SLOT_MSE_M2, |t| t.min(LOST_SLOT_MSE_M2))
        } else {
            LOST_SLOT_MSE_M2
        };
        self.memo[mask] = c;
        c
    }
}

/// Penalty of the geometry at one predicted slot: per violation as
/// [`ConstraintSet::check`] counts them, plus the depth of each. The distance to the target
/// must keep `margin` inside `[L_min, L_max]`.
fn violation_cost(
    c: &ConstraintSet,
    active: Vec3,
    passives: &[Vec3],
    target: Vec3,
    margin: f64,
) -> f64 {
    let depth = |d: f64, lo: f64, hi: f64| -> f64 {
        if d < lo {
            lo - d
        } else if d > hi {
            d - hi
        } else {
            -1.0
        }
    };
    let mut cost = 0.0;
    let mut add = |depth: f64| {
        if depth >= 0.0 {
            cost += VIOLATION_PENALTY_M2 + VIOLATION_DEPTH_PENALTY_M2_PER_M * depth;
        }
    };
    let uav = |i: usize| if i == 0 { active } else { passives[i - 1] };
    let n = 1 + passives.len();
    for i in 0..n {
        let q = uav(i);
        add(depth(
            (q - target).norm(),
            c.l_min + margin,
            c.l_max - margin,
        ));
        for j in i + 1..n {
            add(depth((q - uav(j)).norm(), c.l_min, c.l_max));
        }
        let mut outside = -1.0f64;
        for a in 0..3 {
            outside = outside.max(c.box_min[a] - q[a]).max(q[a] - c.box_max[a]);
        }
        if outside > 0.0 {
            add(outside);
        }
    }
    cost
}
