//! An experiment's results: the seeds aggregated per point (`aggregate.csv` per epoch for
//! a curve, `final.csv` per series and x, from each run's final evaluation), the figure as
//! PNG and SVG with 95% intervals and the reference policies (random, straight, heuristic,
//! oracle) as lines, the score, and the paper's claims measured (`claims.csv`, `claims.md`).
//! The Theorem-1 floor stays in `final.csv`, off the plot: no policy of this world can
//! reach it within an episode.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, anyhow};
use armarl_bs_coordinator::episode::{Reference, eval_ids, final_ids, reference_totals, score};
use armarl_bs_coordinator::positioning::floor_mse;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::plot::{Figure, metrics_column, save_png_and_svg};

use super::spec::{Kind, Point, Spec, show};
use super::stats::{Summary, group};

/// Each point's `(seed, final value)`s, keyed by `(series, x)`.
pub type Finals = BTreeMap<(usize, Option<usize>), Vec<(u64, f64)>>;

/// Everything the figure and the tables are drawn from.
#[derive(Debug, Clone, Default)]
pub struct Stats {
    /// `(series, epoch)` → over the seeds (curves).
    pub per_epoch: BTreeMap<(usize, usize), Summary>,
    /// `(series, x)` → the seeds' final values.
    pub finals: Finals,
    /// `(series, x)` → the reference policies' values and the floor.
    pub references: BTreeMap<(usize, Option<usize>), References>,
    /// `(series, x)` → the seeds' scores (0 = straight, 1 = oracle).
    pub scores: Finals,
    /// Runs whose results are missing.
    pub missing: usize,
}

/// The policies drawn as lines, in [`References::values`] order.
pub const LINES: [Reference; 4] = [
    Reference::Random,
    Reference::Straight,
    Reference::Heuristic,
    Reference::Oracle,
];

/// The reference policies of one point on its final evaluation episodes, in the spec's
/// metric, and the MSEs the score is measured between.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct References {
    /// Random, straight, heuristic, oracle ([`LINES`]).
    pub values: [f64; 4],
    /// The same policies on the episodes the figure plots: a curve's points are the
    /// per-epoch evaluations (`epochs.eval_episodes` episodes), a sweep's the final
    /// evaluation's. The MSE is heavy-tailed (a slot with two reports or fewer can cost
    /// thousands of m²), so a few episodes seldom hold one: a line drawn from other
    /// episodes than the curve's would not be level with it.
    pub lines: [f64; 4],
    pub straight_mse: f64,
    pub oracle_mse: f64,
    /// Theorem 1 at Prop. 1's geometry (tables only).
    pub floor: f64,
}

fn references(spec: &Spec, p: &Point) -> anyhow::Result<References> {
    let mut values = [f64::NAN; 4];
    let mut lines = [f64::NAN; 4];
    let (mut straight_mse, mut oracle_mse) = (f64::NAN, f64::NAN);
    for ((v, line), r) in values.iter_mut().zip(lines.iter_mut()).zip(LINES) {
        let t = reference_totals(&p.config, r, final_ids(&p.config))
            .with_context(|| format!("evaluating the {} policy", r.name()))?;
        *v = in_metric(spec, t.mse_m2(), t.mean_error_m());
        *line = match spec.kind {
            Kind::Sweep => *v,
            Kind::Curve => {
                let t = reference_totals(&p.config, r, eval_ids(&p.config))
                    .with_context(|| format!("evaluating the {} policy", r.name()))?;
                in_metric(spec, t.mse_m2(), t.mean_error_m())
            }
        };
        match r {
            Reference::Straight => straight_mse = t.mse_m2(),
            Reference::Oracle => oracle_mse = t.mse_m2(),
            _ => {}
        }
    }
    let floor = floor_mse(&p.config).unwrap_or(f64::NAN);
    Ok(References {
        values,
        lines,
        straight_mse,
        oracle_mse,
        // An error in metres: Theorem 1's error, the root of its MSE.
        floor: if spec.metric == "mse_m2" {
            floor
        } else {
            floor.sqrt()
        },
    })
}

