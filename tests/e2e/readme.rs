//! The README tells the truth: every block it shows as printed is what the binary prints
//! today, every `armarl` command it shows parses as the binary's command line, and its
//! test command is the one CI runs. The user guide's marked blocks and its commands'
//! flags are checked the same way.
//!
//! A block is marked by `<!-- checked: COMMAND -->` right before it: the command runs (in
//! the repository's root, the tested `armarl` first on the PATH) and its stdout must be
//! the block. The default training run is too long for the test suite, so its block is
//! marked `<!-- checked: armarl train (kept in DIR) -->`: the block must be the kept run's
//! `summary.txt` and the line that names the run folder, DIR's config must be the
//! command's, and every line must have the form (the same words, numbers aside) of what a
//! short run of the binary prints today. That the kept run is what `armarl train` gives
//! today is checked by hand (`-- --ignored readme_default_run`), not in CI.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use armarl_launch::cli::Cli;
use armarl_protocol::RunConfig;
use armarl_tests::markdown::{
    Block, anchors, armarl_commands, blocks, code_spans, fill_placeholder, form, links,
};
use armarl_tests::{TempDir, armarl_bin, workspace_root};
use clap::{CommandFactory, Parser};

use crate::train::{ok, read, wait_with_deadline};

/// The README's test command, which `.ci/run` runs.
const TEST_COMMAND: &str = "cargo test --workspace --release";

fn readme() -> (PathBuf, String) {
    let path = workspace_root().join("README.md");
    let text = read(&path);
    (path, text)
}

/// The user guide's pages and the Python page.
fn guide() -> Vec<(PathBuf, String)> {
    let root = workspace_root();
    let dir = root.join("docs").join("guide");
    let mut pages: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    pages.push(root.join("docs").join("python.md"));
    pages.sort();
    pages.into_iter().map(|p| (p.clone(), read(&p))).collect()
}

/// Every `armarl` command of a markdown file, with its line: in its code spans and in its
/// shell blocks.
fn commands(markdown: &str) -> Vec<(usize, armarl_tests::markdown::Shown)> {
    let mut found = Vec::new();
    for (line, span) in code_spans(markdown) {
        found.extend(armarl_commands(&span).into_iter().map(|c| (line, c)));
    }
    for b in blocks(markdown) {
        if matches!(b.lang.as_str(), "sh" | "bash" | "") {
            for (i, l) in b.text.lines().enumerate() {
                found.extend(armarl_commands(l).into_iter().map(|c| (b.line + 1 + i, c)));
            }
        }
    }
    found
}

#[test]
fn every_armarl_command_in_the_readme_parses() {
    let (path, text) = readme();
    let shown = commands(&text);
    assert!(
        shown.iter().any(|(_, c)| c.args == ["train"]),
        "the README shows `armarl train`: {shown:?}"
    );
    for (line, c) in shown {
        assert!(
            !c.usage,
            "{}:{line}: a usage, not a command: {:?}",
            path.display(),
            c.args
        );
        let words =
            std::iter::once("armarl".to_string()).chain(c.args.iter().map(|a| fill_placeholder(a)));
        if let Err(e) = Cli::try_parse_from(words) {
            panic!(
                "{}:{line}: `armarl {}` does not parse:\n{e}",
                path.display(),
                c.args.join(" ")
            );
        }
    }
}

#[test]
fn every_armarl_command_in_the_guide_names_a_command_and_flags_it_has() {
    let cli = Cli::command();
    for (path, text) in guide() {
        for (line, c) in commands(&text) {
            let at = format!("{}:{line}: armarl {}", path.display(), c.args.join(" "));
            let Some(sub) = cli.find_subcommand(&c.args[0]) else {
                panic!("{at}: no command {}", c.args[0]);
            };
            let longs: Vec<String> = sub
                .get_arguments()
                .filter_map(|a| a.get_long().map(str::to_string))
                .chain(["help".to_string()])
                .collect();
            for word in &c.args[1..] {
                let flag = word.trim_start_matches('[').trim_end_matches(']');
                if let Some(long) = flag.strip_prefix("--").filter(|l| !l.is_empty()) {
                    let long = long.split('=').next().unwrap_or(long);
                    assert!(
                        longs.iter().any(|l| l == long),
                        "{at}: {} has no --{long}",
                        c.args[0]
                    );
                }
            }
        }
    }
}

