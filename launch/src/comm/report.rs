//! `armarl comm-report RUN_DIR`: what a finished run's traffic costs per update and per
//! agent, which of it a real deployment would send over the UAV–BS radio link, and how long
//! that takes under three rate models against the episode it belongs to.
//!
//! Per update: every update round follows `learning.update_every` training episodes (1 by
//! default), so a service sent per slot (observations, actions, reports, estimates) counts
//! that many episodes' bytes (training, evaluation and final episodes have the same
//! traffic), and a service of the update round or of the epochs' boundaries (tensors,
//! gradients, update requests, statuses, controls) its bytes per update.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, bail};
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::RunDir;
use serde::Serialize;

use armarl_protocol::transport::CommRow;

use super::{COMM_HEADER, link_rate_bps};

/// Reads `comm.csv`; a line that is not a row of [`COMM_HEADER`] is refused by number.
pub fn read_comm_csv(path: &Path) -> anyhow::Result<Vec<CommRow>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(COMM_HEADER) {
        bail!("{} does not begin with `{COMM_HEADER}`", path.display());
    }
    let columns = COMM_HEADER.split(',').count();
    lines
        .enumerate()
        .map(|(i, line)| super::parse_row(path, i + 2, line, columns))
        .collect()
}

/// Which way a service's bytes go, seen from the UAV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// From the UAV (to the BS, or to the simulated world).
    Up,
    /// To the UAV.
    Down,
    /// Neither: between the BS, the world and the launcher.
    Neither,
}

/// Who receives a service's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Audience {
    /// One agent's own service.
    Agent(usize),
    /// The world's one reports service, carrying every passive UAV's reports.
    Passive,
    /// One message that every agent reads.
    Broadcast,
    /// No agent.
    Nobody,
}

/// What a service is: its name without the agent, its direction, whether a real
/// deployment has it (the UAV–BS link) or only the simulation does, and how often it is
/// sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Kind {
    name: &'static str,
    direction: Direction,
    link: bool,
    per: Per,
    audience: Audience,
}

/// How often a service is sent, which says how its bytes count per update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Per {
    /// Every slot of every episode: `update_every` episodes' bytes per update.
    Slot,
    /// Every update round or epoch boundary: its bytes over the updates.
    Update,
    /// Once per training episode (the acting split's values): `update_every` messages'
    /// bytes per update.
    TrainingEpisode,
}

fn classify(service: &str) -> Kind {
    let kind = |name, direction, link, per, audience| Kind {
        name,
        direction,
        link,
        per,
        audience,
    };
    use Direction::*;
    use Per::*;
    let (head, rest) = service.split_once('/').unwrap_or((service, ""));
    let index = |k: &str| k.parse::<usize>().ok().map(Audience::Agent);
    // `tensors/<k>`, `acting/<k>`, `grads/<k>`, `obs/<k>`, `action/<k>` are an agent's
    // own; `status/agent/<k>` and `control/agent/<k>` its membership.
    let own = index(rest);
    let member = rest.strip_prefix("agent/").and_then(index);
    match (head, own, member, rest) {
        ("tensors", Some(a), _, _) => kind("tensors", Up, true, Update, a),
        ("acting", Some(a), _, _) => kind("acting", Up, true, TrainingEpisode, a),
        ("grads", Some(a), _, _) => kind("grads", Down, true, Update, a),
        ("obs", Some(a), _, _) => kind("obs", Down, false, Slot, a),
        ("action", Some(a), _, _) => kind("action", Up, false, Slot, a),
        ("status", _, Some(a), _) => kind("status", Up, true, Update, a),
        ("control", _, Some(a), _) => kind("control", Down, true, Update, a),
        ("update", _, _, "") => kind("update", Down, true, Update, Audience::Broadcast),
        ("reports", _, _, "") => kind("reports", Up, true, Slot, Audience::Passive),
        ("estimate", _, _, "") => kind("estimate", Down, true, Slot, Audience::Broadcast),
        ("control", _, _, "world") => kind("control/world", Neither, false, Slot, Audience::Nobody),
        ("status", _, _, "world") => kind("status/world", Neither, false, Update, Audience::Nobody),
        ("progress", _, _, "") => kind("progress", Neither, false, Update, Audience::Nobody),
        _ => kind("other", Neither, false, Update, Audience::Nobody),
    }
}

/// One service's bytes per update, for one agent that uses it (the mean over them).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServiceCost {
    pub service: String,
    pub direction: Direction,
    /// Whether a real deployment sends it over the UAV–BS link.
    pub link: bool,
    pub header_bytes: f64,
    pub payload_bytes: f64,
}

