//! A cluster across hosts, on this one machine: two network namespaces joined by a veth
//! pair, the launcher, the BS and the world in one ("ground"), the five agents in the
//! other ("uavs"), every byte between them on the veth pair's addresses, which the test
//! made and removes. Built with the `zenoh` feature; needs root (`ip netns`).
//!
//! The link's delay comes from `delay-relay` (this crate's binary) in the uavs namespace:
//! the agents connect to it on their own loopback, and it forwards to the launcher across
//! the veth, each byte late by the delay in each direction (these kernels have no
//! `netem`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use armarl_tests::netns::{Background, Namespaces, RELAY_PORT, run};
use armarl_tests::{SmallConfig, TempDir, armarl_bin};

use crate::faults::{restarts, rows, wait_until};

const RELAY: &str = env!("CARGO_BIN_EXE_delay-relay");

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The bytes the agents sent by the protocol, from a finished run's `comm.csv`.
fn agents_sent(out: &Path) -> u64 {
    read(&out.join("comm.csv"))
        .lines()
        .skip(1)
        .filter(|l| {
            l.split(',')
                .nth(1)
                .is_some_and(|from| from.starts_with("agent/"))
        })
        .map(|l| {
            l.split(',')
                .nth(6)
                .and_then(|b| b.parse::<u64>().ok())
                .unwrap_or(0)
        })
        .sum()
}

/// A shared-memory run of `config`: the numbers every cross-host run must equal.
fn shared_memory_run(dir: &TempDir, config: &Path) -> PathBuf {
    let out = dir.path().join("shm");
    run(Command::new(armarl_bin())
        .args(["train", "--quiet", "--config"])
        .arg(config)
        .arg("--out")
        .arg(&out));
    out
}

fn assert_same_numbers(got: &Path, want: &Path, case: &str) {
    for file in ["metrics.csv", "final_eval.csv"] {
        assert_eq!(
            read(&got.join(file)),
            read(&want.join(file)),
            "{case}: {file} differs from the shared-memory run's"
        );
    }
}

fn setup(name: &str, c: &SmallConfig) -> (TempDir, PathBuf) {
    let dir = TempDir::new(name);
    dir.write("cluster.credentials", "armarl:a-long-test-password\n");
    dir.write("wrong.credentials", "armarl:not-the-password\n");
    let config = dir.write("c.toml", &c.toml());
    (dir, config)
}

/// A training run across the namespaces, in the background, its agents behind a delay
/// relay of `delay_ms`; [`Across::finish`] waits for it to succeed.
struct Across {
    out: PathBuf,
    train: Background,
    /// Held for the run: dropping it stops the relay.
    _relay: Background,
}

impl Across {
    /// Starts it and waits for its first epoch.
    fn start(ns: &Namespaces, dir: &TempDir, config: &Path, delay_ms: u64) -> Self {
        let relay = ns.delay_relay(Path::new(RELAY), delay_ms, None);
        let hosts = ns.hosts_file(dir, "hosts.toml", &format!("tcp/127.0.0.1:{RELAY_PORT}"));
        let out = dir.path().join("across");
        let train = Background::new(
            ns.train(config, &hosts, &out)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("armarl train starts"),
        );
        wait_until("the first epoch", Duration::from_secs(120), || {
            rows(&out) >= 1
        });
        Self {
            out,
            train,
            _relay: relay,
        }
    }

    /// Waits for the run; fails with its stderr unless it succeeded.
    fn finish(mut self, what: &str) -> PathBuf {
        let status = self.train.wait().expect("armarl train ends");
        let mut err = String::new();
        let _ =
            std::io::Read::read_to_string(&mut self.train.stderr.take().expect("piped"), &mut err);
        assert!(status.success(), "{what}:\n{err}");
        // The relay goes with `self`.
        self.out
    }
}

