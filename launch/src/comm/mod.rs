//! `comm.csv`: every service's messages and bytes, per direction, from every role's send
//! counts, with the time the same bytes would take over the paper's UAV–BS link.

use std::path::{Path, PathBuf};

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::RunDir;
use armarl_protocol::transport::CommRow;

pub mod figure;
pub mod report;
pub mod round;
pub use report::CommReport;

pub const COMM_HEADER: &str =
    "service,from,to,messages,header_bytes,payload_bytes,total_bytes,link_s";

/// The rate of the report link at its deadline (bit/s): `D` bits in `ζ` seconds, i.e.
/// `B log2(1 + γ_th)` at the threshold SINR, the slowest link that still delivers a report.
pub fn link_rate_bps(c: &RunConfig) -> f64 {
    c.report.payload_bits / c.report.deadline_s
}

/// The service name without its `armarl/<run id>/` prefix, so that runs compare.
pub fn short_service(name: &str) -> &str {
    let mut parts = name.splitn(3, '/');
    match (parts.next(), parts.next(), parts.next()) {
        (Some("armarl"), Some(_run), Some(rest)) => rest,
        _ => name,
    }
}

/// Line `number` of a count file at `path` — `service,from,to,messages,header_bytes,
/// payload_bytes`, then `columns − 6` more that are not read — refused by its number.
pub fn parse_row(
    path: &Path,
    number: usize,
    line: &str,
    columns: usize,
) -> anyhow::Result<CommRow> {
    let bad = || anyhow::anyhow!("{} line {number}: `{line}`", path.display());
    let f: Vec<&str> = line.split(',').collect();
    if f.len() != columns {
        return Err(bad());
    }
    let n = |s: &str| s.parse::<u64>().map_err(|_| bad());
    Ok(CommRow {
        service: f[0].into(),
        from: f[1].into(),
        to: f[2].into(),
        messages: n(f[3])?,
        header_bytes: n(f[4])?,
        payload_bytes: n(f[5])?,
    })
}

pub fn comm_row_csv(r: &CommRow, rate_bps: f64) -> String {
    let total = r.header_bytes + r.payload_bytes;
    format!(
        "{},{},{},{},{},{},{},{}",
        short_service(&r.service),
        r.from,
        r.to,
        r.messages,
        r.header_bytes,
        r.payload_bytes,
        total,
        total as f64 * 8.0 / rate_bps
    )
}

/// Merges `comm/*.csv` of a finished run into `comm.csv`: one row per service and
/// direction, summed over every process that used it (restarted clusters included).
pub fn write_comm_csv(dir: &Path, c: &RunConfig) -> anyhow::Result<()> {
    let mut merged: std::collections::BTreeMap<(String, String, String), CommRow> =
        std::collections::BTreeMap::new();
    for r in read_comm_parts(dir)? {
        let key = (
            short_service(&r.service).to_string(),
            r.from.clone(),
            r.to.clone(),
        );
        let e = merged.entry(key).or_insert_with(|| CommRow {
            service: short_service(&r.service).to_string(),
            messages: 0,
            header_bytes: 0,
            payload_bytes: 0,
            ..r.clone()
        });
        e.messages += r.messages;
        e.header_bytes += r.header_bytes;
        e.payload_bytes += r.payload_bytes;
    }
    let rows: Vec<CommRow> = merged.into_values().collect();
    let rate = link_rate_bps(c);
    let mut text = format!("{COMM_HEADER}\n");
    for r in &rows {
        text.push_str(&comm_row_csv(r, rate));
        text.push('\n');
    }
    let path = RunDir::new(dir).comm();
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}

/// Where each role process writes its send counts: `comm/` of the run folder.
pub fn comm_dir(out: &Path) -> PathBuf {
    RunDir::new(out).comm_counts()
}

pub(crate) fn write_comm_part(out: &Path, role: &str, rows: &[CommRow]) -> anyhow::Result<()> {
    let dir = comm_dir(out);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut text = String::from("service,from,to,messages,header_bytes,payload_bytes\n");
    for r in rows {
        text.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.service, r.from, r.to, r.messages, r.header_bytes, r.payload_bytes
        ));
    }
    // One file per process: a restarted or swapped-in role does not overwrite the counts
    // of the process before it.
    for n in 0.. {
        let path = if n == 0 {
            dir.join(format!("{role}.csv"))
        } else {
            dir.join(format!("{role}.{n}.csv"))
        };
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(mut f) => {
                use std::io::Write;
                return f
                    .write_all(text.as_bytes())
                    .with_context(|| format!("writing {}", path.display()));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e).with_context(|| format!("creating {}", path.display())),
        }
    }
    unreachable!("the file numbers are unbounded")
}

/// Every role's send counts of a finished run, read back from `comm/`.
pub fn read_comm_parts(out: &Path) -> anyhow::Result<Vec<CommRow>> {
    let dir = comm_dir(out);
    let mut rows = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    for path in files {
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        for (i, line) in text.lines().enumerate().skip(1) {
            rows.push(parse_row(&path, i + 1, line, 6)?);
        }
    }
    rows.sort_by(|a, b| a.service.cmp(&b.service));
    Ok(rows)
}