impl ServiceCost {
    pub fn bytes(&self) -> f64 {
        self.header_bytes + self.payload_bytes
    }
}

/// One agent's bytes per update on the UAV–BS link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AgentLoad {
    pub up_bytes: f64,
    /// Broadcasts included.
    pub down_bytes: f64,
}

/// A rate model and what it gives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateModel {
    pub name: &'static str,
    /// bit/s; `None` when the run does not hold what it needs.
    pub rate_bps: Option<f64>,
    /// Seconds per update for the busiest agent, and for the band (every agent's traffic,
    /// each broadcast once).
    pub busiest_agent_s: Option<f64>,
    pub band_s: Option<f64>,
}

impl RateModel {
    /// Whether the band's air time per update fits in the time between two updates.
    pub fn fits(&self, interval_s: f64) -> Option<bool> {
        self.band_s.map(|s| s <= interval_s)
    }
}

/// Where the BS's and the agents' wall time went (`timing.csv`, summed over the epochs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WallShares {
    pub elapsed_s: f64,
    /// Shares of `elapsed_s`: the BS acting (the episodes), computing its update, waiting
    /// for the agents' forward halves, and of that wait the agents' compute (the slowest
    /// agent's) and the rest — the wire and the scheduling.
    pub acting: f64,
    pub bs_compute: f64,
    pub wait_agents: f64,
    pub agents_forward: f64,
    pub wire_and_scheduling: f64,
}

/// The whole report (its [`CommReport::text`] is what `armarl comm-report` prints).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CommReport {
    pub updates: u64,
    /// Episodes played, from the reports' messages; not a whole number when the counts hold
    /// the part of an episode a restarted cluster played again (`partial_episodes`).
    pub episodes: f64,
    pub partial_episodes: bool,
    /// `learning.update_every`: the training episodes (and their acting traffic) of one
    /// update.
    pub episodes_per_update: usize,
    pub agents: usize,
    pub episode_s: f64,
    /// The time between two updates, the budget of their air time: `episodes_per_update`
    /// episodes.
    pub update_interval_s: f64,
    /// UAV–BS services first, then the simulation's.
    pub services: Vec<ServiceCost>,
    pub per_agent: Vec<AgentLoad>,
    /// Every agent's link traffic per update, each broadcast counted once.
    pub band_bytes: f64,
    /// Header bytes' share of the link traffic.
    pub header_share: f64,
    pub rates: Vec<RateModel>,
    pub wall: Option<WallShares>,
}

/// The names of the rate models, in [`CommReport::rates`] order.
pub const RATE_MODELS: [&str; 3] = [
    "deadline rate D/ζ (worst case)",
    "Shannon B·log2(1+γ) at the run's SINRs",
    "practical uplink (3GPP TR 36.942 A.2)",
];

impl CommReport {
    /// The report of the run in `dir` from its `comm.csv`, `config.toml`, `final_eval.csv`
    /// (the link's spectral efficiencies) and `timing.csv`.
    pub fn of_run(dir: &Path) -> anyhow::Result<Self> {
        let files = RunDir::new(dir);
        let c = RunConfig::load(&files.config())
            .with_context(|| format!("loading {}", files.config().display()))?;
        let lines = read_comm_csv(&files.comm())?;
        let efficiency = match files.final_eval().exists() {
            true => {
                let e = crate::references::read_final_evaluation(dir)?.diagnostics;
                (e.shannon_bps_hz, e.cellular_bps_hz)
            }
            false => (f64::NAN, f64::NAN),
        };
        let wall = match files.timing().exists() {
            true => Some(read_wall(&files.timing())?),
            false => None,
        };
        Ok(Self::new(&c, &lines, efficiency, wall))
    }

