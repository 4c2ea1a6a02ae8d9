//! An experiment's figure: one line per series with its 95% interval (a band for a curve,
//! error bars for a sweep) and the reference policies as dashed lines, on a log axis.

use std::collections::BTreeMap;

use anyhow::anyhow;
use plotters::coord::Shift;
use plotters::coord::combinators::WithKeyPoints;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::super::spec::{Kind, Spec, XAxis};
use super::super::stats::Summary;
use super::{Stats, x_number};
use crate::plot::{Figure, dashed_legend, draw_legend, solid_legend};

pub(super) struct ExperimentFigure<'a> {
    pub(super) spec: &'a Spec,
    pub(super) stats: &'a Stats,
}

/// A series' points in x order: `(x, mean, ci low, ci high)`.
type Points = Vec<(f64, f64, f64, f64)>;

/// A point's reference lines: `(series, x, the LINES' values)`.
type RefPoint = (usize, f64, [f64; 4]);

type Chart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<RangedCoordf64, WithKeyPoints<LogCoord<f64>>>>;

/// The reference policies in [`super::LINES`] order: legend name and dash length (px).
const REFERENCE_STYLE: [(&str, u32); 4] = [
    ("random policy", 3),
    ("straight", 6),
    ("heuristic", 10),
    ("oracle", 16),
];

/// The figure's axes: the y range (log), every drawn value clamped into it, and the x range.
#[derive(Clone, Copy)]
struct Axes {
    y_min: f64,
    y_max: f64,
    x_min: f64,
    x_max: f64,
}

impl Axes {
    fn clamp(&self, v: f64) -> f64 {
        if v.is_finite() {
            v.clamp(self.y_min, self.y_max)
        } else {
            self.y_min
        }
    }
}

impl ExperimentFigure<'_> {
    fn series_points(&self) -> Vec<Points> {
        let (spec, stats) = (self.spec, self.stats);
        (0..spec.series.values.len())
            .map(|s| match spec.kind {
                Kind::Curve => stats
                    .per_epoch
                    .iter()
                    .filter(|((si, _), _)| *si == s)
                    .map(|(&(_, e), v)| (self.epoch_x(s, e), v.mean, v.ci_low, v.ci_high))
                    .collect(),
                Kind::Sweep | Kind::Traffic => stats
                    .finals
                    .iter()
                    .filter(|((si, _), _)| *si == s)
                    .map(|(&(_, x), v)| {
                        let v = Summary::of(&v.iter().map(|p| p.1).collect::<Vec<_>>());
                        (x_number(spec, x), v.mean, v.ci_low, v.ci_high)
                    })
                    .collect(),
            })
            .collect()
    }

    /// Where epoch `e` (1-based) of series `s` is on a curve's x axis.
    fn epoch_x(&self, s: usize, e: usize) -> f64 {
        match self.spec.x_axis {
            XAxis::Epochs => e as f64,
            XAxis::UplinkMb => self.stats.uplink_at(s, e),
        }
    }

    fn reference_points(&self) -> Vec<RefPoint> {
        self.stats
            .references
            .iter()
            .map(|(&(s, x), r)| (s, x_number(self.spec, x), r.lines))
            .collect()
    }

    /// A log axis: the MSE spans orders of magnitude between a diverged episode, the
    /// schemes and the oracle.
    fn axes(&self, lines: &[Points], refs: &[RefPoint]) -> Axes {
        let spec = self.spec;
        let positive = |v: &f64| v.is_finite() && *v > 0.0;
        let all = || {
            lines
                .iter()
                .flatten()
                .flat_map(|p| [p.1, p.2, p.3])
                .chain(refs.iter().flat_map(|r| r.2))
                .filter(positive)
        };
        let top = all().fold(1e-9, f64::max) * 1.3;
        let y_min = all().fold(f64::INFINITY, f64::min).min(top / 10.0) * 0.7;
        // Room above every line for the legend in the upper right: its rows' share of the
        // plot's height (about 15 px a row of about 430), as decades of the log axis. A
        // legend in a corner the data reach would hide the points there.
        let rows = lines.len() + REFERENCE_STYLE.len();
        let share = ((rows as f64 * 15.0 + 20.0) / 430.0).min(0.6);
        let y_max = top * 10f64.powf(share * (top / y_min).log10() / (1.0 - share));
        let (x_min, x_max) = match spec.kind {
            Kind::Curve => {
                let end = lines
                    .iter()
                    .flatten()
                    .map(|p| p.0)
                    .filter(|x| x.is_finite())
                    .fold(1.0, f64::max);
                match spec.x_axis {
                    XAxis::Epochs => (0.0, end + 0.5),
                    XAxis::UplinkMb => (0.0, end * 1.02),
                }
            }
            Kind::Sweep | Kind::Traffic => {
                let xs: Vec<f64> = (0..spec.sweep.as_ref().map_or(0, |s| s.values.len()))
                    .map(|i| x_number(spec, Some(i)))
                    .collect();
                let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let pad = ((hi - lo) * 0.05).max(0.01);
                (lo - pad, hi + pad)
            }
        };
        Axes {
            y_min,
            y_max,
            x_min,
            x_max,
        }
    }

    fn x_label(&self) -> String {
        match (self.spec.kind, self.spec.x_axis) {
            (Kind::Curve, XAxis::Epochs) => "Number of training epochs".to_string(),
            (Kind::Curve, XAxis::UplinkMb) => {
                "Cumulative uplink of the busiest agent (MB, UAV-BS link)".to_string()
            }
            (Kind::Sweep | Kind::Traffic, _) => self
                .spec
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
        }
    }
}

