//! The controller process: one fixed-rate loop of sensors → estimate → plan requests → path
//! following → actuation over iceoryx2.

use clap::Parser;
use controller::alloc_count::{self, CountingAlloc};
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::bus::{Bus, Topic};
use ipc_types::latency::LatencyHistogram;
use ipc_types::pool_service;
use ipc_types::process;
use ipc_types::{ControllerTiming, Header, PathMsg, SensorFrame, Source};
use std::path::PathBuf;
use std::time::Duration;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// The truck's controller process (EKF, map, tracking, low-level control).
///
/// It subscribes to the sensor frames of plant-sim and answers each with an actuation command
/// (vRef, brake demand, curvature demand); it asks the planner for paths. Start plant-sim and
/// planner with the same SCENARIO and --run-id (by hand, one per terminal, or let
/// `truck-sim run` do it).
#[derive(Parser)]
#[command(name = "controller", verbatim_doc_comment, after_help = AFTER_HELP)]
struct Cli {
    /// The scenario (the same file for plant-sim and the planner)
    #[arg(value_name = "SCENARIO.toml")]
    scenario: PathBuf,
    /// iceoryx2 services are truck/ID/...
    #[arg(long, value_name = "ID", default_value = "manual")]
    run_id: String,
    /// Wall-clock mode: absolute-deadline loop on CLOCK_MONOTONIC, SCHED_FIFO,
    /// mlockall and CPU pinning from [controller.realtime] when permitted
    /// (a warning when not); default is lockstep
    #[arg(long, verbatim_doc_comment)]
    realtime: bool,
    /// A recorder (truck-sim) subscribes too: wait for it as well
    #[arg(long)]
    recorder: bool,
    /// Override [controller] moving_obstacle_method: 1, 2, 3, 4 or auto
    #[arg(long, value_name = "M")]
    method: Option<config::MovingObstacleMethod>,
    /// Override [controller] kind: mpc or pure_pursuit
    #[arg(long, value_name = "K")]
    controller: Option<config::ControllerKind>,
}

const AFTER_HELP: &str = "\
Output:
  stdout: a start line (scenario, run id, mode, what it waits for) and, at the end, a
  summary (ticks, deadline misses, step and wake-up p50/p99/max, allocations after init and
  iceoryx2 pool takes); stderr: a progress line about once a second, warnings, errors.

Exit codes:
  0  the run ended: plant-sim sent its end of run, or SIGINT/SIGTERM arrived
  2  it could not start (bad arguments or scenario, a peer missing for 30 s) or the run
     broke off (plant-sim silent for 30 s, the planner silent for 120 s, a service gone)
";

fn main() {
    process::child_main("controller", Cli::parse, run);
}