#[test]
fn a_run_across_namespaces_equals_the_shared_memory_run_at_0_5_and_20_ms_of_delay() {
    let (dir, config) = setup("xhost-same", &SmallConfig::default());
    let shm = shared_memory_run(&dir, &config);
    let ns = Namespaces::new(1);
    for delay_ms in [0, 5, 20] {
        let case = format!("{delay_ms} ms");
        let (relay, connect) = match delay_ms {
            0 => (None, ns.ground_endpoint()),
            d => (
                Some(ns.delay_relay(Path::new(RELAY), d, None)),
                format!("tcp/127.0.0.1:{RELAY_PORT}"),
            ),
        };
        let hosts = ns.hosts_file(&dir, &format!("hosts-{delay_ms}.toml"), &connect);
        let out = dir.path().join(format!("across-{delay_ms}"));
        let before = ns.uav_tx_bytes();
        run(&mut ns.train(&config, &hosts, &out));
        let crossed = ns.uav_tx_bytes() - before;
        assert_same_numbers(&out, &shm, &case);
        // The agents' traffic crossed the veth pair: at least what they sent by the
        // protocol left the uavs namespace (with Zenoh's, TCP's and IP's framing on top).
        let sent = agents_sent(&out);
        assert!(sent > 0, "{case}: the agents sent nothing?");
        assert!(
            crossed >= sent,
            "{case}: {crossed} bytes left the uavs namespace, less than the {sent} the agents sent"
        );
        drop(relay);
    }
}

#[test]
fn strangers_are_refused_by_name_and_the_run_goes_on_to_the_same_numbers() {
    let c = SmallConfig {
        epochs: 8,
        ..SmallConfig::default()
    };
    let (dir, config) = setup("xhost-strangers", &c);
    let shm = shared_memory_run(&dir, &config);
    let ns = Namespaces::new(2);
    // Through a slow link, so that the run is still going when the strangers come.
    let mut across = Across::start(&ns, &dir, &config, 20);
    let out = across.out.clone();
    let run_id = read(&out.join("run_id")).trim().to_string();
    let endpoint = ns.ground_endpoint();

    // Agent processes started by hand in the uavs namespace, as a stranger would.
    let agent = |credentials: &str, extra: &[&str]| -> Output {
        let mut cmd = ns.exec(&ns.uavs);
        cmd.arg(armarl_bin())
            .args(["agent", "--index", "1", "--kind", "gru", "--instance", "7"])
            .args(extra)
            .args(["--run-id", &run_id, "--config"])
            .arg(out.join("config.toml"))
            .arg("--out")
            .arg(dir.path().join("stranger"))
            .args([
                "--connect",
                &endpoint,
                "--connect-timeout",
                "3",
                "--credentials",
            ])
            .arg(dir.path().join(credentials));
        cmd.output().expect("an agent starts")
    };
    // With the credentials but another protocol version, the BS refuses it by name.
    let old = agent(
        "cluster.credentials",
        &["--replace", "--hello-version", "99"],
    );
    let old_err = String::from_utf8_lossy(&old.stderr);
    assert!(
        !old.status.success(),
        "an agent of protocol version 99 got in"
    );
    for needle in [
        "protocol version 99".to_string(),
        format!("expects {}", armarl_protocol::PROTOCOL_VERSION),
    ] {
        assert!(old_err.contains(&needle), "{old_err}\nmissing `{needle}`");
    }

    // A Zenoh client without credentials never gets in.
    let stranger = run(ns
        .exec(&ns.uavs)
        .arg(env!("CARGO_BIN_EXE_zenoh-stranger"))
        .args([&endpoint, &run_id]));
    let said = String::from_utf8_lossy(&stranger.stdout);
    assert!(said.starts_with("refused"), "the stranger says {said}");

    // An agent with the wrong password is refused at the handshake.
    let wrong = agent("wrong.credentials", &[]);
    let wrong_err = String::from_utf8_lossy(&wrong.stderr);
    assert!(
        !wrong.status.success(),
        "an agent with the wrong password got in"
    );
    assert!(
        wrong_err.contains(&format!("connecting to {endpoint}")),
        "{wrong_err}"
    );
    // Refused, not unreachable: the launcher answered its handshake with a close (Zenoh's
    // log line of a refused open, as Zenoh =1.10.2 words it).
    assert!(
        wrong_err.contains("Received a close message"),
        "the wrong password was not refused by the listener:\n{wrong_err}"
    );

    assert!(
        across
            .train
            .try_wait()
            .expect("armarl train can be waited for")
            .is_none(),
        "the run ended before the last stranger came: the test saw nothing"
    );

    across.finish("the run did not go on");
    assert!(
        restarts(&out).is_empty(),
        "the strangers made the cluster restart"
    );
    assert_same_numbers(&out, &shm, "with strangers");
}