impl Figure for ExperimentFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let spec = self.spec;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        area.fill(&WHITE).map_err(err)?;
        let lines = self.series_points();
        let refs = self.reference_points();
        let axes = self.axes(&lines, &refs);
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!("{}: {}", spec.figure, spec.title),
                ("sans-serif", 20),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(
                axes.x_min..axes.x_max,
                (axes.y_min..axes.y_max)
                    .log_scale()
                    .with_key_points(log_ticks(axes.y_min, axes.y_max, &[1.0, 2.0, 5.0]))
                    .with_light_points(log_ticks(
                        axes.y_min,
                        axes.y_max,
                        &[3.0, 4.0, 6.0, 7.0, 8.0, 9.0],
                    )),
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label())
            .y_desc(format!("{} (log scale)", spec.y_label))
            // `10`, not `10.0`: epochs, ports and speeds are whole; uncertainty keeps `0.1`.
            .x_label_formatter(&|x| format!("{}", (x * 1e6).round() / 1e6))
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
            draw_series(&mut chart, spec, s, line, axes).map_err(err)?;
        }
        for pick in 0..REFERENCE_STYLE.len() {
            draw_reference(&mut chart, spec, &refs, pick, axes).map_err(err)?;
        }
        // The axes leave room for it above the data.
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}

