//! README.md against the CLI, so the guide cannot drift from `springride --help`:
//! - the table under "## Commands" is exactly clap's list of subcommands (name and one-line
//!   description, in order);
//! - every long flag the README gives a subcommand exists in that subcommand's `--help`: the
//!   flags of each command line `springride SUB …` (or `cargo run --release -- SUB …`) in a code
//!   block or code span, and every flag in a code span of a section headed "### `SUB`…" (a
//!   heading naming several, "### `synth`, `inspect`", takes a flag of any of them).
//!
//! Self-contained (no `tests/common`), so it can move into any test harness as a module.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

const README: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/README.md");

fn help(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_springride"))
        .args(args)
        .env("COLUMNS", "200")
        .output()
        .expect("run springride");
    assert!(o.status.success(), "springride {args:?} failed");
    String::from_utf8(o.stdout).expect("help is UTF-8")
}

/// `springride --help`'s "Commands:" section as (name, description), `help` left out; a
/// description clap wrapped onto further lines is joined.
fn subcommands() -> Vec<(String, String)> {
    let h = help(&["--help"]);
    let mut out: Vec<(String, String)> = Vec::new();
    for line in h
        .lines()
        .skip_while(|l| *l != "Commands:")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
    {
        let indent = line.len() - line.trim_start().len();
        let text = line.trim();
        match out.last_mut() {
            Some(last) if indent > 2 => {
                last.1.push(' ');
                last.1.push_str(text);
            }
            _ => {
                let (name, about) = text.split_once(char::is_whitespace).unwrap_or((text, ""));
                out.push((name.to_string(), about.trim().to_string()));
            }
        }
    }
    out.retain(|(name, _)| name != "help");
    assert!(
        !out.is_empty(),
        "no subcommands found in `springride --help`:\n{h}"
    );
    out
}

/// The command table as the README must have it.
fn table(cmds: &[(String, String)]) -> String {
    let mut t = String::from("| command | what it does |\n|---|---|\n");
    for (name, about) in cmds {
        t += &format!("| `springride {name}` | {} |\n", about.replace('|', "\\|"));
    }
    t
}

/// The first table after the "## Commands" heading, as (name, description).
fn readme_table(readme: &str) -> Vec<(String, String)> {
    readme
        .lines()
        .skip_while(|l| l.trim() != "## Commands")
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2) // header and separator
        .map(|row| {
            let cells = row.trim().trim_start_matches('|').trim_end_matches('|');
            let (name, about) = cells.split_once(" | ").unwrap_or((cells, ""));
            let name = name.trim().trim_matches('`');
            let name = name.strip_prefix("springride ").unwrap_or(name);
            (name.to_string(), about.trim().replace("\\|", "|"))
        })
        .collect()
}

/// The long flags an option line of `--help` defines (`  -c, --config <FILE>` → `--config`).
fn defined_flags(help: &str) -> BTreeSet<String> {
    help.lines()
        .map(str::trim_start)
        .filter(|l| l.starts_with('-'))
        .flat_map(|l| {
            l.split([' ', ','])
                .filter(|t| !t.is_empty())
                .take_while(|t| t.starts_with('-'))
                .filter_map(flag_name)
                .collect::<Vec<_>>()
        })
        .collect()
}

/// `--name` of a token like `--name`, `--name=V` or `--name[=V]`; `None` for anything else.
fn flag_name(token: &str) -> Option<String> {
    let rest = token.strip_prefix("--")?;
    let name: String = rest
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
        .collect();
    (name.len() > 1 && name.starts_with(|c: char| c.is_ascii_lowercase()))
        .then(|| format!("--{name}"))
}

/// The subcommand and long flags of one command line (`springride SUB …` or
/// `cargo run --release -- SUB …`), up to a pipe, `;`, `&&` or a comment.
fn command_flags(line: &str, subs: &BTreeSet<&str>) -> Option<(String, Vec<String>)> {
    let line = line.trim().trim_start_matches("$ ");
    let line = line.split(['|', ';', '#']).next()?.split("&&").next()?;
    let mut words = line.split_whitespace();
    match words.next()? {
        "springride" => {}
        "cargo" => {
            // cargo run [--release] -- SUB …
            let before: Vec<&str> = words.by_ref().take_while(|w| *w != "--").collect();
            if before.first() != Some(&"run") {
                return None;
            }
        }
        _ => return None,
    }
    let sub = words.next()?;
    subs.contains(sub).then(|| {
        (
            sub.to_string(),
            words.filter_map(flag_name).collect::<Vec<_>>(),
        )
    })
}

