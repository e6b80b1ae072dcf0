//! The planner process: answers every plan request of the controller with a path (or "keep
//! the current one"), at lower priority than the controller.

use controller::planner::HighLevelPlanner;
use ipc_types::bus::{Bus, Topic};
use ipc_types::process::{self, Args};
use ipc_types::{Header, PathMsg, PathStatus, PlanRequest, PlannerTiming, Source};
use std::path::PathBuf;
use std::time::Duration;

const HELP: &str = "\
planner — the high-level planner process.

USAGE:
    planner SCENARIO.toml [--run-id ID] [--recorder]

It answers each plan request of the controller (same SCENARIO and --run-id) with a path over
the map the controller has built (the optimal control problem of 4.2, warm-started by a hybrid
A* search), or with KeepCurrent when the map change does not matter (Algorithm 3).
It runs at a lower priority (nice 10) than the controller.

In lockstep (default) its solve is bounded by iteration limits only, so a run does not depend on
how fast this machine is; with --realtime [planner] time_budget_ms bounds it too.

OPTIONS:
    --run-id ID   iceoryx2 services are truck/ID/... (default: manual)
    --recorder    a recorder (truck-sim) subscribes too: wait for it as well
    --realtime    bound each solve by [planner] time_budget_ms (wall clock)
    -h, --help    this text
";

fn main() {
    process::child_main("planner", HELP, &["run-id"], &["realtime", "recorder"], run);
}

fn run(args: &Args) -> Result<(), String> {
    let mut loaded =
        config::load_scenario(&PathBuf::from(&args.positional[0])).map_err(|e| e.to_string())?;
    if !args.flag("realtime") {
        // Lockstep: a wall-clock budget would make the path depend on machine load.
        loaded.params.planner.time_budget_ms = 1e7;
    }
    let mut planner = HighLevelPlanner::new(&loaded.params, &loaded.scenario.map)
        .map_err(|e| format!("planner set-up: {e:?}"))?;
    process::lower_priority(10);
    let rec = usize::from(args.flag("recorder"));
    let run_id = args.value("run-id").unwrap_or("manual");
    let bus = Bus::new(run_id, "planner").map_err(|e| e.to_string())?;
    let requests = bus
        .subscriber::<PlanRequest>(Topic::PlanRequest)
        .map_err(|e| e.to_string())?;
    let paths = bus
        .publisher::<PathMsg>(Topic::Path)
        .map_err(|e| e.to_string())?;
    let timing = bus
        .publisher(Topic::PlannerTiming)
        .map_err(|e| e.to_string())?;
    paths
        .wait_for_subscribers(1 + rec, Duration::from_secs(30))
        .map_err(|e| format!("{e} (is the controller running?)"))?;
    let mut current: Box<PathMsg> = Box::default();
    let mut have_current = false;
    let mut req: Box<PlanRequest> = Box::default();
    let mut out: Box<PathMsg> = Box::default();
    let mut seq = 0u64;
    while !process::terminate_requested() {
        if !requests
            .recv_timeout(&mut req, Duration::from_millis(100))
            .map_err(|_| "request service gone")?
        {
            continue;
        }
        let t0 = process::monotonic_ns();
        *out = PathMsg::default();
        let cur = if have_current { Some(&*current) } else { None };
        let rep = planner.handle_request(&req, cur, &mut out);
        if out.status == PathStatus::NewPath {
            *current = *out;
            have_current = true;
        }
        out.header = Header::new(Source::Planner, seq, req.header.sim_time_ns);
        out.request_id = req.request_id;
        out.effective_tick = req.effective_tick;
        out.map_version = req.map.version;
        let solve_ns = process::monotonic_ns() - t0;
        paths.send(&*out).map_err(|_| "path send failed")?;
        timing
            .send(&PlannerTiming {
                header: out.header,
                request_id: req.request_id,
                solve_ns,
                status: out.status,
                search_ns: rep.search_time.as_nanos() as u64,
                scp_build_ns: rep.build_time.as_nanos() as u64,
                scp_qp_ns: rep.qp_time.as_nanos() as u64,
            })
            .map_err(|_| "timing send failed")?;
        seq += 1;
    }
    Ok(())
}
