//! The BS's inputs of recorded episodes as a CSV file, for estimators outside armarl to run
//! on the very slots armarl's estimators saw (`examples/estimators.rs --write-streams`,
//! `experiments/stonesoup/`), with the truth kept apart for scoring and each of armarl's
//! estimates beside it.
//!
//! One row per slot of an episode, the episode's rows in slot order. The columns, in order
//! (`N` passive UAVs, `k = 1..N`; positions in metres, the world's frame):
//!
//! | columns | what |
//! | --- | --- |
//! | `trajectory`, `speed_mps` | the point: the target's path and speed |
//! | `policy`, `seed` | the reference policy that flew the UAVs, the run's seed |
//! | `episodes`, `episode` | `final` (the run's final episodes) or `train`, and the episode's index in that stream |
//! | `slot`, `time_s` | slot t and its time `t·Δt` |
//! | `prior_x/y/z` | the BS's starting guess of the target's position (the passive UAVs' centroid at slot 0) |
//! | `prior_position_std_m`, `prior_velocity_std_mps` | the prior's standard deviation per axis: position about the guess, velocity about 0 |
//! | `active_x/y/z` | the active UAV's position at the slot |
//! | `uavk_x/y/z` | passive UAV k's position at the slot |
//! | `uavk_delivered` | 1 if its report met the deadline and reached the BS, else 0 |
//! | `uavk_range_m`, `uavk_sigma_m` | the delivered report's measured bistatic range `m̂_k` and its σ_k; empty when not delivered |
//! | `truth_x/y/z`, `truth_floor_mse_m2` | **truth, for scoring only**: the target's position and the world's floor at the slot |
//! | `est_NAME_x/y/z` | armarl estimator NAME's estimate of the slot, one triple per estimator |
//!
//! A report's range is `‖u−q_0‖ + ‖u−q_k‖ + e_k`, `e_k ~ N(0, σ_k²)`, with q_0 the active
//! UAV and q_k the passive one. Numbers are written in Rust's shortest form that reads back
//! to the same `f64`. [`read`] is the format's reader.

use std::io::Write;

use armarl_sim_world::{SlotOutcome, Vec3};

/// The prefix of the columns that only scoring may read.
pub const TRUTH: &str = "truth_";

/// One recorded episode of one point.
#[derive(Debug, Clone)]
pub struct Episode<'a> {
    pub trajectory: &'a str,
    pub speed_mps: f64,
    pub policy: &'a str,
    pub seed: u64,
    /// `final` or `train`.
    pub episodes: &'a str,
    pub episode: u64,
    pub slot_s: f64,
    /// The BS's starting guess, and the prior's spread per axis.
    pub prior: Vec3,
    pub prior_position_std_m: f64,
    pub prior_velocity_std_mps: f64,
    pub slots: &'a [SlotOutcome],
}

/// Why a file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum StreamsError {
    #[error("estimator name {0:?}: use letters, digits and _ . + - only")]
    Name(String),
    #[error("{0}")]
    Shape(String),
    #[error("line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

fn axes(prefix: &str) -> [String; 3] {
    ["x", "y", "z"].map(|a| format!("{prefix}_{a}"))
}

/// The header's columns for `passive` passive UAVs and the estimators `names`.
pub fn columns(passive: usize, names: &[String]) -> Vec<String> {
    let mut c: Vec<String> = [
        "trajectory",
        "speed_mps",
        "policy",
        "seed",
        "episodes",
        "episode",
        "slot",
        "time_s",
    ]
    .map(String::from)
    .into();
    c.extend(axes("prior"));
    c.extend([
        "prior_position_std_m".into(),
        "prior_velocity_std_mps".into(),
    ]);
    c.extend(axes("active"));
    for k in 1..=passive {
        c.extend(axes(&format!("uav{k}")));
        c.extend(["delivered", "range_m", "sigma_m"].map(|s| format!("uav{k}_{s}")));
    }
    c.extend(axes("truth"));
    c.push(format!("{TRUTH}floor_mse_m2"));
    for n in names {
        c.extend(axes(&format!("est_{n}")));
    }
    c
}

