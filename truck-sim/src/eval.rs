//! The evaluation side of a run: collects what the recorder receives (truth, controller state,
//! timings, paths), and turns it into `report.json`, the human summary (`eval/summary.rs`) and
//! `trajectory.svg` (`eval/svg.rs`). It reads the truth; nothing here is ever fed back to the
//! controller or the planner.

use config::Loaded;
use controller::path::TrackedPath;
use ipc_types::geometry::wrap_angle;
use ipc_types::{
    ControllerState, ControllerTiming, Outcome, PathMsg, PathStatus, PlanRequest, PlannerTiming,
    PlantTiming, SupervisorReason, Truth,
};
use serde::Serialize;

mod summary;
mod svg;
pub use summary::summary;
pub use svg::trajectory_svg;

/// One tick of the true trajectory.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TruePose {
    /// Sim time [s].
    pub t: f64,
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub psi: f64,
    /// Speed [m/s].
    pub v: f64,
}

/// Everything the evaluation keeps of a run.
#[derive(Debug, Default)]
pub struct RunRecord {
    /// True pose per tick, indexed by tick.
    pub truth: Vec<TruePose>,
    /// The last truth message.
    pub last_truth: Option<Box<Truth>>,
    /// Every truth message, in tick order (for the estimator's evaluation).
    pub truths: Vec<Truth>,
    /// Every controller state, in tick order.
    pub states: Vec<ControllerState>,
    /// True positions of each moving obstacle, every 10 ticks (id, x, y).
    pub moving: Vec<(u32, f64, f64)>,
    /// The controller's lateral error (of its position estimate) from the followed path, per
    /// tick [m].
    pub lateral_errors: Vec<f64>,
    /// Points (x, y) of every new path received, in order.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// Every new path received, in order (for the true trajectory's lateral deviation).
    pub path_msgs: Vec<Box<PathMsg>>,
    /// Plan requests seen.
    pub requests: u64,
    /// Of those by reason: initial, map changed, off path, stuck.
    pub requests_by_reason: [u64; 4],
    /// Answers by status: new, keep, none.
    pub answers: [u64; 3],
    /// Controller step times [ns].
    pub step_ns: Vec<u64>,
    /// Last controller timing.
    pub last_timing: Option<ControllerTiming>,
    /// Controller wake-up latencies against the absolute deadline, every tick (realtime) [ns].
    pub wakeup_ns: Vec<u64>,
    /// Plant-sim wake-up latencies, every period (realtime) [ns].
    pub plant_wakeup_ns: Vec<u64>,
    /// Last plant-sim timing.
    pub last_plant_timing: Option<PlantTiming>,
    /// Last planner timing.
    pub last_planner_timing: Option<PlannerTiming>,
    /// Planner solve times [ns].
    pub solve_ns: Vec<u64>,
    /// Of those: search and warm start [ns].
    pub search_ns: Vec<u64>,
    /// Of those: SCP QP build [ns].
    pub scp_build_ns: Vec<u64>,
    /// Of those: clarabel [ns].
    pub scp_qp_ns: Vec<u64>,
    /// Safety supervisor wall times [ns], every tick.
    pub supervisor_ns: Vec<u64>,
    /// Ticks the supervisor overrode the command.
    pub supervisor_active_ticks: u64,
    /// Where the supervisor's stops started (estimate x, y) and the last tick of each.
    pub supervisor_marks: Vec<(f64, f64, u64)>,
    /// Actuation commands seen.
    pub actuations: u64,
    /// Largest brake demand commanded [m/s²].
    pub max_brake_demand: f64,
    /// CAN frames sent.
    pub can_frames: u64,
    /// Largest lateral acceleration v² c of the true trajectory [m/s²].
    pub max_lateral_accel: f64,
    /// MPC QP solve times [ns] (ticks where the MPC solved).
    pub qp_solve_ns: Vec<u64>,
    /// MPC QP build times [ns] (the same ticks).
    pub qp_build_ns: Vec<u64>,
    /// MPC preparation times [ns] (the same ticks).
    pub mpc_prepare_ns: Vec<u64>,
    /// MPC method selection times [ns] (ticks that had one).
    pub mpc_select_ns: Vec<u64>,
    /// Estimator step times [ns] (every tick).
    pub estimator_ns: Vec<u64>,
    /// Ticks with each moving-obstacle method (1..4) engaged.
    pub method_ticks: [u64; 4],
}

