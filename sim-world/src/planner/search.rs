//! The candidate search: coordinate descent over the UAVs' movements on the lookahead cost,
//! and over the current slot's ports on the actual channel.

use super::Planner;
use super::cache::{Ctx, delivered_mask};
use crate::motion::{Action, nearest};
use crate::observe::gain_db;
use crate::policy::LEVEL_RULE_DB;
use crate::world::World;

impl Planner {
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
    /// on the current slot's cost, run from two starts — each UAV's own strongest port, and
    /// each UAV's port nearest the level rule's [`LEVEL_RULE_DB`] — and the end of lower
    /// cost taken (the strongest ports' on a tie). One port at a time cannot leave the
    /// convention it starts in when the others hold theirs (a UAV alone at the level still
    /// drowns in the others' strong reports), so a single start can stop in the worse one.
    fn joint_ports(&mut self, world: &World) -> Vec<usize> {
        let p = world.params();
        let st = world.state();
        let active = st.uavs[0].position;
        let target = st.target.position;
        let sc = &mut self.scratch;
        sc.positions.clear();
        sc.positions.extend(st.uavs[1..].iter().map(|u| u.position));
        sc.slot_information(p, active, target);
        let strongest: Vec<usize> = st.channels.iter().map(|c| c.best_port()).collect();
        let level: Vec<usize> = st
            .channels
            .iter()
            .map(|c| nearest_level(&c.port_gain, LEVEL_RULE_DB))
            .collect();
        let (from_strongest, cost_strongest) = self.descend(world, strongest);
        if level == from_strongest {
            return from_strongest;
        }
        let (from_level, cost_level) = self.descend(world, level);
        if cost_level < cost_strongest {
            from_level
        } else {
            from_strongest
        }
    }

    /// Coordinate descent over the ports from `ports` on the current slot's cost (the
    /// slot's information already in the scratch): at most `sweeps` sweeps, a port moves
    /// only to a strictly lower cost. Returns the ports and their cost.
    fn descend(&mut self, world: &World, mut ports: Vec<usize>) -> (Vec<usize>, f64) {
        let p = world.params();
        let st = world.state();
        let sc = &mut self.scratch;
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
        (ports, cost)
    }
}

/// The port whose power gain is nearest `level_db` (dB), as the level rule picks it from
/// its observation; the first such port on a tie.
fn nearest_level(port_gain: &[f64], level_db: f64) -> usize {
    let off = |n: usize| (gain_db(port_gain[n]) - level_db).abs();
    (0..port_gain.len())
        .min_by(|&a, &b| off(a).total_cmp(&off(b)))
        .expect("a channel has ports")
}