/// Whether every estimator name can head a column: letters, digits and `_ . + -`.
pub fn check_names(names: &[String]) -> Result<(), StreamsError> {
    match names.iter().find(|n| {
        n.is_empty()
            || !n
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_.+-".contains(c))
    }) {
        Some(bad) => Err(StreamsError::Name(bad.clone())),
        None => Ok(()),
    }
}

/// Writes the streams: the header first, then [`Self::episode`] per episode.
pub struct Writer<W: Write> {
    out: W,
    passive: usize,
    names: usize,
}

impl<W: Write> Writer<W> {
    /// A file of episodes with `passive` passive UAVs and the estimates of `names`.
    pub fn new(mut out: W, passive: usize, names: &[String]) -> Result<Self, StreamsError> {
        check_names(names)?;
        writeln!(out, "{}", columns(passive, names).join(","))?;
        Ok(Self {
            out,
            passive,
            names: names.len(),
        })
    }

    /// One episode's rows; `estimates[i][t]` is estimator i's estimate of slot t.
    pub fn episode(
        &mut self,
        e: &Episode<'_>,
        estimates: &[Vec<Vec3>],
    ) -> Result<(), StreamsError> {
        let bad = StreamsError::Shape;
        if estimates.len() != self.names || estimates.iter().any(|s| s.len() != e.slots.len()) {
            return Err(bad("one estimate per estimator and slot".into()));
        }
        for (t, out) in e.slots.iter().enumerate() {
            if out.reports.len() != self.passive {
                return Err(bad(format!(
                    "slot {t} has {} reports for {} passive UAVs",
                    out.reports.len(),
                    self.passive
                )));
            }
            let mut row: Vec<String> = vec![
                e.trajectory.into(),
                e.speed_mps.to_string(),
                e.policy.into(),
                e.seed.to_string(),
                e.episodes.into(),
                e.episode.to_string(),
                out.slot.to_string(),
                (out.slot as f64 * e.slot_s).to_string(),
            ];
            let v3 = |row: &mut Vec<String>, v: &Vec3| row.extend(v.iter().map(f64::to_string));
            v3(&mut row, &e.prior);
            row.push(e.prior_position_std_m.to_string());
            row.push(e.prior_velocity_std_mps.to_string());
            v3(&mut row, &out.active_position);
            for r in &out.reports {
                v3(&mut row, &r.position);
                row.push(u8::from(r.delivered).to_string());
                if r.delivered {
                    row.extend([r.estimate_m.to_string(), r.sigma_m.to_string()]);
                } else {
                    row.extend([String::new(), String::new()]);
                }
            }
            v3(&mut row, &out.truth);
            row.push(out.geometry.floor_mse_m2.to_string());
            for s in estimates {
                v3(&mut row, &s[t]);
            }
            writeln!(self.out, "{}", row.join(","))?;
        }
        Ok(())
    }

    pub fn finish(mut self) -> Result<W, StreamsError> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A passive UAV at one slot as the file has it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uav {
    pub position: Vec3,
    /// The delivered report's `(range_m, sigma_m)`; `None` when it missed the deadline.
    pub report: Option<(f64, f64)>,
}

/// One row read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub trajectory: String,
    pub speed_mps: f64,
    pub policy: String,
    pub seed: u64,
    pub episodes: String,
    pub episode: u64,
    pub slot: usize,
    pub time_s: f64,
    pub prior: Vec3,
    pub prior_position_std_m: f64,
    pub prior_velocity_std_mps: f64,
    pub active: Vec3,
    pub uavs: Vec<Uav>,
    pub truth: Vec3,
    pub truth_floor_mse_m2: f64,
    /// Each estimator's name and estimate, in the file's order.
    pub estimates: Vec<(String, Vec3)>,
}

