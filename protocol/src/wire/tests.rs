use super::*;
use crate::codes::Precision;

/// `type name size align field@offset …` of a header.
macro_rules! layout {
    ($t:ty; $($f:ident),+) => {{
        // SAFETY: `type_name` only returns the name given by `#[type_name]`.
        let name = unsafe { <$t as ZeroCopySend>::type_name() };
        let mut line = format!(
            "{name} {} {}",
            std::mem::size_of::<$t>(),
            std::mem::align_of::<$t>()
        );
        $(line += &format!(" {}@{}", stringify!($f), std::mem::offset_of!($t, $f));)+
        // The fields fill the struct: no implicit padding, so its bytes are all its own
        // (`transport::Plain`, which the relay relies on).
        let filled = 0 $(+ field_size(|v: &$t| &v.$f))+;
        assert_eq!(filled, std::mem::size_of::<$t>(), "{name} has implicit padding");
        line
    }};
}

fn field_size<T, F>(_: impl Fn(&T) -> &F) -> usize {
    std::mem::size_of::<F>()
}

/// Every header's layout as built.
fn layouts() -> Vec<String> {
    use agent_to_bs::{ActingTensors, Tensors};
    use agent_to_world::Action;
    use bs_to_agent::{Estimate, Gradients, UpdateRequest};
    use bs_to_launcher::Progress;
    use membership::{Control, Status};
    use swap::{SwapReply, SwapRequest};
    use world_to_agent::Observation;
    use world_to_bs::{Report, SlotReports};
    vec![
        layout!(Stamp; run_id, version, sender),
        layout!(Status; stamp, what, kind, actions, chi, obs_len, epoch, steps, epsilon,
            forward_s, backward_s, instance, precision),
        layout!(Control; stamp, command, reason, expected, got, episode, epoch, instance,
            _pad),
        layout!(Observation; stamp, episode, slot, last, advice),
        layout!(Action; stamp, episode, slot, _pad, action),
        layout!(SlotReports; stamp, episode, slot, what, delivered, missed, violations, done,
            active, truth, predicted_mse_m2, active_to_target_m, passive_to_target_m,
            passive_to_bs_m, shannon_bps_hz, cellular_bps_hz, floor_mse_m2),
        layout!(Report; agent, _pad, range_m, position, sigma_m),
        layout!(Estimate; stamp, episode, slot, _pad, position),
        layout!(UpdateRequest; stamp, update, batch, _pad),
        layout!(Gradients; stamp, update, batch, slots, chi, sync_targets, skipped, precision),
        layout!(Tensors; stamp, update, batch, slots, chi, precision),
        layout!(ActingTensors; stamp, episode, slots, chi, precision, _pad),
        layout!(Progress; stamp, what, agent, epoch, episodes, updates, mean_error, epsilon,
            skipped, reason, _pad, expected, got),
        layout!(SwapRequest; stamp, request, agent, kind, checkpoint_len, config_len),
        layout!(SwapReply; stamp, request, agent, outcome, epoch, reason, _pad, expected,
            got),
    ]
}

