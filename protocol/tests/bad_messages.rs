//! Bad messages sent over a real iceoryx2 service and checked the way the roles check
//! them (`wire::validate`): each is refused with its reason — the wrong protocol version,
//! another run's id, a wrong length, another precision, a corrupted int8 encoding, a NaN —
//! and a good one passes.

use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::codes::Precision;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Local, Shutdown, Wire};
use armarl_protocol::wire::agent_to_bs::Tensors;
use armarl_protocol::wire::bs_to_agent::Gradients;
use armarl_protocol::wire::precision::PrecisionError;
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::{Sender, Stamp, WireError, names};

const SHAPE: UpdateShape = UpdateShape {
    update: 7,
    batch: 2,
    slots: 3,
    chi: 4,
    precision: Precision::F32,
};

/// `values` encoded at `shape`'s precision, as the agent sends them.
fn encoded(shape: UpdateShape, values: &[f32]) -> Vec<u8> {
    let mut bytes = Vec::new();
    shape
        .precision
        .encode(&shape.split_tensors(values).unwrap().parts(), &mut bytes);
    bytes
}

#[test]
fn tensors_with_a_wrong_version_run_id_length_or_a_nan_are_refused_with_their_reason() {
    let run = RunId::fresh();
    let wire = Wire::<Local>::open(run, Shutdown::new()).unwrap();
    let endpoint = names::tensors(run, 1);
    let n = SHAPE.tensors_len();
    let outbox = wire
        .outbox::<u8, Tensors>(&endpoint, SHAPE.tensors_bytes() + 4, "agent-1", "bs")
        .unwrap();
    let inbox = wire.inbox::<u8, Tensors>(&endpoint).unwrap();
    let good = SHAPE.tensors(Stamp::new(run, Sender::Agent(1)));
    let values = encoded(SHAPE, &vec![0.5f32; n]);
    let mut nan = vec![0.5f32; n];
    nan[5] = f32::NAN;
    let nan = encoded(SHAPE, &nan);
    let int8 = UpdateShape {
        precision: Precision::Int8,
        ..SHAPE
    };
    let mut minus128 = encoded(int8, &vec![0.5f32; n]);
    minus128[4] = 0x80;
    let cases: Vec<(&str, Tensors, Vec<u8>)> = vec![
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
        ("length", good, values[..4 * n - 4].to_vec()),
        ("update", Tensors { update: 6, ..good }, values.clone()),
        ("nan", good, nan),
        ("good", good, values.clone()),
        (
            "precision",
            Tensors {
                precision: Precision::Bf16.code(),
                ..good
            },
            values.clone(),
        ),
        (
            "int8 value",
            Tensors {
                precision: Precision::Int8.code(),
                ..good
            },
            minus128,
        ),
    ];
    let mut verdicts = Vec::new();
    for (what, header, payload) in &cases {
        outbox.send(*header, &[payload]).unwrap();
        let s = inbox.try_recv().unwrap().expect("the message arrived");
        let want = if *what == "int8 value" { int8 } else { SHAPE };
        verdicts.push(validate::tensors(
            inbox.name(),
            s.user_header(),
            s.payload(),
            run,
            1,
            want,
            &mut Vec::new(),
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
        WireError::Encoding { source: PrecisionError::Length { got, expected, .. }, .. }
            if got == 4 * n - 4 && expected == 4 * n
    ));
    assert!(
        err(3)
            .to_string()
            .contains("update = 6 where 7 was expected")
    );
    // A NaN in the tensors is not a protocol error: the update is skipped everywhere.
    assert_eq!(verdicts[4], Ok(false));
    assert_eq!(verdicts[5], Ok(true));
    assert!(
        err(6)
            .to_string()
            .contains("precision = bf16 where f32 was expected"),
        "{}",
        err(6)
    );
    assert!(
        matches!(
            err(7),
            WireError::Encoding {
                source: PrecisionError::Int8Value { at: 4 },
                ..
            }
        ),
        "{}",
        err(7)
    );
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

    let g = SHAPE.gradients(Stamp::new(run, Sender::Bs));
    let n = SHAPE.gradients_len();
    let mut values = vec![0.0f32; n];
    let encode = |v: &[f32]| {
        let (dq, dchi) = SHAPE.split_gradients(v).unwrap();
        let mut bytes = Vec::new();
        SHAPE.precision.encode(&[dq, dchi], &mut bytes);
        bytes
    };
    let out = &mut Vec::new();
    assert!(validate::gradients("grads", &g, &encode(&values), run, SHAPE, out).is_ok());
    values[n - 1] = f32::NAN;
    let grads = encode(&values);
    let e = validate::gradients("grads", &g, &grads, run, SHAPE, out).unwrap_err();
    assert!(e.to_string().contains(&format!("value {}", n - 1)), "{e}");
    // A skipped update carries no gradients, and says so.
    let skipped = Gradients { skipped: 1, ..g };
    assert!(validate::gradients("grads", &skipped, &[], run, SHAPE, out).is_ok());
    assert!(validate::gradients("grads", &skipped, &grads, run, SHAPE, out).is_err());
    assert!(
        validate::gradients(
            "grads",
            &Gradients { skipped: 2, ..g },
            &[],
            run,
            SHAPE,
            out
        )
        .unwrap_err()
        .to_string()
        .contains("skipped = 2")
    );
}
