//! The cluster across hosts against shared memory: the same short training run on one host
//! (every role a process, over shared memory) and across two network namespaces (the BS
//! and the world in one, the agents in the other) at 0, 5 and 20 ms of added delay each
//! way. Prints updates/s and slots/s (medians over repetitions, the modes alternating),
//! each against shared memory, and the bytes that crossed the link against the protocol's
//! count in `comm.csv`, with the overhead per message.
//!
//! Run with `cargo bench -p armarl-tests --features zenoh --bench cross_host` (as root: it
//! makes network namespaces). In test mode (`cargo test --benches`, or `-- --test`) it runs
//! each case once on a tiny run.
//!
//! The rates come from each run's `timing.csv` (the BS's clocks), so process start-up and
//! the link's setup are not counted. The bytes are counted twice: at the uavs side of the
//! veth pair (its interface counters: Ethernet frames, so TCP/IP headers, ACKs and Zenoh's
//! keep-alives are in) and, with a delay, by the delay relay (the TCP stream: Zenoh's
//! framing and the relay's envelopes, no TCP/IP).

use std::path::Path;
use std::process::Command;

use armarl_tests::netns::{Namespaces, RELAY_PORT, run};
use armarl_tests::{TempDir, armarl_bin};

const REPS: usize = 3;
const RELAY: &str = env!("CARGO_BIN_EXE_delay-relay");
/// The agents of the default preset: a broadcast reaches each across the link.
const AGENTS: u64 = 5;

#[derive(Debug, Clone, Copy, Default)]
struct Rates {
    updates_per_s: f64,
    slots_per_s: f64,
}

fn rates(out: &Path) -> Rates {
    let text = std::fs::read_to_string(out.join("timing.csv")).expect("timing.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let (mut updates, mut update_s, mut slots, mut acting_s) = (0.0, 0.0, 0.0, 0.0);
    for l in lines {
        let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap_or(0.0)).collect();
        updates += f[col("updates")];
        update_s += f[col("update_s")];
        slots += f[col("slots")];
        acting_s += f[col("acting_s")];
    }
    Rates {
        updates_per_s: updates / update_s,
        slots_per_s: slots / acting_s,
    }
}

/// Messages and bytes the protocol sent across the link (to or from an agent), from
/// `comm.csv`: a broadcast to the agents crosses once per agent.
fn protocol_crossing(out: &Path) -> (u64, u64) {
    let text = std::fs::read_to_string(out.join("comm.csv")).expect("comm.csv");
    let (mut messages, mut bytes) = (0, 0);
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let (from, to) = (f[1], f[2]);
        let copies = if from.starts_with("agent/") || to.starts_with("agent/") {
            1
        } else if to == "agents" {
            AGENTS
        } else {
            0
        };
        messages += copies * f[3].parse::<u64>().unwrap_or(0);
        bytes += copies * f[6].parse::<u64>().unwrap_or(0);
    }
    (messages, bytes)
}

/// Bytes the delay relay carried, summed over its connections (its stderr lines
/// `connection N up|down: B bytes`).
fn relay_bytes(log: &Path) -> u64 {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            l.rsplit(": ")
                .next()?
                .strip_suffix(" bytes")?
                .parse::<u64>()
                .ok()
        })
        .sum()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

struct Case {
    name: String,
    delay_ms: Option<u64>,
    rates: Vec<Rates>,
    bytes: Vec<Bytes>,
}