#[test]
fn cutting_the_link_to_the_uavs_restarts_the_cluster_which_ends_identically() {
    let c = SmallConfig {
        epochs: 4,
        restart_backoff_s: Some(1.0),
        ..SmallConfig::default()
    };
    let (dir, config) = setup("xhost-cut", &c);
    let shm = shared_memory_run(&dir, &config);
    let ns = Namespaces::new(3);
    // A slow link keeps the run going while the cut is made.
    let across = Across::start(&ns, &dir, &config, 5);
    let out = across.out.clone();
    // Longer than Zenoh's 10 s lease: the link is lost, not merely slow.
    ns.set_link(false);
    wait_until("a restart", Duration::from_secs(60), || {
        !restarts(&out).is_empty()
    });
    ns.set_link(true);
    across.finish("the run did not recover");
    // The lost link was noticed as peers that died, by the roles on either side of it.
    let logs: Vec<String> = std::fs::read_dir(out.join("logs"))
        .expect("the run has logs")
        .filter_map(|e| std::fs::read_to_string(e.ok()?.path()).ok())
        .collect();
    assert!(
        logs.iter()
            .any(|l| l.contains("peers died without closing their connection")),
        "no role noticed the lost link as a dead peer; restarts: {:?}",
        restarts(&out)
    );
    assert_same_numbers(&out, &shm, "after the cut");
}

#[test]
fn an_agent_is_swapped_across_hosts_by_a_tool_that_connects_to_the_launcher() {
    let c = SmallConfig {
        epochs: 4,
        ..SmallConfig::default()
    };
    let (dir, config) = setup("xhost-swap", &c);
    let shm = shared_memory_run(&dir, &config);
    let ns = Namespaces::new(4);
    let across = Across::start(&ns, &dir, &config, 20);
    let out = across.out.clone();
    // The tool runs on the ground and reaches the launcher over the link.
    let swap = run(ns
        .exec(&ns.ground)
        .arg(armarl_bin())
        .arg("swap")
        .arg(&out)
        .args(["--agent", "2", "--kind", "mlp", "--timeout", "120"])
        .args(["--connect", &ns.ground_endpoint(), "--credentials"])
        .arg(dir.path().join("cluster.credentials")));
    let said = String::from_utf8_lossy(&swap.stdout);
    assert!(
        said.contains("agent 2 is now a mlp agent"),
        "the tool says {said}"
    );
    across.finish("the run did not go on after the swap");
    // The replacement ran where agent 2's host is, and the run went on from the swap.
    let log = read(&out.join("logs").join("agent-2.1.log"));
    assert!(log.contains("agent joined agent=2 kind=\"mlp\""), "{log}");
    let epochs_before = |p: &Path| -> Vec<String> {
        read(&p.join("metrics.csv"))
            .lines()
            .take(2)
            .map(str::to_string)
            .collect()
    };
    assert_eq!(
        epochs_before(&out),
        epochs_before(&shm),
        "the epoch before the swap differs from the shared-memory run's"
    );
}

