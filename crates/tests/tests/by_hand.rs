//! The three processes started by hand, as a user would in three terminals (README "Each binary
//! can be started by hand"): no `truck-sim` launcher and no recorder. Each prints its start
//! line, ends on its own (plant-sim with the outcome, the controller after plant-sim's end of
//! run, the planner once the controller is gone) with exit code 0 and its summary, and no
//! process of the run is left. Lockstep, so that the run does not depend on the machine's load;
//! the 120 s watchdog only catches a hang.
use std::fs::File;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use tests::*;

fn start(name: &str, dir: &Path, run_id: &str, scenario_file: &Path) -> Child {
    let out = File::create(dir.join(format!("{name}.out"))).unwrap();
    let err = File::create(dir.join(format!("{name}.err"))).unwrap();
    Command::new(bin_dir().join(name))
        .arg(scenario_file)
        .args(["--run-id", run_id])
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .unwrap_or_else(|e| panic!("start {name}: {e}"))
}

fn text(dir: &Path, name: &str, ext: &str) -> String {
    std::fs::read_to_string(dir.join(format!("{name}.{ext}"))).unwrap_or_default()
}

#[test]
fn three_processes_started_by_hand_end_on_their_own_with_their_summaries() {
    let dir = out_dir("by-hand");
    std::fs::create_dir_all(&dir).unwrap();
    let run_id = format!("byhand{}", std::process::id());
    let file = scenario("straight");
    // In the order of the README's three terminals.
    let names = ["planner", "controller", "plant-sim"];
    let mut kids: Vec<(&str, Child, Option<ExitStatus>)> = names
        .iter()
        .map(|n| (*n, start(n, &dir, &run_id, &file), None))
        .collect();
    let pids: Vec<u32> = kids.iter().map(|(_, c, _)| c.id()).collect();
    let t0 = Instant::now();
    while kids.iter().any(|(_, _, s)| s.is_none()) {
        for (_, c, s) in kids.iter_mut() {
            if s.is_none() {
                *s = c.try_wait().unwrap();
            }
        }
        if t0.elapsed() > Duration::from_secs(120) {
            let report: Vec<String> = kids
                .iter()
                .map(|(n, _, s)| {
                    format!(
                        "{n}: {s:?}\n{}{}",
                        text(&dir, n, "out"),
                        text(&dir, n, "err")
                    )
                })
                .collect();
            for (_, c, _) in kids.iter_mut() {
                let _ = c.kill();
            }
            panic!("a process did not end on its own:\n{}", report.join("\n"));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for (n, _, s) in &kids {
        let out = text(&dir, n, "out");
        let err = text(&dir, n, "err");
        assert_eq!(s.unwrap().code(), Some(0), "{n} exit code\n{out}\n{err}");
        let mut lines = out.lines();
        let first = lines.next().unwrap_or_default();
        assert!(
            first.starts_with(&format!("{n}: scenario straight"))
                && first.contains(&format!("run id {run_id}"))
                && first.contains("lockstep mode")
                && first.contains("waiting for"),
            "{n} start line: {out}"
        );
        let last = out.lines().last().unwrap_or_default();
        match *n {
            "plant-sim" => assert!(
                last.starts_with("plant-sim: goal_reached after")
                    && last.contains("goal error")
                    && last.contains("allocations after init 0"),
                "plant-sim summary: {out}"
            ),
            "controller" => assert!(
                last.starts_with("controller: end of run after")
                    && last.contains("deadline misses 0")
                    && last.contains("step p50")
                    && last.contains("wake-up")
                    && last.contains("allocations after init 0 (system allocator)")
                    && !last.contains("pool takes 0"),
                "controller summary: {out}"
            ),
            _ => assert!(
                last.starts_with("planner: the controller is gone after")
                    && last.contains("1 new paths")
                    && last.contains("solve p50"),
                "planner summary: {out}"
            ),
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    for p in pids {
        assert!(!alive(p), "{p} ({:?}) outlived the run", comm(p));
    }
}

/// One realtime run through the launcher: the controller and plant-sim allocate nothing after
/// init there too (iceoryx2 included), and report their wake-up latency against the absolute
/// deadline. Only the presence and consistency of the figures is checked, never their size.
#[test]
fn a_realtime_run_allocates_nothing_and_reports_wakeup_latency() {
    let out = out_dir("realtime-alloc");
    let o = truck_sim(
        &[
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--realtime",
        ],
        Duration::from_secs(180),
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}");
    let r = report(&out);
    assert_eq!(r["mode"], "realtime");
    assert_controller_allocates_nothing(&r);
    for who in ["controller", "plant"] {
        let p50 = num(&r, &[who, "wakeup_latency_us", "p50"]);
        let p99 = num(&r, &[who, "wakeup_latency_us", "p99"]);
        let max = num(&r, &[who, "wakeup_latency_us", "max"]);
        assert!(
            0.0 <= p50 && p50 <= p99 && p99 <= max,
            "{who}: {p50} {p99} {max}"
        );
    }
    assert!(stdout.contains(", wake-up p50 "), "{stdout}");
}