impl RunRecord {
    /// Takes one truth message.
    pub fn on_truth(&mut self, t: &Truth) {
        let p = TruePose {
            t: t.header.sim_time_ns as f64 * 1e-9,
            x: t.truck.x,
            y: t.truck.y,
            psi: t.truck.psi,
            v: t.truck.v,
        };
        self.truth.push(p);
        self.truths.push(*t);
        self.max_lateral_accel = self
            .max_lateral_accel
            .max((t.truck.v * t.truck.v * t.truck.c).abs());
        if t.tick.is_multiple_of(10) {
            for o in t.obstacles().iter().filter(|o| o.moving && o.active) {
                self.moving.push((o.id, o.x, o.y));
            }
        }
        match &mut self.last_truth {
            Some(b) => **b = *t,
            None => self.last_truth = Some(Box::new(*t)),
        }
    }

    /// Takes one controller state.
    pub fn on_state(&mut self, s: &ControllerState) {
        self.states.push(*s);
        if s.supervisor.active != ipc_types::SupervisorReason::None {
            self.supervisor_active_ticks += 1;
            let e = &s.estimate.pose;
            if self
                .supervisor_marks
                .last()
                .is_none_or(|m| m.2 + 1 < s.tick)
            {
                self.supervisor_marks.push((e.x, e.y, s.tick));
            } else if let Some(m) = self.supervisor_marks.last_mut() {
                m.2 = s.tick;
            }
        }
        for (m, n) in self.method_ticks.iter_mut().enumerate() {
            if s.mpc_methods & (1 << m) != 0 {
                *n += 1;
            }
        }
        if s.path_request_id != 0 {
            self.lateral_errors.push(s.lateral_error_m);
        }
    }

    /// Takes one planner answer.
    pub fn on_path(&mut self, p: &PathMsg) {
        match p.status {
            PathStatus::NewPath => {
                self.answers[0] += 1;
                self.paths
                    .push(p.points().iter().map(|q| (q.x, q.y)).collect());
                self.path_msgs.push(Box::new(*p));
            }
            PathStatus::KeepCurrent => self.answers[1] += 1,
            PathStatus::NoPath => self.answers[2] += 1,
        }
    }

    /// Takes one plan request.
    pub fn on_request(&mut self, r: &PlanRequest) {
        self.requests += 1;
        self.requests_by_reason[r.reason as usize] += 1;
    }

    /// Takes one controller timing message.
    pub fn on_timing(&mut self, t: &ControllerTiming) {
        self.step_ns.push(t.step_ns);
        self.estimator_ns.push(t.estimator_ns);
        if t.qp_solve_ns > 0 {
            self.qp_solve_ns.push(t.qp_solve_ns);
            self.qp_build_ns.push(t.qp_build_ns);
            self.mpc_prepare_ns.push(t.mpc_prepare_ns);
        }
        if t.mpc_select_ns > 0 {
            self.mpc_select_ns.push(t.mpc_select_ns);
        }
        self.supervisor_ns.push(t.supervisor_ns);
        self.wakeup_ns.push(t.wakeup_latency_ns);
        self.last_timing = Some(*t);
    }

    /// Takes one plant-sim timing message.
    pub fn on_plant_timing(&mut self, t: &PlantTiming) {
        self.plant_wakeup_ns.push(t.wakeup_latency_ns);
        self.last_plant_timing = Some(*t);
    }

    /// Takes one planner timing message.
    pub fn on_planner_timing(&mut self, t: &PlannerTiming) {
        self.last_planner_timing = Some(*t);
        if t.status == PathStatus::NewPath {
            self.solve_ns.push(t.solve_ns);
            self.search_ns.push(t.search_ns);
            self.scp_build_ns.push(t.scp_build_ns);
            self.scp_qp_ns.push(t.scp_qp_ns);
        }
    }
}

fn percentile(v: &[u64], q: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    let i = ((q * (s.len() - 1) as f64).round() as usize).min(s.len() - 1);
    s[i]
}