/// The points `m·10^k` (`m` from `mantissas`) inside `[lo, hi]`: a log axis' lines at
/// 1-2-5 (labelled) and the other digits (light), one of each per decade, where the plotting
/// library's own light lines crowd into a grey band below a decade the range does not reach.
/// A range within one decade gets a line at every digit, so that it has more than one.
fn log_ticks(lo: f64, hi: f64, mantissas: &[f64]) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return Vec::new();
    }
    let in_range = |ms: &[f64]| -> Vec<f64> {
        let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (first..=last)
            .flat_map(|k| ms.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let ticks = in_range(mantissas);
    let narrow = hi / lo < 10.0 && mantissas.contains(&1.0);
    if narrow && ticks.len() < 3 {
        in_range(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    } else {
        ticks
    }
}

/// Series `s`: its mean as a line, its interval as a band (a curve) or as error bars at
/// its points (a sweep).
fn draw_series<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    spec: &Spec,
    s: usize,
    line: &Points,
    axes: Axes,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let clamp = |v| axes.clamp(v);
    let color = Palette99::pick(s).to_rgba();
    let finite = |p: &&(f64, f64, f64, f64)| p.2.is_finite() && p.3.is_finite();
    let band: Vec<(f64, f64)> = line
        .iter()
        .filter(finite)
        .map(|p| (p.0, clamp(p.3)))
        .chain(line.iter().rev().filter(finite).map(|p| (p.0, clamp(p.2))))
        .collect();
    if spec.kind == Kind::Curve && band.len() > 2 {
        chart.draw_series(std::iter::once(Polygon::new(
            band,
            color.mix(0.18).filled(),
        )))?;
    }
    chart
        .draw_series(LineSeries::new(
            line.iter().map(|p| (p.0, clamp(p.1))),
            color.stroke_width(2),
        ))?
        .label(spec.series_label(s))
        .legend(solid_legend(color));
    if spec.kind == Kind::Sweep {
        chart.draw_series(line.iter().filter(|p| p.2.is_finite()).map(|p| {
            ErrorBar::new_vertical(
                p.0,
                clamp(p.2),
                clamp(p.1),
                clamp(p.3),
                color.stroke_width(1),
                8,
            )
        }))?;
        chart.draw_series(
            line.iter()
                .map(|p| Circle::new((p.0, p.1), 4, color.filled())),
        )?;
    }
    Ok(())
}

/// Reference policy `pick` ([`super::LINES`]): one black or grey line where every series
/// shares it; otherwise one line per series in the series' colour, and one legend entry for
/// all of them (the dash tells the policy, the colour the series). A curve's reference, or
/// a sweep's with one point, is level across the plot.
fn draw_reference<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    spec: &Spec,
    refs: &[RefPoint],
    pick: usize,
    axes: Axes,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (what, dash) = REFERENCE_STYLE[pick];
    let gap = dash / 2 + 2;
    let mut by_x: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for r in refs {
        by_x.entry((r.1 * 1e6) as i64).or_default().push(r.2[pick]);
    }
    let shared = by_x.values().all(|v| {
        v.iter()
            .all(|y| (y - v[0]).abs() <= 1e-9 * v[0].abs().max(1.0))
    });
    let groups: Vec<(usize, Vec<(f64, f64)>)> = if shared {
        let pts = by_x.iter().map(|(x, v)| (*x as f64 / 1e6, v[0])).collect();
        vec![(0, pts)]
    } else {
        (0..spec.series.values.len())
            .map(|s| {
                let pts = refs
                    .iter()
                    .filter(|r| r.0 == s)
                    .map(|r| (r.1, r.2[pick]))
                    .collect();
                (s, pts)
            })
            .collect()
    };
    let black_or_grey = match pick {
        1 | 3 => BLACK,
        _ => RGBColor(130, 130, 130),
    }
    .to_rgba();
    let mut drawn = false;
    for (s, mut pts) in groups {
        pts.retain(|p| p.1.is_finite());
        if pts.is_empty() {
            continue;
        }
        for p in pts.iter_mut() {
            p.1 = axes.clamp(p.1);
        }
        if spec.kind == Kind::Curve || pts.len() == 1 {
            let y = pts[0].1;
            pts = vec![(axes.x_min, y), (axes.x_max, y)];
        }
        let color = if shared {
            black_or_grey
        } else {
            Palette99::pick(s).to_rgba()
        };
        let series =
            chart.draw_series(DashedLineSeries::new(pts, dash, gap, color.stroke_width(1)))?;
        if shared {
            series
                .label(what)
                .legend(move |(x, y)| dashed_legend((x, y), dash, gap, color));
        }
        drawn = true;
    }
    if drawn && !shared {
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
            .label(format!("{what} (each series' colour)"))
            .legend(move |(x, y)| dashed_legend((x, y), dash, gap, BLACK.to_rgba()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::log_ticks;

    #[test]
    fn a_log_axis_is_labelled_at_1_2_5_of_every_decade_it_spans() {
        assert_eq!(
            log_ticks(6.0, 450.0, &[1.0, 2.0, 5.0]),
            vec![10.0, 20.0, 50.0, 100.0, 200.0]
        );
        // The light lines: one per other digit, never a run of them between two labels.
        let light = log_ticks(6.0, 450.0, &[3.0, 4.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(
            light.iter().filter(|v| (80.0..=110.0).contains(*v)).count(),
            2
        );
    }

    #[test]
    fn a_range_within_a_decade_gets_a_label_at_every_digit() {
        assert_eq!(
            log_ticks(11.0, 45.0, &[1.0, 2.0, 5.0]),
            vec![20.0, 30.0, 40.0]
        );
        assert!(log_ticks(0.0, 45.0, &[1.0]).is_empty());
        assert!(log_ticks(f64::NAN, 45.0, &[1.0]).is_empty());
    }
}
