//! What the launcher tells a person, and where: the progress line (a bar as wide as the
//! terminal leaves, and the fields that fit beside it), lines above it, the run's
//! `events.log`, the tail of a role's log.

use std::path::Path;
use std::time::Duration;

use armarl_protocol::run_dir::RunDir;
use indicatif::{ProgressBar, ProgressStyle};

/// The progress line: the elapsed time, a bar as wide as the rest of the line leaves, and
/// the message, which [`fit`] keeps to the columns [`BESIDE_MESSAGE`] leaves.
const LINE: &str = "{elapsed_precise} [{wide_bar}] {msg}";

/// The columns of the progress line besides its message: the elapsed time (8), the
/// brackets and spaces around the bar (4) and the narrowest bar still worth drawing (10).
pub const BESIDE_MESSAGE: usize = 8 + 4 + 10;

/// A progress bar of `len` steps drawn on stderr as [`LINE`] (hidden when `hidden`, or
/// when stderr is not a terminal); its elapsed time moves on between updates.
pub fn progress_bar(len: u64, hidden: bool) -> ProgressBar {
    let bar = if hidden {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(len)
    };
    bar.set_style(
        ProgressStyle::with_template(LINE)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    if !bar.is_hidden() {
        bar.enable_steady_tick(Duration::from_millis(500));
    }
    bar
}

/// One field of a progress line's message.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub text: String,
    /// When the terminal is narrow, fields are dropped highest rank first; rank 0 is never
    /// dropped.
    pub drop_rank: u8,
}

impl Field {
    /// A field that is never dropped.
    pub fn keep(text: impl Into<String>) -> Self {
        Self::droppable(0, text)
    }

    /// A field dropped, when the line is too wide, before every field of a lower rank.
    pub fn droppable(drop_rank: u8, text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            drop_rank,
        }
    }
}

/// The message of `fields` in at most `columns` columns: the fields in their order,
/// joined by ` | `, less those dropped (the highest rank first, the later field first
/// among equal ranks) until the rest fits; fields that are never dropped are cut at
/// `columns` if they alone do not fit.
pub fn fit(columns: usize, fields: &[Field]) -> String {
    let mut kept: Vec<&Field> = fields.iter().collect();
    loop {
        let text = kept
            .iter()
            .map(|f| f.text.as_str())
            .collect::<Vec<_>>()
            .join(" | ");
        if console::measure_text_width(&text) <= columns {
            return text;
        }
        let Some(drop) = kept
            .iter()
            .enumerate()
            .filter(|(_, f)| f.drop_rank > 0)
            .max_by_key(|&(i, f)| (f.drop_rank, i))
            .map(|(i, _)| i)
        else {
            let tail = if columns == 0 { "" } else { "…" };
            return console::truncate_str(&text, columns, tail).into_owned();
        };
        kept.remove(drop);
    }
}

/// The columns a progress line's message may take on stderr: the terminal's width less
/// [`BESIDE_MESSAGE`] (unbounded when stderr is not a terminal).
fn message_columns() -> usize {
    console::Term::stderr()
        .size_checked()
        .map_or(usize::MAX, |(_, cols)| {
            usize::from(cols).saturating_sub(BESIDE_MESSAGE)
        })
}

/// Sets `bar`'s message to the `fields` that fit the terminal beside its bar.
pub fn show(bar: &ProgressBar, fields: &[Field]) {
    if !bar.is_hidden() {
        bar.set_message(fit(message_columns(), fields));
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// A training line's fields as the launcher shows them.
    fn training() -> Vec<Field> {
        vec![
            Field::keep("240/1200 episodes"),
            Field::droppable(3, "1 minute left"),
            Field::droppable(1, "epoch 5/60"),
            Field::droppable(2, "eval error 2.84 m"),
            Field::droppable(4, "ε 0.937"),
            Field::droppable(5, "6.3 updates/s"),
        ]
    }

    fn shown(msg: &str) -> Vec<&str> {
        msg.split(" | ").collect()
    }

    #[test]
    fn a_wide_terminal_shows_every_field_in_order() {
        let all: Vec<String> = training().into_iter().map(|f| f.text).collect();
        assert_eq!(shown(&fit(200 - BESIDE_MESSAGE, &training())), all);
    }

    #[test]
    fn at_100_columns_the_line_fits_by_dropping_the_update_rate() {
        let msg = fit(100 - BESIDE_MESSAGE, &training());
        assert!(
            BESIDE_MESSAGE + console::measure_text_width(&msg) <= 100,
            "{msg}"
        );
        assert_eq!(
            shown(&msg),
            [
                "240/1200 episodes",
                "1 minute left",
                "epoch 5/60",
                "eval error 2.84 m",
                "ε 0.937"
            ]
        );
    }

    #[test]
    fn narrower_terminals_drop_fields_highest_rank_first_and_always_fit() {
        let fields = training();
        let mut dropped_before = 0;
        for columns in (0..=120).rev() {
            let msg = fit(columns, &fields);
            assert!(
                console::measure_text_width(&msg) <= columns,
                "{columns}: {msg}"
            );
            let kept = shown(&msg);
            // What is dropped is always the fields of the highest ranks: a wider message
            // keeps every field a narrower one keeps.
            let dropped: Vec<&Field> = fields
                .iter()
                .filter(|f| !kept.contains(&f.text.as_str()))
                .collect();
            let lowest_dropped = dropped.iter().map(|f| f.drop_rank).min();
            let highest_kept = fields
                .iter()
                .filter(|f| kept.contains(&f.text.as_str()))
                .map(|f| f.drop_rank)
                .max();
            if let (Some(d), Some(k)) = (lowest_dropped, highest_kept)
                && columns >= "240/1200 episodes".len()
            {
                assert!(
                    d > k,
                    "{columns}: dropped rank {d} while rank {k} is kept: {msg}"
                );
            }
            assert!(dropped.len() >= dropped_before, "{columns}: {msg}");
            dropped_before = dropped.len();
        }
        assert_eq!(fit(17, &fields), "240/1200 episodes");
    }

    #[test]
    fn a_field_that_is_never_dropped_is_cut_at_the_width() {
        let msg = fit(8, &training());
        assert_eq!(console::measure_text_width(&msg), 8);
        assert!(msg.starts_with("240/120"), "{msg}");
        assert_eq!(fit(0, &training()), "");
    }
}
