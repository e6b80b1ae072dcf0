//! Determinism end to end (issue 20): the three real processes (plant-sim, controller with the
//! MPC, planner) in lockstep, on scenarios with static obstacles (`busy_road`, `parking_lot`),
//! moving ones (`busy_road`, `crossing_left`) and re-plans (`busy_road`). Two runs
//! with the scenario's seed write byte-identical logs of every deterministic topic (each
//! `log/*.bin` and `can.log`); a third run with another seed differs in its sensors, its
//! commands and the truck's true motion. Each run's controller also reports its own allocation
//! count after init, which must be 0, iceoryx2 included, with every loan a take of the fixed
//! pool (the process-level counterpart of `alloc_controller_mpc`).
use std::path::{Path, PathBuf};
use std::time::Duration;
use tests::*;

/// Every topic the recorder logs (`truck-sim`'s `Recorder`): the test fails when the folder holds
/// another set, so a new topic cannot go unchecked.
const TOPICS: [&str; 6] = [
    "actuation",
    "controller_state",
    "path",
    "plan_request",
    "sensors",
    "truth",
];

/// Scenario and another seed for the third run.
const SCENARIOS: [(&str, u64); 3] = [("busy_road", 8), ("parking_lot", 24), ("crossing_left", 8)];

/// The logs of one run: `(file name, bytes)`, the topic logs in [`TOPICS`] order, then
/// `can.log`.
struct Run {
    dir: PathBuf,
    logs: Vec<(String, Vec<u8>)>,
    report: serde_json::Value,
}

fn run(name: &str, seed: Option<u64>, tag: &str) -> Run {
    let dir = out_dir(&format!("det-{name}-{tag}"));
    let file = scenario(name);
    let seed_arg = seed.map(|s| s.to_string());
    let mut args = vec![
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ];
    if let Some(s) = &seed_arg {
        args.extend(["--seed", s]);
    }
    let o = truck_sim(&args, Duration::from_secs(300));
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut found: Vec<String> = std::fs::read_dir(dir.join("log"))
        .expect("log folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    found.sort();
    let want: Vec<String> = TOPICS.iter().map(|t| format!("{t}.bin")).collect();
    assert_eq!(found, want, "{name}: the recorder's topic logs");
    let mut logs: Vec<(String, Vec<u8>)> = want
        .iter()
        .map(|f| (f.clone(), read(&dir.join("log").join(f))))
        .collect();
    logs.push(("can.log".into(), read(&dir.join("can.log"))));
    for (f, bytes) in &logs {
        assert!(!bytes.is_empty(), "{name} ({tag}): {f} is empty");
    }
    let report = report(&dir);
    Run { dir, logs, report }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Where two logs first differ: the byte offset and, for a length-prefixed topic log, the
/// record index (a message, not megabytes of bytes).
fn first_difference(file: &str, a: &[u8], b: &[u8]) -> Option<String> {
    let at = a
        .iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or((a.len() != b.len()).then(|| a.len().min(b.len())))?;
    let record = if file.ends_with(".bin") {
        let (mut i, mut k) = (0usize, 0usize);
        while i + 4 <= a.len() {
            let n = u32::from_le_bytes(a[i..i + 4].try_into().unwrap()) as usize;
            if at < i + 4 + n {
                break;
            }
            i += 4 + n;
            k += 1;
        }
        format!(", record {k}")
    } else {
        let line = a[..at.min(a.len())].iter().filter(|&&c| c == b'\n').count() + 1;
        format!(", line {line}")
    };
    Some(format!(
        "{file}: first difference at byte {at}{record} (lengths {} and {})",
        a.len(),
        b.len()
    ))
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes_with_the_mpc() {
    let mut problems = Vec::new();
    for (name, other_seed) in SCENARIOS {
        let a = run(name, None, "a");
        let b = run(name, None, "b");
        let c = run(name, Some(other_seed), "c");
        let own_seed = count(&a.report, &["seed"]);
        assert_ne!(
            own_seed, other_seed,
            "{name}: the third run needs another seed"
        );
        for r in [&a, &b, &c] {
            assert_eq!(r.report["controller_kind"], "mpc", "{name}");
            assert_eq!(r.report["mode"], "lockstep", "{name}");
            assert_controller_allocates_nothing(&r.report);
        }
        // The planner planned: the logs hold the stages under test.
        let requests: Vec<ipc_types::msg::PlanRequest> =
            read_log(&a.dir.join("log/plan_request.bin"));
        assert!(!requests.is_empty(), "{name}: no plan request");
        for ((f, x), (_, y)) in a.logs.iter().zip(&b.logs) {
            if let Some(d) = first_difference(f, x, y) {
                problems.push(format!("{name}, same seed {own_seed}: {d}"));
            }
        }
        for (f, x) in &a.logs {
            let stem = f.trim_end_matches(".bin");
            if !["sensors", "actuation", "truth"].contains(&stem) {
                continue;
            }
            let y = &c.logs.iter().find(|(g, _)| g == f).expect("same files").1;
            if first_difference(f, x, y).is_none() {
                problems.push(format!(
                    "{name}: {f} is identical with seeds {own_seed} and {other_seed}"
                ));
            }
        }
        println!(
            "{name}: {} / {} / {} ({} requests); {} logs compared",
            a.report["outcome"],
            b.report["outcome"],
            c.report["outcome"],
            requests.len(),
            a.logs.len()
        );
        for r in [a, b, c] {
            let _ = std::fs::remove_dir_all(&r.dir);
        }
    }
    assert!(problems.is_empty(), "{problems:#?}");
}
