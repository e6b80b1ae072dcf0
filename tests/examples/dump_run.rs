//! Prints a run's logs tick by tick, for debugging a failed run:
//! `cargo run --release -p tests --example dump_run -- DIR [FROM_S] [TO_S] [EVERY]`.
//! Per printed tick: the true pose and speed, the estimate, the command, the supervisor, the
//! methods engaged, the tracks, and the true moving obstacles.
//! `dump_run DIR paths [EVERY]` prints every planner answer instead: status, and every EVERY-th
//! point of each new path (time, pose, speed, curvature).

use ipc_types::{Actuation, ControllerState, PathMsg, PathStatus, SensorFrame, Truth, NUM_RADARS};
use std::path::Path;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 2 {
        eprintln!("usage: dump_run DIR [FROM_S] [TO_S] [EVERY]");
        std::process::exit(2);
    }
    let dir = Path::new(&a[1]).join("log");
    if a.get(2).map(String::as_str) == Some("paths") {
        let every: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(10).max(1);
        let paths: Vec<PathMsg> = tests::read_log(&dir.join("path.bin"));
        for m in &paths {
            println!(
                "t={:7.2} request {} effective tick {} map v{} {:?}: {} points, objective {:.1}, clearance {:.2}",
                m.header.sim_time_ns as f64 * 1e-9,
                m.request_id,
                m.effective_tick,
                m.map_version,
                m.status,
                m.count,
                m.objective,
                m.min_clearance_m
            );
            if m.status == PathStatus::NewPath {
                let n = m.count as usize;
                for (i, p) in m.points.iter().take(n).enumerate() {
                    if i % every == 0 || i + 1 == n {
                        println!(
                            "    {i:4} t {:6.2} ({:7.2},{:7.2}) psi {:6.3} v {:5.2} c {:6.3}",
                            p.t, p.x, p.y, p.heading, p.speed, p.curvature
                        );
                    }
                }
            }
        }
        return;
    }
    let from: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let to: f64 = a
        .get(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::INFINITY);
    let every: u64 = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(5);
    let truths: Vec<Truth> = tests::read_log(&dir.join("truth.bin"));
    let states: Vec<ControllerState> = tests::read_log(&dir.join("controller_state.bin"));
    let acts: Vec<Actuation> = tests::read_log(&dir.join("actuation.bin"));
    let sensors: Vec<SensorFrame> = tests::read_log(&dir.join("sensors.bin"));
    let mut scans = [0u64; NUM_RADARS];
    let mut dets = [0u64; NUM_RADARS];
    for f in &sensors {
        for i in 0..NUM_RADARS {
            if f.radar_scan(i).valid {
                scans[i] += 1;
                dets[i] += f.radar_scan(i).count as u64;
            }
        }
    }
    println!("radar scans {scans:?}, detections {dets:?} (front, rear, left, right)");
    let by_tick = |tick: u64| states.iter().find(|s| s.tick == tick);
    let act_of = |tick: u64| acts.iter().find(|s| s.tick == tick);
    for t in &truths {
        let ts = t.header.sim_time_ns as f64 * 1e-9;
        if ts < from || ts > to || t.tick % every != 0 {
            continue;
        }
        let tr = &t.truck;
        print!(
            "t={ts:7.2} true ({:7.2},{:7.2}) psi {:6.3} v {:5.2} c {:6.3}",
            tr.x, tr.y, tr.psi, tr.v, tr.c
        );
        if let Some(s) = by_tick(t.tick) {
            let sp = &s.supervisor;
            print!(
                " | lat {:.3} | sup {:?} tth {:.2} clr {:.2} | meth {:#b} map {} req {}",
                s.lateral_error_m,
                sp.active,
                sp.time_to_hit_s,
                sp.min_predicted_clearance_m,
                s.mpc_methods,
                s.map_count,
                s.path_request_id
            );
            for k in s.tracks.tracks.iter().take(s.tracks.count as usize) {
                print!(
                    " | trk{} ({:.1},{:.1}) h {:.2} v {:.2} w {:.2} {:?} r {:.1}",
                    k.id, k.x, k.y, k.heading, k.speed, k.turn_rate, k.model, k.radius
                );
            }
        }
        if let Some(u) = act_of(t.tick) {
            print!(
                " | cmd vref {:.2} b {:.2} c {:.3} {:?}",
                u.vref_mps, u.brake_demand_mps2, u.curvature_demand_1pm, u.mode
            );
        }
        for o in t.obstacles.iter().take(t.obstacle_count as usize) {
            if o.moving && o.active {
                print!(
                    " | mov{} ({:.1},{:.1}) h {:.2} v {:.2}",
                    o.id, o.x, o.y, o.heading, o.speed
                );
            }
        }
        println!();
    }
}
