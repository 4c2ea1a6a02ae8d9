//! The oracle planner against the `straight` reference policy, on the world itself.

use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::geometry::predicted_mse;
use armarl_sim_world::observe::gain_db;
use armarl_sim_world::planner::{
    LOST_SLOT_MSE_M2, Planner, PlannerOptions, delivered_mse, straight_actions,
};
use armarl_sim_world::policy::LEVEL_RULE_DB;
use armarl_sim_world::{SlotOutcome, World, WorldParams};

fn params(c: &RunConfig) -> WorldParams {
    WorldParams::new(c).expect("valid config")
}

/// Per-episode figures of one policy.
#[derive(Debug, Default, Clone, Copy)]
struct Score {
    /// Σ over slots of the predicted MSE of the delivered set (lost-slot cost for < 3).
    mse_sum: f64,
    /// Σ over slots of the predicted MSE had all four reports arrived: the geometry alone.
    full_sum: f64,
    slots: usize,
    misses: usize,
    reports: usize,
    lost: usize,
    violations: u32,
}

impl Score {
    fn add(&mut self, o: &SlotOutcome) {
        let m = delivered_mse(o);
        self.mse_sum += m;
        self.full_sum += predicted_mse(
            o.active_position,
            o.reports.iter().map(|r| (r.position, r.sigma_m)),
            o.truth,
        )
        .expect("four reports in general position");
        self.slots += 1;
        self.lost += (m == LOST_SLOT_MSE_M2) as usize;
        self.reports += o.reports.len();
        self.misses += o.reports.iter().filter(|r| !r.delivered).count();
        self.violations += o.violations.total() - o.violations.deadline;
    }

    fn merge(&mut self, o: Score) {
        self.mse_sum += o.mse_sum;
        self.full_sum += o.full_sum;
        self.slots += o.slots;
        self.misses += o.misses;
        self.reports += o.reports;
        self.lost += o.lost;
        self.violations += o.violations;
    }
}

#[derive(Clone, Copy)]
enum Policy {
    Straight,
    Oracle(PlannerOptions),
}

fn play(world: &mut World, policy: Policy, per_slot: &mut Vec<f64>) -> Score {
    let mut planner = match policy {
        Policy::Oracle(o) => Some(Planner::new(world.params(), o, 7)),
        Policy::Straight => None,
    };
    let mut score = Score::default();
    while !world.is_done() {
        let _observations = world.observations();
        let actions = match &mut planner {
            Some(p) => p.plan(world),
            None => straight_actions(world),
        };
        let o = world.step(&actions).expect("valid actions");
        per_slot.push(delivered_mse(&o));
        score.add(&o);
    }
    score
}

fn run(c: &RunConfig, episodes: u64, policy: Policy) -> Score {
    let p = params(c);
    let mut total = Score::default();
    for e in 0..episodes {
        let mut w = World::for_episode(p.clone(), &c.seeds, EpisodeId::eval(e));
        total.merge(play(&mut w, policy, &mut Vec::new()));
    }
    total
}

fn independent() -> PlannerOptions {
    PlannerOptions {
        coordinated: false,
        ..PlannerOptions::default()
    }
}

#[test]
fn oracle_is_never_worse_than_straight() {
    let c = RunConfig::default_preset();
    let straight = run(&c, 10, Policy::Straight);
    let oracle = run(&c, 10, Policy::Oracle(PlannerOptions::default()));
    let indep = run(&c, 10, Policy::Oracle(independent()));
    println!(
        "summed predicted MSE over 10 episodes: straight {:.1}, oracle_independent {:.1}, oracle {:.1} m²",
        straight.mse_sum, indep.mse_sum, oracle.mse_sum
    );
    assert!(
        oracle.mse_sum <= straight.mse_sum,
        "{oracle:?} vs {straight:?}"
    );
    assert!(
        indep.mse_sum <= straight.mse_sum,
        "{indep:?} vs {straight:?}"
    );
    assert_eq!(oracle.violations, 0, "{oracle:?}");
    assert_eq!(indep.violations, 0, "{indep:?}");
}

