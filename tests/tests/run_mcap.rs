//! `run.mcap`, `plots.svg` and `truck-sim replay` (issue 18) on real runs of the three
//! processes: `run.mcap` read back with the `mcap` crate holds every channel, each logged topic
//! with as many messages as its postcard log and their times (sim time in lockstep, the
//! recorder's wall-clock receipt in realtime), the derived Foxglove channels with the counts
//! their sources imply (`/mpc/prediction`: one per controller state with a prediction, the
//! logged points); a replay of the run directory writes the same two files byte for byte.
use ipc_types::{
    Actuation, ControllerState, ControllerTiming, PathMsg, PathStatus, PlanRequest, PlannerTiming,
    PlantTiming, SensorFrame, Truth,
};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;
use tests::*;

/// One message of the file.
struct Msg {
    log_time: u64,
    publish_time: u64,
    sequence: u32,
    json: serde_json::Value,
}

/// The messages of `run.mcap` by topic, in file order, after checking that the summary's
/// channels, schemas and statistics agree with them.
fn read_mcap(dir: &Path) -> BTreeMap<String, Vec<Msg>> {
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let mut by_topic: BTreeMap<String, Vec<Msg>> = BTreeMap::new();
    let mut ids: BTreeMap<String, u16> = BTreeMap::new();
    let mut last_log = 0;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a readable message");
        assert_eq!(m.channel.message_encoding, "json", "{}", m.channel.topic);
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let s: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema JSON");
        assert_eq!(s["title"], schema.name.as_str());
        assert!(
            m.log_time >= last_log,
            "{}: out of log-time order",
            m.channel.topic
        );
        last_log = m.log_time;
        ids.insert(m.channel.topic.clone(), m.channel.id);
        let json = serde_json::from_slice(&m.data)
            .unwrap_or_else(|e| panic!("{}: not JSON: {e}", m.channel.topic));
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push(Msg {
                log_time: m.log_time,
                publish_time: m.publish_time,
                sequence: m.sequence,
                json,
            });
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("a summary")
        .expect("a summary section");
    let mut topics: Vec<(String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().expect("a schema");
            (c.topic.clone(), schema.name.clone())
        })
        .collect();
    topics.sort();
    let want = mcap_channels_sorted();
    assert_eq!(topics, want, "the channels of run.mcap");
    let stats = summary.stats.expect("statistics");
    for (topic, id) in &ids {
        assert_eq!(
            stats.channel_message_counts[id],
            by_topic[topic].len() as u64,
            "{topic}: statistics"
        );
        for (i, m) in by_topic[topic].iter().enumerate() {
            assert_eq!(m.sequence, i as u32, "{topic}: sequence");
        }
    }
    assert_eq!(
        stats.message_count,
        by_topic.values().map(|v| v.len() as u64).sum::<u64>()
    );
    let meta = summary.metadata_indexes.len();
    assert_eq!(
        meta, 1,
        "one metadata record (the run's scenario, seed, clock)"
    );
    by_topic
}

/// The logged messages' sim times [ns].
fn sim_times<T: serde::de::DeserializeOwned>(path: &Path, t: impl Fn(&T) -> u64) -> Vec<u64> {
    read_log::<T>(path).iter().map(t).collect()
}

/// Checks one logged topic's channel against its postcard log: the same number of messages,
/// publish time the message's sim time, log time the sim time (lockstep) or increasing wall
/// clock (realtime), and `t_s` the sim time in seconds.
fn check_logged(by: &BTreeMap<String, Vec<Msg>>, topic: &str, sims: &[u64], realtime: bool) {
    let ms = by.get(topic).map(Vec::as_slice).unwrap_or_default();
    assert_eq!(ms.len(), sims.len(), "{topic}: messages against its log");
    for (m, &sim) in ms.iter().zip(sims) {
        assert_eq!(m.publish_time, sim, "{topic}: publish time");
        if realtime {
            // After 2020-01-01: a wall clock, not the sim time.
            assert!(
                m.log_time > 1_577_836_800_000_000_000,
                "{topic}: {}",
                m.log_time
            );
        } else {
            assert_eq!(m.log_time, sim, "{topic}: log time");
        }
        let t_s = m.json["t_s"].as_f64().expect("t_s");
        assert!((t_s - sim as f64 * 1e-9).abs() < 1e-9, "{topic}: t_s {t_s}");
    }
}