fn run(args: &Cli) -> Result<(), String> {
    let mut loaded = config::load_scenario(&args.scenario).map_err(|e| e.to_string())?;
    if let Some(m) = args.method {
        loaded.params.controller.moving_obstacle_method = m;
    }
    if let Some(k) = args.controller {
        loaded.params.controller.kind = k;
    }
    let realtime = args.realtime;
    let rec = usize::from(args.recorder);
    let run_id = args.run_id.as_str();
    println!(
        "controller: scenario {}, run id {run_id}, {} mode, {} controller at {} Hz; waiting for plant-sim and the planner{} (30 s each)",
        loaded.scenario.name,
        if realtime { "realtime" } else { "lockstep" },
        loaded.params.controller.kind.as_str(),
        loaded.params.controller.rate_hz,
        if rec == 1 { " and the recorder" } else { "" },
    );
    let bus = Bus::new(run_id, "controller").map_err(|e| e.to_string())?;
    let sensors = bus
        .subscriber::<SensorFrame>(Topic::Sensors)
        .map_err(|e| e.to_string())?;
    let paths = bus
        .subscriber::<PathMsg>(Topic::Path)
        .map_err(|e| e.to_string())?;
    let actuation = bus.publisher(Topic::Actuation).map_err(|e| e.to_string())?;
    let requests = bus
        .publisher(Topic::PlanRequest)
        .map_err(|e| e.to_string())?;
    let states = bus
        .publisher(Topic::ControllerState)
        .map_err(|e| e.to_string())?;
    let timing = bus
        .publisher(Topic::ControllerTiming)
        .map_err(|e| e.to_string())?;
    let wait = Duration::from_secs(30);
    actuation
        .wait_for_subscribers(1 + rec, wait)
        .map_err(|e| format!("{e} (is plant-sim running?)"))?;
    requests
        .wait_for_subscribers(1 + rec, wait)
        .map_err(|e| format!("{e} (is the planner running?)"))?;
    // Connect to the planner's and the plant's publishers now, inside init (iceoryx2 connects,
    // and allocates, on the first receive after a publisher appears; the planner creates its
    // path publisher after its request subscriber, so that could fall on any early tick).
    paths
        .wait_for_publishers(1, wait)
        .map_err(|e| format!("{e} (is the planner running?)"))?;
    sensors
        .wait_for_publishers(1, wait)
        .map_err(|e| format!("{e} (is plant-sim running?)"))?;
    // Likewise for the publishers (the first plan request is sent about 1 s into the run).
    for (n, what) in [
        (states.wait_for_subscribers(rec, wait), "controller state"),
        (timing.wait_for_subscribers(rec, wait), "controller timing"),
    ] {
        n.map_err(|e| format!("{e} (is the {what} recorder running?)"))?;
    }
    actuation.connect().map_err(|e| e.to_string())?;
    requests.connect().map_err(|e| e.to_string())?;
    states.connect().map_err(|e| e.to_string())?;
    timing.connect().map_err(|e| e.to_string())?;

    let mut core = ControllerCore::new(&loaded, !realtime).map_err(|e| e.to_string())?;
    let period_ns = loaded.params.controller.period_ns();
    if realtime {
        let rt = &loaded.params.controller.realtime;
        let rep = process::setup_realtime(rt.fifo_priority, rt.mlockall, rt.cpu);
        for w in &rep.warnings {
            eprintln!("controller: warning: {w}");
        }
    }
    let mut frame: Box<SensorFrame> = Box::default();
    let mut path_buf: Box<PathMsg> = Box::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut t = ControllerTiming::default();
    let mut deadline_misses = 0u64;
    let mut published = 0u64;
    // Fixed histograms (no allocation per record) for the progress line and the summary.
    let mut step_hist: Box<LatencyHistogram> = Box::default();
    let mut wake_hist: Box<LatencyHistogram> = Box::default();
    let mut wakeup_ns = 0u64;
    let mut takes_at_init = pool_service::stats().takes;
    let mut next_progress = process::monotonic_ns() + 1_000_000_000;
    let mut sim_time_ns = 0u64;
    let summary = |why: &str,
                   sim_time_ns: u64,
                   ticks: u64,
                   misses: u64,
                   step: &LatencyHistogram,
                   wake: &LatencyHistogram,
                   allocs: u64,
                   takes: u64,
                   caught_up: u64| {
        let wake = if realtime {
            format!(
                "wake-up {} | {caught_up} frames handled late, catching up",
                wake.summary()
            )
        } else {
            "wake-up n/a (lockstep)".into()
        };
        println!(
            "controller: {why} after {ticks} ticks ({:.1} s sim): deadline misses {misses} | step {} | {wake} | allocations after init {allocs} (system allocator), iceoryx2 pool takes {takes}",
            sim_time_ns as f64 * 1e-9,
            step.summary()
        );
    };
    let alloc_trace = std::env::var_os("TRUCK_ALLOC_TRACE").is_some();
    // Init ends with the first tick: iceoryx2 connects its ports lazily on first use.
    let mut allocs_at_init = alloc_count::allocations();
    let mut first_tick = true;
    let mut ticks = 0u64;
    // Realtime: frames queued behind the one just handled (plant-sim was late, then caught up
    // with back-to-back periods) are handled at once, without sleeping, instead of one a
    // period: otherwise the controller stays that many frames behind for good, and once it is
    // more than three behind every command it sends is stale to the plant's ECU.
    let mut catching_up = false;
    let mut caught_up = 0u64;
    macro_rules! finish {
        ($why:expr) => {{
            summary(
                $why,
                sim_time_ns,
                ticks,
                deadline_misses,
                &step_hist,
                &wake_hist,
                t.allocations_after_init,
                t.pool_takes_after_init,
                caught_up,
            );
            return Ok(());
        }};
    }

    // Realtime: the loop is phase-locked to the first frame, then runs on absolute deadlines.
    let mut next_wake = 0u64;
    loop {
        if process::terminate_requested() {
            finish!("terminated by a signal");
        }
        let got = if realtime {
            if next_wake != 0 && !catching_up {
                process::sleep_until_ns(next_wake);
                // How late this wake-up is against its absolute deadline, every period.
                wakeup_ns = process::monotonic_ns().saturating_sub(next_wake);
                wake_hist.record(wakeup_ns);
            }
            let got = if next_wake == 0 {
                // Before the first frame: sleep on the sensor topic's listener.
                sensors
                    .recv_timeout(&mut frame, Duration::from_secs(30))
                    .map_err(|_| "sensor service gone")?
            } else {
                sensors
                    .recv_into(&mut frame)
                    .map_err(|_| "sensor service gone")?
            };
            if !got {
                if next_wake == 0 {
                    if process::terminate_requested() {
                        continue;
                    }
                    return Err("no sensor frame for 30 s: plant-sim is gone".into());
                }
                next_wake += period_ns;
                continue;
            }
            if next_wake == 0 {
                next_wake = process::monotonic_ns() + period_ns;
            } else if !catching_up {
                next_wake += period_ns;
            }
            true
        } else {
            sensors
                .recv_timeout(&mut frame, Duration::from_secs(30))
                .map_err(|_| "sensor service gone")?
        };
        if !got {
            if process::terminate_requested() {
                continue;
            }
            return Err("no sensor frame for 30 s: plant-sim is gone".into());
        }
        if frame.end_of_run {
            finish!("end of run");
        }
        while paths
            .recv_into(&mut path_buf)
            .map_err(|_| "path service gone")?
        {
            core.on_path(&path_buf);
        }
        if !realtime {
            // Lockstep: the path of an outstanding request takes effect at its effective tick.
            while let Some((id, eff)) = core.outstanding_request() {
                if eff > frame.tick {
                    break;
                }
                let ok = paths
                    .recv_timeout(&mut path_buf, Duration::from_secs(120))
                    .map_err(|_| "path service gone")?;
                if !ok {
                    if process::terminate_requested() {
                        finish!("terminated by a signal");
                    }
                    return Err(format!("planner did not answer request {id} within 120 s"));
                }
                core.on_path(&path_buf);
            }
        }
        let t0 = process::monotonic_ns();
        core.step(&frame, &mut out);
        let t1 = process::monotonic_ns();
        actuation
            .send(&out.actuation)
            .map_err(|_| "actuation send failed")?;
        states.send(&out.state).map_err(|_| "state send failed")?;
        published += 2; // actuation and state (the timing sample is counted once sent)
        if out.request_ready {
            requests
                .send(&out.request)
                .map_err(|_| "request send failed")?;
            published += 1;
        }
        if realtime && process::monotonic_ns() > next_wake {
            deadline_misses += 1;
        }
        t.header = Header::new(Source::Controller, frame.tick, frame.header.sim_time_ns);
        t.tick = frame.tick;
        t.step_ns = t1 - t0;
        t.deadline_misses = deadline_misses;
        t.allocations_after_init = alloc_count::allocations() - allocs_at_init;
        t.samples_published = published;
        t.pool_takes_after_init = pool_service::stats().takes - takes_at_init;
        t.wakeup_latency_ns = wakeup_ns;
        // 0 on ticks without a solve (pure pursuit, holding for a path, a stop before the QP):
        // the report counts only solved ticks.
        let m = core.mpc_output();
        t.qp_build_ns = m.map_or(0, |m| m.build_ns);
        t.qp_solve_ns = m.map_or(0, |m| m.solve_ns);
        t.mpc_prepare_ns = m.map_or(0, |m| m.prepare_ns);
        t.mpc_select_ns = m.map_or(0, |m| m.select_ns);
        t.estimator_ns = core.estimator_ns();
        t.supervisor_ns = core.supervisor_ns();
        if alloc_trace {
            eprintln!(
                "tick {} allocs {} published {}",
                frame.tick, t.allocations_after_init, published
            );
        }
        timing.send(&t).map_err(|_| "timing send failed")?;
        published += 1;
        ticks += 1;
        sim_time_ns = frame.header.sim_time_ns;
        if realtime {
            catching_up = sensors.has_pending().map_err(|_| "sensor service gone")?;
            caught_up += u64::from(catching_up);
        }
        step_hist.record(t.step_ns);
        if first_tick {
            first_tick = false;
            allocs_at_init = alloc_count::allocations();
            takes_at_init = pool_service::stats().takes;
            published = 0;
        }
        let now = process::monotonic_ns();
        if now >= next_progress {
            next_progress = now + 1_000_000_000;
            progress(
                ticks,
                sim_time_ns,
                deadline_misses,
                &step_hist,
                &wake_hist,
                &t,
            );
        }
    }
}

/// One progress line on stderr (formatting numbers into the unbuffered stderr allocates
/// nothing, so the line may come from the loop).
fn progress(
    ticks: u64,
    sim_time_ns: u64,
    misses: u64,
    step: &LatencyHistogram,
    wake: &LatencyHistogram,
    t: &ControllerTiming,
) {
    let w = wake.summary();
    eprintln!(
        "controller: t = {:.1} s sim, {ticks} ticks | deadline misses {misses} | step p99 {:.0} µs | wake-up p99 {:.0} µs (max {:.0}) | allocations after init {}, pool takes {}",
        sim_time_ns as f64 * 1e-9,
        step.quantile_us(0.99),
        w.p99_us,
        w.max_us,
        t.allocations_after_init,
        t.pool_takes_after_init
    );
}