#[test]
fn plans_are_deterministic_and_never_touch_the_world() {
    let mut c = RunConfig::default_preset();
    c.target.uncertainty = 0.3;
    c.geometry.init_jitter_m = 20.0;
    let p = params(&c);
    for options in [PlannerOptions::default(), independent()] {
        let mut world = World::for_episode(p.clone(), &c.seeds, EpisodeId::eval(3));
        let mut a = Planner::new(&p, options, 11);
        let mut b = Planner::new(&p, options, 11);
        while !world.is_done() {
            let before = world.clone();
            let plan = a.plan(&world);
            assert_eq!(world, before, "planning changed the world");
            // A fresh planner of the same seed, and the same planner again, agree.
            assert_eq!(b.plan(&before.clone()), plan);
            assert_eq!(a.plan(&world), plan);
            for (k, &action) in plan.iter().enumerate() {
                p.actions.decode(k, action).expect("a valid action");
            }
            world.step(&plan).expect("valid actions");
        }
    }
}

#[test]
fn oracle_flies_in_when_it_starts_far_away() {
    // Passive UAVs 600 m from the target on a cone above it (pairwise ≤ 850 m), the active
    // UAV 300 m below it.
    let mut c = RunConfig::default_preset();
    let t = c.geometry.target_start;
    let alpha = 45f64.to_radians();
    c.geometry.passive_start = (0..4)
        .map(|i| {
            let phi = i as f64 * std::f64::consts::FRAC_PI_2;
            [
                t[0] + 600.0 * alpha.sin() * phi.cos(),
                t[1] + 600.0 * alpha.sin() * phi.sin(),
                t[2] + 600.0 * alpha.cos(),
            ]
        })
        .collect();
    c.geometry.active_start = [t[0], t[1], t[2] - 300.0];
    let p = params(&c);
    let mut world = World::for_episode(p.clone(), &c.seeds, EpisodeId::eval(0));
    let start_distance = mean_passive_distance(&world);
    let mut per_slot = Vec::new();
    let score = play(
        &mut world,
        Policy::Oracle(PlannerOptions::default()),
        &mut per_slot,
    );
    let end_distance = mean_passive_distance(&world);
    let first: f64 = per_slot[..5].iter().sum::<f64>() / 5.0;
    let last: f64 = per_slot[per_slot.len() - 5..].iter().sum::<f64>() / 5.0;
    println!(
        "far start: passive distance {start_distance:.0} → {end_distance:.0} m, predicted MSE {first:.1} → {last:.1} m²"
    );
    assert_eq!(score.violations, 0);
    assert!(
        end_distance < start_distance - 40.0,
        "{start_distance} → {end_distance}"
    );
    assert!(last < 0.7 * first, "{first} → {last}");
}

fn mean_passive_distance(w: &World) -> f64 {
    let s = w.state();
    s.uavs[1..]
        .iter()
        .map(|u| (u.position - s.target.position).norm())
        .sum::<f64>()
        / (s.uavs.len() - 1) as f64
}

/// The comparison of the report (run with `--nocapture`): 20 evaluation episodes of the
/// default config, and of the default config with the paper's turn probability p = 0.2
/// (which the planner does not foresee).
#[test]
fn comparison_on_twenty_eval_episodes() {
    for uncertainty in [0.0, 0.2] {
        let mut c = RunConfig::default_preset();
        c.target.uncertainty = uncertainty;
        for (name, policy) in [
            ("straight", Policy::Straight),
            ("oracle_independent", Policy::Oracle(independent())),
            ("oracle", Policy::Oracle(PlannerOptions::default())),
        ] {
            let s = run(&c, 20, policy);
            println!(
                "p = {uncertainty}: {name:>18}: mean per-slot predicted MSE {:.2} m² (all four reports: {:.2} m²), miss rate {:.2}%, lost slots {}, geometry violations {}",
                s.mse_sum / s.slots as f64,
                s.full_sum / s.slots as f64,
                100.0 * s.misses as f64 / s.reports as f64,
                s.lost,
                s.violations
            );
        }
    }
}

