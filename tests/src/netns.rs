//! Two network namespaces joined by a veth pair, for the cross-host tests and benchmark:
//! "ground" (the launcher, the BS, the world) and "uavs" (the agents), on a /24 of
//! 10.201.0.0/16 that only they use. Removed on drop. Needs root.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use crate::{TempDir, armarl_bin};

/// The port the launcher listens on, in the ground namespace.
pub const PORT: u16 = 7447;
/// The port of a delay relay, on the uavs namespace's loopback.
pub const RELAY_PORT: u16 = 7448;

/// A process a test started, killed when the test ends — also when it fails, so that no
/// relay or role outlives its namespaces.
pub struct Background(Option<Child>);

impl Background {
    pub fn new(child: Child) -> Self {
        Self(Some(child))
    }

    /// Waits for the process to end and collects what it printed (its pipes).
    pub fn wait_with_output(mut self) -> Output {
        self.0
            .take()
            .expect("still held")
            .wait_with_output()
            .expect("the process can be waited for")
    }
}

impl std::ops::Deref for Background {
    type Target = Child;
    fn deref(&self) -> &Child {
        self.0.as_ref().expect("still held")
    }
}

impl std::ops::DerefMut for Background {
    fn deref_mut(&mut self) -> &mut Child {
        self.0.as_mut().expect("still held")
    }
}

impl Drop for Background {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `cmd` and fails, with its stderr, unless it succeeds.
pub fn run(cmd: &mut Command) -> Output {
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
pub struct Namespaces {
    pub ground: String,
    pub uavs: String,
    /// The uavs side of the veth pair.
    uav_veth: String,
    subnet: String,
}

impl Namespaces {
    /// Namespaces of their own for this process and `tag`.
    pub fn new(tag: u32) -> Self {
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

    pub fn ground_endpoint(&self) -> String {
        format!("tcp/{}.1:{PORT}", self.subnet)
    }

    pub fn exec(&self, ns: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]);
        c
    }

    /// Bytes the uavs namespace sent on the veth pair so far.
    pub fn uav_tx_bytes(&self) -> u64 {
        self.uav_counter("tx_bytes")
    }

    /// Bytes the uavs namespace received on the veth pair so far.
    pub fn uav_rx_bytes(&self) -> u64 {
        self.uav_counter("rx_bytes")
    }

    fn uav_counter(&self, name: &str) -> u64 {
        let path = format!("/sys/class/net/{}/statistics/{name}", self.uav_veth);
        let out = run(self.exec(&self.uavs).args(["cat", &path]));
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .expect("a byte count")
    }

    pub fn set_link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.uavs, "link", "set", &self.uav_veth, state]);
    }

    /// Starts `relay` (the `delay-relay` binary) in the uavs namespace on its loopback,
    /// to the launcher; its byte counts go to `log` if given.
    pub fn delay_relay(&self, relay: &Path, delay_ms: u64, log: Option<&Path>) -> Background {
        let stderr = match log {
            Some(p) => Stdio::from(std::fs::File::create(p).expect("the relay's log")),
            None => Stdio::null(),
        };
        let mut child = self
            .exec(&self.uavs)
            .arg(relay)
            .args([
                format!("127.0.0.1:{RELAY_PORT}"),
                format!("{}.1:{PORT}", self.subnet),
                delay_ms.to_string(),
            ])
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .expect("the delay relay starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("piped"))
            .read_line(&mut line)
            .expect("the relay prints");
        assert_eq!(line.trim(), "listening");
        Background::new(child)
    }

    /// A hosts file: bs and world on the ground, the agents in the uavs namespace, which
    /// reach the launcher at `uav_connect`.
    pub fn hosts_file(&self, dir: &TempDir, name: &str, uav_connect: &str) -> PathBuf {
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
    pub fn train(&self, config: &Path, hosts: &Path, out: &Path) -> Command {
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
