//! Reading the documentation as the README's checks do: its fenced blocks with the
//! `<!-- checked: COMMAND -->` marker before them, the `armarl` commands it shows, and the
//! form of a printed line (its words, with every number one `#`).

/// A fenced block of a markdown file.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// The line of its opening fence (from 1).
    pub line: usize,
    /// The fence's language (`text`, `sh`, …; empty when none).
    pub lang: String,
    /// Its lines, each with a newline, unindented by its fence's indent.
    pub text: String,
    /// The command of the `<!-- checked: COMMAND -->` marker right before it (blank
    /// lines between allowed).
    pub checked: Option<String>,
}

/// The fenced blocks of `markdown`, in order.
pub fn blocks(markdown: &str) -> Vec<Block> {
    let mut found = Vec::new();
    let mut marker: Option<String> = None;
    let mut open: Option<(Block, usize)> = None;
    for (i, line) in markdown.lines().enumerate() {
        let trimmed = line.trim_start();
        if let Some((block, indent)) = open.as_mut() {
            if trimmed.starts_with("```") {
                found.push(open.take().expect("a block is open").0);
                continue;
            }
            let cut = line.len() - line.trim_start_matches(' ').len();
            block.text.push_str(&line[cut.min(*indent)..]);
            block.text.push('\n');
            continue;
        }
        if let Some(lang) = trimmed.strip_prefix("```") {
            let indent = line.len() - trimmed.len();
            let block = Block {
                line: i + 1,
                lang: lang.trim().to_string(),
                text: String::new(),
                checked: marker.take(),
            };
            open = Some((block, indent));
        } else if let Some(command) = trimmed
            .strip_prefix("<!-- checked:")
            .and_then(|rest| rest.trim_end().strip_suffix("-->"))
        {
            marker = Some(command.trim().to_string());
        } else if !trimmed.is_empty() {
            marker = None;
        }
    }
    found
}

/// The lines of `markdown` outside its fenced blocks (the fences too left out), each with
/// its number (from 1).
fn prose_lines(markdown: &str) -> Vec<(usize, &str)> {
    let mut fenced = false;
    let mut found = Vec::new();
    for (i, line) in markdown.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced {
            found.push((i + 1, line));
        }
    }
    found
}

/// The inline code spans of `markdown` outside its fenced blocks, each with its line; a
/// span that wraps onto the next line is joined with a space.
pub fn code_spans(markdown: &str) -> Vec<(usize, String)> {
    let mut prose = String::new();
    let mut lines_of = Vec::new();
    for (number, line) in prose_lines(markdown) {
        for _ in 0..=line.len() {
            lines_of.push(number);
        }
        prose.push_str(line);
        prose.push('\n');
    }
    let mut spans = Vec::new();
    let mut rest = prose.as_str();
    let mut at = 0;
    while let Some(start) = rest.find('`') {
        let ticks = rest[start..].chars().take_while(|&c| c == '`').count();
        let fence = "`".repeat(ticks);
        let body = &rest[start + ticks..];
        let Some(end) = body.find(&fence) else { break };
        let line = lines_of.get(at + start).copied().unwrap_or(0);
        spans.push((line, body[..end].replace('\n', " ").trim().to_string()));
        let consumed = start + ticks + end + ticks;
        at += consumed;
        rest = &rest[consumed..];
    }
    spans
}

/// The targets of the links of `markdown` outside its fenced blocks (`[text](target)`),
/// each with its line.
pub fn links(markdown: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (number, line) in prose_lines(markdown) {
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let target = &rest[at + 2..];
            let Some(end) = target.find(')') else { break };
            found.push((number, target[..end].to_string()));
            rest = &target[end..];
        }
    }
    found
}

/// The anchor a heading gets on GitHub: lower case, without the characters that are not
/// letters, digits, `-`, `_` or spaces, its spaces as `-`.
pub fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | ' '))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of the headings of `markdown` (outside its fenced blocks).
pub fn anchors(markdown: &str) -> Vec<String> {
    prose_lines(markdown)
        .into_iter()
        .filter(|(_, line)| line.starts_with('#'))
        .map(|(_, line)| anchor(line.trim_start_matches('#')))
        .collect()
}

/// One `armarl` command shown in the documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Shown {
    /// Its words after `armarl` (the subcommand first), up to the end of the command.
    pub args: Vec<String>,
    /// Written as a usage (`[--flag X]`, `a|b`): only its subcommand and flags can be
    /// checked, not that it parses.
    pub usage: bool,
}

/// Words that end a command in a shell line.
const ENDS: [&str; 8] = ["&&", "||", ";", "|", "&", ">", "<", "#"];

/// The `armarl` commands in `text` (a code span or a line of a shell block): each
/// `armarl SUBCOMMAND …` (also `… --bin armarl -- SUBCOMMAND …`), up to a shell operator,
/// a comment or the end.
pub fn armarl_commands(text: &str) -> Vec<Shown> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let mut found = Vec::new();
    for (i, w) in words.iter().enumerate() {
        if !(*w == "armarl" || w.ends_with("/armarl")) {
            continue;
        }
        let mut rest = &words[i + 1..];
        if rest.first() == Some(&"--") {
            rest = &rest[1..];
        }
        let Some(sub) = rest.first() else { continue };
        if !sub.chars().all(|c| c.is_ascii_lowercase() || c == '-') || sub.starts_with('-') {
            continue;
        }
        let mut args = Vec::new();
        for w in rest {
            if ENDS.contains(w) || w.starts_with("$(") || w.starts_with('#') {
                break;
            }
            let closes = w.ends_with(')') && !w.contains('(');
            let word = w.trim_end_matches([';', ')']);
            if !word.is_empty() {
                args.push(word.to_string());
            }
            if closes || w.ends_with(';') {
                break;
            }
        }
        let usage = args.iter().any(|a| a.contains(['[', ']', '|', '…']));
        found.push(Shown { args, usage });
    }
    found
}

