//! The run's plot: the evaluation's mean positioning error per epoch, as PNG and SVG.

use plotters::element::DashedPathElement;
use std::path::Path;

use anyhow::{Context, anyhow};
use armarl_protocol::run_dir::{self, RunDir};
use plotters::coord::Shift;
use plotters::prelude::*;

/// `(epoch, mean_error_m)` of every row of `metrics.csv`, epochs counted from 1.
pub fn read_errors(dir: &Path) -> anyhow::Result<Vec<(f64, f64)>> {
    let path = RunDir::new(dir).metrics();
    let epochs = metrics_column(&path, "epoch")?;
    let errors = metrics_column(&path, "mean_error_m")?;
    Ok(epochs.into_iter().map(|e| e + 1.0).zip(errors).collect())
}

/// One column of a `metrics.csv`, by its header name, per row.
pub fn metrics_column(path: &Path, name: &str) -> anyhow::Result<Vec<f64>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let at = header
        .iter()
        .position(|h| *h == name)
        .ok_or_else(|| anyhow!("{} has no {name} column", path.display()))?;
    lines
        .map(|l| {
            l.split(',')
                .nth(at)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| anyhow!("{}: bad row `{l}`", path.display()))
        })
        .collect()
}

/// A figure drawn by one piece of code onto any plotters backend, so that its PNG and its
/// SVG are the same picture.
pub trait Figure {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static;
}

/// Draws `figure` into `<stem>.png` and `<stem>.svg`, `size` pixels.
pub fn save_png_and_svg(figure: &impl Figure, stem: &Path, size: (u32, u32)) -> anyhow::Result<()> {
    let with = |ext: &str| {
        let mut p = stem.as_os_str().to_owned();
        p.push(ext);
        std::path::PathBuf::from(p)
    };
    let (png, svg) = (with(".png"), with(".svg"));
    figure
        .draw(BitMapBackend::new(&png, size).into_drawing_area())
        .with_context(|| format!("drawing {}", png.display()))?;
    figure
        .draw(SVGBackend::new(&svg, size).into_drawing_area())
        .with_context(|| format!("drawing {}", svg.display()))
}

/// Writes `error_per_epoch.png` and `.svg` of `points` (from [`read_errors`]) into the run
/// folder, with a horizontal line for each `(label, error)` reference.
pub fn plot_errors(
    dir: &Path,
    points: &[(f64, f64)],
    references: &[(&str, f64)],
) -> anyhow::Result<()> {
    let figure = ErrorPlot { points, references };
    save_png_and_svg(&figure, &dir.join(run_dir::ERROR_PER_EPOCH), (800, 500))
}

struct ErrorPlot<'a> {
    points: &'a [(f64, f64)],
    references: &'a [(&'a str, f64)],
}

impl Figure for ErrorPlot<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (points, references) = (self.points, self.references);
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        area.fill(&WHITE).map_err(err)?;
        let x_max = points.iter().map(|p| p.0).fold(1.0, f64::max);
        let y_max = points
            .iter()
            .map(|p| p.1)
            .chain(references.iter().map(|r| r.1))
            .filter(|v| v.is_finite())
            .fold(1.0, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .caption("Positioning error per epoch", ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..x_max.max(1.0) + 0.5, 0.0..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("Epoch")
            .x_label_formatter(&epoch_label)
            .y_desc("Mean positioning error (m)")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(points.iter().copied(), &BLUE))
            .map_err(err)?
            .label("evaluation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + LEGEND_LINE, y)], BLUE));
        chart
            .draw_series(points.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
            .map_err(err)?;
        let x_end = x_max.max(1.0) + 0.5;
        for (i, (label, y)) in references.iter().enumerate() {
            let color = Palette99::pick(i + 1).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    [(0.0, *y), (x_end, *y)],
                    color.stroke_width(1),
                ))
                .map_err(err)?
                .label(format!("{label}: {y:.2} m"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + LEGEND_LINE, y)], color));
        }
        // The errors and the references lie well above 0: the space below is free.
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight).map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}

/// An epoch tick's label: the whole number, and nothing at a tick between two epochs.
fn epoch_label(x: &f64) -> String {
    if (x - x.round()).abs() < 1e-9 {
        format!("{}", x.round() as i64)
    } else {
        String::new()
    }
}

/// The columns of `metrics.csv` the error decomposition draws, with their legend.
const DECOMPOSITION: [(&str, &str); 5] = [
    ("mse_m2", "MSE, all slots"),
    ("mse_4plus_m2", "MSE of slots with ≥ 4 reports"),
    ("mse_3_m2", "MSE of slots with 3 reports"),
    ("mse_2minus_m2", "MSE of slots with ≤ 2 reports"),
    (
        "predicted_mse_m2",
        "predicted MSE of the geometry, Tr((WᵀΣ⁻¹W)⁻¹)",
    ),
];