/// A run's final value in the spec's metric and its MSE, from its final evaluation
/// (`final_eval.csv`); `None` for a run that has none.
fn final_value(spec: &Spec, run: &Path) -> anyhow::Result<Option<(f64, f64)>> {
    if !run.join(armarl_protocol::run_dir::FINAL_EVAL).exists() {
        return Ok(None);
    }
    let e = crate::references::read_final_evaluation(run)?;
    Ok(Some((in_metric(spec, e.mse_m2, e.mean_error_m), e.mse_m2)))
}

/// A value in the spec's metric from an MSE and a mean error (the spec allows `mse_m2`,
/// `rmse_m` and `mean_error_m`).
fn in_metric(spec: &Spec, mse: f64, mean_error: f64) -> f64 {
    match spec.metric.as_str() {
        "mse_m2" => mse,
        "rmse_m" => mse.sqrt(),
        _ => mean_error,
    }
}

/// Reads every finished run of the spec.
pub fn aggregate(spec: &Spec, points: &[Point], dir: &Path) -> anyhow::Result<Stats> {
    let mut stats = Stats::default();
    let mut curves: Vec<((usize, usize), f64)> = Vec::new();
    for p in points {
        let key = (p.series, p.x);
        if let std::collections::btree_map::Entry::Vacant(e) = stats.references.entry(key) {
            e.insert(references(spec, p)?);
        }
        let run = dir.join(&p.hash);
        let metrics = run.join(armarl_protocol::run_dir::METRICS);
        if !metrics.exists() {
            stats.missing += 1;
            continue;
        }
        let Some((fin, mse)) = final_value(spec, &run)? else {
            stats.missing += 1;
            continue;
        };
        let values = metrics_column(&metrics, &spec.metric)?;
        stats.finals.entry(key).or_default().push((p.seed, fin));
        let r = &stats.references[&key];
        stats
            .scores
            .entry(key)
            .or_default()
            .push((p.seed, score(mse, r.straight_mse, r.oracle_mse)));
        if spec.kind == Kind::Curve {
            curves.extend(
                values
                    .iter()
                    .enumerate()
                    .map(|(e, &v)| ((p.series, e + 1), v)),
            );
        }
    }
    stats.per_epoch = group(curves)
        .into_iter()
        .map(|(k, v)| (k, Summary::of(&v)))
        .collect();
    Ok(stats)
}

fn x_value(spec: &Spec, x: Option<usize>) -> String {
    match (&spec.sweep, x) {
        (Some(s), Some(i)) => show(&s.values[i]),
        _ => String::new(),
    }
}

fn x_number(spec: &Spec, x: Option<usize>) -> f64 {
    match (&spec.sweep, x) {
        (Some(s), Some(i)) => match &s.values[i] {
            toml::Value::Integer(v) => *v as f64,
            toml::Value::Float(v) => *v,
            _ => i as f64,
        },
        _ => 0.0,
    }
}

/// One measured claim.
#[derive(Debug, Clone)]
pub struct Measured {
    pub what: String,
    pub at: String,
    pub paper_percent: f64,
    /// `100 (a − b) / b` per seed, over the seeds both have.
    pub ours: Option<Summary>,
}

impl Measured {
    pub fn same_direction(&self) -> Option<bool> {
        self.ours
            .map(|s| s.mean.signum() == self.paper_percent.signum())
    }

    /// Whether the 95% interval excludes no difference.
    pub fn confident(&self) -> Option<bool> {
        self.ours
            .filter(|s| s.n > 1)
            .map(|s| s.ci_low > 0.0 || s.ci_high < 0.0)
    }
}

