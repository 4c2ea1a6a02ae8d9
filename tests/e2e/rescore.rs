//! `armarl rescore`: a finished run's references evaluated again give the files the run
//! wrote, and say what moved; a folder that is not a finished run is refused by name.

use std::process::Command;

use armarl_tests::{TempDir, armarl_bin};

use crate::train::{ok, read, train};

fn rescore(run: &std::path::Path) -> std::process::Output {
    Command::new(armarl_bin())
        .args(["rescore", "--quiet"])
        .arg(run)
        .output()
        .expect("armarl starts")
}

/// `text` with the field `column` of the row whose first field starts with `row` set to
/// `value`.
fn set_field(text: &str, row: &str, column: usize, value: &str) -> String {
    text.lines()
        .map(|l| {
            if l.starts_with(row) {
                let mut v: Vec<&str> = l.split(',').collect();
                v[column] = value;
                v.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

#[test]
fn a_rescored_run_gets_todays_references_and_says_what_moved() {
    let dir = TempDir::new("rescore");
    let (out, run) = train(&dir, "run", &["--in-process"]);
    ok(&out);
    let references = read(&run.join("references.csv"));
    let summary = read(&run.join("summary.txt"));
    // As an earlier armarl would have left it: another oracle, and the score against it.
    let header: Vec<&str> = references.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let earlier = set_field(&references, "oracle,", col("mse_m2"), "99");
    let earlier = set_field(&earlier, "ar (this run),", col("score"), "0.123");
    std::fs::write(run.join("references.csv"), &earlier).unwrap();
    let (first, rest) = summary.split_once('\n').unwrap();
    assert!(first.starts_with("score: "), "{summary}");
    std::fs::write(
        run.join("summary.txt"),
        format!("score: 0.123 (earlier)\n{rest}"),
    )
    .unwrap();

    let out = rescore(&run);
    ok(&out);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("the oracle's MSE 99.00 → ") && said.contains("the run's score 0.123 → "),
        "{said}"
    );
    assert!(
        said.contains("references.csv and summary.txt rewritten"),
        "{said}"
    );
    assert_eq!(read(&run.join("references.csv")), references);
    assert_eq!(read(&run.join("summary.txt")), summary);
    let events = read(&run.join("events.log"));
    assert!(
        events.contains("the references evaluated again"),
        "{events}"
    );
}

#[test]
fn a_folder_that_is_not_a_finished_run_is_refused_by_name() {
    let dir = TempDir::new("rescore-refused");
    let out = rescore(dir.path());
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("config.toml") && err.contains("a run folder"),
        "{err}"
    );

    let (out, run) = train(&dir, "run", &["--in-process"]);
    ok(&out);
    let references = read(&run.join("references.csv"));
    std::fs::remove_file(run.join("final_eval.csv")).unwrap();
    let out = rescore(&run);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no final_eval.csv") && err.contains("armarl train --resume"),
        "{err}"
    );
    assert_eq!(
        read(&run.join("references.csv")),
        references,
        "a refusal wrote"
    );
}