#[test]
fn without_a_launcher_the_bs_names_an_agent_killed_on_the_other_host_long_before_its_timeout() {
    let c = SmallConfig {
        epochs: 40,
        peer_timeout_s: 120.0,
        ..SmallConfig::default()
    };
    let (dir, config) = setup("xhost-by-hand", &c);
    let resolved = dir.path().join("resolved.toml");
    let text = run(Command::new(armarl_bin())
        .arg("config")
        .arg("--config")
        .arg(&config));
    std::fs::write(&resolved, &text.stdout).expect("the resolved config is written");
    let ns = Namespaces::new(5);
    let out = dir.path().join("by-hand");
    std::fs::create_dir_all(&out).expect("the run folder");
    let run_id = format!("{:016x}", 0xa5a5_0000_u64 + std::process::id() as u64);
    let creds = dir.path().join("cluster.credentials");
    let role = |ns_name: &str, args: &[&str], link: &[&str]| {
        ns.exec(ns_name)
            .arg(armarl_bin())
            .args(args)
            .args(["--run-id", &run_id, "--config"])
            .arg(&resolved)
            .arg("--out")
            .arg(&out)
            .args(link)
            .arg("--credentials")
            .arg(&creds)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map(Background::new)
            .expect("a role starts")
    };
    let endpoint = ns.ground_endpoint();
    let bs = role(&ns.ground, &["bs"], &["--listen", &endpoint]);
    let world = role(&ns.ground, &["world"], &["--connect", &endpoint]);
    let agents: Vec<Background> = (0..5)
        .map(|k| {
            let k = k.to_string();
            role(
                &ns.uavs,
                &["agent", "--index", &k, "--kind", "gru"],
                &["--connect", &endpoint],
            )
        })
        .collect();
    wait_until("the first epoch", Duration::from_secs(120), || {
        rows(&out) >= 1
    });
    let victim = agents[3].id();
    let killed_at = std::time::Instant::now();
    run(Command::new("kill").args(["-KILL", &victim.to_string()]));
    let bs_out = bs.wait_with_output();
    let noticed = killed_at.elapsed();
    let said = String::from_utf8_lossy(&bs_out.stderr);
    assert!(!bs_out.status.success(), "the BS went on without agent 3");
    assert!(
        said.contains(&format!(
            "peers died without closing their connection: agent-3 (pid {victim} on "
        )),
        "the BS did not name the killed agent:\n{said}"
    );
    assert!(
        noticed < Duration::from_secs(60),
        "the BS took {noticed:?}, as long as waiting out its peer timeout"
    );
    // The world and the other agents are stopped as they go out of scope.
    drop((agents, world));
}

#[test]
fn a_killed_launcher_of_a_run_across_hosts_is_resumed_with_its_hosts_to_identical_metrics() {
    let c = SmallConfig {
        epochs: 5,
        ..SmallConfig::default()
    };
    let (dir, config) = setup("xhost-resume", &c);
    let shm = shared_memory_run(&dir, &config);
    let ns = Namespaces::new(6);
    let mut across = Across::start(&ns, &dir, &config, 20);
    let out = across.out.clone();
    wait_until("two epochs", Duration::from_secs(120), || rows(&out) >= 2);
    // `ip netns exec` execs armarl: this is the launcher itself.
    across.train.kill().expect("SIGKILL the launcher");
    let _ = across.train.wait();
    // Its roles, on both sides, stop on their parent-death signal; the resume waits for
    // them to be gone, listens again and starts each on its host.
    let hosts = dir.path().join("hosts.toml");
    run(ns
        .exec(&ns.ground)
        .arg(armarl_bin())
        .args(["train", "--quiet", "--resume"])
        .arg(&out)
        .arg("--hosts")
        .arg(&hosts));
    assert_same_numbers(&out, &shm, "resumed across hosts");
    let events = read(&out.join("events.log"));
    assert!(events.contains("resumed after epoch"), "{events}");
}
