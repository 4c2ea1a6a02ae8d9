//! The tracking BS against synthetic targets with known Gaussian ranging noise, and against
//! the per-slot least squares on report streams recorded from the default world.

use armarl_bs_coordinator::imm::Imm;
use armarl_bs_coordinator::positioning::{Method, PositionEstimator, RangeReport};
use armarl_bs_coordinator::track::{RangeFilter, Track};
use armarl_bs_coordinator::tracker::{TrackStep, Tracker, TrackerParams};
use armarl_protocol::RunConfig;
use armarl_protocol::config::EstimatorMethod;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::sensing::SensingModel;
use armarl_sim_world::{Vec3, World, WorldParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

// ---------------------------------------------------------------------------------------
// Synthetic scenes: the default start geometry held still, a target on a known path, and
// ranges with Gaussian noise of the σ the sensing model gives at the truth.

struct Scene {
    active: Vec3,
    passives: Vec<Vec3>,
    sensing: SensingModel,
    config: RunConfig,
}

fn scene() -> Scene {
    let c = RunConfig::default_preset();
    let g = &c.geometry;
    Scene {
        active: Vec3::from(g.active_start),
        passives: g.passive_start.iter().map(|p| Vec3::from(*p)).collect(),
        sensing: SensingModel::new(&c.sensing),
        config: c,
    }
}

impl Scene {
    fn start(&self) -> Vec3 {
        self.passives.iter().sum::<Vec3>() / self.passives.len() as f64
    }

    /// Reports of the passive UAVs `which` for a target at `u`.
    fn reports(&self, u: Vec3, which: &[usize], rng: &mut ChaCha8Rng) -> Vec<RangeReport> {
        let d0 = (u - self.active).norm();
        which
            .iter()
            .map(|&k| {
                let q = self.passives[k];
                let dk = (u - q).norm();
                let sigma = self.sensing.sigma(d0, dk);
                let z: f64 = StandardNormal.sample(rng);
                RangeReport {
                    position: q,
                    range_m: d0 + dk + sigma * z,
                    sigma_m: sigma,
                }
            })
            .collect()
    }

    fn tracker(&self, process_noise: f64) -> Tracker {
        let mut p = TrackerParams::from_config(&self.config);
        p.process_noise_mps2 = process_noise;
        Tracker::new(p, self.start())
    }

    fn ls(&self) -> PositionEstimator {
        let mut c = self.config.clone();
        c.estimator.method = EstimatorMethod::Ls;
        PositionEstimator::new(&c, self.start())
    }
}

const T0: [f64; 3] = [500.0, 600.0, 500.0];

/// Straight and level at 5 m/s.
fn straight(t: f64) -> Vec3 {
    Vec3::from(T0) + t * Vec3::new(4.0, 3.0, 0.0)
}

/// The c_line arc: radius 300 m at 5 m/s, counter-clockwise from heading +x.
fn arc(t: f64) -> Vec3 {
    let (r, v) = (300.0, 5.0);
    let w = v / r;
    let c = Vec3::from(T0) + Vec3::new(0.0, r, 0.0);
    c + r * Vec3::new((w * t).sin(), -(w * t).cos(), 0.0)
}

/// χ² quantile (Wilson–Hilferty; accurate to < 0.5 % at the hundreds of degrees used here).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

fn position_nees(t: &Tracker, truth: Vec3) -> f64 {
    let e = truth - t.position();
    let inv = t
        .position_covariance()
        .try_inverse()
        .expect("positive definite");
    (e.transpose() * inv * e)[(0, 0)]
}

/// Mean position NEES per slot over `runs` runs of `slots` slots with all four reports.
fn anees(path: fn(f64) -> Vec3, process_noise: f64, runs: usize, slots: usize) -> Vec<f64> {
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut sum = vec![0.0; slots];
    for _ in 0..runs {
        let mut t = s.tracker(process_noise);
        for (i, acc) in sum.iter_mut().enumerate() {
            let u = path(i as f64);
            t.step(s.active, &s.reports(u, &[0, 1, 2, 3], &mut rng));
            *acc += position_nees(&t, u);
        }
    }
    sum.iter().map(|x| x / runs as f64).collect()
}

fn assert_consistent(name: &str, path: fn(f64) -> Vec3, process_noise: f64) {
    let (runs, slots, burn_in) = (200, 60, 10);
    let a = anees(path, process_noise, runs, slots);
    let k = (3 * runs) as f64;
    let (lo, hi) = (
        chi2_quantile(k, -1.959964) / runs as f64,
        chi2_quantile(k, 1.959964) / runs as f64,
    );
    let inside = a[burn_in..].iter().filter(|&&x| x >= lo && x <= hi).count();
    let share = inside as f64 / (slots - burn_in) as f64;
    let mean = a[burn_in..].iter().sum::<f64>() / (slots - burn_in) as f64;
    println!(
        "{name}: q = {process_noise} m/s², ANEES band [{lo:.3}, {hi:.3}], mean {mean:.3}, {:.0} % of slots inside",
        100.0 * share
    );
    assert!(
        mean >= lo && mean <= hi,
        "{name}: mean ANEES {mean} outside [{lo}, {hi}]: {a:?}"
    );
    assert!(
        share >= 0.8,
        "{name}: only {share} of the slots' ANEES inside [{lo}, {hi}]: {a:?}"
    );
}

#[test]
fn nees_of_a_straight_line_target_lies_in_its_95_percent_band() {
    // No acceleration at all: a small process noise is the matched model. (The default
    // 1 m/s² is conservative here: ANEES ≈ 2.5.)
    assert_consistent("straight", straight, 0.005);
}

#[test]
fn nees_of_a_turning_target_lies_in_its_95_percent_band() {
    // The arc's centripetal acceleration is v²/R = 0.083 m/s²; as white noise it takes
    // σ_a ≈ 0.2 m/s² to cover it (0.1 gives ANEES ≈ 5, 0.5 ≈ 2.5).
    assert_consistent("c_line arc", arc, 0.2);
}

/// Errors per slot of the tracker and of the LS on `slots` slots after a first slot with
/// all four reports, `per_slot` reports (rotating over the UAVs) afterwards.
fn sparse_errors(path: fn(f64) -> Vec3, per_slot: usize, slots: usize) -> (Vec<f64>, Vec<f64>) {
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut tracker = s.tracker(s.config.estimator.process_noise_mps2);
    let mut ls = s.ls();
    let (mut et, mut el) = (vec![], vec![]);
    for i in 0..=slots {
        let u = path(i as f64);
        let which: Vec<usize> = if i == 0 {
            vec![0, 1, 2, 3]
        } else {
            (0..per_slot).map(|j| (i + j) % 4).collect()
        };
        let r = s.reports(u, &which, &mut rng);
        tracker.step(s.active, &r);
        let l = ls.estimate(s.active, &r).position;
        if i > 0 {
            et.push((tracker.position() - u).norm());
            el.push((l - u).norm());
        }
    }
    (et, el)
}

#[test]
fn with_one_or_two_reports_per_slot_the_tracker_stays_bounded_where_the_ls_diverges() {
    const BOUND_M: f64 = 25.0;
    for (name, path) in [("straight", straight as fn(f64) -> Vec3), ("arc", arc)] {
        for per_slot in [1, 2] {
            let (t, l) = sparse_errors(path, per_slot, 50);
            let tmax = t.iter().copied().fold(0.0, f64::max);
            let lmax = l.iter().copied().fold(0.0, f64::max);
            println!(
                "{name}, {per_slot} report(s)/slot: tracker max {tmax:.1} m, LS max {lmax:.1} m"
            );
            assert!(tmax < BOUND_M, "{name}/{per_slot}: tracker {t:?}");
            assert!(lmax > BOUND_M, "{name}/{per_slot}: LS {l:?}");
        }
    }
}

#[test]
fn a_gross_outlier_is_gated_and_barely_moves_the_estimate() {
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut t = s.tracker(0.5);
    for i in 0..10 {
        t.step(
            s.active,
            &s.reports(straight(i as f64), &[0, 1, 2, 3], &mut rng),
        );
    }
    let u = straight(10.0);
    let clean = s.reports(u, &[0, 1, 2, 3], &mut rng);
    let mut with_outlier = clean.clone();
    with_outlier[2].range_m += 500.0;
    let mut others = clean.clone();
    others.remove(2);
    let (mut a, mut b, mut c) = (t.clone(), t.clone(), t.clone());
    assert_eq!(
        a.step(s.active, &clean),
        TrackStep::Updated { fused: 4, gated: 0 }
    );
    assert_eq!(
        b.step(s.active, &with_outlier),
        TrackStep::Updated { fused: 3, gated: 1 }
    );
    c.step(s.active, &others);
    assert_eq!(b.gated_total, t.gated_total + 1);
    assert!(!b.is_lost());
    // The estimate is the one the three good reports give, and near the clean one.
    let (vs_three, vs_clean) = (
        (b.position() - c.position()).norm(),
        (b.position() - a.position()).norm(),
    );
    println!(
        "outlier: {vs_three:.2e} m from the 3 good reports' estimate, {vs_clean:.2} m from all 4 clean ones'"
    );
    assert!(vs_three < 1e-9, "{vs_three}");
    assert!(vs_clean < 10.0, "{vs_clean}");
    assert!((b.position() - u).norm() < 10.0);
}

/// Slot 0 without a report only predicts; slot 1's four reports start the filter from the
/// least squares; slots 2–9 track the straight-line target.
fn started_and_tracked<F: RangeFilter>(t: &mut Track<F>, s: &Scene, rng: &mut ChaCha8Rng) {
    assert_eq!(t.step(s.active, &[]), TrackStep::Predicted);
    assert!(!t.is_initialised());
    assert_eq!(
        t.step(s.active, &s.reports(straight(1.0), &[0, 1, 2, 3], rng)),
        TrackStep::Initialised
    );
    for i in 2..10 {
        t.step(s.active, &s.reports(straight(i as f64), &[0, 1, 2, 3], rng));
    }
}

/// The straight-line target jumps by `jump` at slot `from`: every report is gated for
/// `n − 1` slots, the n-th declares the target lost and restarts the filter from the least
/// squares of its reports, within three standard deviations of the truth. Returns that
/// slot.
fn lost_and_restarted<F: RangeFilter>(
    t: &mut Track<F>,
    s: &Scene,
    rng: &mut ChaCha8Rng,
    jump: Vec3,
    from: usize,
    n: usize,
) -> usize {
    let jumped = |i: usize| straight(i as f64) + jump;
    let resets = t.resets;
    for i in from..from + n - 1 {
        let step = t.step(s.active, &s.reports(jumped(i), &[0, 1, 2, 3], rng));
        assert_eq!(step, TrackStep::Updated { fused: 0, gated: 4 });
    }
    let i = from + n - 1;
    assert_eq!(
        t.step(s.active, &s.reports(jumped(i), &[0, 1, 2, 3], rng)),
        TrackStep::Initialised
    );
    assert_eq!(t.resets, resets + 1);
    let err = (t.position() - jumped(i)).norm();
    let spread = t.position_covariance().trace().sqrt();
    assert!(
        err < 3.0 * spread,
        "re-initialised {err} m off, covariance trace {spread}²"
    );
    i
}

#[test]
fn a_lost_target_is_reinitialised_from_the_least_squares() {
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let params = TrackerParams::from_config(&s.config);
    let mut t = Tracker::new(params, s.start());
    started_and_tracked(&mut t, &s, &mut rng);
    // The target jumps 200 m: every report is gated for `reset_gated_slots` slots, then the
    // filter re-initialises from the least squares in the slot that declared it lost.
    let jump = Vec3::new(0.0, 0.0, 200.0);
    let jumped = |i: usize| straight(i as f64) + jump;
    let i = lost_and_restarted(&mut t, &s, &mut rng, jump, 10, params.reset_gated_slots);
    // Losing it by covariance: no report for long enough that the trace passes the limit.
    // While lost with fewer than 3 reports it predicts; 3 reports re-initialise it.
    let mut slot = i + 1;
    while !t.is_lost() {
        t.step(s.active, &[]);
        slot += 1;
        assert!(slot < 10_000, "the covariance never grew past the limit");
    }
    assert!(t.position_covariance().trace() > params.reset_trace_m2);
    let two = s.reports(jumped(slot), &[0, 1], &mut rng);
    assert_eq!(t.step(s.active, &two), TrackStep::Predicted);
    slot += 1;
    let three = s.reports(jumped(slot), &[0, 1, 2], &mut rng);
    assert_eq!(t.step(s.active, &three), TrackStep::Initialised);
    assert!(!t.is_lost());
    assert_eq!(t.resets, 2);
}

// ---------------------------------------------------------------------------------------
// Evidence: LS against the tracker on the same report streams of the default world.

struct Slot {
    active: Vec3,
    reports: Vec<RangeReport>,
    truth: Vec3,
    /// The world's floor of the slot (m²).
    floor: f64,
}

struct Stream {
    start: Vec3,
    slots: Vec<Slot>,
}

/// Plays `episodes` evaluation episodes of `c` with every UAV straight on, and each passive
/// UAV on its best port or (with `random_ports`) a uniformly random one.
fn record(c: &RunConfig, episodes: u64, random_ports: bool) -> Vec<Stream> {
    let params = WorldParams::new(c).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    (0..episodes)
        .map(|e| {
            let mut world = World::for_episode(params.clone(), &c.seeds, EpisodeId::eval(e));
            let start = world.passive_centroid();
            let mut slots = vec![];
            while !world.is_done() {
                let mut actions = armarl_sim_world::planner::straight_actions(&world);
                if random_ports {
                    let a = &world.params().actions;
                    for (k, action) in actions.iter_mut().enumerate().skip(1) {
                        let mut d = a.decode(k, *action).unwrap();
                        d.port = Some(rng.random_range(0..a.ports()));
                        *action = a.encode(d);
                    }
                }
                let out = world.step(&actions).unwrap();
                slots.push(Slot {
                    active: out.active_position,
                    reports: out
                        .delivered()
                        .map(|r| RangeReport {
                            position: r.position,
                            range_m: r.estimate_m,
                            sigma_m: r.sigma_m,
                        })
                        .collect(),
                    truth: out.truth,
                    floor: out.geometry.floor_mse_m2,
                });
            }
            Stream { start, slots }
        })
        .collect()
}

struct Stats {
    mse: f64,
    median: f64,
    p99: f64,
    max: f64,
}

fn errors(c: &RunConfig, method: EstimatorMethod, streams: &[Stream]) -> Stats {
    let mut c = c.clone();
    c.estimator.method = method;
    let mut e: Vec<f64> = vec![];
    for s in streams {
        let mut est = PositionEstimator::new(&c, s.start);
        for slot in &s.slots {
            let u = est.estimate(slot.active, &slot.reports);
            if method != EstimatorMethod::Ls {
                assert!(!matches!(u.method, Method::Solved { .. }));
            }
            e.push((u.position - slot.truth).norm());
        }
    }
    e.sort_by(f64::total_cmp);
    let q = |p: f64| e[((e.len() - 1) as f64 * p).round() as usize];
    Stats {
        mse: e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64,
        median: q(0.5),
        p99: q(0.99),
        max: e[e.len() - 1],
    }
}

/// Prints the table (`--nocapture`) and asserts the tracker's MSE is below the LS's on
/// both stream sets of the default config, and on those of an s_line target and of random
/// turns (p = 0.2).
#[test]
fn the_tracker_beats_the_least_squares_on_recorded_report_streams() {
    use armarl_protocol::config::Trajectory;
    let episodes = 200;
    println!(
        "{episodes} evaluation episodes × {} slots, UAVs straight on; errors in m",
        RunConfig::default_preset().motion.episode_slots
    );
    println!(
        "{:<20} {:<8} {:<8} {:>10} {:>8} {:>8} {:>8} {:>8}",
        "target", "ports", "method", "MSE (m²)", "median", "p99", "max", "<3 rep."
    );
    for (target, trajectory, p) in [
        ("default (c_line)", Trajectory::CLine, 0.0),
        ("s_line", Trajectory::SLine, 0.0),
        ("c_line, p = 0.2", Trajectory::CLine, 0.2),
    ] {
        let mut c = RunConfig::default_preset();
        c.target.trajectory = trajectory;
        c.target.uncertainty = p;
        for (ports, random) in [("best", false), ("random", true)] {
            let streams = record(&c, episodes, random);
            let slots: Vec<&Slot> = streams.iter().flat_map(|s| &s.slots).collect();
            let few =
                slots.iter().filter(|s| s.reports.len() < 3).count() as f64 / slots.len() as f64;
            let ls = errors(&c, EstimatorMethod::Ls, &streams);
            let tr = errors(&c, EstimatorMethod::Tracker, &streams);
            for (name, s) in [("ls", &ls), ("tracker", &tr)] {
                println!(
                    "{target:<20} {ports:<8} {name:<8} {:>10.2} {:>8.3} {:>8.2} {:>8.1} {:>7.1}%",
                    s.mse,
                    s.median,
                    s.p99,
                    s.max,
                    100.0 * few
                );
            }
            assert!(
                tr.mse < ls.mse,
                "{target}, {ports} ports: tracker MSE {} ≥ LS MSE {}",
                tr.mse,
                ls.mse
            );
        }
    }
}

#[test]
fn the_estimator_keys_are_read_and_bad_values_refused_naming_the_key() {
    let c = RunConfig::from_toml_str("[estimator]\nmethod = \"ls\"\ngate_sigma = 5.0\n").unwrap();
    assert_eq!(c.estimator.method, EstimatorMethod::Ls);
    assert_eq!(c.estimator.gate_sigma, 5.0);
    assert_eq!(
        RunConfig::default_preset().estimator.method,
        EstimatorMethod::Tracker
    );
    assert_eq!(
        RunConfig::paper_preset().estimator.method,
        EstimatorMethod::Ls
    );
    for (line, key, allowed) in [
        (
            "process_noise_mps2 = 0.0",
            "estimator.process_noise_mps2",
            "> 0",
        ),
        ("gate_sigma = 0.5", "estimator.gate_sigma", "[1, 1000]"),
        ("reset_trace_m2 = -1.0", "estimator.reset_trace_m2", "> 0"),
        (
            "reset_gated_slots = 0",
            "estimator.reset_gated_slots",
            "1 to 1000",
        ),
        ("method = \"ekf\"", "estimator.method", "tracker"),
    ] {
        let e = RunConfig::from_toml_str(&format!("[estimator]\n{line}\n"))
            .expect_err(line)
            .to_string();
        assert!(e.contains(key) && e.contains(allowed), "{line}: {e}");
    }
}

// ---------------------------------------------------------------------------------------
// The IMM tracker, on the same kinds of scenes and streams.

fn imm(s: &Scene) -> Imm {
    let mut c = s.config.clone();
    c.estimator.method = EstimatorMethod::Imm;
    Imm::from_config(&c, s.start())
}

#[test]
fn the_imm_gates_an_outlier_and_reinitialises_a_lost_target_as_the_tracker_does() {
    let s = scene();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut t = imm(&s);
    started_and_tracked(&mut t, &s, &mut rng);
    let mut with_outlier = s.reports(straight(10.0), &[0, 1, 2, 3], &mut rng);
    with_outlier[2].range_m += 500.0;
    assert_eq!(
        t.step(s.active, &with_outlier),
        TrackStep::Updated { fused: 3, gated: 1 }
    );
    assert!((t.position() - straight(10.0)).norm() < 10.0);
    let p = t.mode_probabilities();
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12 && p.iter().all(|&x| x >= 0.0));
    // A jump of 208 m that moves every report's range by 100 m or more (along z alone one
    // range would move by 8 m, inside the turn model's wider gate): every report gated for
    // `reset_gated_slots` slots, then the least squares starts it again.
    let n = s.config.estimator.reset_gated_slots;
    lost_and_restarted(&mut t, &s, &mut rng, Vec3::new(120.0, 120.0, 120.0), 11, n);
    assert_eq!(
        t.mode_probabilities(),
        [0.5, 0.5],
        "a reset starts at `start`"
    );
}

