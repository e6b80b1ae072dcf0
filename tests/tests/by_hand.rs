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

/// The tests run one after the other: two realtime runs and a lockstep one at once on a
/// 2-core machine would measure each other.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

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
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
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
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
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

/// Started by hand in realtime, the controller is killed mid-run: the planner notices within
/// its one-second idle check and ends with exit code 0 and its summary, plant-sim ends with
/// exit code 2 ("the controller is gone") instead of driving on to the scenario's duration, and
/// no process of the run is left.
#[test]
fn a_killed_controller_takes_the_planner_and_plant_sim_with_it() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("by-hand-kill");
    std::fs::create_dir_all(&dir).unwrap();
    let run_id = format!("byhandkill{}", std::process::id());
    let file = scenario("straight");
    let start_rt = |name: &str| {
        let out = File::create(dir.join(format!("{name}.out"))).unwrap();
        let err = File::create(dir.join(format!("{name}.err"))).unwrap();
        Command::new(bin_dir().join(name))
            .arg(&file)
            .args(["--run-id", &run_id, "--realtime"])
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"))
    };
    let mut planner = start_rt("planner");
    let mut controller = start_rt("controller");
    let mut plant = start_rt("plant-sim");
    // Wait until the controller has ticked (its first progress line), then kill it.
    let t0 = Instant::now();
    while !text(&dir, "controller", "err").contains("controller: t = ") {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the controller never ticked: {}",
            text(&dir, "controller", "err")
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    controller.kill().unwrap();
    controller.wait().unwrap();
    let wait = |c: &mut Child, name: &str| -> ExitStatus {
        let t1 = Instant::now();
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                return s;
            }
            if t1.elapsed() > Duration::from_secs(30) {
                let _ = c.kill();
                panic!(
                    "{name} outlived the controller: {}",
                    text(&dir, name, "out")
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let ps = wait(&mut planner, "planner");
    let ss = wait(&mut plant, "plant-sim");
    let pout = text(&dir, "planner", "out");
    assert_eq!(ps.code(), Some(0), "{pout}");
    assert!(
        pout.lines()
            .last()
            .unwrap_or_default()
            .starts_with("planner: the controller is gone after"),
        "{pout}"
    );
    let serr = text(&dir, "plant-sim", "err");
    assert_eq!(ss.code(), Some(2), "{serr}");
    assert!(serr.contains("the controller is gone"), "{serr}");
}

/// Started by hand in realtime, plant-sim is stopped for 0.3 s (SIGSTOP, as a long preemption
/// would) and then catches up with back-to-back periods; the controller handles the frames
/// that queued up at once instead of one a period, so it does not stay behind (more than three
/// frames behind, every command is stale to the ECU and the truck stands until the scenario's
/// duration: `timeout` before this was fixed), and the run still reaches the goal.
#[test]
fn the_controller_catches_up_after_plant_sim_was_stopped() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("by-hand-stall");
    std::fs::create_dir_all(&dir).unwrap();
    let run_id = format!("byhandstall{}", std::process::id());
    let file = scenario("straight");
    let start_rt = |name: &str| {
        let out = File::create(dir.join(format!("{name}.out"))).unwrap();
        let err = File::create(dir.join(format!("{name}.err"))).unwrap();
        Command::new(bin_dir().join(name))
            .arg(&file)
            .args(["--run-id", &run_id, "--realtime"])
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"))
    };
    let mut kids = [
        start_rt("planner"),
        start_rt("controller"),
        start_rt("plant-sim"),
    ];
    let t0 = Instant::now();
    while !text(&dir, "plant-sim", "err").contains("plant-sim: t = ") {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "plant-sim never ran"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let plant = kids[2].id() as i32;
    // SAFETY: signals to our own child.
    unsafe { libc::kill(plant, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(300));
    unsafe { libc::kill(plant, libc::SIGCONT) };
    for (k, name) in kids.iter_mut().zip(["planner", "controller", "plant-sim"]) {
        let t1 = Instant::now();
        let s = loop {
            if let Some(s) = k.try_wait().unwrap() {
                break s;
            }
            if t1.elapsed() > Duration::from_secs(120) {
                let _ = k.kill();
                panic!("{name} hung: {}", text(&dir, name, "out"));
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        assert_eq!(s.code(), Some(0), "{name}: {}", text(&dir, name, "out"));
    }
    let plant_out = text(&dir, "plant-sim", "out");
    assert!(
        plant_out
            .lines()
            .last()
            .unwrap_or_default()
            .starts_with("plant-sim: goal_reached"),
        "{plant_out}"
    );
    let ctl = text(&dir, "controller", "out");
    let last = ctl.lines().last().unwrap_or_default();
    assert!(
        last.contains("allocations after init 0 (system allocator)")
            && !last.contains("| 0 frames handled late"),
        "{ctl}"
    );
}