/// The layouts of protocol version 7. A header whose size, alignment, field order or
/// type name changes fails here: raise `PROTOCOL_VERSION` (so that old and new
/// processes refuse each other at the hello) and pin the new layouts with it.
const PINNED: (u32, &str) = (7, "\
armarl::Stamp 16 8 run_id@0 version@8 sender@12
armarl::Status 88 8 stamp@0 what@16 kind@20 actions@24 chi@32 obs_len@36 epoch@40 steps@48 epsilon@56 forward_s@64 backward_s@72 instance@80 precision@84
armarl::Control 64 8 stamp@0 command@16 reason@20 expected@24 got@32 episode@40 epoch@48 instance@56 _pad@60
armarl::Observation 40 8 stamp@0 episode@16 slot@24 last@28 advice@32
armarl::Action 40 8 stamp@0 episode@16 slot@24 _pad@28 action@32
armarl::SlotReports 152 8 stamp@0 episode@16 slot@24 what@28 delivered@32 missed@36 violations@40 done@44 active@48 truth@72 predicted_mse_m2@96 active_to_target_m@104 passive_to_target_m@112 passive_to_bs_m@120 shannon_bps_hz@128 cellular_bps_hz@136 floor_mse_m2@144
armarl::Report 48 8 agent@0 _pad@4 range_m@8 position@16 sigma_m@40
armarl::Estimate 56 8 stamp@0 episode@16 slot@24 _pad@28 position@32
armarl::UpdateRequest 32 8 stamp@0 update@16 batch@24 _pad@28
armarl::Gradients 48 8 stamp@0 update@16 batch@24 slots@28 chi@32 sync_targets@36 skipped@40 precision@44
armarl::Tensors 40 8 stamp@0 update@16 batch@24 slots@28 chi@32 precision@36
armarl::ActingTensors 40 8 stamp@0 episode@16 slots@24 chi@28 precision@32 _pad@36
armarl::Progress 96 8 stamp@0 what@16 agent@20 epoch@24 episodes@32 updates@40 mean_error@48 epsilon@56 skipped@64 reason@72 _pad@76 expected@80 got@88
armarl::SwapRequest 40 8 stamp@0 request@16 agent@24 kind@28 checkpoint_len@32 config_len@36
armarl::SwapReply 64 8 stamp@0 request@16 agent@24 outcome@28 epoch@32 reason@40 _pad@44 expected@48 got@56
");

#[test]
fn a_tensor_or_gradient_payload_splits_into_its_parts_in_the_order_the_sender_put_them() {
    use agent_to_bs::{TensorParts, tensors_len};
    use bs_to_agent::{gradients_len, split_gradients};
    let (b, t, h) = (2, 3, 4);
    let payload: Vec<u32> = (0..tensors_len(b, t, h) as u32).collect();
    let parts = TensorParts::split(&payload, b, t, h).unwrap();
    assert_eq!(parts.q_taken, &payload[..6]);
    assert_eq!(parts.chi, &payload[6..30]);
    assert_eq!(parts.q_target, &payload[30..36]);
    assert_eq!(parts.chi_target, &payload[36..]);
    assert_eq!(parts.parts().concat(), payload);
    assert_eq!(TensorParts::split(&payload[1..], b, t, h), None);
    assert_eq!(TensorParts::split(&payload, b, t, h + 1), None);

    let grads = &payload[..gradients_len(b, t, h)];
    let (dq, dchi) = split_gradients(grads, b, t, h).unwrap();
    assert_eq!((dq.len(), dchi.len()), (6, 24));
    assert_eq!([dq, dchi].concat(), grads);
    assert_eq!(split_gradients(&payload, b, t, h), None);
}

#[test]
fn the_headers_an_update_shape_builds_pass_the_checks_of_that_shape_and_only_of_it() {
    let c = crate::RunConfig::default_preset();
    let run = RunId(7);
    let want = validate::UpdateShape::new(&c, 3, 2);
    assert_eq!(
        (want.update, want.batch, want.slots, want.chi),
        (3, 2, c.motion.episode_slots, c.learning.hidden)
    );
    let tensors = vec![0.5f32; agent_to_bs::tensors_len(2, want.slots, want.chi)];
    let parts = want.split_tensors(&tensors).unwrap();
    assert_eq!(parts.parts().concat(), tensors);
    let mut bytes = Vec::new();
    want.precision.encode(&parts.parts(), &mut bytes);
    assert_eq!(bytes.len(), want.tensors_bytes());
    let header = want.tensors(Stamp::new(run, Sender::Agent(1)));
    let mut out = Vec::new();
    assert_eq!(
        validate::tensors("t", &header, &bytes, run, 1, want, &mut out),
        Ok(true)
    );
    assert_eq!(out, tensors);
    let next = validate::UpdateShape { update: 4, ..want };
    assert!(validate::tensors("t", &header, &bytes, run, 1, next, &mut out).is_err());
    // Tensors at another precision than the run's are refused by name.
    let bf16 = validate::UpdateShape {
        precision: Precision::Bf16,
        ..want
    };
    let e = validate::tensors("t", &header, &bytes, run, 1, bf16, &mut out).unwrap_err();
    assert!(e.to_string().contains("precision = f32 where bf16"), "{e}");

    let grads = vec![0.25f32; want.gradients_len()];
    let (dq, dchi) = want.split_gradients(&grads).unwrap();
    want.precision.encode(&[dq, dchi], &mut bytes);
    let header = want.gradients(Stamp::new(run, Sender::Bs));
    assert_eq!((header.sync_targets, header.skipped), (0, 0));
    assert!(validate::gradients("g", &header, &bytes, run, want, &mut out).is_ok());
    assert_eq!(out, grads);
    let wider = validate::UpdateShape {
        chi: want.chi + 1,
        ..want
    };
    assert!(validate::gradients("g", &header, &bytes, run, wider, &mut out).is_err());
    let (dq, dchi) = want.split_gradients(&grads).unwrap();
    assert_eq!(
        (dq.len(), dchi.len()),
        (2 * want.slots, 2 * want.slots * want.chi)
    );
    assert_eq!(want.split_gradients(&grads[1..]), None);
}

#[test]
fn the_header_layouts_are_pinned_to_the_protocol_version() {
    let built = layouts().join("\n") + "\n";
    assert_eq!(
        (PROTOCOL_VERSION, built.as_str()),
        PINNED,
        "a header layout or the version changed: raise PROTOCOL_VERSION and pin:\n{built}"
    );
}

#[test]
fn an_unknown_command_status_kind_or_sender_is_refused_by_name() {
    use crate::codes::{Command, Kind, StatusWhat};
    let run = RunId(7);
    let bs = Stamp::new(run, Sender::Bs);
    let control = |command| membership::Control {
        stamp: bs,
        command,
        ..Default::default()
    };
    assert_eq!(
        validate::control("ctl", &control(Command::Stop.code()), run),
        Ok(Command::Stop)
    );
    let e = validate::control("ctl", &control(99), run).unwrap_err();
    assert_eq!(
        e.to_string(),
        "ctl: command code 99 is not one of accept (1), refuse (2), run episode (3), \
         checkpoint (4), stop (5), activate (6)"
    );

    let agent = Stamp::new(run, Sender::Agent(2));
    let status = |what, kind| membership::Status {
        stamp: agent,
        what,
        kind,
        ..Default::default()
    };
    let check = |st| validate::status("st", &st, run, Sender::Agent(2));
    assert_eq!(check(status(3, 1)), Ok(StatusWhat::Join));
    let e = check(status(9, 1)).unwrap_err().to_string();
    assert!(
        e.starts_with("st: status code 9 is not one of hello (1)"),
        "{e}"
    );
    // The kind is left to the BS's admission, which refuses an unknown one by name.
    assert_eq!(check(status(1, 77)), Ok(StatusWhat::Hello));
    let e = WireError::code("st")(Kind::try_from(77).unwrap_err()).to_string();
    assert!(
        e.starts_with("st: kind code 77 is not one of world (0)"),
        "{e}"
    );
    // An unknown sender code is not taken for an agent.
    let stranger = Stamp {
        sender: 0xFFFF_0009,
        ..agent
    };
    let from_stranger = membership::Status {
        stamp: stranger,
        ..status(1, 1)
    };
    let e = check(from_stranger).unwrap_err().to_string();
    assert!(
        e.starts_with("st: sender code 4294901769 is not one of"),
        "{e}"
    );
    assert_eq!(Sender::try_from(5), Ok(Sender::Agent(5)));

    let reports = world_to_bs::SlotReports {
        stamp: Stamp::new(run, Sender::World),
        what: 7,
        ..Default::default()
    };
    let e = validate::reports("rep", &reports, &[], run, (0, 0), 5).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("rep: reports code 7 is not one of begin (1), slot (2)"),
        "{e}"
    );
}