/// Writes `error_decomposition.png` and `.svg` into the run folder: per epoch, the
/// evaluation's MSE beside the MSE of the slots by how many reports arrived and the
/// geometry's predicted MSE (above, log axis), and each class's share of the MSE
/// (below): whether the error comes from the geometry, from the estimator, or from the
/// few slots in which too few reports arrived.
pub fn plot_decomposition(dir: &Path) -> anyhow::Result<()> {
    let metrics = RunDir::new(dir).metrics();
    let epochs: Vec<f64> = metrics_column(&metrics, "epoch")?
        .into_iter()
        .map(|e| e + 1.0)
        .collect();
    let mut curves = Vec::new();
    for (column, label) in DECOMPOSITION {
        curves.push((label, metrics_column(&metrics, column)?));
    }
    let mut shares = Vec::new();
    for (mse, share, label) in [
        ("mse_4plus_m2", "share_4plus", "≥ 4 reports"),
        ("mse_3_m2", "share_3", "3 reports"),
        ("mse_2minus_m2", "share_2minus", "≤ 2 reports"),
    ] {
        let part: Vec<f64> = metrics_column(&metrics, mse)?
            .iter()
            .zip(metrics_column(&metrics, share)?)
            .zip(&curves[0].1)
            .map(|((m, s), total)| {
                let p = if s > 0.0 { m * s } else { 0.0 };
                if *total > 0.0 { p / total } else { f64::NAN }
            })
            .collect();
        shares.push((label, part));
    }
    let figure = Decomposition {
        epochs,
        curves,
        shares,
    };
    save_png_and_svg(&figure, &dir.join(run_dir::ERROR_DECOMPOSITION), (900, 800))
}

struct Decomposition<'a> {
    epochs: Vec<f64>,
    curves: Vec<(&'a str, Vec<f64>)>,
    shares: Vec<(&'a str, Vec<f64>)>,
}

impl Figure for Decomposition<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        area.fill(&WHITE).map_err(err)?;
        let (top, bottom) = area.split_vertically(480);
        let x_end = self.epochs.iter().copied().fold(1.0, f64::max) + 0.5;
        self.draw_curves(&top, x_end).map_err(err)?;
        self.draw_shares(&bottom, x_end).map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}

impl Decomposition<'_> {
    /// Each epoch's MSE, by slot class and predicted, on a log axis.
    fn draw_curves<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        x_end: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let positive = || {
            self.curves
                .iter()
                .flat_map(|c| c.1.iter().copied())
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        let y_max = positive().fold(1.0, f64::max) * 1.5;
        let y_min = positive().fold(f64::INFINITY, f64::min).min(y_max / 10.0) * 0.7;
        let mut chart = ChartBuilder::on(area)
            .caption("Where the error comes from", ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..x_end, (y_min..y_max).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("Epoch")
            .y_desc("MSE (m², log)")
            .x_label_formatter(&epoch_label)
            .draw()?;
        for (i, (label, values)) in self.curves.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let pts: Vec<(f64, f64)> = self
                .epochs
                .iter()
                .zip(values)
                .filter(|(_, v)| v.is_finite() && **v > 0.0)
                .map(|(e, v)| (*e, v.clamp(y_min, y_max)))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                .label(*label)
                .legend(solid_legend(color));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
    }

    /// Each slot class's share of the epoch's MSE.
    fn draw_shares<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        x_end: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let mut chart = ChartBuilder::on(area)
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..x_end, 0.0..1.05)?;
        chart
            .configure_mesh()
            .x_desc("Epoch")
            .y_desc("Share of the MSE")
            .x_label_formatter(&epoch_label)
            .draw()?;
        for (i, (label, values)) in self.shares.iter().enumerate() {
            let color = Palette99::pick(i + 1).to_rgba();
            let pts: Vec<(f64, f64)> = self
                .epochs
                .iter()
                .zip(values)
                .filter(|(_, v)| v.is_finite())
                .map(|(e, v)| (*e, *v))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                .label(format!("slots with {label}"))
                .legend(solid_legend(color));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// How long a legend entry's line is: [`LEGEND_LINE`] pixels, so that a dashed one shows
/// its pattern; the legend keeps room for it ([`draw_legend`]).
pub(crate) const LEGEND_LINE: i32 = 42;

/// A legend entry for a solid line of `color`, 2 px wide.
pub(crate) fn solid_legend(color: RGBAColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + LEGEND_LINE, y)], color.stroke_width(2))
}

/// A legend entry for a dashed line, [`LEGEND_LINE`] long: two dashes and a gap even of
/// the longest pattern, so that the entries tell the policies apart as the plot does.
pub(crate) fn dashed_legend(
    (x, y): (i32, i32),
    dash: u32,
    gap: u32,
    color: RGBAColor,
) -> DashedPathElement<std::vec::IntoIter<(i32, i32)>, u32> {
    DashedPathElement::new(vec![(x, y), (x + LEGEND_LINE, y)], dash, gap, color)
}

/// The legend box of every figure: framed, over a nearly opaque white, at `position`.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .legend_area_size(LEGEND_LINE + 10)
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epochs_are_labelled_as_whole_numbers() {
        assert_eq!(epoch_label(&10.0), "10");
        assert_eq!(epoch_label(&0.0), "0");
        assert_eq!(epoch_label(&0.5), "");
        let dir = std::env::temp_dir().join(format!("armarl-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let points: Vec<(f64, f64)> = (0..60)
            .map(|e| (e as f64, 10.0 - e as f64 / 10.0))
            .collect();
        plot_errors(&dir, &points, &[("random policy", 10.7)]).unwrap();
        let svg = std::fs::read_to_string(dir.join("error_per_epoch.svg")).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        // A label is the text between `<text ...>` and `</text>`, on its own line.
        let label = |t: &str| format!("\n{t}\n</text>");
        assert!(
            svg.contains(&label("20")) && svg.contains(&label("40")),
            "{svg}"
        );
        assert!(
            !svg.contains(&label("20.0")) && !svg.contains(&label("40.0")),
            "{svg}"
        );
    }
}