    /// The report from a run's counts; `efficiency` is the link's mean spectral efficiency
    /// (bit/s/Hz) by Shannon and by the practical uplink (NaN: not measured).
    pub fn new(
        c: &RunConfig,
        lines: &[CommRow],
        efficiency: (f64, f64),
        wall: Option<WallShares>,
    ) -> Self {
        let agents = c.uav_count();
        let slots = c.motion.episode_slots as u64;
        let (updates, episodes) = updates_and_episodes(lines, slots);
        // Each update round follows `update_every` training episodes.
        let every = c.learning.update_every as f64;
        let mut tally = Tally::new(agents);
        for l in lines {
            let k = classify(&l.service);
            let per = match (k.per, updates, episodes) {
                (Per::Slot, _, e) if e > 0.0 => every / e,
                (Per::TrainingEpisode, _, _) if l.messages > 0 => every / l.messages as f64,
                (Per::Update, u, _) if u > 0 => 1.0 / u as f64,
                _ => 0.0,
            };
            tally.add(
                &k,
                l.header_bytes as f64 * per,
                l.payload_bytes as f64 * per,
            );
        }
        let rate_of = |efficiency: f64| {
            (efficiency.is_finite() && efficiency > 0.0)
                .then_some(c.report.bandwidth_hz * efficiency)
        };
        let rates = [
            Some(link_rate_bps(c)),
            rate_of(efficiency.0),
            rate_of(efficiency.1),
        ];
        let busiest = tally
            .per_agent
            .iter()
            .map(|l| l.up_bytes + l.down_bytes)
            .fold(0.0, f64::max);
        let band_bytes = tally.band_bytes;
        let rates = RATE_MODELS
            .iter()
            .zip(rates)
            .map(|(&name, rate)| RateModel {
                name,
                rate_bps: rate,
                busiest_agent_s: rate.map(|r| busiest * 8.0 / r),
                band_s: rate.map(|r| band_bytes * 8.0 / r),
            })
            .collect();
        Self {
            updates,
            episodes,
            partial_episodes: episodes.fract() != 0.0,
            episodes_per_update: c.learning.update_every,
            agents,
            episode_s: slots as f64 * c.motion.slot_s,
            update_interval_s: every * slots as f64 * c.motion.slot_s,
            header_share: if band_bytes > 0.0 {
                tally.header_bytes / band_bytes
            } else {
                0.0
            },
            services: tally.services(),
            per_agent: tally.per_agent,
            band_bytes,
            rates,
            wall,
        }
    }

    /// A service's row by name.
    pub fn service(&self, name: &str) -> Option<&ServiceCost> {
        self.services.iter().find(|s| s.service == name)
    }

    /// The report as `armarl comm-report` prints it and `summary.txt` keeps it.
    pub fn text(&self) -> String {
        let mut t = format!(
            "communication per update ({} updates, {} episodes played; an update follows every {} training episode{})\n",
            self.updates,
            self.episodes,
            self.episodes_per_update,
            if self.episodes_per_update == 1 {
                ""
            } else {
                "s"
            }
        );
        if self.partial_episodes {
            t.push_str(
                "  (the counts hold parts of episodes played again after a restart: per episode, the means over all the work done)\n",
            );
        }
        self.services_text(&mut t);
        self.air_time_text(&mut t);
        if let Some(w) = &self.wall {
            let _ = writeln!(
                t,
                "wall time ({:.1} s, timing.csv): acting {:.1} %, the BS computing updates {:.1} %, waiting for the agents {:.1} % (their forward halves {:.1} %, the wire and scheduling {:.1} %)",
                w.elapsed_s,
                100.0 * w.acting,
                100.0 * w.bs_compute,
                100.0 * w.wait_agents,
                100.0 * w.agents_forward,
                100.0 * w.wire_and_scheduling
            );
        }
        t
    }

    /// The services' table, each agent's load and the band's.
    fn services_text(&self, t: &mut String) {
        let _ = writeln!(
            t,
            "  bytes per update for one agent (a broadcast counts in full for each agent; the reports are shared by the passive UAVs):"
        );
        let _ = writeln!(
            t,
            "  {:<14} {:<9} {:>12} {:>12} {:>12}  sent by a deployment?",
            "service", "direction", "header", "payload", "total"
        );
        for s in &self.services {
            let direction = match s.direction {
                Direction::Up => "up",
                Direction::Down => "down",
                Direction::Neither => "-",
            };
            let link = if s.link {
                "yes, UAV-BS link"
            } else {
                "no, simulation only"
            };
            let _ = writeln!(
                t,
                "  {:<14} {direction:<9} {:>12.0} {:>12.0} {:>12.0}  {link}",
                s.service,
                s.header_bytes,
                s.payload_bytes,
                s.bytes(),
            );
        }
        for (k, l) in self.per_agent.iter().enumerate() {
            let _ = writeln!(
                t,
                "  agent {k} on the link: up {:.1} kB, down {:.1} kB per update",
                l.up_bytes / 1e3,
                l.down_bytes / 1e3
            );
        }
        let _ = writeln!(
            t,
            "  the band: {:.1} kB per update (every agent's link traffic, each broadcast once; headers {:.2} %)",
            self.band_bytes / 1e3,
            100.0 * self.header_share
        );
    }

