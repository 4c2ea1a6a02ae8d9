//! Nothing lost, nothing silently wrong: a damaged checkpoint is refused and the run goes
//! on from the epoch before, a run none of whose kept epochs is intact fails saying what
//! to do and deletes nothing, and `--out` over a run refuses to replace it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

use armarl_tests::{TempDir, armarl};

use crate::train::{leftovers, ok, read, train};

/// Flips one bit in the middle of the data section of a safetensors file (a tensor's
/// value: the file stays well-formed).
pub(crate) fn flip_a_tensor_bit(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let data = 8 + n;
    assert!(bytes.len() > data, "{} has no tensor data", path.display());
    let at = data + (bytes.len() - data) / 2;
    bytes[at] ^= 0x10;
    std::fs::write(path, bytes).unwrap();
}

/// Every file under `dir` and its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &mut out);
    out
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn resume(run: &Path) -> Output {
    armarl(&["train", "--quiet", "--resume", run.to_str().unwrap()])
}

fn checkpoint(run: &Path, epoch: u64, file: &str) -> PathBuf {
    run.join("checkpoints")
        .join(format!("epoch-{epoch:04}"))
        .join(file)
}

#[test]
fn a_damaged_latest_epoch_is_refused_and_the_run_resumes_from_the_one_before_to_identical_metrics()
{
    let dir = TempDir::new("damage-latest");
    let (reference, ref_run) = train(&dir, "reference", &["--epochs", "3"]);
    ok(&reference);
    let (first, run) = train(&dir, "run", &[]);
    ok(&first);
    // The case: a bit of agent 2's latest checkpoint flipped, one more epoch asked.
    let damaged = checkpoint(&run, 1, "agent-2.safetensors");
    flip_a_tensor_bit(&damaged);
    let config = run.join("config.toml");
    let text = read(&config);
    assert!(text.contains("\ncount = 2\n"), "{text}");
    std::fs::write(&config, text.replace("\ncount = 2\n", "\ncount = 3\n")).unwrap();

    let resumed = resume(&run);
    ok(&resumed);
    assert_eq!(
        read(&run.join("metrics.csv")),
        read(&ref_run.join("metrics.csv")),
        "the resumed run's metrics differ from the uninterrupted 3-epoch run's"
    );
    let events = read(&run.join("events.log"));
    let line = events
        .lines()
        .find(|l| l.contains("the checkpoints of epoch 1 are damaged"))
        .unwrap_or_else(|| panic!("events.log does not say epoch 1 is damaged:\n{events}"));
    assert!(
        line.contains(&damaged.display().to_string())
            && line.contains("CRC-32")
            && line.contains("continuing after epoch 0 instead"),
        "{line}"
    );
    assert!(events.contains("resumed after epoch 0"), "{events}");
    assert!(
        stderr(&resumed).contains("the checkpoints of epoch 1 are damaged"),
        "{}",
        stderr(&resumed)
    );
    // Epoch 1 ran again and wrote an intact checkpoint in place of the damaged one.
    let rewritten = armarl_nn::checkpoint::Checkpoint::open(&damaged);
    assert!(rewritten.is_ok(), "{:?}", rewritten.err());
    assert!(leftovers(&run).is_empty());
}

#[test]
fn a_run_whose_every_kept_epoch_is_damaged_fails_saying_what_to_do_and_deletes_nothing() {
    let dir = TempDir::new("damage-all");
    let (first, run) = train(&dir, "run", &[]);
    ok(&first);
    let bs0 = checkpoint(&run, 0, "bs.safetensors");
    let agent1 = checkpoint(&run, 1, "agent-0.safetensors");
    flip_a_tensor_bit(&bs0);
    flip_a_tensor_bit(&agent1);
    let before = snapshot(&run);

    let out = resume(&run);
    assert!(!out.status.success(), "a run with no intact epoch resumed");
    let err = stderr(&out);
    for needle in [
        "no kept epoch",
        &bs0.display().to_string(),
        &agent1.display().to_string(),
        "Nothing was deleted",
        "--resume",
        "--force",
    ] {
        assert!(err.contains(needle), "the error lacks `{needle}`:\n{err}");
    }
    let after = snapshot(&run);
    for (path, bytes) in &before {
        let name = path.file_name().unwrap().to_string_lossy();
        let now = after
            .get(path)
            .unwrap_or_else(|| panic!("{} was deleted", path.display()));
        match name.as_ref() {
            // The refused resume took the lock (its pid) and logged why it stopped.
            ".lock" => {}
            "events.log" => assert!(now.starts_with(bytes), "events.log was rewritten"),
            _ => assert_eq!(now, bytes, "{} changed", path.display()),
        }
    }
    let events = read(&run.join("events.log"));
    assert!(
        events.contains("no kept epoch's checkpoints are intact"),
        "{events}"
    );
}

#[test]
fn train_out_over_a_finished_run_refuses_and_leaves_every_file_as_it_was() {
    let dir = TempDir::new("damage-out");
    let (first, run) = train(&dir, "run", &[]);
    ok(&first);
    let before = snapshot(&run);
    let (again, _) = train(&dir, "run", &[]);
    assert!(!again.status.success(), "a second run replaced the first");
    let err = stderr(&again);
    assert!(
        err.contains("already holds a run")
            && err.contains(&format!("--resume {}", run.display()))
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(snapshot(&run), before, "the refused run changed the folder");
    // Asked for, the new run replaces the old one's results.
    let (forced, _) = train(&dir, "run", &["--force"]);
    ok(&forced);
    assert_eq!(
        read(&run.join("metrics.csv")),
        String::from_utf8_lossy(&before[&run.join("metrics.csv")])
    );
}