#[test]
fn every_link_of_the_readme_and_the_docs_leads_to_a_file_and_a_heading_that_exist() {
    let root = workspace_root();
    let (readme_path, readme_text) = readme();
    let mut pages = vec![(readme_path, readme_text)];
    for dir in [root.join("docs"), root.join("docs").join("guide")] {
        for e in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let p = e.expect("a directory entry").path();
            if p.extension().is_some_and(|x| x == "md") {
                let text = read(&p);
                pages.push((p, text));
            }
        }
    }
    for e in std::fs::read_dir(root.join("experiments")).expect("experiments/") {
        let p = e.expect("a directory entry").path().join("README.md");
        if p.is_file() {
            let text = read(&p);
            pages.push((p, text));
        }
    }
    for (path, text) in &pages {
        for (line, target) in links(text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (file, heading) = target.split_once('#').unwrap_or((&target, ""));
            let to = match file {
                "" => path.clone(),
                f => path.parent().expect("a folder").join(f),
            };
            let at = format!("{}:{line}: ({target})", path.display());
            assert!(to.exists(), "{at}: {} does not exist", to.display());
            if !heading.is_empty() && to.extension().is_some_and(|x| x == "md") {
                assert!(
                    anchors(&read(&to)).iter().any(|a| a == heading),
                    "{at}: no such heading"
                );
            }
        }
    }
}

#[test]
fn the_readme_test_command_is_what_ci_runs() {
    let (_, text) = readme();
    let shown = format!("bash .ci/setup && {TEST_COMMAND}");
    assert!(text.contains(&shown), "the README shows `{shown}`");
    let ci = read(&workspace_root().join(".ci").join("run"));
    assert!(
        ci.lines().any(|l| l.trim() == TEST_COMMAND) && ci.contains("bash .ci/setup"),
        ".ci/run sets up and runs `{TEST_COMMAND}`:\n{ci}"
    );
    // Every test command the README names as run by CI is in its scripts, word for word.
    let scripts = ci + &read(&workspace_root().join(".ci").join("python"));
    for (line, span) in code_spans(&text) {
        let named = span.starts_with("cargo test")
            || (span.starts_with("bash .ci/") && span != "bash .ci/run");
        if named && !span.contains("&&") {
            assert!(
                scripts.contains(&span),
                "README.md:{line}: `{span}` is not in .ci/run or .ci/python"
            );
        }
    }
}

/// The checked blocks of the README (all its `text` blocks must be) and of the guide.
fn checked_blocks() -> Vec<(PathBuf, Block)> {
    let (path, text) = readme();
    let mut found = Vec::new();
    for b in blocks(&text) {
        if b.lang == "text" {
            assert!(
                b.checked.is_some(),
                "{}:{}: a printed block without a `<!-- checked: COMMAND -->` marker",
                path.display(),
                b.line
            );
        }
        found.push((path.clone(), b));
    }
    for (path, text) in guide() {
        found.extend(blocks(&text).into_iter().map(|b| (path.clone(), b)));
    }
    found.retain(|(_, b)| b.checked.is_some());
    found
}