    /// Each rate model's air time against the time between two updates.
    fn air_time_text(&self, t: &mut String) {
        let (k, budget) = (self.episodes_per_update, self.update_interval_s);
        let _ = match k {
            1 => writeln!(
                t,
                "air time per update against the episode's {budget:.1} s:"
            ),
            _ => writeln!(
                t,
                "air time per update against the {k} episodes between two updates ({budget:.1} s):"
            ),
        };
        for r in &self.rates {
            let (Some(rate), Some(agent), Some(band)) = (r.rate_bps, r.busiest_agent_s, r.band_s)
            else {
                let _ = writeln!(
                    t,
                    "  {:<40} not measured (final_eval.csv lacks the link's efficiency, or it was 0)",
                    r.name
                );
                continue;
            };
            let verdict = if band <= budget {
                "fits".to_string()
            } else if k == 1 {
                format!("{:.1}× the episode", band / budget)
            } else {
                format!("{:.1}× the time between updates", band / budget)
            };
            let _ = writeln!(
                t,
                "  {:<40} {:>10.1} kbit/s   busiest agent {agent:>9.1} s   all agents {band:>9.1} s   {verdict}",
                r.name,
                rate / 1e3,
            );
        }
    }
}

/// The number of update rounds (`update` messages) and of episodes played (the `reports`
/// service sends a begin message and one per slot each episode; a cluster started again
/// after a failure plays the failed epoch's episodes again, so their count can hold a part
/// of one).
fn updates_and_episodes(lines: &[CommRow], slots: u64) -> (u64, f64) {
    let count = |name: &str| {
        lines
            .iter()
            .filter(|l| l.service == name)
            .map(|l| l.messages)
            .sum::<u64>()
    };
    let reports = count("reports");
    (count("update"), reports as f64 / (slots + 1) as f64)
}

/// The services' bytes per update as they are added up line by line.
struct Tally {
    agents: usize,
    /// Summed over each service's lines, with how many lines.
    rows: Vec<(ServiceCost, u64)>,
    per_agent: Vec<AgentLoad>,
    band_bytes: f64,
    header_bytes: f64,
}

impl Tally {
    fn new(agents: usize) -> Self {
        let idle = AgentLoad {
            up_bytes: 0.0,
            down_bytes: 0.0,
        };
        Self {
            agents,
            rows: Vec::new(),
            per_agent: vec![idle; agents],
            band_bytes: 0.0,
            header_bytes: 0.0,
        }
    }

    /// One line of `comm.csv`, `h` and `p` its header and payload bytes per update.
    fn add(&mut self, k: &Kind, h: f64, p: f64) {
        let agents = self.agents;
        let passive = agents.saturating_sub(1).max(1);
        // Who pays: one agent, each passive UAV its share, or every agent in full.
        let (receivers, share): (Vec<usize>, f64) = match k.audience {
            Audience::Agent(a) if a < agents => (vec![a], 1.0),
            Audience::Passive => ((1..agents).collect(), 1.0 / passive as f64),
            Audience::Broadcast => ((0..agents).collect(), 1.0),
            _ => (Vec::new(), 1.0),
        };
        if k.link {
            self.band_bytes += h + p;
            self.header_bytes += h;
            for &a in &receivers {
                let load = &mut self.per_agent[a];
                match k.direction {
                    Direction::Up => load.up_bytes += (h + p) * share,
                    _ => load.down_bytes += (h + p) * share,
                }
            }
        }
        // A service's row: the mean over its agents' lines, a passive UAV's share of the
        // reports, a broadcast in full.
        let (h, p) = (h * share, p * share);
        match self.rows.iter_mut().find(|(s, _)| s.service == k.name) {
            Some((s, n)) => {
                s.header_bytes += h;
                s.payload_bytes += p;
                *n += 1;
            }
            None => self.rows.push((
                ServiceCost {
                    service: k.name.to_string(),
                    direction: k.direction,
                    link: k.link,
                    header_bytes: h,
                    payload_bytes: p,
                },
                1,
            )),
        }
    }

    /// The services' rows, the link's first.
    fn services(&self) -> Vec<ServiceCost> {
        let mut v: Vec<ServiceCost> = self
            .rows
            .iter()
            .map(|(s, n)| ServiceCost {
                header_bytes: s.header_bytes / *n as f64,
                payload_bytes: s.payload_bytes / *n as f64,
                ..s.clone()
            })
            .collect();
        v.sort_by_key(|s| !s.link);
        v
    }
}

