//! Every message validator against arbitrary headers and payloads: none panics; a message
//! built to fit is accepted; a message whose stamp is off in any field is refused.

use armarl_protocol::codes::Precision;
use armarl_protocol::ids::RunId;
use armarl_protocol::wire::agent_to_bs::{ActingTensors, Tensors, tensors_len};
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest, gradients_len};
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::membership::{Control, Status};
use armarl_protocol::wire::swap::SwapRequest;
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::world_to_bs::{Report, SlotReports};
use armarl_protocol::wire::{Sender, Stamp, episode_from_code};
use proptest::prelude::*;

const RUN: RunId = RunId(0x0123_4567_89ab_cdef);

fn stamp() -> impl Strategy<Value = Stamp> {
    prop_oneof![
        // Mostly this run's, from any sender, at any version.
        (any::<u32>(), any::<u32>()).prop_map(|(version, sender)| Stamp {
            run_id: RUN.0,
            version,
            sender,
        }),
        (any::<u64>(), any::<u32>(), any::<u32>()).prop_map(|(run_id, version, sender)| Stamp {
            run_id,
            version,
            sender,
        }),
    ]
}

/// Any f32 or f64 bit pattern: NaNs, infinities, subnormals included.
fn f32s(max: usize) -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(any::<u32>().prop_map(f32::from_bits), 0..max)
}

fn f64s(max: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(
        prop_oneof![
            any::<u64>().prop_map(f64::from_bits),
            (0u8..6).prop_map(f64::from)
        ],
        0..max,
    )
}

fn shape() -> impl Strategy<Value = UpdateShape> {
    (any::<u64>(), 0usize..5, 0usize..5, 0usize..5, 0usize..3).prop_map(
        |(update, batch, slots, chi, p)| UpdateShape {
            update,
            batch,
            slots,
            chi,
            precision: Precision::ALL[p],
        },
    )
}

