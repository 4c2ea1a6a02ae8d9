//! The planner's per-plan tables (each UAV's course under each movement, the target's
//! path, the sampled strongest-port gains), and the cost `J` evaluated on them, with the
//! memo of each delivered set's cost.

use super::{LOST_SLOT_MSE_M2, Planner, VIOLATION_DEPTH_PENALTY_M2_PER_M, VIOLATION_PENALTY_M2};
use crate::Vec3;
use crate::constraints::ConstraintSet;
use crate::geometry::{jacobian_row, trace_of_inverse};
use crate::link::C64;
use crate::motion::{Action, Moves, UavState};
use crate::world::{World, WorldParams};
use nalgebra::Matrix3;

/// Per-plan tables, kept between plans to avoid allocation.
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    /// UAV state of UAV k under movement m at lookahead slot h: `(k·M + m)·H + h`.
    pub(super) traj: Vec<UavState>,
    /// Strongest-port power gain of passive i under movement m, slot h, sample s:
    /// `((i·M + m)·H + h)·S + s`.
    pub(super) gain: Vec<f64>,
    /// Predicted target position at each lookahead slot.
    pub(super) targets: Vec<Vec3>,
    /// How far unforeseen turns can have moved the target by each lookahead slot (one
    /// turn per slot; 0 when the target never turns).
    pub(super) target_margin: Vec<f64>,
    /// LoS phasors of the ports.
    pub(super) los: Vec<C64>,
    /// Per-passive information contribution and received power of one slot.
    pub(super) info: Vec<Matrix3<f64>>,
    pub(super) usable: Vec<bool>,
    pub(super) received: Vec<f64>,
    pub(super) positions: Vec<Vec3>,
    /// Cost of each delivered set of one slot, NaN until computed.
    pub(super) memo: Vec<f64>,
}

/// The constants of one plan that [`Scratch`]'s evaluation reads.
pub(super) struct Ctx<'a> {
    pub(super) params: &'a WorldParams,
    pub(super) movements: usize,
    pub(super) horizon: usize,
    pub(super) samples: usize,
}

impl Scratch {
    /// The tables of a planner of `passive` passive UAVs with `ports` ports each.
    pub(super) fn new(passive: usize, ports: usize) -> Self {
        Self {
            memo: vec![f64::NAN; 1 << passive],
            info: vec![Matrix3::zeros(); passive],
            usable: vec![false; passive],
            received: vec![0.0; passive],
            los: vec![C64::new(0.0, 0.0); ports],
            ..Self::default()
        }
    }
}

impl Planner {
    /// Fills the trajectories, target path and sampled strongest-port gains of this slot.
    pub(super) fn prepare(&mut self, ctx: &Ctx, world: &World) {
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
}

/// Bit i set: passive i's report meets the deadline at the received powers.
pub(super) fn delivered_mask(p: &WorldParams, received: &[f64]) -> usize {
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
    pub(super) fn lookahead_cost(&mut self, ctx: &Ctx, passive: usize, choice: &[usize]) -> f64 {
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
    pub(super) fn slot_information(&mut self, p: &WorldParams, active: Vec3, target: Vec3) {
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
    pub(super) fn set_cost(&mut self, mask: usize) -> f64 {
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