/// The wall-time shares from `timing.csv`.
fn read_wall(path: &Path) -> anyhow::Result<WallShares> {
    use armarl_bs_coordinator::role::TIMING_HEADER;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = match lines.next() {
        Some(h) if h == TIMING_HEADER => h.split(',').collect(),
        _ => bail!("{} does not begin with `{TIMING_HEADER}`", path.display()),
    };
    let mut sums = vec![0.0; header.len()];
    for (i, line) in lines.enumerate() {
        let v: Vec<f64> = line
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("{} line {}: `{line}`", path.display(), i + 2))?;
        if v.len() != header.len() {
            bail!("{} line {}: `{line}`", path.display(), i + 2);
        }
        for (s, x) in sums.iter_mut().zip(v) {
            *s += x;
        }
    }
    let get = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .map_or(0.0, |i| sums[i])
    };
    let elapsed = get("elapsed_s");
    let share = |v: f64| if elapsed > 0.0 { v / elapsed } else { 0.0 };
    let (wait, forward) = (get("wait_agents_s"), get("agent_forward_s"));
    Ok(WallShares {
        elapsed_s: elapsed,
        acting: share(get("acting_s")),
        bs_compute: share(get("bs_compute_s")),
        wait_agents: share(wait),
        agents_forward: share(forward.min(wait)),
        wire_and_scheduling: share((wait - forward).max(0.0)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(service: &str, messages: u64, header: u64, payload: u64) -> CommRow {
        CommRow {
            service: service.into(),
            from: String::new(),
            to: String::new(),
            messages,
            header_bytes: header,
            payload_bytes: payload,
        }
    }

    /// Two episodes of the default config's 25 slots and one update, five agents.
    fn lines() -> Vec<CommRow> {
        let mut v = vec![
            line("reports", 52, 5200, 4000),
            line("estimate", 50, 1000, 0),
            line("update", 1, 32, 256),
            line("progress", 3, 300, 0),
        ];
        for k in 0..5 {
            v.push(line(&format!("tensors/{k}"), 1, 40, 1000));
            v.push(line(&format!("grads/{k}"), 1, 48, 500));
            v.push(line(&format!("obs/{k}"), 50, 2000, 400 * (k as u64 + 1)));
        }
        v
    }

    #[test]
    fn traffic_is_counted_per_update_broadcasts_once_on_the_band_and_reports_per_passive_uav() {
        let c = RunConfig::default_preset();
        let r = CommReport::new(&c, &lines(), (0.5, 0.2), None);
        assert_eq!((r.updates, r.episodes, r.agents), (1, 2.0, 5));
        assert!(!r.partial_episodes);
        // Per slot services count per episode: half of two episodes' bytes.
        let reports = r.service("reports").unwrap();
        assert_eq!(
            (reports.header_bytes, reports.payload_bytes),
            (650.0, 500.0)
        );
        assert_eq!(r.service("estimate").unwrap().bytes(), 500.0);
        // An agent's own services: the mean over the agents.
        assert_eq!(r.service("obs").unwrap().payload_bytes, 600.0);
        assert!(!r.service("obs").unwrap().link);
        // Agent 0 sends its tensors; a passive UAV adds its share of the reports.
        assert_eq!(r.per_agent[0].up_bytes, 1040.0);
        assert_eq!(r.per_agent[1].up_bytes, 1040.0 + 1150.0);
        // Down: its gradients and, in full, the estimates and the update request.
        assert_eq!(r.per_agent[0].down_bytes, 548.0 + 500.0 + 288.0);
        // The band: every agent's tensors and gradients, the reports, each broadcast once.
        let band = 5.0 * (1040.0 + 548.0) + 4600.0 + 500.0 + 288.0;
        assert_eq!(r.band_bytes, band);
        // Air time: bits over each rate; Shannon's rate is B times the efficiency.
        let shannon = &r.rates[1];
        assert_eq!(shannon.rate_bps, Some(c.report.bandwidth_hz * 0.5));
        assert_eq!(
            shannon.band_s,
            Some(band * 8.0 / (c.report.bandwidth_hz * 0.5))
        );
        assert_eq!(
            r.rates[0].fits(r.update_interval_s),
            Some(band * 8.0 / link_rate_bps(&c) <= 25.0)
        );
        assert!(r.text().contains("air time per update"));
    }

    #[test]
    fn an_unmeasured_link_and_the_part_of_an_episode_played_again_are_said_so() {
        let c = RunConfig::default_preset();
        let r = CommReport::new(&c, &lines(), (f64::NAN, f64::NAN), None);
        assert_eq!(r.rates[1].rate_bps, None);
        assert!(r.text().contains("not measured"), "{}", r.text());
        // A restarted cluster played the first slots of an episode twice.
        let mut again = lines();
        again[0].messages = 60;
        let r = CommReport::new(&c, &again, (0.5, 0.2), None);
        assert!(r.partial_episodes && (r.episodes - 60.0 / 26.0).abs() < 1e-12);
        assert!(
            r.text().contains("played again after a restart"),
            "{}",
            r.text()
        );
    }
}
