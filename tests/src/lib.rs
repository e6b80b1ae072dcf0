//! Helpers for the integration tests that launch the real binaries: finding them, running
//! `truck-sim` with a watchdog, reading reports, and listing a process's children.
#![deny(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// Every channel of `run.mcap` and its schema, as `truck-sim run --foxglove` advertises them
/// too: the tests fail on one more or one fewer, so a new channel cannot go unchecked.
pub const MCAP_CHANNELS: [(&str, &str); 18] = [
    ("/sensors", "truck.SensorFrame"),
    ("/gps", "foxglove.LocationFix"),
    ("/actuation", "truck.Actuation"),
    ("/plan_request", "truck.PlanRequest"),
    ("/path", "truck.Path"),
    ("/controller_state", "truck.ControllerState"),
    ("/truth", "truck.Truth"),
    ("/can", "truck.CanFrame"),
    ("/controller_timing", "truck.ControllerTiming"),
    ("/planner_timing", "truck.PlannerTiming"),
    ("/plant_timing", "truck.PlantTiming"),
    ("/tf", "foxglove.FrameTransform"),
    ("/scene/static", "foxglove.SceneUpdate"),
    ("/scene/map", "foxglove.SceneUpdate"),
    ("/scene/tracks", "foxglove.SceneUpdate"),
    ("/scene/world", "foxglove.SceneUpdate"),
    ("/scene/path", "foxglove.SceneUpdate"),
    ("/mpc/prediction", "foxglove.SceneUpdate"),
];