#[test]
fn episode_codes_round_trip_both_kinds() {
    for id in [
        EpisodeId::train(0),
        EpisodeId::train(123_456),
        EpisodeId::eval(0),
        EpisodeId::eval(9),
    ] {
        assert_eq!(episode_from_code(episode_code(id)), id);
    }
    assert_ne!(
        episode_code(EpisodeId::train(3)),
        episode_code(EpisodeId::eval(3))
    );
}

#[test]
fn a_stamp_is_refused_naming_both_sides() {
    let run = RunId(7);
    let s = Stamp::new(run, Sender::Agent(2));
    assert!(s.check("x", run, Sender::Agent(2)).is_ok());
    let e = s.check("x", RunId(8), Sender::Agent(2)).unwrap_err();
    assert!(matches!(
        e,
        WireError::RunId {
            got: 7,
            expected: 8,
            ..
        }
    ));
    let e = s
        .with_version(PROTOCOL_VERSION + 1)
        .check("x", run, Sender::Agent(2))
        .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains(&format!("version {}", PROTOCOL_VERSION + 1)),
        "{msg}"
    );
    assert!(
        msg.contains(&format!("version {PROTOCOL_VERSION}")),
        "{msg}"
    );
    let e = s.check("x", run, Sender::Agent(3)).unwrap_err();
    assert!(e.to_string().contains("agent 2 where agent 3"), "{e}");
    // A hello's origin is checked without its version, which the BS answers itself.
    let newer = s.with_version(PROTOCOL_VERSION + 1);
    assert!(newer.check_origin("x", run, Sender::Agent(2)).is_ok());
    assert!(newer.check_origin("x", RunId(8), Sender::Agent(2)).is_err());
    assert!(newer.check_origin("x", run, Sender::World).is_err());
}