/// A JSON number equals the logged value (to the last bits a decimal round trip may lose).
fn same(j: &serde_json::Value, v: f64) {
    let x = j.as_f64().unwrap_or_else(|| panic!("{j} is not a number"));
    assert!((x - v).abs() <= 1e-12 * v.abs().max(1.0), "{x} against {v}");
}

/// Checks `run.mcap` of the run in `dir` against its logs.
fn check_run(dir: &Path, realtime: bool) {
    let by = read_mcap(dir);
    let log = |n: &str| dir.join("log").join(format!("{n}.bin"));
    let wall = |n: &str| dir.join("wall").join(format!("{n}.bin"));

    let sensors: Vec<SensorFrame> = read_log(&log("sensors"));
    let sims: Vec<u64> = sensors.iter().map(|f| f.header.sim_time_ns).collect();
    check_logged(&by, "/sensors", &sims, realtime);
    let acts: Vec<Actuation> = read_log(&log("actuation"));
    let sims: Vec<u64> = acts.iter().map(|a| a.header.sim_time_ns).collect();
    check_logged(&by, "/actuation", &sims, realtime);
    for (a, m) in acts.iter().zip(&by["/actuation"]) {
        same(&m.json["vref_mps"], a.vref_mps);
        same(&m.json["brake_demand_mps2"], a.brake_demand_mps2);
        same(&m.json["curvature_demand_1pm"], a.curvature_demand_1pm);
    }
    let paths: Vec<PathMsg> = read_log(&log("path"));
    let sims: Vec<u64> = paths.iter().map(|p| p.header.sim_time_ns).collect();
    check_logged(&by, "/path", &sims, realtime);
    let states: Vec<ControllerState> = read_log(&log("controller_state"));
    let sims: Vec<u64> = states.iter().map(|s| s.header.sim_time_ns).collect();
    check_logged(&by, "/controller_state", &sims, realtime);
    let truths: Vec<Truth> = read_log(&log("truth"));
    let sims: Vec<u64> = truths.iter().map(|t| t.header.sim_time_ns).collect();
    check_logged(&by, "/truth", &sims, realtime);
    for (t, m) in truths.iter().zip(&by["/truth"]) {
        same(&m.json["x"], t.truck.x);
        same(&m.json["v_mps"], t.truck.v);
    }
    let req = sim_times(&log("plan_request"), |r: &PlanRequest| r.header.sim_time_ns);
    check_logged(&by, "/plan_request", &req, realtime);
    let ct = sim_times(&wall("controller_timing"), |t: &ControllerTiming| {
        t.header.sim_time_ns
    });
    assert_eq!(ct.len(), acts.len(), "a timing message per tick");
    check_logged(&by, "/controller_timing", &ct, realtime);
    let pt = sim_times(&wall("planner_timing"), |t: &PlannerTiming| {
        t.header.sim_time_ns
    });
    check_logged(&by, "/planner_timing", &pt, realtime);
    let plt = sim_times(&wall("plant_timing"), |t: &PlantTiming| {
        t.header.sim_time_ns
    });
    check_logged(&by, "/plant_timing", &plt, realtime);

    // The channels derived from the logs.
    let n = |t: &str| by.get(t).map_or(0, Vec::len);
    let gps = sensors.iter().filter(|f| f.gps.valid).count();
    assert!(gps > 0);
    assert_eq!(n("/gps"), gps);
    let can_lines = std::fs::read_to_string(dir.join("can.log"))
        .expect("can.log")
        .lines()
        .filter(|l| !l.trim().is_empty())
        .count();
    assert!(can_lines > 0);
    assert_eq!(n("/can"), can_lines);
    assert_eq!(n("/tf"), truths.len() + states.len());
    let tf_truck = by["/tf"]
        .iter()
        .filter(|m| m.json["child_frame_id"] == "truck")
        .count();
    assert_eq!(tf_truck, truths.len());
    assert_eq!(n("/scene/static"), 1);
    assert_eq!(n("/scene/world"), truths.len());
    assert_eq!(n("/scene/tracks"), states.len());
    let new_paths = paths
        .iter()
        .filter(|p| p.status == PathStatus::NewPath)
        .count();
    assert!(new_paths > 0);
    assert_eq!(n("/scene/path"), new_paths);
    check_prediction(&by, &states, realtime);
    let mut versions: Vec<u32> = states.iter().map(|s| s.map.version).collect();
    versions.dedup();
    assert_eq!(n("/scene/map"), versions.len());
    // Every SceneUpdate entity carries its primitives' frame.
    for m in &by["/scene/static"] {
        let frames: Vec<&str> = m.json["entities"]
            .as_array()
            .expect("entities")
            .iter()
            .map(|e| e["frame_id"].as_str().expect("frame_id"))
            .collect();
        assert!(
            frames.contains(&"map") && frames.contains(&"truck"),
            "{frames:?}"
        );
    }
}