/// `report.json` (the fields of INTERFACES.md and more).
#[derive(Debug, Serialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// "lockstep" or "realtime".
    pub mode: String,
    /// Controller kind.
    pub controller_kind: String,
    /// goal_reached | timeout | collision | aborted.
    pub outcome: String,
    /// Why the run was aborted, when it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abort_reason: Option<String>,
    /// Sim time at the end [s].
    pub sim_time_s: f64,
    /// Final errors against the goal.
    pub goal_error: GoalErrorReport,
    /// Length of the executed true trajectory [m].
    pub path_length_m: f64,
    /// Smallest footprint clearance to any obstacle over the run [m].
    pub min_clearance_m: f64,
    /// The same, to static obstacles only [m] (`null` without one); against the MPC's
    /// `static_margin_m`.
    pub min_clearance_static_m: f64,
    /// The same, to moving obstacles only [m] (`null` without one); against the MPC's
    /// `moving_margin_m`.
    pub min_clearance_moving_m: f64,
    /// Collision events.
    pub collisions: u32,
    /// Of those, the ones the truck is at fault for: all but a moving obstacle running into a
    /// truck that had stood still (≤ 0.1 m/s for ≥ 0.5 s), nuPlan's rule.
    pub collisions_at_fault: u32,
    /// The first collision (`null` without one): time, obstacle, truck pose and speed.
    pub first_collision: Option<CollisionReport>,
    /// Ticks the plant ran without a fresh command.
    pub stale_commands: u32,
    /// Controller figures.
    pub controller: ControllerReport,
    /// Planner figures.
    pub planner: PlannerReport,
    /// Plant-sim figures (its own process's wall clock and allocations).
    pub plant: PlantReport,
    /// Estimator figures.
    pub estimator: EstimatorReport,
    /// Tracking of the planned path.
    pub tracking: TrackingReport,
    /// CAN figures.
    pub can: CanReport,
}

/// Final errors.
#[derive(Debug, Serialize)]
pub struct GoalErrorReport {
    /// [m].
    pub position_m: f64,
    /// [rad].
    pub heading_rad: f64,
    /// [m/s].
    pub speed_mps: f64,
}

/// Percentiles [µs].
#[derive(Debug, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// p50, p99 and max of `v` [ns] in µs (zeros when empty).
    fn of_ns(v: &[u64]) -> Self {
        Self {
            p50: percentile(v, 0.5) as f64 / 1000.0,
            p99: percentile(v, 0.99) as f64 / 1000.0,
            max: percentile(v, 1.0) as f64 / 1000.0,
        }
    }

    /// `p50 / p99 / max` in µs, whole numbers.
    fn text(&self) -> String {
        format!("{:.0} / {:.0} / {:.0}", self.p50, self.p99, self.max)
    }
}

/// Controller figures.
#[derive(Debug, Serialize)]
pub struct ControllerReport {
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Ticks answered.
    pub ticks: u64,
    /// Step wall time [µs].
    pub step_us: Percentiles,
    /// Deadline misses (realtime).
    pub deadline_misses: u64,
    /// Wake-up latency against the absolute deadline, every tick [µs] (`null` in lockstep,
    /// which has no deadline).
    pub wakeup_latency_us: Option<Percentiles>,
    /// Heap allocations in the controller process after init (all of them, dependencies too:
    /// everything that reached the system allocator).
    pub allocations_after_init: u64,
    /// Samples published after init (each an iceoryx2 loan).
    pub samples_published: u64,
    /// Blocks taken from the fixed, static iceoryx2 pool after init (`pool_service`; one per
    /// loan, not the heap, so not in `allocations_after_init`).
    pub iceoryx2_pool_takes: u64,
    /// Largest brake demand commanded [m/s²].
    pub max_brake_demand_mps2: f64,
    /// Largest lateral acceleration of the true trajectory, v² c [m/s²].
    pub max_lateral_accel_mps2: f64,
    /// MPC QP solve wall time [µs] over the ticks the MPC solved (zeros with the baseline
    /// controller).
    pub qp_solve_us: Percentiles,
    /// MPC QP build wall time [µs], the same ticks.
    pub qp_build_us: Percentiles,
    /// MPC preparation wall time [µs] (reference, linearisation, obstacle selection, track
    /// update), the same ticks.
    pub mpc_prepare_us: Percentiles,
    /// MPC method selection wall time [µs] over the ticks that had one (4.3.6).
    pub method_selection_us: Percentiles,
    /// Ticks with a method selection.
    pub method_selection_ticks: u64,
    /// Estimator step wall time [µs] (EKF, map, tracker), every tick.
    pub estimator_us: Percentiles,
    /// Ticks with each moving-obstacle method engaged, Methods 1, 2, 3, 4 (4.3.3).
    pub method_ticks: [u64; 4],
    /// The configured `moving_obstacle_method` (after `--method`): "1" … "4" or "auto".
    pub moving_obstacle_method: String,
    /// Safety supervisor stops that started (a stop held over many ticks counts once).
    pub supervisor_interventions: u32,
    /// Of those, by the kind of the first predicted hit.
    pub supervisor_reasons: SupervisorReasons,
    /// Ticks the supervisor's stop overrode the controller's command.
    pub supervisor_active_ticks: u64,
    /// Of the interventions, evasions: a standing truck driven out of a track's way.
    pub supervisor_evasions: u32,
    /// Ticks a standing truck was threatened by a track and no evasion line was clear.
    pub supervisor_evasion_blocked_ticks: u32,
    /// Ticks that predicted a hit while the supervisor was disabled (`supervisor.enabled =
    /// false`: counted, not acted on).
    pub supervisor_predicted_while_disabled: u32,
    /// Safety supervisor wall time [µs], every tick.
    pub supervisor_us: Percentiles,
}

