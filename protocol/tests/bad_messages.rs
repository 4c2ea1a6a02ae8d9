//! Bad messages sent over a real iceoryx2 service and checked the way the roles check
//! them (`wire::validate`): each is refused with its reason — the wrong protocol version,
//! another run's id, a wrong length, a NaN — and a good one passes.

use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Local, Shutdown, Wire};
use armarl_protocol::wire::agent_to_bs::{Tensors, tensors_len};
use armarl_protocol::wire::bs_to_agent::Gradients;
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::{Sender, Stamp, WireError, names};

const SHAPE: UpdateShape = UpdateShape {
    update: 7,
    batch: 2,
    slots: 3,
    chi: 4,
};

#[test]
fn tensors_with_a_wrong_version_run_id_length_or_a_nan_are_refused_with_their_reason() {
    let run = RunId::fresh();
    let wire = Wire::<Local>::open(run, Shutdown::new()).unwrap();
    let endpoint = names::tensors(run, 1);
    let n = tensors_len(SHAPE.batch, SHAPE.slots, SHAPE.chi);
    let outbox = wire
        .outbox::<f32, Tensors>(&endpoint, n + 1, "agent-1", "bs")
        .unwrap();
    let inbox = wire.inbox::<f32, Tensors>(&endpoint).unwrap();
    let good = Tensors {
        stamp: Stamp::new(run, Sender::Agent(1)),
        update: SHAPE.update,
        batch: SHAPE.batch as u32,
        slots: SHAPE.slots as u32,
        chi: SHAPE.chi as u32,
        _pad: 0,
    };
    let values = vec![0.5f32; n];
    let mut nan = values.clone();
    nan[5] = f32::NAN;
    let cases: Vec<(&str, Tensors, Vec<f32>)> = vec![
        (
            "version",
            Tensors {
                stamp: good.stamp.with_version(PROTOCOL_VERSION + 1),
                ..good
            },
            values.clone(),
        ),
        (
            "run id",
            Tensors {
                stamp: Stamp::new(RunId(run.0 ^ 1), Sender::Agent(1)),
                ..good
            },
            values.clone(),
        ),
        ("length", good, values[..n - 1].to_vec()),
        ("update", Tensors { update: 6, ..good }, values.clone()),
        ("nan", good, nan),
        ("good", good, values.clone()),
    ];
    let mut verdicts = Vec::new();
    for (_, header, payload) in &cases {
        outbox.send(*header, &[payload]).unwrap();
        let s = inbox.try_recv().unwrap().expect("the message arrived");
        verdicts.push(validate::tensors(
            inbox.name(),
            s.user_header(),
            s.payload(),
            run,
            1,
            SHAPE,
        ));
    }
    assert_eq!(verdicts.len(), cases.len());
    let err = |i: usize| verdicts[i].clone().unwrap_err();
    assert!(
        matches!(err(0), WireError::Version { got, expected, .. } if got == PROTOCOL_VERSION + 1 && expected == PROTOCOL_VERSION)
    );
    assert!(
        err(0).to_string().contains("protocol version"),
        "{}",
        err(0)
    );
    assert!(matches!(err(1), WireError::RunId { .. }));
    assert!(
        err(1).to_string().contains("is not this run's"),
        "{}",
        err(1)
    );
    assert!(matches!(
        err(2),
        WireError::PayloadLength { got, expected, .. } if got == n - 1 && expected == n
    ));
    assert!(
        err(3)
            .to_string()
            .contains("update = 6 where 7 was expected")
    );
    // A NaN in the tensors is not a protocol error: the update is skipped everywhere.
    assert_eq!(verdicts[4], Ok(false));
    assert_eq!(verdicts[5], Ok(true));
}

#[test]
fn a_nan_in_an_observation_or_in_gradients_is_refused_naming_where() {
    let run = RunId::fresh();
    let o = Observation {
        stamp: Stamp::new(run, Sender::World),
        episode: 3,
        slot: 0,
        last: 0,
        advice: armarl_protocol::wire::world_to_agent::NO_ADVICE,
    };
    let mut obs = vec![0.1f32; 6];
    assert!(validate::observation("obs", &o, &obs, run, 6).is_ok());
    obs[2] = f32::INFINITY;
    let e = validate::observation("obs", &o, &obs, run, 6).unwrap_err();
    assert!(matches!(e, WireError::NotFinite { index: 2, .. }), "{e}");
    let e = validate::observation("obs", &Observation { last: 2, ..o }, &obs[..6], run, 6);
    assert!(e.unwrap_err().to_string().contains("last = 2"));

    let g = Gradients {
        stamp: Stamp::new(run, Sender::Bs),
        update: SHAPE.update,
        batch: SHAPE.batch as u32,
        slots: SHAPE.slots as u32,
        chi: SHAPE.chi as u32,
        ..Gradients::default()
    };
    let n = SHAPE.batch * SHAPE.slots * (1 + SHAPE.chi);
    let mut grads = vec![0.0f32; n];
    assert!(validate::gradients("grads", &g, &grads, run, SHAPE).is_ok());
    grads[n - 1] = f32::NAN;
    let e = validate::gradients("grads", &g, &grads, run, SHAPE).unwrap_err();
    assert!(e.to_string().contains(&format!("value {}", n - 1)), "{e}");
    // A skipped update carries no gradients, and says so.
    let skipped = Gradients { skipped: 1, ..g };
    assert!(validate::gradients("grads", &skipped, &[], run, SHAPE).is_ok());
    assert!(validate::gradients("grads", &skipped, &grads, run, SHAPE).is_err());
    assert!(
        validate::gradients("grads", &Gradients { skipped: 2, ..g }, &[], run, SHAPE)
            .unwrap_err()
            .to_string()
            .contains("skipped = 2")
    );
}