/// `/mpc/prediction`: one message per controller state with a prediction, at its times, each a
/// line strip in `map` through the logged points; the first one's content against its state.
fn check_prediction(by: &BTreeMap<String, Vec<Msg>>, states: &[ControllerState], realtime: bool) {
    let with: Vec<&ControllerState> = states.iter().filter(|s| s.prediction.count > 0).collect();
    // Both runs drive with the MPC, which solves most ticks.
    assert!(
        with.len() * 2 > states.len(),
        "{} of {}",
        with.len(),
        states.len()
    );
    let ms = by
        .get("/mpc/prediction")
        .map(Vec::as_slice)
        .unwrap_or_default();
    assert_eq!(
        ms.len(),
        with.len(),
        "/mpc/prediction against the states with one"
    );
    // Each at its state's times: the same log time as that state's /controller_state message.
    let state_log: BTreeMap<u64, u64> = by["/controller_state"]
        .iter()
        .map(|m| (m.json["tick"].as_u64().expect("tick"), m.log_time))
        .collect();
    for (s, m) in with.iter().zip(ms) {
        assert_eq!(
            m.publish_time, s.header.sim_time_ns,
            "/mpc/prediction: publish time"
        );
        assert_eq!(m.log_time, state_log[&s.tick], "/mpc/prediction: log time");
        if !realtime {
            assert_eq!(m.log_time, s.header.sim_time_ns);
        }
        let e = &m.json["entities"][0];
        assert_eq!(e["metadata"][0]["value"], s.tick.to_string(), "its tick");
    }
    // One message in full: the one in the middle of the run.
    let (s, m) = (with[with.len() / 2], &ms[with.len() / 2]);
    let es = m.json["entities"].as_array().expect("entities");
    assert_eq!(es.len(), 1);
    let e = &es[0];
    assert_eq!(e["frame_id"], "map");
    assert_eq!(e["id"], "mpc_prediction");
    assert_eq!(e["timestamp"]["sec"], m.log_time / 1_000_000_000);
    assert_eq!(e["timestamp"]["nsec"], m.log_time % 1_000_000_000);
    assert!(e["lifetime"]["nsec"].as_u64().expect("a lifetime") > 0);
    assert_eq!(e["metadata"][1]["key"], "step_s");
    same(
        &serde_json::from_str(e["metadata"][1]["value"].as_str().unwrap()).unwrap(),
        s.prediction.step_s,
    );
    let lines = e["lines"].as_array().expect("lines");
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["type"], 0, "a line strip");
    let pts = lines[0]["points"].as_array().expect("points");
    let logged = s.prediction.points();
    assert_eq!(pts.len(), logged.len());
    assert!(logged.len() > 2);
    for (j, p) in pts.iter().zip(logged) {
        same(&j["x"], p.x);
        same(&j["y"], p.y);
    }
    // Step 0 is the tick's estimate.
    let est = &s.estimate.pose;
    assert!((logged[0].x - est.x).abs() < 1e-6 && (logged[0].y - est.y).abs() < 1e-6);
}

