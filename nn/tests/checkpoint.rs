//! Checkpoints round-trip networks and optimizer states, and refuse what does not fit.

use armarl_nn::checkpoint::{CHECKSUM_KEY, Checkpoint, CheckpointError, TensorSet};
use armarl_nn::linear::Linear;
use armarl_nn::{Adam, Module};
use rand::SeedableRng;

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("armarl-nn-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("ck.safetensors")
}

#[test]
fn round_trip_of_parameters_and_adam() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut net = Linear::<f32>::new("agent.fc1", 3, 2, &mut rng);
    let mut adam = Adam::new(&net, 1e-3);
    net.weight.grad = vec![0.1, -0.2, 0.3, 0.4, 0.5, -0.6];
    net.bias.grad = vec![1.0, -1.0];
    adam.step(&mut net);
    let path = temp("round-trip");
    let mut set = TensorSet::new();
    set.add_module(&net);
    set.add_adam(&net, &adam, "adam");
    set.add_metadata("kind", "test");
    set.save(&path).unwrap();

    let ck = Checkpoint::open(&path).unwrap();
    assert_eq!(ck.metadata("kind").as_deref(), Some("test"));
    let mut other = Linear::<f32>::new("agent.fc1", 3, 2, &mut rng);
    let mut other_adam = Adam::new(&other, 1e-3);
    ck.load_module(&mut other).unwrap();
    ck.load_adam(&other, &mut other_adam, "adam").unwrap();
    assert_eq!(other.flat_values(), net.flat_values());
    assert_eq!(other_adam, adam);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn mismatched_or_corrupt_checkpoints_are_refused_with_the_reason() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let net = Linear::<f32>::new("agent.fc1", 3, 2, &mut rng);
    let path = temp("mismatch");
    let mut set = TensorSet::new();
    set.add_module(&net);
    set.save(&path).unwrap();
    let ck = Checkpoint::open(&path).unwrap();

    let mut wider = Linear::<f32>::new("agent.fc1", 4, 2, &mut rng);
    let before = wider.flat_values();
    let err = ck.load_module(&mut wider).unwrap_err();
    assert!(matches!(err, CheckpointError::Mismatch { .. }));
    assert!(err.to_string().contains("agent.fc1.weight"), "{err}");
    assert_eq!(
        wider.flat_values(),
        before,
        "a refused load changes nothing"
    );

    let mut renamed = Linear::<f32>::new("agent.fc2", 3, 2, &mut rng);
    assert!(matches!(
        ck.load_module(&mut renamed),
        Err(CheckpointError::Missing { .. })
    ));

    std::fs::write(&path, b"not a checkpoint").unwrap();
    let err = Checkpoint::open(&path).err().expect("corrupt file refused");
    assert!(err.to_string().contains("not a safetensors file"), "{err}");
    assert!(err.to_string().contains(path.to_str().unwrap()));
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn plain_tensors_round_trip_and_are_checked_by_type_and_shape() {
    let path = temp("plain");
    let mut set = TensorSet::new();
    set.add_plain("ids", &[3], &[7u64, u64::MAX, 0]);
    set.add_plain("obs", &[2, 2], &[0.5f32, -1.0, f32::MIN_POSITIVE, 3.25]);
    set.add_plain("acts", &[2], &[11u32, u32::MAX]);
    set.save(&path).unwrap();
    let ck = Checkpoint::open(&path).unwrap();
    assert_eq!(
        ck.read_plain::<u64>("ids", &|s| s.len() == 1).unwrap(),
        (vec![3], vec![7, u64::MAX, 0])
    );
    assert_eq!(
        ck.read_plain::<f32>("obs", &|s| s == [2, 2]).unwrap().1,
        vec![0.5, -1.0, f32::MIN_POSITIVE, 3.25]
    );
    assert_eq!(
        ck.read_plain::<u32>("acts", &|_| true).unwrap().1,
        vec![11, u32::MAX]
    );
    // The wrong type or a shape the reader does not accept is refused, not reinterpreted.
    assert!(ck.read_plain::<u32>("ids", &|_| true).is_err());
    assert!(ck.read_plain::<f32>("obs", &|s| s == [4]).is_err());
}

