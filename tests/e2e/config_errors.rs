//! A bad config stops `armarl` with an error that names the key; nothing starts.

use armarl_tests::{TempDir, armarl};

fn fails_with(config: &str, needles: &[&str]) {
    let dir = TempDir::new("bad-config");
    let path = dir.write("run.toml", config);
    let out = armarl(&["model-report", "--config", path.to_str().unwrap()]);
    assert!(!out.status.success(), "{config:?} was accepted");
    assert!(out.stdout.is_empty(), "nothing is printed but the error");
    let err = String::from_utf8_lossy(&out.stderr);
    for n in needles {
        assert!(err.contains(n), "error for {config:?} lacks {n:?}:\n{err}");
    }
}

#[test]
fn unknown_key() {
    fails_with(
        "[sensing]\nactive_powr_w = 5.0\n",
        &["sensing.active_powr_w", "unknown field"],
    );
}

#[test]
fn wrong_type() {
    fails_with("[fas]\nports = \"many\"\n", &["fas.ports", "invalid type"]);
}

#[test]
fn too_few_ports() {
    fails_with("[fas]\nports = 1\n", &["fas.ports = 1", "2 to 1024"]);
}

#[test]
fn negative_power() {
    fails_with(
        "[report]\npassive_power_w = -1.0\n",
        &["report.passive_power_w = -1", "> 0"],
    );
}

#[test]
fn l_min_not_below_l_max() {
    fails_with(
        "[constraints]\nl_min_m = 500.0\nl_max_m = 400.0\n",
        &["constraints.l_max_m = 400", "constraints.l_min_m = 500"],
    );
}

#[test]
fn not_toml() {
    fails_with("[fas\nports = 3", &["not valid TOML"]);
}

#[test]
fn missing_file_is_named() {
    let out = armarl(&["model-report", "--config", "/nonexistent/run.toml"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/run.toml"), "{err}");
    // The OS's reason, once.
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}

#[test]
fn resolved_config_round_trips() {
    let out = armarl(&["config", "--preset", "paper"]);
    assert!(out.status.success());
    let dir = TempDir::new("round-trip");
    let path = dir.write("paper.toml", &String::from_utf8_lossy(&out.stdout));
    let again = armarl(&["config", "--config", path.to_str().unwrap()]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(out.stdout, again.stdout);
    assert!(String::from_utf8_lossy(&out.stdout).contains("ranging = \"paper\""));
    // Arrays print on their key's line, not one number per line.
    let text = String::from_utf8_lossy(&out.stdout);
    let lone: Vec<&str> = text
        .lines()
        .filter(|l| l.trim().trim_end_matches(',').parse::<f64>().is_ok())
        .collect();
    assert!(lone.is_empty(), "lines holding a lone number: {lone:?}");
    let default = armarl(&["config", "--preset", "default"]);
    assert!(
        String::from_utf8_lossy(&default.stdout)
            .contains("passive_start = [[237.0, 890.0, 744.0], [310.0, 743.0, 891.0], "),
        "{}",
        String::from_utf8_lossy(&default.stdout)
    );
}

#[test]
fn the_learnable_movement_keys_print_in_both_presets_and_are_read_from_a_file() {
    // The default preset's state and reward let a movement be learned; the paper preset
    // keeps the paper's (issue #9).
    for (preset, observe, shaping, level) in [
        ("default", "true", "geometry", "true"),
        ("paper", "false", "none", "false"),
    ] {
        let out = armarl(&["config", "--preset", preset]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        let table = |name: &str| -> String {
            text.split(&format!("[{name}]"))
                .nth(1)
                .and_then(|s| s.split("\n[").next())
                .unwrap_or_else(|| panic!("no [{name}] table:\n{text}"))
                .to_string()
        };
        let has = |t: &str, line: &str| t.lines().any(|l| l.trim() == line);
        let learning = table("learning");
        assert!(
            has(&learning, &format!("observe_estimate = {observe}")),
            "{preset}: {learning}"
        );
        assert!(
            has(&learning, "movement = \"learned\""),
            "{preset}: {learning}"
        );
        assert!(
            has(&learning, &format!("port_level = {level}")),
            "{preset}: {learning}"
        );
        assert!(
            has(&learning, "port_level_start_db = -110.0"),
            "{preset}: {learning}"
        );
        let reward = table("reward");
        assert!(
            has(&reward, &format!("shaping = \"{shaping}\"")),
            "{preset}: {reward}"
        );
    }
    let dir = TempDir::new("observe-estimate");
    let path = dir.write(
        "off.toml",
        "[learning]\nobserve_estimate = false\nmovement = \"straight\"\nport_level_start_weight = 0.0\n[reward]\nshaping = \"delivered\"\n",
    );
    let out = armarl(&["config", "--config", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("observe_estimate = false"), "{text}");
    assert!(text.contains("movement = \"straight\""), "{text}");
    assert!(text.contains("port_level_start_weight = 0.0"), "{text}");
    assert!(text.contains("shaping = \"delivered\""), "{text}");
}