/// [`MCAP_CHANNELS`] as owned `(topic, schema name)` pairs, sorted: what a reader of run.mcap or
/// the live server compares its sorted channels with.
pub fn mcap_channels_sorted() -> Vec<(String, String)> {
    let mut want: Vec<(String, String)> = MCAP_CHANNELS
        .iter()
        .map(|(t, s)| (t.to_string(), s.to_string()))
        .collect();
    want.sort();
    want
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A scenario file under `scenarios/`.
pub fn scenario(name: &str) -> PathBuf {
    repo().join("scenarios").join(format!("{name}.toml"))
}

/// The folder of the workspace's binaries for the profile this test was built with.
pub fn bin_dir() -> PathBuf {
    // target/<profile>/deps/<test binary>
    let exe = std::env::current_exe().expect("test binary path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf();
    for b in ["truck-sim", "plant-sim", "controller", "planner"] {
        assert!(
            dir.join(b).exists(),
            "{} is missing: build the workspace first (cargo build --release && cargo test --release)",
            dir.join(b).display()
        );
    }
    dir
}

/// A fresh output folder for one test run.
pub fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("truck-sim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs `truck-sim ARGS`, killing it after `watchdog` (a hang detector, not a timing check).
pub fn truck_sim(args: &[&str], watchdog: Duration) -> Output {
    let mut child = Command::new(bin_dir().join("truck-sim"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start truck-sim");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if t0.elapsed() > watchdog {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "truck-sim {args:?} hung for {watchdog:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Reads `DIR/report.json`.
pub fn report(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("report.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join("report.json").display()));
    serde_json::from_str(&text).expect("report.json is JSON")
}

/// The value at `path` of a report (`&["controller", "ticks"]`), or a panic naming the path.
fn at<'a>(r: &'a serde_json::Value, path: &[&str]) -> &'a serde_json::Value {
    let mut v = r;
    for k in path {
        v = v
            .get(*k)
            .unwrap_or_else(|| panic!("{}: {path:?} missing from the report", r["scenario"]));
    }
    v
}

/// A measured number of a report: missing, `null` (serde_json's NaN and ±inf) or not a number
/// is a failure, never a default (issue 20).
pub fn num(r: &serde_json::Value, path: &[&str]) -> f64 {
    let v = at(r, path);
    v.as_f64()
        .filter(|x| x.is_finite())
        .unwrap_or_else(|| panic!("{}: {path:?} = {v}: not a finite number", r["scenario"]))
}

/// A count of a report (a whole number); missing or anything else is a failure.
pub fn count(r: &serde_json::Value, path: &[&str]) -> u64 {
    let v = at(r, path);
    v.as_u64()
        .unwrap_or_else(|| panic!("{}: {path:?} = {v}: not a count", r["scenario"]))
}

/// A minimum clearance of a report (`min_clearance_m`, `min_clearance_static_m`,
/// `min_clearance_moving_m`): `None` when the report writes `null`, which it may only when
/// `present` is false (the scenario has no obstacle of that kind); with obstacles it must be a
/// finite number, and the key must exist either way.
pub fn clearance(r: &serde_json::Value, key: &str, present: bool) -> Option<f64> {
    let v = at(r, &[key]);
    match (present, v) {
        (false, serde_json::Value::Null) => None,
        (false, _) => panic!(
            "{}: {key} = {v} although the scenario has no such obstacle",
            r["scenario"]
        ),
        (true, _) => Some(num(r, &[key])),
    }
}

/// The controller process allocates nothing after init (`controller.allocations_after_init`,
/// from its counting global allocator: everything that reached the system allocator, iceoryx2
/// included), and its iceoryx2 loans were served by the fixed pool
/// (`controller.iceoryx2_pool_takes`, one per published sample, at least two a tick, so a 0
/// there means the count was lost, not that nothing was published). The plant-sim process
/// allocates nothing after its first period either (`plant.allocations_after_init`).
pub fn assert_controller_allocates_nothing(r: &serde_json::Value) {
    let own = count(r, &["controller", "allocations_after_init"]);
    let takes = count(r, &["controller", "iceoryx2_pool_takes"]);
    let published = count(r, &["controller", "samples_published"]);
    let ticks = count(r, &["controller", "ticks"]);
    assert!(
        ticks > 100 && published >= 2 * ticks && takes == published,
        "{}: {takes} pool takes and {published} samples in {ticks} ticks",
        r["scenario"]
    );
    assert_eq!(
        own, 0,
        "{}: the controller allocated {own} times after init",
        r["scenario"]
    );
    assert_eq!(
        count(r, &["plant", "allocations_after_init"]),
        0,
        "{}: plant-sim allocated after init",
        r["scenario"]
    );
}

/// `truck-sim run FILE --out DIR` (lockstep, 600 s watchdog); asserts that the run completed and
/// returns its report.
pub fn run_report(file: &Path, out: &Path) -> serde_json::Value {
    let o = truck_sim(
        &[
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(600),
    );
    assert!(
        o.status.success(),
        "{}: {}",
        file.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    report(out)
}

/// The direct children of process `pid` (Linux /proc).
pub fn children(pid: u32) -> Vec<u32> {
    let path = format!("/proc/{pid}/task/{pid}/children");
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect()
}

/// The executable name of process `pid`, if it is alive.
pub fn comm(pid: u32) -> Option<String> {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .ok()
        .map(|s| s.trim().to_string())
}

/// True while process `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s
            .rsplit_once(") ")
            .is_some_and(|(_, rest)| rest.starts_with('Z') || rest.starts_with('X')),
        Err(_) => false,
    }
}

/// Reads a length-prefixed postcard message log written by `truck-sim` (`DIR/log/*.bin`).
pub fn read_log<T: serde::de::DeserializeOwned>(path: &Path) -> Vec<T> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    let mut i = 0;
    while i + 4 <= bytes.len() {
        let n = u32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes")) as usize;
        i += 4;
        out.push(postcard::from_bytes(&bytes[i..i + n]).expect("a valid record"));
        i += n;
    }
    assert_eq!(i, bytes.len(), "{}: trailing bytes", path.display());
    out
}

/// A copy of the shipped scenario `name`, written into `dir`, driven by the controller `kind`
/// (`"mpc"` or `"pure_pursuit"`): the scenario's own `[controller] kind` line is replaced, or
/// the line added to its `[controller]` table, or the table appended. For tests whose subject is
/// one controller rather than the default.
pub fn scenario_with_controller(name: &str, kind: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name))
        .unwrap_or_else(|e| panic!("{}: {e}", scenario(name).display()));
    let line = format!("kind = \"{kind}\"");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if let Some(l) = lines.iter_mut().find(|l| l.starts_with("kind =")) {
        *l = line;
    } else if let Some(i) = lines.iter().position(|l| l.trim() == "[controller]") {
        lines.insert(i + 1, line);
    } else {
        lines.push("[controller]".into());
        lines.push(line);
    }
    std::fs::create_dir_all(dir).expect("scenario folder");
    let file = dir.join(format!("{name}-{kind}.toml"));
    std::fs::write(&file, lines.join("\n") + "\n").expect("write the scenario copy");
    file
}

/// The `*.toml` files of `dir`, sorted by name.
pub fn scenario_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|f| f.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// A map of the circles `(x, y, radius)`, each confirmed with 20 detections.
pub fn map_of(obstacles: &[(f64, f64, f64)]) -> ipc_types::MapSnapshot {
    let mut m = ipc_types::MapSnapshot::default();
    for (i, &(x, y, radius)) in obstacles.iter().enumerate() {
        m.obstacles[i] = ipc_types::MapObstacle {
            x,
            y,
            radius,
            id: i as u32 + 1,
            hits: 20,
        };
    }
    m.count = obstacles.len() as u32;
    m
}

/// What a controller that ignores obstacles predicts from `s`: straight on at `v` for 4 s, in
/// the MPC's 0.1 s steps.
pub fn straight_prediction(
    s: &ipc_types::TruckState,
    v: f64,
    out: &mut [controller::mpc::PredictedPoint; 41],
) {
    let (sn, cs) = s.psi.sin_cos();
    for (k, p) in out.iter_mut().enumerate() {
        let d = v * 0.1 * k as f64;
        *p = controller::mpc::PredictedPoint {
            x: s.x + d * cs,
            y: s.y + d * sn,
            heading: s.psi,
            speed: v,
        };
    }
}