#[test]
fn the_imm_knows_a_straight_target_from_a_turning_one() {
    // 60 slots, all four reports: on the straight line the turn model loses weight; on a
    // 50 m circle at 15 m/s (17°/s) it holds more than twice as much, and the mixture's
    // turn rate has the circle's sign and size (the mixing with the constant-velocity
    // model, which turns at no rate, pulls it low by about a fifth).
    let s = scene();
    let circle = |t: f64| {
        let (r, w) = (50.0, 0.3);
        Vec3::from(T0) + r * Vec3::new((w * t).sin(), 1.0 - (w * t).cos(), 0.0)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut turn = [0.0; 2];
    let mut rate = 0.0;
    for (k, path) in [straight as fn(f64) -> Vec3, circle]
        .into_iter()
        .enumerate()
    {
        let mut t = imm(&s);
        for i in 0..60 {
            t.step(
                s.active,
                &s.reports(path(i as f64), &[0, 1, 2, 3], &mut rng),
            );
            if i >= 30 {
                turn[k] += t.mode_probabilities()[1] / 30.0;
                if k == 1 {
                    rate += t.turn_rate() / 30.0;
                }
            }
        }
    }
    println!(
        "turn model's mean probability: straight {:.3}, circle {:.3}; circle's rate {:.4} rad/s",
        turn[0], turn[1], rate
    );
    assert!(turn[0] < 0.25 && turn[1] > 2.0 * turn[0], "{turn:?}");
    assert!((rate - 0.3).abs() < 0.1, "{rate}");
}

/// The IMM against the tracker, and the world's floor under both, on the recorded streams
/// of straight flight: the default path, a tight circle at 15 m/s and the S line at 10 m/s.
#[test]
fn the_imm_follows_turns_the_tracker_loses_and_the_floor_is_below_both() {
    use armarl_protocol::config::Trajectory;
    for (name, trajectory, speed, better) in [
        ("default (c_line, 5 m/s)", Trajectory::CLine, 5.0, 1.05),
        (
            "uniform_circle, 15 m/s",
            Trajectory::UniformCircle,
            15.0,
            0.8,
        ),
        ("s_line, 10 m/s", Trajectory::SLine, 10.0, 0.8),
    ] {
        let mut c = RunConfig::default_preset();
        c.target.trajectory = trajectory;
        c.target.speed_mps = speed;
        let streams = record(&c, 100, false);
        let tr = errors(&c, EstimatorMethod::Tracker, &streams);
        let im = errors(&c, EstimatorMethod::Imm, &streams);
        let slots: Vec<&Slot> = streams.iter().flat_map(|s| &s.slots).collect();
        let floor = slots.iter().map(|s| s.floor).sum::<f64>() / slots.len() as f64;
        println!(
            "{name}: MSE tracker {:.1}, IMM {:.1}, floor {floor:.2} m²",
            tr.mse, im.mse
        );
        assert!(
            im.mse < better * tr.mse,
            "{name}: IMM {} vs tracker {}",
            im.mse,
            tr.mse
        );
        assert!(floor < im.mse && floor < tr.mse, "{name}: floor {floor}");
    }
}

// ---------------------------------------------------------------------------------------
// The loss rule against the slot's own fix (`estimator.fix_gate_sigma`).

/// `t` tracks the straight-line target for 40 slots, then the target jumps 200 m: with the
/// rule `on`, `t` is never lost while it tracks, and the slot of the jump itself restarts
/// it from that slot's fix; without it, `t` stays 200 m off.
fn jump_against_the_fix<F: RangeFilter>(name: &str, t: &mut Track<F>, s: &Scene, on: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    t.step(s.active, &[]);
    for i in 1..40 {
        t.step(
            s.active,
            &s.reports(straight(i as f64), &[0, 1, 2, 3], &mut rng),
        );
        assert_eq!(
            t.resets, 0,
            "{name}, rule on {on}: lost while tracking at slot {i}"
        );
    }
    let truth = straight(40.0) + Vec3::new(0.0, 0.0, 200.0);
    let step = t.step(s.active, &s.reports(truth, &[0, 1, 2, 3], &mut rng));
    let err = (t.position() - truth).norm();
    if on {
        assert_eq!(step, TrackStep::Initialised, "{name}");
        assert_eq!(t.resets, 1, "{name}");
        let spread = t.position_covariance().trace().sqrt();
        assert!(
            err < 3.0 * spread,
            "{name}: restarted {err} m off, spread {spread} m"
        );
    } else {
        // A report or two can pass the gate, and neither of the other rules finds the
        // filter lost.
        assert!(
            matches!(step, TrackStep::Updated { .. }),
            "{name}: {step:?}"
        );
        assert_eq!(t.resets, 0, "{name}");
        assert!(err > 100.0, "{name}: {err} m off without the rule");
    }
}

#[test]
fn a_filter_far_from_the_slots_own_fix_is_restarted_from_it_at_once() {
    let s = scene();
    for on in [false, true] {
        let mut c = s.config.clone();
        c.estimator.fix_gate_sigma = if on { 5.0 } else { 0.0 };
        let mut tracker = Tracker::new(TrackerParams::from_config(&c), s.start());
        jump_against_the_fix("tracker", &mut tracker, &s, on);
        c.estimator.method = EstimatorMethod::Imm;
        let mut imm = Imm::from_config(&c, s.start());
        jump_against_the_fix("imm", &mut imm, &s, on);
    }
}

#[test]
fn the_fix_rule_is_off_at_zero_or_between_one_and_a_thousand_deviations() {
    for (line, ok) in [
        ("fix_gate_sigma = 0.0", true),
        ("fix_gate_sigma = 5.0", true),
        ("fix_gate_sigma = 0.5", false),
        ("fix_gate_sigma = -1.0", false),
        ("fix_gate_sigma = nan", false),
        ("fix_gate_sigma = 1e9", false),
    ] {
        let r = RunConfig::from_toml_str(&format!("[estimator]\n{line}\n"));
        match (r, ok) {
            (Ok(_), true) => {}
            (Err(e), false) => {
                let e = e.to_string();
                assert!(
                    e.contains("estimator.fix_gate_sigma") && e.contains("0 (off) or [1, 1000]"),
                    "{line}: {e}"
                );
            }
            (r, _) => panic!("{line}: {r:?}"),
        }
    }
}