pub fn claims(spec: &Spec, stats: &Stats) -> Vec<Measured> {
    spec.claims
        .iter()
        .map(|c| {
            let index = |v: &toml::Value| spec.series.values.iter().position(|s| s == v);
            let x =
                c.at.as_ref()
                    .and_then(|at| spec.sweep.as_ref()?.values.iter().position(|v| v == at));
            let seeds = |s: Option<usize>| -> BTreeMap<u64, f64> {
                s.and_then(|s| stats.finals.get(&(s, x)))
                    .map(|v| v.iter().copied().collect())
                    .unwrap_or_default()
            };
            let (a, b) = (seeds(index(&c.series)), seeds(index(&c.versus)));
            let diffs: Vec<f64> = a
                .iter()
                .filter_map(|(seed, va)| b.get(seed).map(|vb| 100.0 * (va - vb) / vb))
                .collect();
            Measured {
                what: c.what.clone(),
                at: c.at.as_ref().map(show).unwrap_or_default(),
                paper_percent: c.paper_percent,
                ours: (!diffs.is_empty()).then(|| Summary::of(&diffs)),
            }
        })
        .collect()
}

fn f(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4}")
    } else {
        String::new()
    }
}

/// Writes the CSVs, the figure and the claims.
pub fn write_all(spec: &Spec, name: &str, dir: &Path, stats: &Stats) -> anyhow::Result<()> {
    let write = |file: &str, text: String| {
        let path = dir.join(file);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    if spec.kind == Kind::Curve {
        // The reference columns: the policies on the same evaluation episodes.
        let mut t = String::from(
            "series,label,epoch,n,mean,std,ci95_low,ci95_high,random,straight,heuristic,oracle\n",
        );
        for (&(s, e), v) in &stats.per_epoch {
            let r = stats.references.get(&(s, None)).map(|r| r.lines);
            let [random, straight, heuristic, oracle] = r.unwrap_or([f64::NAN; 4]);
            t.push_str(&format!(
                "{},{},{e},{},{},{},{},{},{},{},{},{}\n",
                show(&spec.series.values[s]),
                spec.series_label(s),
                v.n,
                f(v.mean),
                f(v.std),
                f(v.ci_low),
                f(v.ci_high),
                f(random),
                f(straight),
                f(heuristic),
                f(oracle)
            ));
        }
        write("aggregate.csv", t)?;
    }
    let x_key = spec.sweep.as_ref().map(|s| s.key.as_str()).unwrap_or("x");
    let mut t = format!(
        "series,label,{x_key},n,mean,std,ci95_low,ci95_high,score,score_ci95_low,score_ci95_high,random,straight,heuristic,oracle,floor\n"
    );
    let summary = |m: &Finals, key| {
        let values: Vec<f64> = m
            .get(&key)
            .map(|v: &Vec<(u64, f64)>| v.iter().map(|p| p.1).collect())
            .unwrap_or_default();
        (!values.is_empty()).then(|| Summary::of(&values))
    };
    for (&(s, x), r) in &stats.references {
        let v = summary(&stats.finals, (s, x));
        let sc = summary(&stats.scores, (s, x));
        let opt = |v: Option<Summary>, pick: fn(&Summary) -> f64| {
            v.map_or(String::new(), |v| f(pick(&v)))
        };
        t.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            show(&spec.series.values[s]),
            spec.series_label(s),
            x_value(spec, x),
            v.map_or(0, |v| v.n),
            opt(v, |v| v.mean),
            opt(v, |v| v.std),
            opt(v, |v| v.ci_low),
            opt(v, |v| v.ci_high),
            opt(sc, |v| v.mean),
            opt(sc, |v| v.ci_low),
            opt(sc, |v| v.ci_high),
            f(r.values[0]),
            f(r.values[1]),
            f(r.values[2]),
            f(r.values[3]),
            f(r.floor)
        ));
    }
    write("final.csv", t)?;
    let measured = claims(spec, stats);
    let mut csv = String::from(
        "claim,at,paper_percent,n,ours_percent,ci95_low,ci95_high,same_direction,ci_excludes_zero\n",
    );
    let mut md = String::from(
        "| claim | at | paper | ours (mean, 95% CI over seeds) | seeds | same direction | CI excludes 0 |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let yes = |b: Option<bool>| match b {
        Some(true) => "yes",
        Some(false) => "no",
        None => "—",
    };
    for m in &measured {
        let (n, mean, lo, hi) = m.ours.map_or((0, f64::NAN, f64::NAN, f64::NAN), |s| {
            (s.n, s.mean, s.ci_low, s.ci_high)
        });
        csv.push_str(&format!(
            "{},{},{},{n},{},{},{},{},{}\n",
            m.what,
            m.at,
            m.paper_percent,
            f(mean),
            f(lo),
            f(hi),
            yes(m.same_direction()),
            yes(m.confident())
        ));
        let ours = if n == 0 {
            "not run".to_string()
        } else if n == 1 {
            format!("{mean:+.1}%")
        } else {
            format!("{mean:+.1}% [{lo:+.1}, {hi:+.1}]")
        };
        md.push_str(&format!(
            "| {} | {} | {:+.1}% | {ours} | {n} | {} | {} |\n",
            m.what,
            if m.at.is_empty() { "final" } else { &m.at },
            m.paper_percent,
            yes(m.same_direction()),
            yes(m.confident())
        ));
    }
    write("claims.csv", csv)?;
    write("claims.md", md)?;
    save_png_and_svg(
        &ExperimentFigure { spec, stats },
        &dir.join(name),
        (900, 560),
    )
}