/// Plan requests by reason.
#[derive(Debug, Serialize)]
pub struct RequestReasons {
    /// The first plan.
    pub initial: u64,
    /// The map changed.
    pub map_changed: u64,
    /// The truck was off its path.
    pub off_path: u64,
    /// The truck stood still away from the goal (or after a `no_path` answer).
    pub stuck: u64,
}

/// The first collision of a run.
#[derive(Debug, Serialize)]
pub struct CollisionReport {
    /// Sim time [s].
    pub t_s: f64,
    /// Index into the scenario's obstacles: `static_obstacle[i]`, or `moving_obstacle[i − n]`
    /// for n static ones.
    pub obstacle_index: u32,
    /// A moving obstacle.
    pub moving: bool,
    /// The truck was at fault.
    pub at_fault: bool,
    /// Truck pose at contact.
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed at contact [m/s].
    pub speed_mps: f64,
    /// Obstacle centre and radius at contact [m].
    pub obstacle_x: f64,
    /// Y [m].
    pub obstacle_y: f64,
    /// Radius [m].
    pub obstacle_radius: f64,
}

/// Supervisor interventions by reason.
#[derive(Debug, Serialize)]
pub struct SupervisorReasons {
    /// A mapped static obstacle.
    #[serde(rename = "static")]
    pub static_obstacle: u32,
    /// An unconfirmed static candidate detection.
    pub candidate: u32,
    /// A predicted moving-obstacle track.
    pub moving: u32,
}

/// Planner figures.
#[derive(Debug, Serialize)]
pub struct PlannerReport {
    /// New paths after the first.
    pub replans: u64,
    /// Requests made.
    pub requests: u64,
    /// Answers "keep the current path".
    pub kept: u64,
    /// Answers "no path".
    pub no_path: u64,
    /// Requests by reason (Algorithm 3 on the controller side).
    pub requests_by_reason: RequestReasons,
    /// Solve times of new paths [ms].
    pub solve_ms: SolvePercentiles,
    /// Of those: the hybrid A* search and warm start [ms].
    pub search_ms: SolvePercentiles,
    /// Of those: building the SCP's QPs [ms].
    pub scp_build_ms: SolvePercentiles,
    /// Of those: clarabel's set-up and solves [ms].
    pub scp_qp_ms: SolvePercentiles,
    /// Heap allocations in the planner process after init, as of its last answer (the
    /// planner may allocate: clarabel, the search).
    pub allocations_after_init: u64,
    /// Of those, inside the solves.
    pub allocations_in_solves: u64,
}

/// Plant-sim figures.
#[derive(Debug, Serialize)]
pub struct PlantReport {
    /// Periods reported.
    pub periods: u64,
    /// Wake-up latency against the absolute deadline, every period [µs] (`null` in lockstep).
    pub wakeup_latency_us: Option<Percentiles>,
    /// Heap allocations in the plant-sim process after its first period.
    pub allocations_after_init: u64,
}

/// Solve-time figures [ms].
#[derive(Debug, Serialize)]
pub struct SolvePercentiles {
    /// Median.
    pub p50: f64,
    /// Largest.
    pub max: f64,
}

impl SolvePercentiles {
    /// Median and largest of `v` [ns] in ms (zeros when empty).
    fn of_ns(v: &[u64]) -> Self {
        Self {
            p50: percentile(v, 0.5) as f64 / 1e6,
            max: percentile(v, 1.0) as f64 / 1e6,
        }
    }

    /// `p50 / max` in ms, one decimal.
    fn text(&self) -> String {
        format!("{:.1} / {:.1}", self.p50, self.max)
    }
}

