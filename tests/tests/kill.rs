//! Killing any of the three processes mid-run ends the run as `aborted`, leaves no process
//! behind, and the next run succeeds. The run is in realtime mode so that it lasts long enough
//! to be interrupted.
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::*;

fn kill_one(victim: &str) {
    let out = out_dir(&format!("kill-{victim}"));
    let mut child = Command::new(bin_dir().join("truck-sim"))
        .args([
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--realtime",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let launcher = child.id();
    // Wait until the three children run and the truck moves for a while.
    let t0 = Instant::now();
    let kids = loop {
        let k = children(launcher);
        if k.len() == 3 || t0.elapsed() > Duration::from_secs(20) {
            break k;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(kids.len(), 3, "truck-sim did not start three processes");
    std::thread::sleep(Duration::from_millis(1500));
    let target = *kids
        .iter()
        .find(|&&p| comm(p).as_deref() == Some(victim))
        .unwrap_or_else(|| panic!("no {victim} among {kids:?}"));
    unsafe {
        libc::kill(target as i32, libc::SIGKILL);
    }
    let killed_at = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            killed_at.elapsed() < Duration::from_secs(30),
            "truck-sim hangs after {victim} died"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = killed_at.elapsed();
    println!("{victim} killed: truck-sim ended in {took:?} with {status}");
    let r = report(&out);
    assert_eq!(r["outcome"], "aborted", "{r}");
    assert!(r["abort_reason"].as_str().unwrap().contains(victim), "{r}");
    std::thread::sleep(Duration::from_millis(100));
    for k in kids {
        assert!(
            !alive(k),
            "{} ({k}) outlived the run",
            comm(k).unwrap_or_default()
        );
    }
}

#[test]
fn killing_any_process_aborts_the_run_and_the_next_run_succeeds() {
    for victim in ["plant-sim", "controller", "planner"] {
        kill_one(victim);
    }
    let out = out_dir("after-kill");
    let o = truck_sim(
        &[
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(report(&out)["outcome"], "goal_reached");
}

#[test]
fn sigint_aborts_the_run() {
    let out = out_dir("sigint");
    let mut child = Command::new(bin_dir().join("truck-sim"))
        .args([
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--realtime",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while children(child.id()).len() < 3 && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let kids = children(child.id());
    std::thread::sleep(Duration::from_millis(1000));
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let t1 = Instant::now();
    let status = child.wait().unwrap();
    println!(
        "SIGINT: truck-sim ended in {:?} with {status}",
        t1.elapsed()
    );
    assert_eq!(status.code(), Some(1));
    assert_eq!(report(&out)["outcome"], "aborted");
    std::thread::sleep(Duration::from_millis(100));
    for k in kids {
        assert!(!alive(k), "{k} outlived the run");
    }
}