struct ExperimentFigure<'a> {
    spec: &'a Spec,
    stats: &'a Stats,
}

impl Figure for ExperimentFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (spec, stats) = (self.spec, self.stats);
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        area.fill(&WHITE).map_err(err)?;
        let series = spec.series.values.len();
        // Each series: (x, mean, low, high) in x order.
        let lines: Vec<Vec<(f64, f64, f64, f64)>> = (0..series)
            .map(|s| match spec.kind {
                Kind::Curve => stats
                    .per_epoch
                    .iter()
                    .filter(|((si, _), _)| *si == s)
                    .map(|(&(_, e), v)| (e as f64, v.mean, v.ci_low, v.ci_high))
                    .collect(),
                Kind::Sweep => stats
                    .finals
                    .iter()
                    .filter(|((si, _), _)| *si == s)
                    .map(|(&(_, x), v)| {
                        let v = Summary::of(&v.iter().map(|p| p.1).collect::<Vec<_>>());
                        (x_number(spec, x), v.mean, v.ci_low, v.ci_high)
                    })
                    .collect(),
            })
            .collect();
        let refs: Vec<(usize, f64, [f64; 4])> = stats
            .references
            .iter()
            .map(|(&(s, x), r)| (s, x_number(spec, x), r.lines))
            .collect();
        // A log axis: MSE spans orders of magnitude between a diverged episode, the schemes
        // and the oracle. Every value drawn is clamped into the range.
        let positive = |v: &f64| v.is_finite() && *v > 0.0;
        let all = || {
            lines
                .iter()
                .flatten()
                .flat_map(|p| [p.1, p.2, p.3])
                .chain(refs.iter().flat_map(|r| r.2))
                .filter(positive)
        };
        let y_max = all().fold(1e-9, f64::max) * 1.5;
        let y_min = all().fold(f64::INFINITY, f64::min).min(y_max / 10.0) * 0.7;
        let clamp = move |v: f64| {
            if v.is_finite() {
                v.clamp(y_min, y_max)
            } else {
                y_min
            }
        };
        let (x_min, x_max) = match spec.kind {
            Kind::Curve => (
                0.0,
                lines.iter().flatten().map(|p| p.0).fold(1.0, f64::max) + 0.5,
            ),
            Kind::Sweep => {
                let xs: Vec<f64> = (0..spec.sweep.as_ref().map_or(0, |s| s.values.len()))
                    .map(|i| x_number(spec, Some(i)))
                    .collect();
                let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let pad = ((hi - lo) * 0.05).max(0.01);
                (lo - pad, hi + pad)
            }
        };
        let x_label = match spec.kind {
            Kind::Curve => "Number of training epochs".to_string(),
            Kind::Sweep => spec
                .sweep
                .as_ref()
                .map(|s| {
                    if s.label.is_empty() {
                        s.key.clone()
                    } else {
                        s.label.clone()
                    }
                })
                .unwrap_or_default(),
        };
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!("{}: {}", spec.figure, spec.title),
                ("sans-serif", 20),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(x_min..x_max, (y_min..y_max).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(format!("{} (log scale)", spec.y_label))
            .y_label_formatter(&|y| {
                if *y >= 1e4 {
                    format!("{y:.0e}")
                } else if *y >= 1.0 {
                    format!("{y:.0}")
                } else {
                    format!("{y:.2}")
                }
            })
            .draw()
            .map_err(err)?;
        for (s, line) in lines.iter().enumerate() {
            let color = Palette99::pick(s).to_rgba();
            let band: Vec<(f64, f64)> = line
                .iter()
                .filter(|p| p.2.is_finite() && p.3.is_finite())
                .map(|p| (p.0, clamp(p.3)))
                .chain(
                    line.iter()
                        .rev()
                        .filter(|p| p.2.is_finite() && p.3.is_finite())
                        .map(|p| (p.0, clamp(p.2))),
                )
                .collect();
            if spec.kind == Kind::Curve && band.len() > 2 {
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        band,
                        color.mix(0.18).filled(),
                    )))
                    .map_err(err)?;
            }
            chart
                .draw_series(LineSeries::new(
                    line.iter().map(|p| (p.0, clamp(p.1))),
                    color.stroke_width(2),
                ))
                .map_err(err)?
                .label(spec.series_label(s))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            if spec.kind == Kind::Sweep {
                chart
                    .draw_series(line.iter().filter(|p| p.2.is_finite()).map(|p| {
                        ErrorBar::new_vertical(
                            p.0,
                            clamp(p.2),
                            clamp(p.1),
                            clamp(p.3),
                            color.stroke_width(1),
                            8,
                        )
                    }))
                    .map_err(err)?;
                chart
                    .draw_series(
                        line.iter()
                            .map(|p| Circle::new((p.0, p.1), 4, color.filled())),
                    )
                    .map_err(err)?;
            }
        }
        // The reference policies: one line each where every series shares them.
        for (pick, (what, dash)) in [
            ("random policy", 3u32),
            ("straight", 6),
            ("heuristic", 10),
            ("oracle", 16),
        ]
        .into_iter()
        .enumerate()
        {
            let value = |r: &(usize, f64, [f64; 4])| r.2[pick];
            let mut by_x: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
            for r in &refs {
                by_x.entry((r.1 * 1e6) as i64).or_default().push(value(r));
            }
            let shared = by_x.values().all(|v| {
                v.iter()
                    .all(|y| (y - v[0]).abs() <= 1e-9 * v[0].abs().max(1.0))
            });
            let groups: Vec<(String, Vec<(f64, f64)>)> = if shared {
                let pts: Vec<(f64, f64)> =
                    by_x.iter().map(|(x, v)| (*x as f64 / 1e6, v[0])).collect();
                vec![(what.to_string(), pts)]
            } else {
                (0..series)
                    .map(|s| {
                        let pts = refs
                            .iter()
                            .filter(|r| r.0 == s)
                            .map(|r| (r.1, value(r)))
                            .collect();
                        (format!("{what} ({})", spec.series_label(s)), pts)
                    })
                    .collect()
            };
            for (i, (label, mut pts)) in groups.into_iter().enumerate() {
                pts.retain(|p| p.1.is_finite());
                for p in pts.iter_mut() {
                    p.1 = clamp(p.1);
                }
                if pts.is_empty() {
                    continue;
                }
                if spec.kind == Kind::Curve || pts.len() == 1 {
                    let y = pts[0].1;
                    pts = vec![(x_min, y), (x_max, y)];
                }
                let base = match pick {
                    1 | 3 => BLACK,
                    _ => RGBColor(130, 130, 130),
                };
                let color = if shared {
                    base.to_rgba()
                } else {
                    Palette99::pick(i).to_rgba()
                };
                chart
                    .draw_series(DashedLineSeries::new(
                        pts,
                        dash,
                        dash / 2 + 2,
                        color.stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            }
        }
        chart
            .configure_series_labels()
            // Sweeps rise to the right; the space under them is empty on the log axis.
            .position(match spec.kind {
                Kind::Curve => SeriesLabelPosition::UpperRight,
                Kind::Sweep => SeriesLabelPosition::LowerRight,
            })
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}