/// Estimator figures, computed here from truth by `controller::estimator::eval`.
#[derive(Debug, Serialize)]
pub struct EstimatorReport {
    /// RMS position error of the ego estimate [m].
    pub position_rmse_m: f64,
    /// Largest position error [m].
    pub position_error_max_m: f64,
    /// RMS heading error [rad].
    pub heading_rmse_rad: f64,
    /// RMS speed error [m/s].
    pub speed_rmse_mps: f64,
    /// Static obstacles that came within radar range and field of view.
    pub map_obstacles_true: u32,
    /// Of those, the ones in the map (centre within 0.5 m).
    pub map_obstacles_found: u32,
    /// Extra map entries on an already matched obstacle.
    pub map_duplicates: u32,
    /// Map entries inside no true static obstacle.
    pub map_false: u32,
    /// Mean centre error of the found obstacles [m].
    pub map_centre_error_mean_m: f64,
    /// Largest centre error of the found obstacles [m].
    pub map_centre_error_max_m: f64,
    /// Sensor values rejected as non-finite.
    pub rejected_non_finite: u32,
    /// GPS fixes rejected by the innovation gate.
    pub rejected_gps: u32,
    /// Moving-obstacle tracking against truth.
    pub tracking: MovingTrackingReport,
}

/// Moving-obstacle tracking figures (tracks at least 2 s old).
#[derive(Debug, Serialize)]
pub struct MovingTrackingReport {
    /// Moving obstacles that were ever in the radar's view.
    pub moving_obstacles_seen: u32,
    /// Of those, the ones matched by a confirmed track.
    pub moving_obstacles_tracked: u32,
    /// RMS speed error [m/s].
    pub speed_rmse_mps: f64,
    /// Largest speed error [m/s].
    pub speed_error_max_mps: f64,
    /// RMS heading error [rad].
    pub heading_rmse_rad: f64,
    /// Largest heading error [rad].
    pub heading_error_max_rad: f64,
    /// RMS error of the 4 s position prediction [m].
    pub prediction_4s_rmse_m: f64,
    /// Largest error of the 4 s position prediction [m].
    pub prediction_4s_error_max_m: f64,
    /// Scored samples on constant-speed true obstacles (heading constant).
    pub cv_samples: u32,
    /// Largest speed error on constant-speed true obstacles [m/s].
    pub cv_speed_error_max_mps: f64,
    /// Largest heading error on constant-speed true obstacles [rad].
    pub cv_heading_error_max_rad: f64,
    /// Samples with a 4 s prediction error on constant-speed true obstacles.
    pub cv_prediction_samples: u32,
    /// Largest 4 s prediction error on constant-speed true obstacles [m].
    pub cv_prediction_error_max_m: f64,
    /// Scored samples on turning true obstacles.
    pub ct_samples: u32,
    /// Of those, samples whose track reported the coordinated-turn model.
    pub ct_turning_samples: u32,
    /// Largest speed error on turning true obstacles [m/s].
    pub ct_speed_error_max_mps: f64,
    /// Largest heading error on turning true obstacles [rad].
    pub ct_heading_error_max_rad: f64,
    /// Largest 4 s prediction error on turning true obstacles [m].
    pub ct_prediction_error_max_m: f64,
}

/// Path tracking figures, over the ticks that follow a path.
#[derive(Debug, Serialize)]
pub struct TrackingReport {
    /// RMS lateral deviation of the true trajectory from the followed path [m]: control error
    /// plus the position estimate's lateral error.
    pub lateral_rms_m: f64,
    /// Largest lateral deviation of the true trajectory [m].
    pub lateral_max_m: f64,
    /// RMS lateral deviation of the controller's position estimate from the followed path [m]:
    /// what the controller sees and steers out, without the estimate's own error.
    pub estimate_lateral_rms_m: f64,
    /// Largest lateral deviation of the position estimate [m].
    pub estimate_lateral_max_m: f64,
}

/// CAN figures.
#[derive(Debug, Serialize)]
pub struct CanReport {
    /// Frames sent.
    pub frames: u64,
}

/// RMS and largest magnitude of `e` (0 when empty).
fn rms_and_max(e: &[f64]) -> (f64, f64) {
    if e.is_empty() {
        return (0.0, 0.0);
    }
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    (rms, e.iter().fold(0.0f64, |m, x| m.max(x.abs())))
}