/// Over 200 slots the oracle closes in on the target (at p = 0 the target flies as fast as
/// the UAVs, so it closes in less); with random turns it keeps clear of them.
#[test]
fn long_episodes_close_in_without_a_violation() {
    for uncertainty in [0.0, 0.2, 0.5] {
        let mut c = RunConfig::default_preset();
        c.motion.episode_slots = 200;
        c.target.uncertainty = uncertainty;
        let p = params(&c);
        for e in 0..3 {
            let mut world = World::for_episode(p.clone(), &c.seeds, EpisodeId::eval(e));
            let start = mean_passive_distance(&world);
            let mut per_slot = Vec::new();
            let score = play(
                &mut world,
                Policy::Oracle(PlannerOptions::default()),
                &mut per_slot,
            );
            let first: f64 = per_slot[..20].iter().sum::<f64>() / 20.0;
            let last: f64 = per_slot[per_slot.len() - 20..].iter().sum::<f64>() / 20.0;
            let end = mean_passive_distance(&world);
            println!(
                "p = {uncertainty}, episode {e}, 200 slots: passive distance {start:.0} → {end:.1} m, MSE of the first / last 20 slots {first:.3} / {last:.3} m², misses {}, violations {}",
                score.misses, score.violations
            );
            assert_eq!(score.violations, 0, "p = {uncertainty}, episode {e}");
            assert!(end < start && last < first);
        }
    }
}

/// The ports `rule` picks for the passive UAVs on the world's current channel, with the
/// movements of `plan` kept.
fn with_ports(world: &World, plan: &[u64], rule: impl Fn(&[f64]) -> usize) -> Vec<u64> {
    let space = &world.params().actions;
    plan.iter()
        .enumerate()
        .map(|(k, &a)| {
            let mut action = space.decode(k, a).expect("a valid action");
            if k > 0 {
                action.port = Some(rule(&world.state().channels[k - 1].port_gain));
            }
            space.encode(action)
        })
        .collect()
}

/// The slot cost the planner minimises (the delivered set's predicted MSE) of `actions`.
fn slot_cost(world: &World, actions: &[u64]) -> f64 {
    delivered_mse(&world.clone().step(actions).expect("valid actions"))
}

/// The oracle's ports are the best we know on every slot: never a higher slot cost than
/// each UAV on its strongest port, nor than each UAV on the port nearest the level rule's
/// −110 dB, at the oracle's own positions — on the default config and off it (a stronger
/// transmitter, which moves every UAV's ports up against the level).
#[test]
fn the_oracles_ports_beat_both_port_rules_on_every_slot() {
    let level = |gains: &[f64]| {
        let off = |n: usize| (gain_db(gains[n]) - LEVEL_RULE_DB).abs();
        (0..gains.len())
            .min_by(|&a, &b| off(a).total_cmp(&off(b)))
            .expect("ports")
    };
    let strongest = |gains: &[f64]| {
        (0..gains.len())
            .max_by(|&a, &b| gains[a].total_cmp(&gains[b]))
            .expect("ports")
    };
    let mut louder = RunConfig::default_preset();
    louder.report.passive_power_w *= 10.0;
    let (mut won_over_strongest, mut won_over_level) = (0, 0);
    for c in [RunConfig::default_preset(), louder] {
        let p = params(&c);
        for e in 0..6 {
            let mut world = World::for_episode(p.clone(), &c.seeds, EpisodeId::eval(e));
            let mut planner = Planner::new(&p, PlannerOptions::default(), 7);
            while !world.is_done() {
                let _observations = world.observations();
                let plan = planner.plan(&world);
                let oracle = slot_cost(&world, &plan);
                for (rule, won) in [
                    (
                        &strongest as &dyn Fn(&[f64]) -> usize,
                        &mut won_over_strongest,
                    ),
                    (&level, &mut won_over_level),
                ] {
                    let other = slot_cost(&world, &with_ports(&world, &plan, rule));
                    assert!(
                        oracle <= other,
                        "episode {e}: the oracle's ports cost {oracle} m², a port rule's {other}"
                    );
                    *won += usize::from(oracle < other);
                }
                world.step(&plan).expect("valid actions");
            }
        }
    }
    println!(
        "slots where the oracle's ports beat the strongest ports: {won_over_strongest}, the level rule: {won_over_level}"
    );
    assert!(
        won_over_strongest > 0,
        "the strongest ports were never worse"
    );
}
