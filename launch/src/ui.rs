//! What the launcher tells a person, and where: lines above the progress bar, the run's
//! `events.log`, the tail of a role's log.

use std::path::Path;

use armarl_protocol::run_dir::RunDir;
use indicatif::ProgressBar;

/// A line above the progress bar, or on stderr when the bar is hidden (not a terminal).
pub fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// One line in `<run dir>/events.log`: restarts, resumes, swaps.
pub fn append_event(dir: &Path, line: &str) {
    use std::io::Write;
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).events())
    {
        let _ = writeln!(f, "{secs} {line}");
    }
}

/// The last `n` lines of a log file.
pub fn last_lines(path: &Path, n: usize) -> String {
    let Ok(text) = std::fs::read_to_string(path) else {
        return format!("({} could not be read)", path.display());
    };
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}
