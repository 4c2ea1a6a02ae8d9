//! A traffic experiment (`kind = "traffic"`): how an update's bytes grow with one config
//! key (the batch B, the episode's slots T, the coordinator's history T_H, the χ size, the
//! number of UAVs), measured from each run's `comm.csv` and checked against the protocol's
//! sizes. It writes `growth.csv`, `growth.md` and `growth.png`/`.svg` into the experiment's
//! results folder.
//!
//! What is measured per update, on the band (every agent's link traffic, a broadcast
//! once): the update round's bytes — every agent's tensors (the exact split) or its acting
//! values of the `update_every` episodes before the round (the acting split), every agent's
//! gradients, and the update request — which the protocol fixes, and the whole link's
//! bytes, which add the per-slot reports and estimates and the epoch boundary's statuses.
//! The air time is at the deadline rate, the paper's link (`D/ζ`).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, anyhow};
use armarl_protocol::run_dir::RunDir;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::spec::{Axis, Point, Spec, show};
use crate::comm::link_rate_bps;
use crate::comm::report::{CommReport, read_comm_csv};
use crate::comm::round::update_round_bytes;
use crate::plot::{Figure, dashed_legend, draw_legend, save_png_and_svg, solid_legend};

/// One run of a traffic experiment.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    series: usize,
    /// The sweep value as written, and as a number on the figure's x axis.
    x_text: String,
    x: f64,
    measured: f64,
    formula: f64,
    band: f64,
    band_s: f64,
}

/// The x coordinate of a sweep value: a number as it is, a list by its length (the
/// passive UAVs' start positions: the number of passive UAVs).
fn x_of(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        toml::Value::Array(a) => Some(a.len() as f64),
        _ => None,
    }
}

/// Writes the traffic experiment's tables and figure from its finished runs in `dir` (the
/// first seed of each point: bytes do not depend on the seed but through the reports
/// delivered, which are not the update round's).
pub fn write(spec: &Spec, name: &str, points: &[Point], dir: &Path) -> anyhow::Result<()> {
    let sweep = spec
        .sweep
        .as_ref()
        .context("a traffic experiment has a [sweep] table")?;
    let mut rows = Vec::new();
    let mut missing = 0;
    for p in points.iter().filter(|p| p.seed == spec.first_seed) {
        let run = dir.join(&p.hash);
        let files = RunDir::new(&run);
        if !files.comm().exists() {
            missing += 1;
            continue;
        }
        let lines = read_comm_csv(&files.comm())?;
        let report = CommReport::new(&p.config, &lines, (f64::NAN, f64::NAN), None);
        let xi = p.x.context("a traffic experiment's point has an x")?;
        let value = &sweep.values[xi];
        rows.push(Row {
            series: p.series,
            x_text: match value {
                toml::Value::Array(a) => format!("{} entries", a.len()),
                v => show(v),
            },
            x: x_of(value).unwrap_or(xi as f64),
            measured: report.update_round_bytes(),
            formula: update_round_bytes(&p.config),
            band: report.band_bytes,
            band_s: report.band_bytes * 8.0 / link_rate_bps(&p.config),
        });
    }
    let mut csv = String::from(
        "series,x,round_bytes_measured,round_bytes_protocol,band_bytes,band_air_time_s\n",
    );
    for r in &rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{}",
            spec.series_label(r.series),
            r.x_text.replace(',', ";"),
            r.measured,
            r.formula,
            r.band,
            r.band_s
        );
    }
    std::fs::write(dir.join("growth.csv"), csv)?;
    std::fs::write(dir.join("growth.md"), markdown(spec, sweep, &rows, missing))?;
    save_png_and_svg(
        &Growth {
            spec,
            rows: &rows,
            x_label: if sweep.label.is_empty() {
                sweep.key.clone()
            } else {
                sweep.label.clone()
            },
        },
        &dir.join(name),
        (900, 560),
    )
}

fn markdown(spec: &Spec, sweep: &Axis, rows: &[Row], missing: usize) -> String {
    let mut md = format!(
        "# {}\n\nPer update, on the band (every agent's link traffic, a broadcast once), as \
         `{}` varies. The update round: tensors or acting values, gradients and the update \
         request, measured from `comm.csv` and by the protocol's sizes \
         (`armarl_launch::comm::round::update_round_bytes`); the whole link adds the \
         per-slot reports and estimates; its air time is at the deadline rate.\n\n\
         | series | {} | round, measured (kB) | round, protocol (kB) | link (kB) | air time (s) |\n\
         | --- | --- | ---: | ---: | ---: | ---: |\n",
        spec.title, sweep.key, sweep.key
    );
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {:.3} | {:.3} | {:.1} | {:.1} |",
            spec.series_label(r.series),
            r.x_text,
            r.measured / 1e3,
            r.formula / 1e3,
            r.band / 1e3,
            r.band_s
        );
    }
    let off = rows.iter().filter(|r| r.measured != r.formula).count();
    let _ = writeln!(
        md,
        "\n{} of {} runs' update rounds equal the protocol's sizes to the byte{}.",
        rows.len() - off,
        rows.len(),
        if missing > 0 {
            format!("; {missing} runs have no results yet")
        } else {
            String::new()
        }
    );
    md
}

struct Growth<'a> {
    spec: &'a Spec,
    rows: &'a [Row],
    x_label: String,
}

impl Figure for Growth<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        area.fill(&WHITE).map_err(err)?;
        let kb = |v: f64| v / 1e3;
        let y_max = self
            .rows
            .iter()
            .flat_map(|r| [r.measured, r.formula, r.band])
            .map(kb)
            .fold(1e-3, f64::max)
            * 1.15;
        let (lo, hi) = self
            .rows
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                (lo.min(r.x), hi.max(r.x))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let pad = ((hi - lo) * 0.05).max(0.5);
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.spec.title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d((lo - pad)..(hi + pad), 0.0..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc("kB per update, the band")
            .draw()
            .map_err(err)?;
        for s in 0..self.spec.series.values.len() {
            let color = Palette99::pick(s).to_rgba();
            let mut mine: Vec<&Row> = self.rows.iter().filter(|r| r.series == s).collect();
            mine.sort_by(|a, b| a.x.total_cmp(&b.x));
            let label = self.spec.series_label(s);
            chart
                .draw_series(LineSeries::new(
                    mine.iter().map(|r| (r.x, kb(r.formula))),
                    color.stroke_width(2),
                ))
                .map_err(err)?
                .label(format!("{label}: update round, protocol"))
                .legend(solid_legend(color));
            chart
                .draw_series(
                    mine.iter()
                        .map(|r| Circle::new((r.x, kb(r.measured)), 5, color.filled())),
                )
                .map_err(err)?
                .label(format!("{label}: update round, measured"))
                .legend(move |(x, y)| Circle::new((x + 15, y), 5, color.filled()));
            chart
                .draw_series(DashedLineSeries::new(
                    mine.iter().map(|r| (r.x, kb(r.band))),
                    8,
                    5,
                    color.stroke_width(1),
                ))
                .map_err(err)?
                .label(format!("{label}: whole link, measured"))
                .legend(move |(x, y)| dashed_legend((x, y), 8, 5, color));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft).map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}