#[test]
fn payload_checks_name_length_and_the_bad_value() {
    assert!(check_payload("s", &[1.0f32, 2.0], 2).is_ok());
    let e = check_payload("s", &[1.0f32], 2).unwrap_err();
    assert!(matches!(
        e,
        WireError::PayloadLength {
            got: 1,
            expected: 2,
            ..
        }
    ));
    let e = check_payload("s", &[1.0f32, f32::NAN], 2).unwrap_err();
    assert!(matches!(e, WireError::NotFinite { index: 1, .. }));
}

#[test]
fn service_names_live_under_the_run_id() {
    let a = names::obs(RunId(1), 3).name;
    let b = names::obs(RunId(2), 3).name;
    assert_ne!(a, b);
    assert!(a.starts_with("armarl/"));
    assert_eq!(names::event(&a), format!("{a}/event"));
}

#[test]
fn an_episodes_acting_values_pass_the_checks_of_that_episode_and_only_of_it() {
    let mut c = crate::RunConfig::default_preset();
    c.wire.precision = Precision::Int8;
    let run = RunId(7);
    let want = validate::UpdateShape::episode(&c);
    assert_eq!(want.batch, 1);
    let values: Vec<f32> = (0..want.tensors_len()).map(|i| i as f32 / 64.0).collect();
    let parts = want.split_tensors(&values).unwrap();
    let mut bytes = Vec::new();
    want.precision.encode(&parts.parts(), &mut bytes);
    assert_eq!(bytes.len(), want.tensors_bytes());
    let header = want.acting(Stamp::new(run, Sender::Agent(2)), 41);
    let mut out = Vec::new();
    let check = |h: &agent_to_bs::ActingTensors, bytes: &[u8], who: (usize, u64), out: &mut _| {
        validate::acting_tensors("acting/2", h, bytes, run, who, want, out)
    };
    assert_eq!(check(&header, &bytes, (2, 41), &mut out), Ok(true));
    assert_eq!(out.len(), values.len());
    // Another episode's values, another agent's, a shorter payload: refused by name.
    let e = check(&header, &bytes, (2, 42), &mut out).unwrap_err();
    assert!(e.to_string().contains("episode"), "{e}");
    assert!(check(&header, &bytes, (1, 41), &mut out).is_err());
    let e = check(&header, &bytes[1..], (2, 41), &mut out).unwrap_err();
    assert!(e.to_string().contains("acting/2"), "{e}");
    let f32_header = agent_to_bs::ActingTensors {
        precision: Precision::F32.code(),
        ..header
    };
    let e = check(&f32_header, &bytes, (2, 41), &mut out).unwrap_err();
    assert!(e.to_string().contains("precision = f32 where int8"), "{e}");
}
