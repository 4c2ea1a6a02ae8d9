//! A cluster across hosts, on this one machine: two network namespaces joined by a veth
//! pair, the launcher, the BS and the world in one ("ground"), the five agents in the
//! other ("uavs"), every byte between them on the veth pair's addresses, which the test
//! made and removes. Built with the `zenoh` feature; needs root (`ip netns`).
//!
//! The link's delay comes from `delay-relay` (this crate's binary) in the uavs namespace:
//! the agents connect to it on their own loopback, and it forwards to the launcher across
//! the veth, each byte late by the delay in each direction (these kernels have no
//! `netem`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

use armarl_tests::{SmallConfig, TempDir, armarl_bin};

use crate::faults::{restarts, rows, wait_until};

const PORT: u16 = 7447;
const RELAY_PORT: u16 = 7448;

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("the command starts");
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn ip(args: &[&str]) {
    run(Command::new("ip").args(args));
}

/// Two namespaces and the veth pair between them, removed on drop.
struct Namespaces {
    ground: String,
    uavs: String,
    /// The uavs side of the veth pair.
    uav_veth: String,
    subnet: String,
}

impl Namespaces {
    fn new(tag: u32) -> Self {
        let uid = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find_map(|l| l.strip_prefix("Uid:"))
                    .and_then(|l| l.split_whitespace().next().map(str::to_string))
            })
            .unwrap_or_default();
        assert_eq!(
            uid, "0",
            "the cross-host tests make network namespaces: run them as root"
        );
        let id = std::process::id() % 100_000;
        let ns = Self {
            ground: format!("armarl-g{id}-{tag}"),
            uavs: format!("armarl-u{id}-{tag}"),
            uav_veth: format!("av{id}u{tag}"),
            // One /24 per test and process, in 10.201.0.0/16.
            subnet: format!("10.201.{}", (id as u32 * 7 + tag) % 250 + 1),
        };
        let ground_veth = format!("av{id}g{tag}");
        ip(&["netns", "add", &ns.ground]);
        ip(&["netns", "add", &ns.uavs]);
        ip(&[
            "link",
            "add",
            &ground_veth,
            "type",
            "veth",
            "peer",
            "name",
            &ns.uav_veth,
        ]);
        ip(&["link", "set", &ground_veth, "netns", &ns.ground]);
        ip(&["link", "set", &ns.uav_veth, "netns", &ns.uavs]);
        for (n, dev, host) in [(&ns.ground, &ground_veth, 1), (&ns.uavs, &ns.uav_veth, 2)] {
            let addr = format!("{}.{host}/24", ns.subnet);
            ip(&["-n", n, "addr", "add", &addr, "dev", dev]);
            ip(&["-n", n, "link", "set", dev, "up"]);
            ip(&["-n", n, "link", "set", "lo", "up"]);
        }
        ns
    }

    fn ground_endpoint(&self) -> String {
        format!("tcp/{}.1:{PORT}", self.subnet)
    }

    fn exec(&self, ns: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]);
        c
    }

    /// Bytes the uavs namespace sent on the veth pair so far.
    fn uav_tx_bytes(&self) -> u64 {
        let path = format!("/sys/class/net/{}/statistics/tx_bytes", self.uav_veth);
        let out = run(self.exec(&self.uavs).args(["cat", &path]));
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .expect("a byte count")
    }

    fn set_link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.uavs, "link", "set", &self.uav_veth, state]);
    }

    /// Starts a delay relay in the uavs namespace on its loopback, to the launcher.
    fn delay_relay(&self, delay_ms: u64) -> Child {
        let mut child = self
            .exec(&self.uavs)
            .arg(env!("CARGO_BIN_EXE_delay-relay"))
            .args([
                format!("127.0.0.1:{RELAY_PORT}"),
                format!("{}.1:{PORT}", self.subnet),
                delay_ms.to_string(),
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("the delay relay starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("piped"))
            .read_line(&mut line)
            .expect("the relay prints");
        assert_eq!(line.trim(), "listening");
        child
    }

    /// A hosts file: bs and world on the ground, the agents in the uavs namespace, which
    /// reach the launcher at `uav_connect`.
    fn hosts_file(&self, dir: &TempDir, name: &str, uav_connect: &str) -> PathBuf {
        dir.write(
            name,
            &format!(
                "listen = \"{}\"\ncredentials = \"cluster.credentials\"\n\
                 [[host]]\nname = \"ground\"\nroles = [\"bs\", \"world\"]\n\
                 [[host]]\nname = \"uavs\"\nroles = [\"agents\"]\n\
                 command = [\"ip\", \"netns\", \"exec\", \"{}\"]\nconnect = \"{uav_connect}\"\n",
                self.ground_endpoint(),
                self.uavs
            ),
        )
    }

    /// `armarl train` in the ground namespace over `hosts`.
    fn train(&self, config: &Path, hosts: &Path, out: &Path) -> Command {
        let mut c = self.exec(&self.ground);
        c.arg(armarl_bin())
            .args(["train", "--quiet", "--config"])
            .arg(config)
            .arg("--hosts")
            .arg(hosts)
            .arg("--out")
            .arg(out);
        c
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        // Removing a namespace removes its end of the veth pair, and with it the other.
        for n in [&self.ground, &self.uavs] {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
        }
    }
}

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
                Some(ns.delay_relay(d)),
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
        if let Some(mut r) = relay {
            let _ = r.kill();
            let _ = r.wait();
        }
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
    let relay = ns.delay_relay(20);
    let hosts = ns.hosts_file(&dir, "hosts.toml", &format!("tcp/127.0.0.1:{RELAY_PORT}"));
    let out = dir.path().join("across");
    let mut train = ns
        .train(&config, &hosts, &out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl train starts");
    wait_until("the first epoch", Duration::from_secs(120), || {
        rows(&out) >= 1
    });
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
        train
            .try_wait()
            .expect("armarl train can be waited for")
            .is_none(),
        "the run ended before the last stranger came: the test saw nothing"
    );

    let status = train.wait().expect("armarl train ends");
    let mut err = String::new();
    let _ = std::io::Read::read_to_string(&mut train.stderr.take().expect("piped"), &mut err);
    assert!(status.success(), "the run did not go on:\n{err}");
    assert!(
        restarts(&out).is_empty(),
        "the strangers made the cluster restart"
    );
    assert_same_numbers(&out, &shm, "with strangers");
    let mut relay = relay;
    let _ = relay.kill();
    let _ = relay.wait();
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
    let relay = ns.delay_relay(5);
    let hosts = ns.hosts_file(&dir, "hosts.toml", &format!("tcp/127.0.0.1:{RELAY_PORT}"));
    let out = dir.path().join("across");
    let mut train = ns
        .train(&config, &hosts, &out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("armarl train starts");
    wait_until("the first epoch", Duration::from_secs(120), || {
        rows(&out) >= 1
    });
    // Longer than Zenoh's 10 s lease: the link is lost, not merely slow.
    ns.set_link(false);
    wait_until("a restart", Duration::from_secs(60), || {
        !restarts(&out).is_empty()
    });
    ns.set_link(true);
    let status = train.wait().expect("armarl train ends");
    let mut err = String::new();
    let _ = std::io::Read::read_to_string(&mut train.stderr.take().expect("piped"), &mut err);
    assert!(status.success(), "the run did not recover:\n{err}");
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
    let mut relay = relay;
    let _ = relay.kill();
    let _ = relay.wait();
}
