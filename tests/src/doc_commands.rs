//! The command lines the documents show, for the binaries' own tests: every `coordinator
//! ...` or `agent ...` line of a ```sh block in README.md, CONTRIBUTING.md, ARCHITECTURE.md
//! and docs/*.md, split into words as a shell would, so that each binary can hand them to
//! its own argument parser. Standard library only: `coordinator` and `agent` include this
//! file into their unit tests (`#[path]`), and `shoal-tests` into its own.

use std::path::{Path, PathBuf};

/// One command line of the documents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DocCommand {
    /// `file:line` where the command starts.
    pub at: String,
    /// The words, the program's name (without its directory) first.
    pub argv: Vec<String>,
}

/// The documents that show commands, under the workspace root.
pub fn doc_files(root: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = ["README.md", "CONTRIBUTING.md", "ARCHITECTURE.md"]
        .iter()
        .map(|f| root.join(f))
        .collect();
    let mut guide: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "md"))
                .collect()
        })
        .unwrap_or_default();
    guide.sort();
    files.extend(guide);
    files
}

/// Every command line of `program` (`coordinator` or `agent`) in the documents under
/// `root`. Lines with a placeholder (`...`, `…`, `<name>`) are left out.
pub fn commands(root: &Path, program: &str) -> Vec<DocCommand> {
    let mut out = Vec::new();
    for file in doc_files(root) {
        let text =
            std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let name = file
            .strip_prefix(root)
            .unwrap_or(&file)
            .display()
            .to_string();
        for (line, command) in shell_lines(&text) {
            if placeholder(&command) {
                continue;
            }
            for argv in segments(&command) {
                if let Some(argv) = invocation(&argv, program) {
                    out.push(DocCommand {
                        at: format!("{name}:{line}"),
                        argv,
                    });
                }
            }
        }
    }
    out
}

/// The lines of the ```sh (or ```bash, ```shell) blocks, with `\` continuations joined,
/// each with the line number it starts on.
pub fn shell_lines(markdown: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut in_other = false;
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in markdown.lines().enumerate() {
        let trimmed = raw.trim_start();
        if let Some(info) = trimmed.strip_prefix("```") {
            if in_sh || in_other {
                in_sh = false;
                in_other = false;
            } else if ["sh", "bash", "shell"].contains(&info.trim()) {
                in_sh = true;
            } else {
                in_other = true;
            }
            continue;
        }
        if !in_sh {
            continue;
        }
        let (start, mut text) = pending.take().unwrap_or((i + 1, String::new()));
        match raw.trim_end().strip_suffix('\\') {
            Some(head) => {
                text.push_str(head);
                text.push(' ');
                pending = Some((start, text));
            }
            None => {
                text.push_str(raw);
                out.push((start, text));
            }
        }
    }
    out
}

/// A word or a shell operator.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Token {
    Word(String),
    /// `&&`, `||`, `|`, `;`, `&`: between commands.
    Control,
    /// `>`, `>>`, `<`, `2>`: the next word is a file.
    Redirect,
}

/// Split a line into words and operators as a shell would (quotes, backslashes, `#`
/// comments; no expansion).
fn tokens(line: &str) -> Vec<Token> {
    let mut out = Vec::new();
    let mut word = String::new();
    let mut in_word = false;
    let mut chars = line.chars().peekable();
    let flush = |out: &mut Vec<Token>, word: &mut String, in_word: &mut bool| {
        if *in_word {
            out.push(Token::Word(std::mem::take(word)));
            *in_word = false;
        }
    };
    while let Some(c) = chars.next() {
        match c {
            '\'' => {
                in_word = true;
                for q in chars.by_ref() {
                    if q == '\'' {
                        break;
                    }
                    word.push(q);
                }
            }
            '"' => {
                in_word = true;
                while let Some(q) = chars.next() {
                    match q {
                        '"' => break,
                        '\\' => {
                            if let Some(n) = chars.next() {
                                word.push(n);
                            }
                        }
                        _ => word.push(q),
                    }
                }
            }
            '\\' => {
                in_word = true;
                if let Some(n) = chars.next() {
                    word.push(n);
                }
            }
            '#' if !in_word => break,
            ' ' | '\t' => flush(&mut out, &mut word, &mut in_word),
            '&' | '|' | ';' => {
                flush(&mut out, &mut word, &mut in_word);
                if chars.peek() == Some(&c) {
                    chars.next();
                }
                out.push(Token::Control);
            }
            '>' | '<' => {
                if word == "2" || word == "1" {
                    word.clear();
                    in_word = false;
                }
                flush(&mut out, &mut word, &mut in_word);
                if chars.peek() == Some(&'>') {
                    chars.next();
                }
                out.push(Token::Redirect);
            }
            _ => {
                in_word = true;
                word.push(c);
            }
        }
    }
    flush(&mut out, &mut word, &mut in_word);
    out
}