#[test]
fn a_save_replaces_the_file_whole_and_leaves_no_temporary() {
    let path = temp("replace");
    let dir = path.parent().unwrap().to_path_buf();
    for value in [1.0f32, 2.0] {
        let mut set = TensorSet::new();
        set.add_plain("x", &[1], &[value]);
        set.save(&path).unwrap();
        let ck = Checkpoint::open(&path).unwrap();
        assert_eq!(ck.read_plain::<f32>("x", &|_| true).unwrap().1, vec![value]);
    }
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["ck.safetensors".to_string()]);
    armarl_nn::checkpoint::write_atomic(&dir.join("latest"), b"7\n").unwrap();
    assert_eq!(std::fs::read(dir.join("latest")).unwrap(), b"7\n");
}

/// The byte offset of tensor `name`'s data in a safetensors file.
fn data_offset(bytes: &[u8], name: &str) -> usize {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let start = header[name]["data_offsets"][0].as_u64().unwrap() as usize;
    8 + n + start
}

#[test]
fn a_checkpoint_with_one_flipped_bit_in_a_tensor_is_refused_naming_both_checksums() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let net = Linear::<f32>::new("agent.fc1", 3, 2, &mut rng);
    let path = temp("flipped");
    let mut set = TensorSet::new();
    set.add_module(&net);
    set.add_plain("memory.actions", &[4], &[1u32, 2, 3, 4]);
    set.add_metadata("kind", "gru");
    set.save(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let ck = Checkpoint::open(&path).unwrap();
    let stored = ck
        .metadata(CHECKSUM_KEY)
        .expect("the file carries its checksum");
    assert_eq!(stored.len(), 8, "{stored}");

    for (tensor, byte, bit) in [("agent.fc1.weight", 5, 0), ("memory.actions", 12, 7)] {
        let mut bytes = good.clone();
        let at = data_offset(&bytes, tensor) + byte;
        bytes[at] ^= 1 << bit;
        std::fs::write(&path, &bytes).unwrap();
        // Still a well-formed safetensors file: only the checksum can tell.
        assert!(safetensors::SafeTensors::deserialize(&bytes).is_ok());
        let err = Checkpoint::open(&path)
            .err()
            .expect("a flipped bit is refused");
        let CheckpointError::Checksum {
            stored: said,
            computed,
            ..
        } = &err
        else {
            panic!("not a checksum error: {err}");
        };
        assert_eq!(said, &stored);
        assert_ne!(computed, &stored);
        let text = err.to_string();
        assert!(
            text.contains(path.to_str().unwrap())
                && text.contains(&stored)
                && text.contains(computed.as_str()),
            "{text}"
        );
    }

    // A changed metadata value (here the kind, in the header) is refused the same way.
    std::fs::write(&path, &good).unwrap();
    assert!(Checkpoint::open(&path).is_ok(), "the intact file loads");
    let needle = br#""kind":"gru""#;
    let at = good
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("the header holds the kind")
        + needle.len()
        - 4;
    let mut bytes = good.clone();
    bytes[at..at + 3].copy_from_slice(b"mlp");
    std::fs::write(&path, &bytes).unwrap();
    let err = Checkpoint::open(&path)
        .err()
        .expect("a changed kind is refused");
    assert!(matches!(err, CheckpointError::Checksum { .. }), "{err}");

    // A save computes its own checksum, whatever the set was given under that key.
    let mut set = TensorSet::new();
    set.add_module(&net);
    set.add_metadata(CHECKSUM_KEY, "00000000");
    set.save(&path).unwrap();
    assert!(Checkpoint::open(&path).is_ok());
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_checkpoint_without_a_checksum_is_refused() {
    let path = temp("unchecked");
    let data = [1.0f32, 2.0];
    let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &bytes).unwrap();
    let file = safetensors::serialize([("x", view)], None).unwrap();
    std::fs::write(&path, file).unwrap();
    let err = Checkpoint::open(&path).err().expect("refused");
    assert!(matches!(err, CheckpointError::Unchecked { .. }), "{err}");
    assert!(
        err.to_string().contains(path.to_str().unwrap()) && err.to_string().contains(CHECKSUM_KEY),
        "{err}"
    );
    std::fs::remove_file(&path).unwrap();
}