/// Lateral deviation of the true rear-axle position from the path the controller followed, at
/// every controller tick with a path: `TrackedPath::lateral_error` (the controller's own signed
/// error at the nearest point), with the nearest point searched over the whole path when a path
/// is installed and then in a window around the previous one, not cut at direction segments
/// (`TrackedPath::update_nearest` fed with truth stalled on a run: 2.5 m RMS for pure pursuit on
/// two_obstacles at seed 3, against 0.13 m with this search). Each as (sim time [s], error [m]).
pub fn true_lateral_errors(rec: &RunRecord) -> Vec<(f64, f64)> {
    /// Points searched behind and ahead of the previous nearest point.
    const BACK: usize = 20;
    const AHEAD: usize = 80;
    let mut out = Vec::with_capacity(rec.states.len());
    let mut path = TrackedPath::default();
    for s in rec.states.iter().filter(|s| s.path_request_id != 0) {
        let i = rec.truths.partition_point(|t| t.tick < s.tick);
        let Some(t) = rec.truths.get(i).filter(|t| t.tick == s.tick) else {
            continue;
        };
        let (x, y) = (t.truck.x, t.truck.y);
        let fresh = !path.valid || path.msg.request_id != s.path_request_id;
        if fresh {
            match rec
                .path_msgs
                .iter()
                .find(|m| m.request_id == s.path_request_id)
            {
                Some(m) => path.install(m),
                None => path.valid = false,
            }
        }
        if !path.valid {
            continue;
        }
        let pts = path.msg.points();
        let (lo, hi) = if fresh {
            (0, pts.len() - 1)
        } else {
            (
                path.nearest.saturating_sub(BACK),
                (path.nearest + AHEAD).min(pts.len() - 1),
            )
        };
        path.nearest = (lo..=hi)
            .min_by(|&a, &b| {
                let da = (pts[a].x - x).hypot(pts[a].y - y);
                let db = (pts[b].x - x).hypot(pts[b].y - y);
                da.total_cmp(&db)
            })
            .unwrap_or(lo);
        out.push((s.header.sim_time_ns as f64 * 1e-9, path.lateral_error(x, y)));
    }
    out
}