/// Every (subcommands, flag, README line number) the README mentions: the flag must be one of
/// those subcommands' (one, for a command line; those a section heading names, for its prose).
fn readme_flags(readme: &str, subs: &BTreeSet<&str>) -> Vec<(Vec<String>, String, usize)> {
    let mut found = Vec::new();
    let mut in_block = false;
    let mut section: Vec<String> = Vec::new();
    let mut pending = String::new(); // a code line continued with `\`
    for (i, line) in readme.lines().enumerate() {
        let n = i + 1;
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            continue;
        }
        if in_block {
            pending.push_str(line.trim_end().trim_end_matches('\\'));
            pending.push(' ');
            if line.trim_end().ends_with('\\') {
                continue;
            }
            if let Some((sub, flags)) = command_flags(&pending, subs) {
                found.extend(flags.into_iter().map(|f| (vec![sub.clone()], f, n)));
            }
            pending.clear();
            continue;
        }
        if let Some(h) = line.strip_prefix('#') {
            let level = 1 + h.chars().take_while(|c| *c == '#').count();
            if level <= 3 {
                // "### `SUB`…" (or `springride SUB`, or several) starts a command's section.
                section.clear();
                let text = h.trim_start_matches('#').trim();
                if level == 3 && text.starts_with('`') {
                    section = text
                        .split('`')
                        .skip(1)
                        .step_by(2)
                        .map(|c| c.strip_prefix("springride ").unwrap_or(c))
                        .filter(|c| subs.contains(c))
                        .map(str::to_string)
                        .collect();
                }
            }
        }
        // Code spans: `…` pairs on the line.
        for span in line.split('`').skip(1).step_by(2) {
            if let Some((sub, flags)) = command_flags(span, subs) {
                found.extend(flags.into_iter().map(|f| (vec![sub.clone()], f, n)));
            } else if !section.is_empty() && span.starts_with("--") {
                for f in span.split_whitespace().filter_map(flag_name) {
                    found.push((section.clone(), f, n));
                }
            }
        }
    }
    found
}

#[test]
fn readme_command_table_is_clap_help() {
    let readme = std::fs::read_to_string(README).expect("read README.md");
    let cmds = subcommands();
    assert!(
        readme_table(&readme) == cmds,
        "README.md's command table (the first table under \"## Commands\") differs from \
         `springride --help`.\nFix: replace it with the table below, generated from clap's \
         help. A description is changed in src/main.rs (the subcommand's doc comment), not \
         in the README.\n\n{}",
        table(&cmds)
    );
}

#[test]
fn readme_flags_exist_in_each_subcommands_help() {
    let readme = std::fs::read_to_string(README).expect("read README.md");
    let cmds = subcommands();
    let subs: BTreeSet<&str> = cmds.iter().map(|(n, _)| n.as_str()).collect();
    let defined: BTreeMap<&str, BTreeSet<String>> = subs
        .iter()
        .map(|s| (*s, defined_flags(&help(&[s, "--help"]))))
        .collect();
    let mentioned = readme_flags(&readme, &subs);
    assert!(
        mentioned.len() >= 20,
        "only {} flags found in README.md: is the parser still reading it?",
        mentioned.len()
    );
    let unknown: Vec<String> = mentioned
        .iter()
        .filter(|(subs, flag, _)| !subs.iter().any(|s| defined[s.as_str()].contains(flag)))
        .map(|(subs, flag, n)| format!("  README.md:{n}: `{flag}` of `{}`", subs.join("`/`")))
        .collect();
    assert!(
        unknown.is_empty(),
        "README.md mentions flags that `springride SUB --help` does not list (renamed or \
         removed?). Fix the README (or the flag):\n{}",
        unknown.join("\n")
    );
}