/// One run's bytes across the link.
#[derive(Debug, Clone, Copy)]
struct Bytes {
    /// At the uavs side's interface, both directions.
    interface: u64,
    /// In the delay relay's TCP streams (only with a delay).
    stream: Option<u64>,
    /// What crossed by `comm.csv`: messages and their bytes.
    messages: u64,
    protocol: u64,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let test_mode = args.iter().any(|a| a == "--test") || !args.iter().any(|a| a == "--bench");
    let dir = TempDir::new("bench-cross-host");
    dir.write("cluster.credentials", "armarl:a-long-bench-password\n");
    let (reps, epochs, train, eval, batch) = if test_mode {
        (1, 1, 3, 1, 2)
    } else {
        (REPS, 1, 16, 2, 8)
    };
    let config = dir.write(
        "c.toml",
        &format!(
            "preset = \"default\"\n[learning]\nbatch_episodes = {batch}\n[epochs]\ncount = {epochs}\n\
             train_episodes = {train}\neval_episodes = {eval}\nfinal_episodes = {eval}\n"
        ),
    );
    let ns = Namespaces::new(9);
    let mut cases: Vec<Case> = [None, Some(0), Some(5), Some(20)]
        .into_iter()
        .map(|d| Case {
            name: match d {
                None => "shared memory".into(),
                Some(ms) => format!("across, +{ms} ms"),
            },
            delay_ms: d,
            rates: Vec::new(),
            bytes: Vec::new(),
        })
        .collect();
    for rep in 0..reps {
        for (i, case) in cases.iter_mut().enumerate() {
            let out = dir.path().join(format!("run-{i}-{rep}"));
            match case.delay_ms {
                None => {
                    run(Command::new(armarl_bin())
                        .args(["train", "--quiet", "--config"])
                        .arg(&config)
                        .arg("--out")
                        .arg(&out));
                }
                Some(ms) => {
                    let log = dir.path().join(format!("relay-{i}-{rep}.log"));
                    let (relay, connect) = if ms == 0 {
                        (None, ns.ground_endpoint())
                    } else {
                        (
                            Some(ns.delay_relay(Path::new(RELAY), ms, Some(&log))),
                            format!("tcp/127.0.0.1:{RELAY_PORT}"),
                        )
                    };
                    let hosts = ns.hosts_file(&dir, &format!("hosts-{i}-{rep}.toml"), &connect);
                    let (tx0, rx0) = (ns.uav_tx_bytes(), ns.uav_rx_bytes());
                    run(&mut ns.train(&config, &hosts, &out));
                    let link = ns.uav_tx_bytes() - tx0 + ns.uav_rx_bytes() - rx0;
                    let stream = relay.map(|mut r| {
                        // The relay writes its counts as each connection ends.
                        std::thread::sleep(std::time::Duration::from_millis(200));
                        let _ = r.kill();
                        let _ = r.wait();
                        relay_bytes(&log)
                    });
                    let (messages, protocol) = protocol_crossing(&out);
                    case.bytes.push(Bytes {
                        interface: link,
                        stream,
                        messages,
                        protocol,
                    });
                }
            }
            case.rates.push(rates(&out));
        }
    }
    report(&cases, reps, epochs, train, batch, test_mode);
}

fn report(cases: &[Case], reps: usize, epochs: usize, train: usize, batch: usize, test: bool) {
    let note = if test {
        " (test mode: one tiny run each)"
    } else {
        ""
    };
    println!(
        "cluster across two network namespaces, default preset's model, {epochs} epoch × {train} \
         training episodes, batch {batch}; medians of {reps}{note}"
    );
    println!(
        "{:<16} {:>10} {:>10} {:>14} {:>12}",
        "mode", "updates/s", "slots/s", "updates vs shm", "slots vs shm"
    );
    let med = |c: &Case, f: &dyn Fn(&Rates) -> f64| median(c.rates.iter().map(f).collect());
    let base = &cases[0];
    for c in cases {
        let (u, s) = (med(c, &|r| r.updates_per_s), med(c, &|r| r.slots_per_s));
        println!(
            "{:<16} {u:>10.2} {s:>10.1} {:>14.3} {:>12.3}",
            c.name,
            u / med(base, &|r| r.updates_per_s),
            s / med(base, &|r| r.slots_per_s)
        );
    }
    println!("bytes across the link per run (medians), against comm.csv's count of what crossed:");
    println!(
        "{:<16} {:>10} {:>13} {:>13} {:>13} {:>18} {:>18}",
        "mode",
        "messages",
        "protocol B",
        "TCP stream B",
        "interface B",
        "stream B/message",
        "interface B/msg"
    );
    for c in cases.iter().filter(|c| !c.bytes.is_empty()) {
        let m = |f: &dyn Fn(&Bytes) -> f64| median(c.bytes.iter().map(f).collect());
        let messages = m(&|b| b.messages as f64);
        let protocol = m(&|b| b.protocol as f64);
        let link = m(&|b| b.interface as f64);
        let stream = c.bytes[0]
            .stream
            .map(|_| m(&|b| b.stream.unwrap_or(0) as f64));
        let per = |total: f64| (total - protocol) / messages;
        println!(
            "{:<16} {messages:>10.0} {protocol:>13.0} {:>13} {link:>13.0} {:>18} {:>18.1}",
            c.name,
            stream.map_or("-".into(), |s| format!("{s:.0}")),
            stream.map_or("-".into(), |s| format!("{:.1}", per(s))),
            per(link)
        );
    }
}
