//! The command lines of the four binaries (issue 17): `--help` (and `-h`) of every binary and
//! every `truck-sim` subcommand is clap's generated help, exits 0 and documents the exit codes;
//! an unknown option, a missing argument or a bad value gets clap's error on stderr and exit
//! code 2; the checks clap cannot make (`campaign --moving` without `--generate`, `--shard`)
//! keep their messages and exit 2 too. Nothing here starts a run: every command ends while its
//! arguments are read.
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use tests::*;

/// Runs `BIN ARGS` with a watchdog (a binary that did not stop at its arguments would wait
/// for its peers; that is a failure, not a hang).
fn run(bin: &str, args: &[&str]) -> Output {
    let mut child = Command::new(bin_dir().join(bin))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("start {bin}: {e}"));
    let t0 = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if t0.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("{bin} {args:?} did not stop at its arguments");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().expect("output")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// `BIN ARGS --help` and `-h`: exit 0, the generated usage line and the exit-code section on
/// stdout, nothing on stderr.
fn assert_help(bin: &str, args: &[&str], usage: &str) {
    for flag in ["--help", "-h"] {
        let mut a = args.to_vec();
        a.push(flag);
        let o = run(bin, &a);
        let out = text(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{bin} {a:?}: {}", text(&o.stderr));
        assert!(
            out.contains(&format!("Usage: {usage}")),
            "{bin} {a:?}:\n{out}"
        );
        assert!(out.contains("Exit codes"), "{bin} {a:?}:\n{out}");
        assert!(
            out.contains("  2  "),
            "{bin} {a:?} documents no exit code 2:\n{out}"
        );
        assert!(o.stderr.is_empty(), "{bin} {a:?}: {}", text(&o.stderr));
    }
}

/// `BIN ARGS`: exit 2, clap's error (`error: ...` containing `what`) on stderr, nothing on
/// stdout.
fn assert_usage_error(bin: &str, args: &[&str], what: &str) {
    let o = run(bin, args);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{bin} {args:?}: {err}");
    assert!(err.starts_with("error: "), "{bin} {args:?}: {err}");
    assert!(err.contains(what), "{bin} {args:?}: {err}");
    assert!(o.stdout.is_empty(), "{bin} {args:?}: {}", text(&o.stdout));
}

const MISSING: &str = "the following required arguments were not provided";
const UNKNOWN: &str = "unexpected argument '--no-such-option'";

#[test]
fn the_three_processes_have_generated_help_and_exit_2_on_bad_arguments() {
    let s = scenario("straight");
    let s = s.to_str().unwrap();
    for bin in ["controller", "planner", "plant-sim"] {
        assert_help(bin, &[], &format!("{bin} [OPTIONS] <SCENARIO.toml>"));
        assert_usage_error(bin, &[], MISSING);
        assert_usage_error(bin, &[s, "--no-such-option"], UNKNOWN);
        assert_usage_error(
            bin,
            &[s, "--run-id"],
            "a value is required for '--run-id <ID>'",
        );
        assert_usage_error(bin, &[s, s], "unexpected argument");
    }
    assert_usage_error(
        "controller",
        &[s, "--method", "9"],
        "invalid value '9' for '--method <M>'",
    );
    assert_usage_error(
        "controller",
        &[s, "--controller", "lqr"],
        "invalid value 'lqr' for '--controller <K>'",
    );
    assert_usage_error(
        "plant-sim",
        &[s, "--seed", "x"],
        "invalid value 'x' for '--seed <N>'",
    );
    assert_usage_error(
        "plant-sim",
        &[s, "--actuation", "wifi"],
        "invalid value 'wifi' for '--actuation <FROM>'",
    );
}

#[test]
fn every_truck_sim_command_has_generated_help_and_exits_2_on_bad_arguments() {
    let s = scenario("straight");
    let s = s.to_str().unwrap();
    assert_help("truck-sim", &[], "truck-sim <COMMAND>");
    // No arguments at all: the help on stdout, exit 0 (as before clap).
    let o = run("truck-sim", &[]);
    assert_eq!(o.status.code(), Some(0));
    assert!(text(&o.stdout).contains("Usage: truck-sim <COMMAND>"));
    for (cmd, usage) in [
        ("run", "truck-sim run [OPTIONS] <SCENARIO.toml>"),
        ("plan", "truck-sim plan [OPTIONS] <SCENARIO.toml>"),
        ("check", "truck-sim check <SCENARIO.toml>"),
        (
            "generate",
            "truck-sim generate [OPTIONS] --count <N> --seed <S> <OUTDIR>",
        ),
        ("campaign", "truck-sim campaign [OPTIONS] [DIR]"),
        ("replay", "truck-sim replay [OPTIONS] <DIR>"),
    ] {
        assert_help("truck-sim", &[cmd], usage);
        assert_usage_error("truck-sim", &[cmd, s, "--no-such-option"], UNKNOWN);
    }
    assert_help(
        "truck-sim",
        &["campaign", "merge"],
        "truck-sim campaign merge --out <OUT> <OUT1>...",
    );
    assert_usage_error("truck-sim", &["runn", s], "unrecognized subcommand 'runn'");
    for cmd in ["run", "plan", "check", "replay"] {
        assert_usage_error("truck-sim", &[cmd], MISSING);
    }
    assert_usage_error(
        "truck-sim",
        &["generate", "/nonexistent", "--count", "2"],
        MISSING,
    );
    assert_usage_error("truck-sim", &["campaign", "merge", "x"], MISSING);
    assert_usage_error("truck-sim", &["campaign", "merge", "--out", "x"], MISSING);
    assert_usage_error(
        "truck-sim",
        &["run", s, "--method", "5"],
        "invalid value '5' for '--method <M>'",
    );
    assert_usage_error(
        "truck-sim",
        &["campaign", "x", "--controller", "lqr"],
        "invalid value 'lqr' for '--controller <K>'",
    );
    assert_usage_error(
        "truck-sim",
        &["generate", "/nonexistent", "--count", "many", "--seed", "1"],
        "invalid value 'many' for '--count <N>'",
    );
}

/// The campaign's checks that span options are the commands' own: the same messages as
/// before clap, and exit 2 like the parser's.
#[test]
fn campaign_checks_the_parser_cannot_make_exit_2_with_their_messages() {
    let dir = repo().join("scenarios");
    let dir = dir.to_str().unwrap();
    for (args, msg) in [
        (
            vec!["campaign", dir, "--moving"],
            "--moving belongs to --generate N --seed S",
        ),
        (
            vec!["campaign", "--generate", "3"],
            "--generate N needs --seed S (and --seed belongs to --generate)",
        ),
        (
            vec!["campaign"],
            "expected one scenario folder DIR, or --generate N --seed S",
        ),
        (
            vec!["campaign", dir, "--generate", "2", "--seed", "1"],
            "either a folder DIR or --generate N --seed S, not both",
        ),
        (vec!["campaign", dir, "--jobs", "0"], "--jobs 0: at least 1"),
        (
            vec!["campaign", dir, "--shard", "4/3"],
            "--shard 4/3: need 1 ≤ K ≤ N",
        ),
        (
            vec!["campaign", dir, "--shard", "x"],
            "--shard x: expected K/N, e.g. 3/8",
        ),
    ] {
        let o = run("truck-sim", &args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(
            err,
            format!("truck-sim: {msg}; see truck-sim campaign --help\n"),
            "{args:?}"
        );
    }
}
