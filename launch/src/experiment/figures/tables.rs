//! The tables of an experiment: `aggregate.csv` (curves), `final.csv`, `claims.csv` and
//! `claims.md`, and the figure's files.

use std::path::Path;

use anyhow::Context;

use super::super::spec::{Kind, Spec, XAxis, show};
use super::super::stats::Summary;
use super::draw::ExperimentFigure;
use super::{Finals, Stats, claims, x_value};
use crate::plot::save_png_and_svg;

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
        write("aggregate.csv", aggregate_csv(spec, stats))?;
    }
    write("final.csv", final_csv(spec, stats))?;
    let (csv, md) = claims_tables(spec, stats);
    write("claims.csv", csv)?;
    write("claims.md", md)?;
    save_png_and_svg(
        &ExperimentFigure { spec, stats },
        &dir.join(name),
        (900, 560),
    )
}

/// A curve's `aggregate.csv`: each series' mean and interval per epoch, beside the
/// reference policies on the same evaluation episodes (and, drawn against the uplink, the
/// epoch's cumulative uplink in MB).
fn aggregate_csv(spec: &Spec, stats: &Stats) -> String {
    let uplink = spec.x_axis == XAxis::UplinkMb;
    let mut t = String::from(
        "series,label,epoch,n,mean,std,ci95_low,ci95_high,random,straight,heuristic,oracle",
    );
    t.push_str(if uplink { ",uplink_mb\n" } else { "\n" });
    for (&(s, e), v) in &stats.per_epoch {
        let r = stats.references.get(&(s, None)).map(|r| r.lines);
        let [random, straight, heuristic, oracle] = r.unwrap_or([f64::NAN; 4]);
        t.push_str(&format!(
            "{},{},{e},{},{},{},{},{},{},{},{},{}",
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
        if uplink {
            t.push_str(&format!(",{}", f(stats.uplink_at(s, e))));
        }
        t.push('\n');
    }
    t
}

/// `final.csv`: each point's final value and score over the seeds, its reference policies
/// and the floor.
fn final_csv(spec: &Spec, stats: &Stats) -> String {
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
    t
}

/// `claims.csv` and `claims.md`: each of the spec's claims, the paper's number beside ours.
fn claims_tables(spec: &Spec, stats: &Stats) -> (String, String) {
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
    (csv, md)
}