/// The simple commands of a line, redirections left out.
fn segments(line: &str) -> Vec<Vec<String>> {
    let mut out = vec![Vec::new()];
    let mut redirect = false;
    for t in tokens(line) {
        match t {
            Token::Control => out.push(Vec::new()),
            Token::Redirect => redirect = true,
            Token::Word(w) if redirect => {
                redirect = false;
                let _ = w;
            }
            Token::Word(w) => out.last_mut().expect("one segment at least").push(w),
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// Whether a line holds something to fill in: `...`, `…` or a `<name>`.
fn placeholder(line: &str) -> bool {
    let named = line.match_indices('<').any(|(i, _)| {
        let rest = &line[i + 1..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || matches!(c, '-' | '_'))
            .collect();
        !name.is_empty() && rest[name.len()..].starts_with('>')
    });
    named || line.contains("...") || line.contains('…')
}

/// The words of `program` in one simple command: `coordinator ...`,
/// `./target/release/coordinator ...` or `cargo run ... -p coordinator -- ...`.
fn invocation(words: &[String], program: &str) -> Option<Vec<String>> {
    let words: Vec<&String> = words
        .iter()
        .skip_while(|w| w.contains('=') && !w.starts_with('-'))
        .collect();
    let first = words.first()?;
    let args: Vec<&String> = if first.rsplit('/').next() == Some(program) {
        words[1..].to_vec()
    } else if first.as_str() == "cargo" && words.get(1).is_some_and(|w| w.as_str() == "run") {
        let package = words
            .windows(2)
            .find(|w| w[0].as_str() == "-p" || w[0].as_str() == "--package")
            .map(|w| w[1].as_str());
        if package != Some(program) {
            return None;
        }
        let dashes = words.iter().position(|w| w.as_str() == "--")?;
        words[dashes + 1..].to_vec()
    } else {
        return None;
    };
    let mut argv = vec![program.to_string()];
    argv.extend(args.into_iter().cloned());
    Some(argv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(line: &str) -> Vec<Vec<String>> {
        segments(line)
    }

    #[test]
    fn a_shell_line_splits_into_the_commands_a_shell_would_run() {
        let w = words(
            "cargo build -p agent && ./target/release/coordinator run a.toml --out 'r 1' # note",
        );
        assert_eq!(w.len(), 2);
        assert_eq!(
            invocation(&w[1], "coordinator").unwrap(),
            ["coordinator", "run", "a.toml", "--out", "r 1"]
        );
        let w = words("coordinator compose a.toml --secure > docker-compose.yml");
        assert_eq!(
            invocation(&w[0], "coordinator").unwrap(),
            ["coordinator", "compose", "a.toml", "--secure"]
        );
        let w = words("cargo run --release -p coordinator -- simulate a.toml --out x");
        assert_eq!(
            invocation(&w[0], "coordinator").unwrap(),
            ["coordinator", "simulate", "a.toml", "--out", "x"]
        );
        assert_eq!(invocation(&w[0], "agent"), None);
        let w = words("coordinator fault --run r cut 5->3");
        assert_eq!(
            w[0].last().unwrap(),
            "5-",
            "an unquoted > redirects, as in a shell"
        );
        let w = words("coordinator fault --run r cut '5->3'");
        assert_eq!(w[0].last().unwrap(), "5->3");
        let w = words("docker cp \"$(docker-compose ps -q coordinator)\":/runs x");
        assert_eq!(invocation(&w[0], "coordinator"), None);
        assert!(placeholder(
            "coordinator run S --zenoh-config <out>/x.json5"
        ));
        assert!(placeholder("coordinator merge ship-1 ... --out x"));
        assert!(!placeholder(
            "coordinator compose a.toml > docker-compose.yml"
        ));
    }

    #[test]
    fn continuations_join_and_only_shell_blocks_count() {
        let md = "text\n```sh\ncoordinator run a \\\n    --out b\n# c\n```\n```toml\ncoordinator = 1\n```\n";
        assert_eq!(
            shell_lines(md),
            [
                (3, "coordinator run a      --out b".to_string()),
                (5, "# c".to_string())
            ]
        );
    }
}