/// `command` run by `sh` in the repository's root with the tested `armarl` on the PATH
/// (and its temporary files in a folder of the test's own).
fn shell(command: &str) -> String {
    let bin_dir = armarl_bin().parent().expect("the binary's folder");
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let tmp = TempDir::new("readme-shell");
    let out = Command::new("sh")
        .args(["-c", command])
        .current_dir(workspace_root())
        .env("PATH", path)
        .env("TMPDIR", tmp.path())
        .output()
        .expect("sh starts");
    ok(&out);
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

#[test]
fn every_checked_block_is_what_its_command_prints_today() {
    let checked = checked_blocks();
    assert!(
        checked.iter().any(|(_, b)| b
            .checked
            .as_deref()
            .is_some_and(|c| c.contains("(kept in "))),
        "the README's summary of the default run is checked"
    );
    for (path, b) in checked {
        let command = b.checked.clone().expect("checked");
        let at = format!("{}:{}", path.display(), b.line);
        match command.split_once(" (kept in ") {
            Some((train, kept)) => {
                let kept = kept.strip_suffix(')').expect("`(kept in DIR)`");
                check_training_block(&at, train, &workspace_root().join(kept), &b.text);
            }
            None => {
                let printed = shell(&command);
                if let Some(d) = first_difference(&b.text, &printed) {
                    panic!("{at}: `{command}` prints another text than the block: {d}");
                }
            }
        }
    }
}

/// Where `shown` and `printed` first differ, line by line; None when they are the same.
fn first_difference(shown: &str, printed: &str) -> Option<String> {
    if shown == printed {
        return None;
    }
    let (s, p): (Vec<&str>, Vec<&str>) = (shown.lines().collect(), printed.lines().collect());
    let i = (0..s.len().max(p.len()))
        .find(|&i| s.get(i) != p.get(i))
        .unwrap_or(s.len());
    Some(format!(
        "line {} shows {:?}, today {:?}",
        i + 1,
        s.get(i).copied().unwrap_or("(no line)"),
        p.get(i).copied().unwrap_or("(no line)")
    ))
}

/// The block of `armarl train`'s end: the kept run's summary and the line that names the
/// run folder, of the form a short run of today's binary prints.
fn check_training_block(at: &str, command: &str, kept: &Path, block: &str) {
    // The kept run was made by the command: its config is the command's.
    let args: Vec<&str> = command.split_whitespace().collect();
    assert_eq!(
        args[..2],
        ["armarl", "train"],
        "{at}: only `armarl train` is kept"
    );
    let mut config = RunConfig::default_preset();
    match args[2..] {
        [] => {}
        ["--seed", s] => config.seeds.seed = s.parse().expect("a seed"),
        _ => panic!("{at}: the kept run's command takes no flag but --seed: {command}"),
    }
    let kept_config = RunConfig::load(&kept.join("config.toml")).expect("the kept config loads");
    assert_eq!(
        kept_config.to_hash_text(),
        config.to_hash_text(),
        "{at}: {} was not made by `{command}` with today's defaults: run it again and keep its files",
        kept.display()
    );
    let summary = read(&kept.join("summary.txt"));
    let (shown_summary, folder_line) = block
        .trim_end_matches('\n')
        .rsplit_once('\n')
        .expect("the summary and the run folder's line");
    if let Some(d) = first_difference(&format!("{shown_summary}\n"), &summary) {
        panic!(
            "{at}: the block is not {}'s summary.txt: {d}",
            kept.display()
        );
    }

    // Today's binary prints the same lines, numbers aside: a short run, in a folder of its
    // own so that its run folder is `runs/…` as the default's is. It keeps the default's
    // model, batch and episodes, so that its traffic per update against the episode (which
    // the summary says in words: "fits", or "N× the episode") is the default's; it has two
    // epochs (updates start once the replay holds a batch) and few evaluation episodes.
    let dir = TempDir::new("readme-train");
    let short =
        "preset = \"default\"\n[epochs]\ncount = 2\neval_episodes = 3\nfinal_episodes = 3\n";
    let config = dir.write("short.toml", short);
    let child = Command::new(armarl_bin())
        .args([
            "train",
            "--config",
            &config.display().to_string(),
            "--quiet",
        ])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("armarl starts");
    let out = wait_with_deadline(child, Duration::from_secs(180));
    ok(&out);
    let printed = String::from_utf8_lossy(&out.stdout);
    let printed: Vec<&str> = printed.lines().collect();
    let shown: Vec<&str> = shown_summary.lines().chain([folder_line]).collect();
    for (i, (s, p)) in shown.iter().zip(&printed).enumerate() {
        assert_eq!(
            form(s),
            form(p),
            "{at}: line {} of the block has another form than today's",
            i + 1
        );
    }
    assert_eq!(
        shown.len(),
        printed.len(),
        "{at}: the block has {} lines, `armarl train` prints {}:\n{}",
        shown.len(),
        printed.len(),
        printed.join("\n")
    );
    assert!(
        folder_line.contains("runs/ar-seed1-"),
        "{at}: {folder_line}"
    );
}

/// By hand (`cargo test --release -p armarl-tests --test e2e -- --ignored
/// readme_default_run`, several minutes): the default run gives the kept run's files, so
/// the README's numbers are today's. Only the wall-clock line of the summary may differ.
#[test]
#[ignore = "the default run takes minutes: run by hand with --ignored readme_default_run"]
fn readme_default_run_gives_the_kept_results() {
    let kept = workspace_root().join("results").join("default-seed1");
    let dir = TempDir::new("readme-default");
    let run = dir.path().join("run");
    let child = Command::new(armarl_bin())
        .args(["train", "--quiet", "--out", &run.display().to_string()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("armarl starts");
    ok(&wait_with_deadline(child, Duration::from_secs(3600)));
    for f in [
        "config.toml",
        "metrics.csv",
        "final_eval.csv",
        "references.csv",
        "comm.csv",
    ] {
        assert_eq!(
            read(&run.join(f)),
            read(&kept.join(f)),
            "{f} differs from the kept run's"
        );
    }
    let timeless = |s: String| -> Vec<String> {
        s.lines()
            .filter(|l| !l.starts_with("wall time ("))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(
        timeless(read(&run.join("summary.txt"))),
        timeless(read(&kept.join("summary.txt")))
    );
}
