//! `comm_per_update.png` and `.svg`: one agent's bytes per update, stacked by service, up
//! and down, on the UAV–BS link and in the simulation only.

use std::path::Path;

use anyhow::anyhow;
use armarl_protocol::run_dir;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::report::{CommReport, Direction};
use crate::plot::{Figure, draw_legend, save_png_and_svg};

/// Draws the report's services into the run folder `dir`.
pub fn plot(dir: &Path, report: &CommReport) -> anyhow::Result<()> {
    save_png_and_svg(
        &Stacks { report },
        &dir.join(run_dir::COMM_PER_UPDATE),
        (900, 560),
    )
}

struct Stacks<'a> {
    report: &'a CommReport,
}

/// The bars, left to right: `(label, direction, on the link)`.
const BARS: [(&str, Direction, bool); 4] = [
    ("link, up", Direction::Up, true),
    ("link, down", Direction::Down, true),
    ("simulation, up", Direction::Up, false),
    ("simulation, down", Direction::Down, false),
];

impl Figure for Stacks<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        area.fill(&WHITE).map_err(err)?;
        let services = &self.report.services;
        let total = |d: Direction, link: bool| {
            services
                .iter()
                .filter(|s| s.direction == d && s.link == link)
                .map(|s| s.bytes())
                .sum::<f64>()
        };
        let y_max = BARS
            .iter()
            .map(|&(_, d, l)| total(d, l))
            .fold(1.0, f64::max)
            / 1e3
            * 1.15;
        let mut chart = ChartBuilder::on(&area)
            .caption("Bytes per update and agent, by service", ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5f64..(BARS.len() as f64 - 0.5), 0.0..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(BARS.len())
            .x_label_formatter(&|x| {
                let i = x.round();
                match BARS.get(i as usize) {
                    Some(b) if (x - i).abs() < 1e-9 && i >= 0.0 => b.0.to_string(),
                    _ => String::new(),
                }
            })
            .y_desc("kB per update, one agent")
            .draw()
            .map_err(err)?;
        for (i, s) in services.iter().enumerate() {
            let Some(bar) = BARS
                .iter()
                .position(|&(_, d, l)| d == s.direction && l == s.link)
            else {
                continue;
            };
            // The stack below this service: the services before it in the same bar.
            let below: f64 = services[..i]
                .iter()
                .filter(|o| o.direction == s.direction && o.link == s.link)
                .map(|o| o.bytes())
                .sum::<f64>()
                / 1e3;
            let color = Palette99::pick(i).to_rgba();
            let x = bar as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.3, below), (x + 0.3, below + s.bytes() / 1e3)],
                    color.filled(),
                )))
                .map_err(err)?
                .label(format!("{} ({:.1} kB)", s.service, s.bytes() / 1e3))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.filled())
                });
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}