/// Reads a streams file; an error names the line and the column.
pub fn read(text: &str) -> Result<Vec<Row>, StreamsError> {
    let mut lines = text.lines().enumerate();
    let err = |line: usize, message: String| StreamsError::Line {
        line: line + 1,
        message,
    };
    let (_, header) = lines.next().ok_or_else(|| err(0, "no header".into()))?;
    let header: Vec<&str> = header.split(',').collect();
    let passive = header
        .iter()
        .filter(|h| h.starts_with("uav") && h.ends_with("_delivered"))
        .count();
    let names: Vec<String> = header
        .iter()
        .filter_map(|h| h.strip_prefix("est_")?.strip_suffix("_x"))
        .map(String::from)
        .collect();
    if header != columns(passive, &names) {
        return Err(err(0, "the header is not a streams file's".into()));
    }
    lines
        .filter(|(_, l)| !l.is_empty())
        .map(|(i, l)| {
            let cells: Vec<&str> = l.split(',').collect();
            if cells.len() != header.len() {
                return Err(err(
                    i,
                    format!("{} cells, {} columns", cells.len(), header.len()),
                ));
            }
            let mut cursor = Cursor {
                cells: &cells,
                header: &header,
                at: 0,
                line: i,
            };
            let trajectory = cursor.text();
            let speed_mps = cursor.f64()?;
            let policy = cursor.text();
            let seed = cursor.int()?;
            let episodes = cursor.text();
            let episode = cursor.int()?;
            let slot = cursor.int()? as usize;
            let time_s = cursor.f64()?;
            let prior = cursor.vec3()?;
            let prior_position_std_m = cursor.f64()?;
            let prior_velocity_std_mps = cursor.f64()?;
            let active = cursor.vec3()?;
            let mut uavs = Vec::with_capacity(passive);
            for _ in 0..passive {
                let position = cursor.vec3()?;
                let delivered = cursor.int()?;
                let report = match delivered {
                    1 => Some((cursor.f64()?, cursor.f64()?)),
                    0 => {
                        for _ in 0..2 {
                            if !cursor.text().is_empty() {
                                return Err(cursor
                                    .error("a report that was not delivered has no range or σ"));
                            }
                        }
                        None
                    }
                    _ => return Err(cursor.error("delivered is 0 or 1")),
                };
                uavs.push(Uav { position, report });
            }
            let truth = cursor.vec3()?;
            let truth_floor_mse_m2 = cursor.f64()?;
            let estimates = names
                .iter()
                .map(|n| Ok((n.clone(), cursor.vec3()?)))
                .collect::<Result<_, StreamsError>>()?;
            Ok(Row {
                trajectory,
                speed_mps,
                policy,
                seed,
                episodes,
                episode,
                slot,
                time_s,
                prior,
                prior_position_std_m,
                prior_velocity_std_mps,
                active,
                uavs,
                truth,
                truth_floor_mse_m2,
                estimates,
            })
        })
        .collect()
}

/// The cells of one row, read in the header's order.
struct Cursor<'a> {
    cells: &'a [&'a str],
    header: &'a [&'a str],
    at: usize,
    line: usize,
}

impl Cursor<'_> {
    fn text(&mut self) -> String {
        self.at += 1;
        self.cells[self.at - 1].to_string()
    }

    /// An error at the cell read last, naming its column.
    fn error(&self, message: &str) -> StreamsError {
        let at = self.at.max(1) - 1;
        StreamsError::Line {
            line: self.line + 1,
            message: format!("{} = {:?}: {message}", self.header[at], self.cells[at]),
        }
    }

    fn f64(&mut self) -> Result<f64, StreamsError> {
        let t = self.text();
        t.parse().map_err(|_| self.error("not a number"))
    }

    fn int(&mut self) -> Result<u64, StreamsError> {
        let t = self.text();
        t.parse().map_err(|_| self.error("not a whole number"))
    }

    fn vec3(&mut self) -> Result<Vec3, StreamsError> {
        Ok(Vec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
}