/// Builds the report from a finished (or aborted) run.
pub fn build_report(
    loaded: &Loaded,
    rec: &RunRecord,
    realtime: bool,
    abort_reason: Option<String>,
) -> Report {
    let s = &loaded.scenario;
    let p = &loaded.params;
    let last = rec.last_truth.as_deref();
    let outcome = if abort_reason.is_some() {
        Outcome::Aborted
    } else {
        last.map(|t| t.outcome).unwrap_or(Outcome::Aborted)
    };
    let (gp, gh, gv) = match last {
        Some(t) => (
            (t.truck.x - s.goal.x).hypot(t.truck.y - s.goal.y),
            wrap_angle(t.truck.psi - s.goal.heading).abs(),
            (t.truck.v - s.goal.speed).abs(),
        ),
        None => (f64::NAN, f64::NAN, f64::NAN),
    };
    let us = |q: f64| percentile(&rec.step_ns, q) as f64 / 1000.0;
    let ms = |q: f64| percentile(&rec.solve_ns, q) as f64 / 1e6;

    let empty_map = ipc_types::MapSnapshot::default();
    let final_map = rec.states.last().map(|s| &s.map).unwrap_or(&empty_map);
    let e = controller::estimator::eval::evaluate(&controller::estimator::eval::EvalInput::new(
        &rec.states,
        &rec.truths,
        final_map,
        &p.sensors,
    ));
    let (lat_rms, lat_max) = rms_and_max(&rec.lateral_errors);
    let true_lat: Vec<f64> = true_lateral_errors(rec).iter().map(|p| p.1).collect();
    let (true_lat_rms, true_lat_max) = rms_and_max(&true_lat);
    let st = rec.states.last();
    let sup = st.map(|s| &s.supervisor);
    Report {
        scenario: s.name.clone(),
        seed: s.seed,
        mode: if realtime { "realtime" } else { "lockstep" }.into(),
        controller_kind: p.controller.kind.as_str().into(),
        outcome: outcome.as_str().into(),
        abort_reason,
        sim_time_s: last
            .map(|t| t.header.sim_time_ns as f64 * 1e-9)
            .unwrap_or(0.0),
        goal_error: GoalErrorReport {
            position_m: gp,
            heading_rad: gh,
            speed_mps: gv,
        },
        path_length_m: last.map(|t| t.path_length_m).unwrap_or(0.0),
        min_clearance_m: last.map(|t| t.min_clearance_m).unwrap_or(f64::INFINITY),
        min_clearance_static_m: last
            .map(|t| t.min_clearance_static_m)
            .unwrap_or(f64::INFINITY),
        min_clearance_moving_m: last
            .map(|t| t.min_clearance_moving_m)
            .unwrap_or(f64::INFINITY),
        collisions: last.map(|t| t.collisions).unwrap_or(0),
        collisions_at_fault: last.map(|t| t.collisions_at_fault).unwrap_or(0),
        first_collision: last
            .map(|t| t.first_collision)
            .filter(|c| c.valid)
            .map(|c| CollisionReport {
                t_s: c.t_ns as f64 * 1e-9,
                obstacle_index: c.obstacle,
                moving: c.moving,
                at_fault: c.at_fault,
                x: c.x,
                y: c.y,
                heading: c.heading,
                speed_mps: c.speed,
                obstacle_x: c.obstacle_x,
                obstacle_y: c.obstacle_y,
                obstacle_radius: c.obstacle_radius,
            }),
        stale_commands: last.map(|t| t.stale_commands).unwrap_or(0),
        controller: ControllerReport {
            rate_hz: p.controller.rate_hz,
            ticks: rec.actuations,
            step_us: Percentiles {
                p50: us(0.5),
                p99: us(0.99),
                max: us(1.0),
            },
            deadline_misses: rec.last_timing.map(|t| t.deadline_misses).unwrap_or(0),
            allocations_after_init: rec
                .last_timing
                .map(|t| t.allocations_after_init)
                .unwrap_or(0),
            samples_published: rec.last_timing.map(|t| t.samples_published).unwrap_or(0),
            iceoryx2_pool_takes: rec
                .last_timing
                .map(|t| t.pool_takes_after_init)
                .unwrap_or(0),
            wakeup_latency_us: realtime.then(|| Percentiles::of_ns(&rec.wakeup_ns)),
            max_brake_demand_mps2: rec.max_brake_demand,
            max_lateral_accel_mps2: rec.max_lateral_accel,
            method_ticks: rec.method_ticks,
            moving_obstacle_method: p.controller.moving_obstacle_method.as_str().into(),
            qp_solve_us: Percentiles::of_ns(&rec.qp_solve_ns),
            qp_build_us: Percentiles::of_ns(&rec.qp_build_ns),
            mpc_prepare_us: Percentiles::of_ns(&rec.mpc_prepare_ns),
            method_selection_us: Percentiles::of_ns(&rec.mpc_select_ns),
            method_selection_ticks: rec.mpc_select_ns.len() as u64,
            estimator_us: Percentiles::of_ns(&rec.estimator_ns),
            supervisor_interventions: sup.map_or(0, |s| s.interventions),
            supervisor_reasons: SupervisorReasons {
                static_obstacle: sup.map_or(0, |s| s.by_reason[SupervisorReason::Static.index()]),
                candidate: sup.map_or(0, |s| s.by_reason[SupervisorReason::Candidate.index()]),
                moving: sup.map_or(0, |s| s.by_reason[SupervisorReason::Moving.index()]),
            },
            supervisor_active_ticks: rec.supervisor_active_ticks,
            supervisor_evasions: sup.map_or(0, |s| s.evasions),
            supervisor_evasion_blocked_ticks: sup.map_or(0, |s| s.evasion_blocked_ticks),
            supervisor_predicted_while_disabled: sup.map_or(0, |s| s.predicted_while_disabled),
            supervisor_us: Percentiles::of_ns(&rec.supervisor_ns),
        },
        planner: PlannerReport {
            replans: rec.answers[0].saturating_sub(1),
            requests: rec.requests,
            kept: rec.answers[1],
            no_path: rec.answers[2],
            requests_by_reason: RequestReasons {
                initial: rec.requests_by_reason[0],
                map_changed: rec.requests_by_reason[1],
                off_path: rec.requests_by_reason[2],
                stuck: rec.requests_by_reason[3],
            },
            solve_ms: SolvePercentiles {
                p50: ms(0.5),
                max: ms(1.0),
            },
            search_ms: SolvePercentiles::of_ns(&rec.search_ns),
            scp_build_ms: SolvePercentiles::of_ns(&rec.scp_build_ns),
            scp_qp_ms: SolvePercentiles::of_ns(&rec.scp_qp_ns),
            allocations_after_init: rec
                .last_planner_timing
                .map_or(0, |t| t.allocations_after_init),
            allocations_in_solves: rec
                .last_planner_timing
                .map_or(0, |t| t.allocations_in_solves),
        },
        plant: PlantReport {
            periods: rec.plant_wakeup_ns.len() as u64,
            wakeup_latency_us: realtime.then(|| Percentiles::of_ns(&rec.plant_wakeup_ns)),
            allocations_after_init: rec
                .last_plant_timing
                .map_or(0, |t| t.allocations_after_init),
        },
        estimator: EstimatorReport {
            position_rmse_m: e.position_rmse_m,
            position_error_max_m: e.position_error_max_m,
            heading_rmse_rad: e.heading_rmse_rad,
            speed_rmse_mps: e.speed_rmse_mps,
            map_obstacles_true: e.map_obstacles_true,
            map_obstacles_found: e.map_obstacles_found,
            map_duplicates: e.map_duplicates,
            map_false: e.map_false,
            map_centre_error_mean_m: e.centre_error_mean_m,
            map_centre_error_max_m: e.centre_error_max_m,
            rejected_non_finite: st.map(|s| s.rejected_non_finite).unwrap_or(0),
            rejected_gps: st.map(|s| s.rejected_gps).unwrap_or(0),
            tracking: MovingTrackingReport {
                moving_obstacles_seen: e.tracking.moving_obstacles_seen,
                moving_obstacles_tracked: e.tracking.moving_obstacles_tracked,
                speed_rmse_mps: e.tracking.speed_rmse_mps,
                speed_error_max_mps: e.tracking.speed_error_max_mps,
                heading_rmse_rad: e.tracking.heading_rmse_rad,
                heading_error_max_rad: e.tracking.heading_error_max_rad,
                prediction_4s_rmse_m: e.tracking.prediction_rmse_m,
                prediction_4s_error_max_m: e.tracking.prediction_error_max_m,
                cv_samples: e.tracking.cv.samples,
                cv_speed_error_max_mps: e.tracking.cv.speed_error_max_mps,
                cv_heading_error_max_rad: e.tracking.cv.heading_error_max_rad,
                cv_prediction_samples: e.tracking.cv.prediction_samples,
                cv_prediction_error_max_m: e.tracking.cv.prediction_error_max_m,
                ct_samples: e.tracking.ct.samples,
                ct_turning_samples: e.tracking.ct.turning_samples,
                ct_speed_error_max_mps: e.tracking.ct.speed_error_max_mps,
                ct_heading_error_max_rad: e.tracking.ct.heading_error_max_rad,
                ct_prediction_error_max_m: e.tracking.ct.prediction_error_max_m,
            },
        },
        tracking: TrackingReport {
            lateral_rms_m: true_lat_rms,
            lateral_max_m: true_lat_max,
            estimate_lateral_rms_m: lat_rms,
            estimate_lateral_max_m: lat_max,
        },
        can: CanReport {
            frames: rec.can_frames,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::PathPoint;

    /// A straight path along +x (request `id`), 1 m spacing.
    fn straight(id: u64) -> PathMsg {
        let mut p = PathMsg {
            request_id: id,
            status: PathStatus::NewPath,
            ..PathMsg::default()
        };
        for i in 0..50 {
            p.points[i] = PathPoint {
                x: i as f64,
                speed: 5.0,
                ..PathPoint::default()
            };
        }
        p.count = 50;
        p
    }

    #[test]
    fn true_lateral_error_uses_truth_and_the_followed_path() {
        let mut rec = RunRecord::default();
        rec.on_path(&straight(7));
        for tick in 0..20u64 {
            let mut t = Truth {
                tick,
                ..Truth::default()
            };
            t.truck.x = tick as f64;
            t.truck.y = if tick < 10 { 0.2 } else { -0.1 };
            rec.on_truth(&t);
            let mut s = ControllerState {
                tick,
                // No path on the first two ticks; the estimate is 0.5 m off the truth.
                path_request_id: if tick < 2 { 0 } else { 7 },
                lateral_error_m: 0.5,
                ..ControllerState::default()
            };
            s.estimate.pose.y = t.truck.y + 0.5;
            rec.on_state(&s);
        }
        let e: Vec<f64> = true_lateral_errors(&rec).iter().map(|p| p.1).collect();
        assert_eq!(e.len(), 18);
        assert!(e[..8].iter().all(|&x| (x - 0.2).abs() < 1e-12), "{e:?}");
        assert!(e[8..].iter().all(|&x| (x + 0.1).abs() < 1e-12), "{e:?}");
        let (rms, max) = rms_and_max(&e);
        assert!((rms - ((8.0 * 0.04 + 10.0 * 0.01) / 18.0f64).sqrt()).abs() < 1e-12);
        assert!((max - 0.2).abs() < 1e-12);
        // The controller's own figure stays what it reported.
        assert_eq!(rms_and_max(&rec.lateral_errors), (0.5, 0.5));
        // A state whose path never arrived is skipped, not matched to another path.
        rec.states[5].path_request_id = 99;
        rec.states[6].path_request_id = 99;
        assert_eq!(true_lateral_errors(&rec).len(), 16);
    }
}