fn f64x3() -> impl Strategy<Value = [f64; 3]> {
    [
        any::<u64>().prop_map(f64::from_bits),
        any::<u64>().prop_map(f64::from_bits),
        any::<u64>().prop_map(f64::from_bits),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn no_header_or_payload_makes_a_validator_panic(
        s in stamp(),
        a in any::<u64>(), b in any::<u32>(), c in any::<u32>(), d in any::<u32>(),
        e in any::<u32>(), w in any::<u64>(), pos in f64x3(), truth in f64x3(),
        p32 in f32s(48), p64 in f64s(24), codes in prop::collection::vec(any::<u64>(), 0..8),
        want in shape(), agents in 0usize..8, expect in (any::<u64>(), any::<u32>()),
    ) {
        let _ = validate::control("s", &Control { stamp: s, command: b, reason: c, expected: a, got: w, episode: a, epoch: w, instance: d, _pad: 0 }, RUN);
        let _ = validate::status("s", &Status { stamp: s, what: b, kind: c, actions: a, chi: d, obs_len: e, ..Status::default() }, RUN, Sender::Agent(e % 8));
        let _ = validate::progress("s", &Progress { stamp: s, what: b, agent: c, reason: d, ..Progress::default() }, RUN);
        let _ = validate::observation("s", &Observation { stamp: s, episode: a, slot: b, last: c, advice: w }, &p32, RUN, d as usize % 64);
        let _ = validate::action("s", &Action { stamp: s, episode: a, slot: b, _pad: 0, action: w }, RUN, agents, expect, w ^ a);
        let reports: Vec<Report> = p64
            .chunks_exact(6)
            .map(|v| Report { agent: (v[0].to_bits() % 16) as u32, _pad: 0, range_m: v[1], position: [v[2], v[3], v[4]], sigma_m: v[5] })
            .collect();
        let _ = validate::reports("s", &SlotReports {
            stamp: s, episode: a, slot: b, what: c % 4, delivered: d % 16, missed: e, violations: e, done: c % 3, active: pos, truth,
            predicted_mse_m2: pos[0], active_to_target_m: pos[1], passive_to_target_m: pos[2], passive_to_bs_m: truth[0], shannon_bps_hz: truth[1], cellular_bps_hz: truth[2], floor_mse_m2: pos[1],
        }, &reports, RUN, expect, agents);
        let _ = validate::estimate("s", &Estimate { stamp: s, episode: a, slot: b, _pad: 0, position: pos }, RUN, expect);
        let _ = validate::update_request("s", &UpdateRequest { stamp: s, update: a, batch: b % 16, _pad: 0 }, &codes, RUN, d as usize % 16);
        let bytes: Vec<u8> = p32.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut out = Vec::new();
        let _ = validate::tensors("s", &Tensors { stamp: s, update: a, batch: b % 8, slots: c % 8, chi: d % 8, precision: e % 4 }, &bytes, RUN, agents, want, &mut out);
        let _ = validate::acting_tensors("s", &ActingTensors { stamp: s, episode: a, slots: c % 8, chi: d % 8, precision: e % 4, _pad: b % 2 }, &bytes, RUN, (agents, w), want, &mut out);
        let _ = validate::gradients("s", &Gradients { stamp: s, update: a, batch: b % 8, slots: c % 8, chi: d % 8, sync_targets: e % 3, skipped: e % 3, precision: d % 4 }, &bytes, RUN, want, &mut out);
        let _ = validate::swap_request("s", &SwapRequest { stamp: s, request: a, agent: b, kind: c, checkpoint_len: d % 256, config_len: e % 256 }, &bytes, RUN);
        let _ = validate::swap_request("s", &SwapRequest { stamp: s, request: a, agent: b, kind: c, checkpoint_len: d, config_len: e }, &bytes, RUN);
        let _ = episode_from_code(a);
    }

    #[test]
    fn a_swap_request_splits_its_paths_and_refuses_a_wrong_length(
        ck in "[a-z/._-]{0,40}", cfg in "[a-z/._-]{0,40}", off in 1u32..4,
    ) {
        let h = SwapRequest {
            stamp: Stamp::new(RUN, Sender::Tool),
            checkpoint_len: ck.len() as u32,
            config_len: cfg.len() as u32,
            ..SwapRequest::default()
        };
        let payload = [ck.as_bytes(), cfg.as_bytes()].concat();
        let (a, b) = validate::swap_request("s", &h, &payload, RUN).unwrap();
        prop_assert_eq!(a.unwrap_or(""), ck.as_str());
        prop_assert_eq!(b.unwrap_or(""), cfg.as_str());
        let long = SwapRequest { config_len: h.config_len + off, ..h };
        prop_assert!(validate::swap_request("s", &long, &payload, RUN).is_err());
        let from_bs = SwapRequest { stamp: Stamp::new(RUN, Sender::Bs), ..h };
        prop_assert!(validate::swap_request("s", &from_bs, &payload, RUN).is_err());
    }

    #[test]
    fn fitting_messages_pass_and_a_wrong_stamp_is_refused(
        want in shape(), agent in 0usize..5, bad in stamp(), fill in -1e3f32..1e3,
    ) {
        let n = tensors_len(want.batch, want.slots, want.chi);
        let t = want.tensors(Stamp::new(RUN, Sender::Agent(agent as u32)));
        let values = vec![fill; n];
        let mut payload = Vec::new();
        want.precision.encode(&want.split_tensors(&values).unwrap().parts(), &mut payload);
        let mut out = Vec::new();
        prop_assert_eq!(validate::tensors("t", &t, &payload, RUN, agent, want, &mut out), Ok(true));
        prop_assert_eq!(out.len(), n);
        let off = Tensors { stamp: bad, ..t };
        prop_assert_eq!(
            validate::tensors("t", &off, &payload, RUN, agent, want, &mut out).is_ok(),
            bad == t.stamp
        );
        let g = want.gradients(Stamp::new(RUN, Sender::Bs));
        let values = vec![fill; gradients_len(want.batch, want.slots, want.chi)];
        let (dq, dchi) = want.split_gradients(&values).unwrap();
        let mut grads = Vec::new();
        want.precision.encode(&[dq, dchi], &mut grads);
        prop_assert!(validate::gradients("g", &g, &grads, RUN, want, &mut out).is_ok());
        prop_assert_eq!(
            validate::gradients("g", &Gradients { stamp: bad, ..g }, &grads, RUN, want, &mut out).is_ok(),
            bad == g.stamp
        );
    }

    #[test]
    fn reports_pass_only_with_the_episode_slot_and_agents_expected(
        episode in any::<u64>(), slot in 0u32..50, agents in 1usize..6, delivered in 0usize..6,
        off_slot in 1u32..5,
    ) {
        let delivered = delivered.min(agents);
        let r = SlotReports {
            stamp: Stamp::new(RUN, Sender::World),
            episode,
            slot,
            what: armarl_protocol::codes::ReportsWhat::Slot.code(),
            delivered: delivered as u32,
            ..SlotReports::default()
        };
        let payload: Vec<Report> = (0..delivered)
            .map(|k| Report {
                agent: k as u32,
                _pad: 0,
                range_m: 10.0,
                position: [1.0, 2.0, 3.0],
                sigma_m: 1.5,
            })
            .collect();
        prop_assert!(validate::reports("r", &r, &payload, RUN, (episode, slot), agents).is_ok());
        prop_assert!(validate::reports("r", &r, &payload, RUN, (episode, slot + off_slot), agents).is_err());
        prop_assert!(validate::reports("r", &r, &payload, RUN, (episode ^ 1, slot), agents).is_err());
        if delivered > 0 {
            let spoilt = |f: &dyn Fn(&mut Report)| {
                let mut bad = payload.clone();
                f(&mut bad[0]);
                validate::reports("r", &r, &bad, RUN, (episode, slot), agents)
            };
            prop_assert!(spoilt(&|v| v.agent = agents as u32).is_err());
            prop_assert!(spoilt(&|v| v.sigma_m = 0.0).is_err());
            prop_assert!(spoilt(&|v| v.sigma_m = f64::NAN).is_err());
            prop_assert!(spoilt(&|v| v.range_m = f64::INFINITY).is_err());
            prop_assert!(spoilt(&|v| v.position[2] = f64::NAN).is_err());
            prop_assert!(validate::reports("r", &r, &payload[..payload.len() - 1], RUN, (episode, slot), agents).is_err());
        }
        let bad_geometry = SlotReports { predicted_mse_m2: -0.5, ..r };
        prop_assert!(validate::reports("r", &bad_geometry, &payload, RUN, (episode, slot), agents).is_err());
        let bad_distance = SlotReports { passive_to_bs_m: f64::INFINITY, ..r };
        prop_assert!(validate::reports("r", &bad_distance, &payload, RUN, (episode, slot), agents).is_err());
        let bad_rate = SlotReports { shannon_bps_hz: -1.0, ..r };
        prop_assert!(validate::reports("r", &bad_rate, &payload, RUN, (episode, slot), agents).is_err());
        let bad_rate = SlotReports { cellular_bps_hz: f64::NAN, ..r };
        prop_assert!(validate::reports("r", &bad_rate, &payload, RUN, (episode, slot), agents).is_err());
        for floor in [-1.0, f64::NAN, f64::INFINITY] {
            let bad_floor = SlotReports { floor_mse_m2: floor, ..r };
            prop_assert!(validate::reports("r", &bad_floor, &payload, RUN, (episode, slot), agents).is_err());
        }
    }
}
