//! Replays a finished run's plan requests through the high-level planner, offline, and prints
//! each answer beside the one the run got: `cargo run --release -p tests --example replan_run --
//! DIR [SCENARIO.toml]` (the scenario defaults to `DIR/scenario.toml`, which a campaign keeps
//! with each failed run). Lockstep budget, as the planner process uses in lockstep, so the
//! answers should be the same; use it to see why a request got `no_path` and to try a change.

use ipc_types::{PathMsg, PathStatus, PlanRequest};
use planner::HighLevelPlanner;
use std::path::Path;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 2 {
        eprintln!("usage: replan_run DIR [SCENARIO.toml]");
        std::process::exit(2);
    }
    let dir = Path::new(&a[1]);
    let scenario = a
        .get(2)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| dir.join("scenario.toml"));
    let mut loaded = config::load_scenario(&scenario).unwrap_or_else(|e| {
        eprintln!("{}: {e}", scenario.display());
        std::process::exit(2);
    });
    loaded.params.planner.time_budget_ms = 1e7;
    let mut planner = HighLevelPlanner::new(&loaded.params, &loaded.scenario.map)
        .unwrap_or_else(|e| panic!("planner set-up: {e:?}"));
    let reqs: Vec<PlanRequest> = tests::read_log(&dir.join("log/plan_request.bin"));
    let got: Vec<PathMsg> = tests::read_log(&dir.join("log/path.bin"));
    let mut current: Box<PathMsg> = Box::default();
    let mut have = false;
    let mut out: Box<PathMsg> = Box::default();
    for r in &reqs {
        *out = PathMsg::default();
        let cur = have.then_some(&*current);
        let rep = planner.handle_request(r, cur, &mut out);
        if out.status == PathStatus::NewPath {
            *current = *out;
            have = true;
        }
        let was = got
            .iter()
            .find(|m| m.request_id == r.request_id)
            .map(|m| format!("{:?}", m.status))
            .unwrap_or_else(|| "-".into());
        let e = &r.ego.pose;
        let fp = loaded.params.vehicle.footprint();
        let nearest = r
            .map
            .obstacles()
            .iter()
            .map(|o| {
                let c = fp.circle_clearance(e.x, e.y, e.heading, o.x, o.y, o.radius);
                (c, o.x, o.y, o.radius)
            })
            .fold((f64::INFINITY, 0.0, 0.0, 0.0), |m, v| {
                if v.0 < m.0 {
                    v
                } else {
                    m
                }
            });
        println!(
            "  start's footprint clearance to the map {:.3} m (obstacle ({:.2},{:.2}) r {:.2})",
            nearest.0, nearest.1, nearest.2, nearest.3
        );
        println!(
            "request {} t={:.2} {:?} from ({:.2},{:.2}) psi {:.3} v {:.2} c {:.3}, map v{} {} obstacles: \
             {:?} (run: {was}) via {:?}, {} points, objective {:.1}, clearance {:.2}, search {:.1} ms, \
             solve {:.1} ms, SCP {} iterations, violation {:.3}, out of time {}",
            r.request_id,
            r.header.sim_time_ns as f64 * 1e-9,
            r.reason,
            e.x,
            e.y,
            e.heading,
            e.speed,
            r.ego.curvature,
            r.map.version,
            r.map.count,
            out.status,
            rep.source,
            out.count,
            rep.objective,
            rep.min_clearance,
            rep.search_time.as_secs_f64() * 1e3,
            rep.solve_time.as_secs_f64() * 1e3,
            rep.iterations,
            rep.violation,
            rep.out_of_time
        );
    }
}
