//! The streams file (`armarl_bs_coordinator::streams`): what an estimator outside armarl
//! reads must be what the BS read — the world's slots, their delivered reports only, the
//! truth apart — and armarl's estimates beside it must be the BS's own.

use armarl_bs_coordinator::episode::{EpisodeScore, Reference, ReferencePlayers, final_ids};
use armarl_bs_coordinator::streams::{self, Episode, StreamsError};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{EstimatorMethod, START_STD_M};
use armarl_sim_world::{SlotOutcome, Vec3, World, WorldParams};

/// An episode's start, slots and estimates.
type Recorded = (Vec3, Vec<SlotOutcome>, Vec<Vec3>);

/// Three final episodes of straight flight on the default config: their slots, the start
/// and the tracker's estimates.
fn recorded() -> (RunConfig, Vec<Recorded>) {
    let mut c = RunConfig::default_preset();
    c.estimator.method = EstimatorMethod::Tracker;
    let params = WorldParams::new(&c).unwrap();
    let mut players = ReferencePlayers::new(&c, &params, Reference::Straight);
    let episodes = final_ids(&c)
        .take(3)
        .map(|id| {
            let mut world = World::for_episode(params.clone(), &c.seeds, id);
            let start = world.passive_centroid();
            let mut score = EpisodeScore::new(&c, start);
            let (mut slots, mut estimates) = (Vec::new(), Vec::new());
            while !world.is_done() {
                let out = world.step(&players.act_all(&world, start)).unwrap();
                estimates.push(score.outcome(&out));
                slots.push(out);
            }
            (start, slots, estimates)
        })
        .collect();
    (c, episodes)
}

fn written(c: &RunConfig, episodes: &[Recorded]) -> String {
    let names = vec!["tracker".to_string()];
    let mut w = streams::Writer::new(Vec::new(), c.uav_count() - 1, &names).unwrap();
    for (i, (start, slots, estimates)) in episodes.iter().enumerate() {
        let e = Episode {
            trajectory: "c_line",
            speed_mps: c.target.speed_mps,
            policy: "straight",
            seed: c.seeds.seed,
            episodes: "final",
            episode: i as u64,
            slot_s: c.motion.slot_s,
            prior: *start,
            prior_position_std_m: START_STD_M,
            prior_velocity_std_mps: c.target.speed_mps,
            slots,
        };
        w.episode(&e, std::slice::from_ref(estimates)).unwrap();
    }
    String::from_utf8(w.finish().unwrap()).unwrap()
}

#[test]
fn the_streams_file_reads_back_as_the_worlds_slots_with_the_truth_apart() {
    let (c, episodes) = recorded();
    let text = written(&c, &episodes);
    let rows = streams::read(&text).unwrap();
    let slots: usize = episodes.iter().map(|e| e.1.len()).sum();
    assert_eq!(rows.len(), slots);
    let header = text.lines().next().unwrap();
    let truth: Vec<&str> = header
        .split(',')
        .filter(|h| h.starts_with(streams::TRUTH))
        .collect();
    assert_eq!(
        truth,
        ["truth_x", "truth_y", "truth_z", "truth_floor_mse_m2"]
    );
    let mut rows = rows.iter();
    let mut missed = 0usize;
    for (i, (start, slots, estimates)) in episodes.iter().enumerate() {
        for (t, out) in slots.iter().enumerate() {
            let r = rows.next().unwrap();
            assert_eq!((r.episode, r.slot), (i as u64, t));
            assert_eq!(r.time_s, t as f64 * c.motion.slot_s);
            assert_eq!(r.prior, *start);
            assert_eq!(r.prior_position_std_m, START_STD_M);
            assert_eq!(r.active, out.active_position);
            assert_eq!(r.truth, out.truth);
            assert_eq!(r.truth_floor_mse_m2, out.geometry.floor_mse_m2);
            assert_eq!(r.estimates, vec![("tracker".to_string(), estimates[t])]);
            assert_eq!(r.uavs.len(), out.reports.len());
            for (u, report) in r.uavs.iter().zip(&out.reports) {
                assert_eq!(u.position, report.position);
                // Only what reached the BS: a missed report's range is not in the file.
                let expected = report
                    .delivered
                    .then_some((report.estimate_m, report.sigma_m));
                assert_eq!(u.report, expected);
                missed += usize::from(!report.delivered);
            }
        }
    }
    assert!(rows.next().is_none());
    // The tracker read from the file's reports alone gives the estimates the file holds.
    let (start, slots, estimates) = &episodes[0];
    let mut again = EpisodeScore::new(&c, *start);
    for (out, e) in slots.iter().zip(estimates) {
        assert_eq!(again.outcome(out), *e);
    }
    assert!(missed > 0, "the episodes hold a missed report");
}

#[test]
fn a_damaged_streams_file_or_a_bad_estimator_name_is_refused_naming_it() {
    let (c, episodes) = recorded();
    let text = written(&c, &episodes[..1]);
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[1].split(',').map(String::from).collect();
    let at = text
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|h| h == "uav2_delivered")
        .unwrap();
    cells[at] = "yes".into();
    lines[1] = cells.join(",");
    let err = streams::read(&lines.join("\n")).unwrap_err().to_string();
    assert!(
        err.contains("line 2") && err.contains("uav2_delivered") && err.contains("yes"),
        "{err}"
    );
    let short = format!("{}\n1,2,3\n", text.lines().next().unwrap());
    assert!(
        streams::read(&short)
            .unwrap_err()
            .to_string()
            .contains("line 2")
    );
    assert!(matches!(
        streams::read("a,b\n"),
        Err(StreamsError::Line { line: 1, .. })
    ));
    let bad = vec!["imm,fast".to_string()];
    let err = streams::Writer::new(Vec::new(), 4, &bad).err().unwrap();
    assert!(err.to_string().contains("imm,fast"), "{err}");
}