fn run(args: &[&str]) {
    let o = truck_sim(args, Duration::from_secs(300));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{args:?}: {stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("run.mcap ("), "{stdout}");
    assert!(stdout.contains("plots.svg, "), "{stdout}");
}

/// A lockstep run with two static obstacles and a re-plan: `run.mcap` against the logs, the
/// plots' seven panels, and a replay that writes both files again byte for byte.
#[test]
fn lockstep_run_mcap_matches_the_logs_and_replay_rebuilds_it() {
    let dir = out_dir("mcap-lockstep");
    let file = scenario("two_obstacles");
    run(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    check_run(&dir, false);

    let svg = std::fs::read_to_string(dir.join("plots.svg")).expect("plots.svg");
    for title in [
        "vRef against the true speed",
        "Curvature: demand against the true curvature",
        "Brake demand",
        "Lateral error",
        "Footprint clearance",
        "Controller tick time",
        "Moving-obstacle method engaged",
    ] {
        assert!(svg.contains(title), "plots.svg lacks {title:?}");
    }
    assert!(svg.contains("<polyline"), "plots.svg draws no curve");

    let mcap_before = std::fs::read(dir.join("run.mcap")).unwrap();
    std::fs::remove_file(dir.join("run.mcap")).unwrap();
    std::fs::remove_file(dir.join("plots.svg")).unwrap();
    let o = truck_sim(&["replay", dir.to_str().unwrap()], Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}");
    assert!(stdout.contains("18 channels"), "{stdout}");
    assert!(stdout.contains("log time sim time"), "{stdout}");
    assert_eq!(
        std::fs::read(dir.join("run.mcap")).unwrap(),
        mcap_before,
        "replay rebuilds run.mcap"
    );
    assert_eq!(std::fs::read_to_string(dir.join("plots.svg")).unwrap(), svg);
    // Not a run directory: exit 2.
    let o = truck_sim(
        &["replay", dir.join("log").to_str().unwrap()],
        Duration::from_secs(60),
    );
    assert_eq!(o.status.code(), Some(2));
}

/// `--no-views` writes neither; a replay of the run directory writes both.
#[test]
fn no_views_writes_neither_and_a_replay_writes_both() {
    let dir = out_dir("mcap-noviews");
    let file = scenario("straight");
    let o = truck_sim(
        &[
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--no-views",
        ],
        Duration::from_secs(300),
    );
    assert!(o.status.success());
    assert!(dir.join("log").is_dir() && dir.join("report.json").exists());
    assert!(!dir.join("run.mcap").exists() && !dir.join("plots.svg").exists());
    // The run's copy of its scenario is enough for a replay.
    let o = truck_sim(&["replay", dir.to_str().unwrap()], Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("run.mcap").exists() && dir.join("plots.svg").exists());
    // Its reader gone before it prints (`truck-sim replay DIR | head`): it ends quietly, by
    // SIGPIPE like other Unix tools, not with a panic on the broken pipe.
    let mut child = std::process::Command::new(tests::bin_dir().join("truck-sim"))
        .args(["replay", dir.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    use std::os::unix::process::ExitStatusExt;
    assert!(
        o.status.success() || o.status.signal() == Some(libc::SIGPIPE),
        "{:?}: {stderr}",
        o.status
    );
}

/// A realtime run: the log time is the recorder's wall-clock receipt, increasing, and the
/// counts still match the logs.
#[test]
fn realtime_run_mcap_logs_wall_clock_receipt_times() {
    let dir = out_dir("mcap-realtime");
    let file = scenario("straight");
    run(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--realtime",
    ]);
    assert!(dir.join("wall").join("receipt_ns.bin").exists());
    check_run(&dir, true);
}
