//! The planner process: answers every plan request of the controller with a path (or "keep
//! the current one"), at lower priority than the controller.

use clap::Parser;
use ipc_types::alloc_count::{self, CountingAlloc};
use ipc_types::bus::{Bus, Topic};
use ipc_types::process;
use ipc_types::{Header, PathMsg, PathStatus, PlanRequest, PlannerTiming, Source};
use planner::HighLevelPlanner;
use std::path::PathBuf;
use std::time::Duration;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// The high-level planner process.
///
/// It answers each plan request of the controller (same SCENARIO and --run-id) with a path over
/// the map the controller has built (the optimal control problem of 4.2, warm-started by a hybrid
/// A* search), or with KeepCurrent when the map change does not matter (Algorithm 3).
/// It runs at a lower priority (nice 10) than the controller.
///
/// In lockstep (default) its solve is bounded by iteration limits only, so a run does not depend on
/// how fast this machine is; with --realtime [planner] time_budget_ms bounds it too.
///
/// Between requests it sleeps on the request topic's iceoryx2 listener; once a second without a
/// request it checks that the controller is still there and exits when no live process publishes
/// requests any more (the controller ended, or was killed).
#[derive(Parser)]
#[command(name = "planner", verbatim_doc_comment, after_help = AFTER_HELP)]
struct Cli {
    /// The scenario (the same file for the controller and plant-sim)
    #[arg(value_name = "SCENARIO.toml")]
    scenario: PathBuf,
    /// iceoryx2 services are truck/ID/...
    #[arg(long, value_name = "ID", default_value = "manual")]
    run_id: String,
    /// A recorder (truck-sim) subscribes too: wait for it as well
    #[arg(long)]
    recorder: bool,
    /// Bound each solve by [planner] time_budget_ms (wall clock)
    #[arg(long)]
    realtime: bool,
}

const AFTER_HELP: &str = "\
Output:
  stdout: a start line (scenario, run id, mode, what it waits for) and, at the end, a
  summary (requests, new paths, kept, no path, solve times, allocations after init);
  stderr: a progress line about once a second, errors.

Exit codes:
  0  the controller is gone (the run ended), or SIGINT/SIGTERM arrived
  2  it could not start (bad arguments or scenario, planner set-up, no controller for 30 s)
     or a service broke
";

fn main() {
    process::child_main("planner", Cli::parse, run);
}

fn run(args: &Cli) -> Result<(), String> {
    let mut loaded = config::load_scenario(&args.scenario).map_err(|e| e.to_string())?;
    if !args.realtime {
        // Lockstep: a wall-clock budget would make the path depend on machine load.
        loaded.params.planner.time_budget_ms = 1e7;
    }
    let mut planner = HighLevelPlanner::new(&loaded.params, &loaded.scenario.map)
        .map_err(|e| format!("planner set-up: {e:?}"))?;
    process::lower_priority(10);
    let rec = usize::from(args.recorder);
    let run_id = args.run_id.as_str();
    println!(
        "planner: scenario {}, run id {run_id}, {} mode, nice 10; waiting for the controller{} (30 s)",
        loaded.scenario.name,
        if args.realtime { "realtime" } else { "lockstep" },
        if rec == 1 { " and the recorder" } else { "" },
    );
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
    requests
        .wait_for_publishers(1, Duration::from_secs(30))
        .map_err(|e| format!("{e} (is the controller running?)"))?;
    paths.connect().map_err(|e| e.to_string())?;
    timing.connect().map_err(|e| e.to_string())?;
    let mut stats = Stats {
        allocs_at_init: alloc_count::allocations(),
        ..Stats::default()
    };
    let mut next_progress = process::monotonic_ns() + 1_000_000_000;
    let mut current: Box<PathMsg> = Box::default();
    let mut have_current = false;
    let mut req: Box<PlanRequest> = Box::default();
    let mut out: Box<PathMsg> = Box::default();
    let mut seq = 0u64;
    loop {
        if process::terminate_requested() {
            stats.summary("terminated by a signal");
            return Ok(());
        }
        let now = process::monotonic_ns();
        if now >= next_progress {
            next_progress = now + 1_000_000_000;
            stats.progress();
        }
        if !requests
            .recv_timeout(&mut req, Duration::from_secs(1))
            .map_err(|_| "request service gone")?
        {
            if process::terminate_requested() {
                continue;
            }
            // A second without a request: is the controller still there? One that ended
            // removed its request publisher; a killed one left it registered, but its process
            // is gone.
            if requests.live_publishers() == 0 {
                stats.summary("the controller is gone");
                return Ok(());
            }
            continue;
        }
        let t0 = process::monotonic_ns();
        let a0 = alloc_count::allocations();
        *out = PathMsg::default();
        let cur = if have_current { Some(&*current) } else { None };
        let rep = planner.handle_request(&req, cur, &mut out);
        stats.in_solves += alloc_count::allocations() - a0;
        if out.status == PathStatus::NewPath {
            *current = *out;
            have_current = true;
        }
        out.header = Header::new(Source::Planner, seq, req.header.sim_time_ns);
        out.request_id = req.request_id;
        out.effective_tick = req.effective_tick;
        out.map_version = req.map.version;
        let solve_ns = process::monotonic_ns() - t0;
        stats.requests += 1;
        match out.status {
            PathStatus::NewPath => {
                stats.new_paths += 1;
                stats.solve_ms.push(solve_ns as f64 * 1e-6);
            }
            PathStatus::KeepCurrent => stats.kept += 1,
            _ => stats.no_path += 1,
        }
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
                allocations_after_init: alloc_count::allocations() - stats.allocs_at_init,
                allocations_in_solves: stats.in_solves,
            })
            .map_err(|_| "timing send failed")?;
        seq += 1;
    }
}

/// What the planner did, for its progress line and summary.
#[derive(Default)]
struct Stats {
    requests: u64,
    new_paths: u64,
    kept: u64,
    no_path: u64,
    solve_ms: Vec<f64>,
    allocs_at_init: u64,
    in_solves: u64,
}

impl Stats {
    fn solve_text(&self) -> String {
        if self.solve_ms.is_empty() {
            return "no solve".into();
        }
        let mut v = self.solve_ms.clone();
        v.sort_by(f64::total_cmp);
        format!(
            "solve p50 {:.1} ms, max {:.1} ms",
            v[(v.len() - 1) / 2],
            v[v.len() - 1]
        )
    }

    fn progress(&self) {
        eprintln!(
            "planner: {} requests, {} new paths | {}",
            self.requests,
            self.new_paths,
            self.solve_text()
        );
    }

    fn summary(&self, why: &str) {
        let total = alloc_count::allocations() - self.allocs_at_init;
        println!(
            "planner: {why} after {} requests: {} new paths, {} kept, {} no path | {} | allocations after init {total} ({} in solves, {} between them)",
            self.requests,
            self.new_paths,
            self.kept,
            self.no_path,
            self.solve_text(),
            self.in_solves,
            total - self.in_solves
        );
    }
}
