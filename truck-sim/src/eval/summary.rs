//! The human summary of a run, printed at the end of `truck-sim run` (the README's main-job
//! output): one line each for the outcome, the controller, plant-sim, the supervisor, the
//! stages, the planner, the estimator, path tracking and the moving-obstacle methods, all read
//! from the finished [`Report`].

use super::{Percentiles, Report};
use ipc_types::Outcome;
use std::fmt::Write as _;

/// The human summary printed at the end of `truck-sim run`.
pub fn summary(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} after {:.1} s sim ({} mode, {} controller, seed {})",
        r.scenario, r.outcome, r.sim_time_s, r.mode, r.controller_kind, r.seed
    );
    if let Some(a) = &r.abort_reason {
        let _ = writeln!(s, "  aborted: {a}");
    }
    if r.outcome == Outcome::NoPath.as_str() {
        let _ = writeln!(
            s,
            "  no path: the planner found no safe path to the goal over the map as known ({} no_path answers: the request and every retry of [controller.replan] no_path_retries); the truck held still",
            r.planner.no_path
        );
    }
    let _ = writeln!(
        s,
        "  goal error {:.2} m, {:.3} rad, {:.2} m/s | driven {:.1} m | min clearance {:.2} m (static {}, moving {}) | collisions {} ({} at fault)",
        r.goal_error.position_m,
        r.goal_error.heading_rad,
        r.goal_error.speed_mps,
        r.path_length_m,
        r.min_clearance_m,
        clearance_text(r.min_clearance_static_m),
        clearance_text(r.min_clearance_moving_m),
        r.collisions,
        r.collisions_at_fault
    );
    let _ = writeln!(
        s,
        "  controller {} ticks at {} Hz: step p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs{} | deadline misses {} | allocations after init {} ({} iceoryx2 loans from the fixed pool)",
        r.controller.ticks,
        r.controller.rate_hz,
        r.controller.step_us.p50,
        r.controller.step_us.p99,
        r.controller.step_us.max,
        wakeup_text(&r.controller.wakeup_latency_us),
        r.controller.deadline_misses,
        r.controller.allocations_after_init,
        r.controller.iceoryx2_pool_takes
    );
    let _ = writeln!(
        s,
        "  plant-sim: {} periods{} | allocations after init {}",
        r.plant.periods,
        wakeup_text(&r.plant.wakeup_latency_us),
        r.plant.allocations_after_init
    );
    let c = &r.controller;
    let sr = &c.supervisor_reasons;
    let _ = writeln!(
        s,
        "  safety supervisor: {} interventions (static {}, candidate {}, moving {}; {} evasions), {} ticks overriding",
        c.supervisor_interventions,
        sr.static_obstacle,
        sr.candidate,
        sr.moving,
        c.supervisor_evasions,
        c.supervisor_active_ticks
    );
    let _ = write!(
        s,
        "  stages p50 / p99 / max [µs]: estimator {}",
        c.estimator_us.text()
    );
    if r.controller_kind == "mpc" {
        let _ = write!(
            s,
            " | MPC preparation {} | QP build {} | QP solve {} | method selection ",
            c.mpc_prepare_us.text(),
            c.qp_build_us.text(),
            c.qp_solve_us.text()
        );
        if c.method_selection_ticks == 0 {
            s.push_str("none");
        } else {
            let _ = write!(
                s,
                "{} on {} ticks",
                c.method_selection_us.text(),
                c.method_selection_ticks
            );
        }
    }
    let _ = write!(s, " | supervisor {}", c.supervisor_us.text());
    s.push('\n');
    let pl = &r.planner;
    let _ = writeln!(
        s,
        "  planner {} requests, {} replans: solve p50 {:.1} ms, max {:.1} ms (of it at p50 / max: search {}, SCP build {}, clarabel {} ms)",
        pl.requests,
        pl.replans,
        pl.solve_ms.p50,
        pl.solve_ms.max,
        pl.search_ms.text(),
        pl.scp_build_ms.text(),
        pl.scp_qp_ms.text()
    );
    let _ = writeln!(
        s,
        "  estimator position RMSE {:.2} m, heading RMSE {:.3} rad | map {}/{} obstacles, {} duplicates, {} false | tracks {}/{} moving",
        r.estimator.position_rmse_m,
        r.estimator.heading_rmse_rad,
        r.estimator.map_obstacles_found,
        r.estimator.map_obstacles_true,
        r.estimator.map_duplicates,
        r.estimator.map_false,
        r.estimator.tracking.moving_obstacles_tracked,
        r.estimator.tracking.moving_obstacles_seen
    );
    let _ = writeln!(
        s,
        "  path tracking lateral RMS {:.3} m, max {:.2} m (of the estimate: {:.3} m, {:.2} m) | CAN frames {}",
        r.tracking.lateral_rms_m,
        r.tracking.lateral_max_m,
        r.tracking.estimate_lateral_rms_m,
        r.tracking.estimate_lateral_max_m,
        r.can.frames
    );
    if r.controller_kind == "mpc" {
        let m = r.controller.method_ticks;
        let _ = writeln!(
            s,
            "  moving-obstacle methods engaged (ticks, method {}): 1 pass behind {}, 2 yield {}, 3 pass ahead {}, 4 time-varying {}",
            r.controller.moving_obstacle_method, m[0], m[1], m[2], m[3]
        );
    }
    s
}

/// A clearance for the summary line: two decimals, or "none" when no obstacle of that kind was
/// there (infinite).
fn clearance_text(c: f64) -> String {
    if c.is_finite() {
        format!("{c:.2}")
    } else {
        "none".into()
    }
}

/// `, wake-up p50 … µs, p99 … µs, max … µs` (realtime), nothing in lockstep.
fn wakeup_text(p: &Option<Percentiles>) -> String {
    match p {
        Some(p) => format!(
            ", wake-up p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            p.p50, p.p99, p.max
        ),
        None => String::new(),
    }
}
