//! The command line itself: every flag of `chaomask`, `chaomask-tx` and
//! `chaomask-rx` has a help line, no flag shows an empty default, and the
//! three binaries share one vocabulary.

use clap::CommandFactory;

use crate::Cli;

/// Every argument of `cmd` and its subcommands, as `(path, arg)`.
fn walk<'a>(cmd: &'a clap::Command, path: String, out: &mut Vec<(String, &'a clap::Arg)>) {
    for a in cmd.get_arguments() {
        out.push((path.clone(), a));
    }
    for s in cmd.get_subcommands() {
        walk(s, format!("{path} {}", s.get_name()), out);
    }
}

fn commands() -> Vec<clap::Command> {
    vec![
        Cli::command(),
        chaomask_tx::TxArgs::command(),
        chaomask_rx::RxArgs::command(),
    ]
}

fn problems(cmd: &clap::Command) -> Vec<String> {
    let mut args = Vec::new();
    walk(cmd, cmd.get_name().to_string(), &mut args);
    let mut bad = Vec::new();
    for (path, a) in args {
        let id = a.get_id().as_str();
        // clap's own --help and --version, and hidden arguments.
        if matches!(id, "help" | "version") || a.is_hide_set() {
            continue;
        }
        let name = a
            .get_long()
            .map(|l| format!("--{l}"))
            .unwrap_or_else(|| id.to_string());
        if a.get_help().is_none() && a.get_long_help().is_none() {
            bad.push(format!("{path} {name}: no help line"));
        }
        if !a.is_hide_default_value_set() && a.get_default_values().iter().any(|v| v.is_empty()) {
            bad.push(format!("{path} {name}: shows [default: \"\"]"));
        }
    }
    bad
}

#[test]
fn every_flag_of_every_command_has_a_help_line_and_no_empty_default() {
    let bad: Vec<String> = commands().iter().flat_map(problems).collect();
    assert!(
        bad.is_empty(),
        "{} problems:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn the_walk_sees_a_missing_help_line() {
    // The check itself can fail: a bare flag and an empty default.
    let cmd = clap::Command::new("t")
        .arg(clap::Arg::new("bare").long("bare"))
        .arg(
            clap::Arg::new("to")
                .long("to")
                .help("where")
                .default_value(""),
        );
    assert_eq!(
        problems(&cmd),
        ["t --bare: no help line", "t --to: shows [default: \"\"]"]
    );
}

#[test]
fn the_command_definitions_are_consistent() {
    for c in commands() {
        c.debug_assert();
    }
}

#[test]
fn renamed_flags_keep_their_old_spelling_as_a_hidden_alias() {
    use clap::Parser;
    let parse = |args: &[&str]| {
        crate::Cli::try_parse_from(args).unwrap_or_else(|e| panic!("{args:?}: {e}"))
    };
    for flag in ["--replicates", "--seeds"] {
        let c = parse(&["chaomask", "sweep", flag, "3"]);
        let crate::Cmd::Sweep(s) = c.cmd else {
            panic!("not sweep")
        };
        assert_eq!(s.run.seeds, 3, "{flag}");
    }
    for flag in ["--steps", "--size"] {
        let c = parse(&["chaomask", "lyapunov-map", flag, "7"]);
        let crate::Cmd::LyapunovMap(m) = c.cmd else {
            panic!("not lyapunov-map")
        };
        assert_eq!(m.size, 7, "{flag}");
    }
    for flag in ["--sync-threshold", "--threshold"] {
        let c = parse(&["chaomask", "simulate", "sync", flag, "1e-5"]);
        let crate::Cmd::Simulate(crate::lab::SimulateCmd::Sync(s)) = c.cmd else {
            panic!("not simulate sync")
        };
        assert_eq!(s.threshold, 1e-5, "{flag}");
    }
    // The old spellings stay out of the help.
    let help = crate::Cli::command()
        .find_subcommand_mut("sweep")
        .expect("sweep")
        .render_long_help()
        .to_string();
    assert!(
        help.contains("--replicates") && !help.contains("aliases"),
        "{help}"
    );
}