/// A placeholder of a shown command (`RUN_DIR`, `FILE`, `K`) as a value that parses as any
/// argument, a path or a number: `1`.
pub fn fill_placeholder(word: &str) -> String {
    let placeholder = word.starts_with(|c: char| c.is_ascii_uppercase())
        && word
            .chars()
            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_');
    if placeholder {
        "1".to_string()
    } else {
        word.to_string()
    }
}

/// The form of a printed line: every number (digits with an optional sign and decimals)
/// as one `#`, every run of spaces as one space. Two lines of the same form say the same
/// things of possibly other numbers, however their columns are padded.
pub fn form(line: &str) -> String {
    let chars: Vec<char> = line.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let signed = c == '-'
            && chars.get(i + 1).is_some_and(char::is_ascii_digit)
            && (i == 0 || !chars[i - 1].is_alphanumeric());
        if c.is_ascii_digit() || signed {
            i += 1;
            while i < chars.len() {
                let decimal = chars[i] == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit);
                if chars[i].is_ascii_digit() || decimal {
                    i += 1;
                } else {
                    break;
                }
            }
            out.push('#');
        } else if c.is_whitespace() {
            while i < chars.len() && chars[i].is_whitespace() {
                i += 1;
            }
            out.push(' ');
        } else {
            out.push(c);
            i += 1;
        }
    }
    out.trim().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marker_names_the_block_right_after_it_and_no_other() {
        let md = "intro\n<!-- checked: armarl model-report -->\n\n```text\na\n  b\n```\n\nprose\n\
                  <!-- checked: x -->\nbetween\n```sh\nc\n```\n  ```toml\n  k = 1\n  ```\n";
        let b = blocks(md);
        assert_eq!(b.len(), 3);
        assert_eq!(b[0].checked.as_deref(), Some("armarl model-report"));
        assert_eq!(
            (b[0].line, b[0].lang.as_str(), b[0].text.as_str()),
            (4, "text", "a\n  b\n")
        );
        assert_eq!(
            b[1].checked, None,
            "a line between the marker and the block"
        );
        assert_eq!(
            b[2].text, "k = 1\n",
            "an indented block is unindented by its fence"
        );
    }

    #[test]
    fn code_spans_are_found_outside_blocks_and_joined_across_lines() {
        let md = "run `armarl train\n--seed 1` or ``a`b``\n```sh\n`not this`\n```\nthen `c`\n";
        let spans = code_spans(md);
        let texts: Vec<&str> = spans.iter().map(|(_, s)| s.as_str()).collect();
        assert_eq!(texts, ["armarl train --seed 1", "a`b", "c"]);
        assert_eq!(spans[0].0, 1);
        assert_eq!(spans[2].0, 6);
    }

    #[test]
    fn commands_end_at_a_shell_operator_and_a_usage_is_told_apart() {
        let c = armarl_commands(
            "armarl train --out R & sleep 30; kill -9 $(grep ^agent-2 R/processes | cut -d, -f3)",
        );
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].args, ["train", "--out", "R"]);
        let c = armarl_commands("bash .ci/setup && cargo run --release --bin armarl -- train");
        assert_eq!(c[0].args, ["train"]);
        let c = armarl_commands("(`armarl config --config c.toml > run/config.toml`)");
        assert!(
            c.is_empty(),
            "a word in backticks is not the command itself"
        );
        let c = armarl_commands("armarl config --config c.toml > run/config.toml");
        assert_eq!(c[0].args, ["config", "--config", "c.toml"]);
        let c = armarl_commands("armarl experiment NAME [--seeds K] [--jobs J]");
        assert!(c[0].usage);
        assert!(
            armarl_commands("armarl = \"/opt/armarl/armarl\"  # its armarl (default)").is_empty()
        );
        assert_eq!(fill_placeholder("RUN_DIR"), "1");
        assert_eq!(fill_placeholder("run.toml"), "run.toml");
    }

    #[test]
    fn links_and_anchors_are_read_as_github_makes_them() {
        let md = "see [a](x.md#b-c) and [d](#e)\n```\n[no](y.md)\n```\n## The `armarl train` run: what's in it\n";
        assert_eq!(
            links(md),
            [(1, "x.md#b-c".to_string()), (1, "#e".to_string())]
        );
        assert_eq!(anchors(md), ["the-armarl-train-run-whats-in-it"]);
        assert_eq!(anchor("A row of metrics.csv"), "a-row-of-metricscsv");
    }

    #[test]
    fn the_form_of_a_line_keeps_its_words_and_drops_its_numbers_and_padding() {
        assert_eq!(
            form("  random                   4.692      144.88     3.378    13.21 %  -4.879"),
            "random # # # # % #"
        );
        assert_eq!(
            form("  ar (this run)            2.767       10.18     0.02 %   0.947"),
            form("  ar (this run)            12.3         1.00     1.50 %  -0.100")
        );
        assert_eq!(form("runs/ar-seed1-1797873441: x"), "runs/ar-seed#-#: x");
        assert_eq!(
            form("3GPP TR 36.942 A.2, 1.2× the episode."),
            "#GPP TR # A.#, #× the episode."
        );
        assert_ne!(form("score: 0.9 (oracle)"), form("score: 0.9 (straight)"));
    }
}
