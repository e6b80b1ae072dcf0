//! The high-level planner of section 4.2 and Algorithm 3 of the reference.
//!
//! [`HighLevelPlanner::plan`] solves the optimal control problem of 4.2 (point-mass model
//! (4.3)–(4.5), objectives of 4.2.3, static obstacles as circles (4.2)) over the known map:
//! 1. hybrid A* with reverse motions on the inflated obstacles gives a collision-free,
//!    kinematically feasible path ([`search`]), shortened by collision-free Dubins shortcuts
//!    ([`search::HybridAStar::shortcut`]) and timed by a speed profile ([`warm`]);
//! 2. sequential convex programming with Clarabel QPs refines it ([`scp`]);
//! 3. the best safe iterate is re-simulated, checked densely with the exact footprint
//!    ([`collision::dense_clearance`]) and resampled into a [`PathMsg`].
//!
//! Under the time budget the planner returns the best safe path found so far (the optimised one,
//! else the timed search path), never an unsafe one, and `NoPath` when nothing safe exists.
//! [`HighLevelPlanner::needs_replan`] is the `mapHasChanged` test of Algorithm 3.
//!
//! The planner runs in its own lower-priority process, so it allocates while planning.

pub mod collision;
pub mod ipm;
pub mod model;
mod replan;
mod resample;
pub mod scp;
pub mod search;
pub mod warm;

pub use replan::{first_direction, REPEAT_RADIUS_M};
pub use resample::write_timed;

use collision::{Bounds, Circle, Cover};
use ipc_types::geometry::{wrap_angle, Footprint};
use ipc_types::msg::{MapObstacle, PathMsg, PathPoint, PathStatus, Pose};
use model::State;
use replan::RepeatGuard;
use resample::path_length;
use scp::OcpSettings;
use search::{HybridAStar, SearchError, SearchSettings};
use std::time::{Duration, Instant};
use warm::{ProfileLimits, TimedSample, Trajectory};

/// Why the planner could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerInitError {
    /// The map bounds are empty or not finite.
    BadBounds,
    /// The search grid would exceed [`MAX_GRID_CELLS`].
    GridTooLarge,
    /// A limit makes the problem meaningless (e.g. zero speed range).
    BadLimits,
}

impl std::fmt::Display for PlannerInitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::BadBounds => "map bounds are empty or not finite",
            Self::GridTooLarge => {
                "search grid too large: coarsen planner.grid_resolution_m or heading_bins"
            }
            Self::BadLimits => "planner limits leave no feasible speed or steering range",
        })
    }
}
impl std::error::Error for PlannerInitError {}

/// Largest search grid (cells × heading bins).
pub const MAX_GRID_CELLS: usize = 20_000_000;

/// Turning radius of the Dubins shortcuts of the search path, in units of the search's
/// smallest radius. Gentle arcs keep the warm start's steering and lateral-acceleration speed
/// dips small (measured over the six scenarios: 1× → warm J 53 / 78 for one / two obstacles,
/// 3× → 46 / 69, the unshortened search path 62 / 99; SCP then needs about half the
/// iterations to the same objective).
pub const SHORTCUT_RADIUS_FACTOR: f64 = 3.0;

/// Turning radius of the direct connection that replaces the search when it is collision-free
/// ([`search::direct_connection`]), in units of the search's smallest radius. Measured with the
/// default weights (objective after the SCP; with the search's warm start 37.992 and 29.299):
/// 1.5 → free_space 37.989, parking_lot 29.306, in 3 and 5 subproblems as with the search; 3
/// (the shortcuts' radius) → 37.992 and 29.417 in 3 and 6 (parking_lot's SCP then needs 10 to
/// settle, at 29.330); 1 → 38.004 and 29.305 with more subproblems.
pub const DIRECT_RADIUS_FACTOR: f64 = 1.5;

/// A path from a footprint partly off the map may stay as far off it as the start is for this
/// long, then keeps the acceptance clearance inside [m].
pub const OFF_MAP_RELAX_M: f64 = 15.0;
/// `true` when a path from a start whose footprint is `c_start` [m] (≤ 0) off the map comes
/// back onto it: along the first [`OFF_MAP_RELAX_M`] of the poses the footprint is never
/// farther off than the start (5 cm of slack), and after that it keeps `accept` inside.
fn back_onto_map(
    fp: &Footprint,
    poses: impl Iterator<Item = (f64, f64, f64)>,
    bounds: [f64; 4],
    c_start: f64,
    accept: f64,
) -> bool {
    let mut run = 0.0;
    let mut prev: Option<(f64, f64)> = None;
    for (x, y, psi) in poses {
        if let Some((px, py)) = prev {
            run += (x - px).hypot(y - py);
        }
        prev = Some((x, y));
        let need = if run <= OFF_MAP_RELAX_M {
            c_start - 0.05
        } else {
            accept
        };
        if fp.box_clearance(x, y, psi, bounds) < need {
            return false;
        }
    }
    true
}

/// A standing truck this close to its goal [m] may approach it along a straight line
/// ([`HighLevelPlanner::straight_approach`]).
pub const STRAIGHT_APPROACH_M: f64 = 5.0;

/// Candidate stretches checked per pose by the shortcut pass (bounds its time).
pub const SHORTCUT_TRIES: usize = 16;

/// Below this speed [m/s] the truck counts as standing: its plan may start in either direction.
pub const STANDING_SPEED_MPS: f64 = 0.3;

/// An optimised path is accepted when its first interval's curvature exceeds the steering-rate
/// envelope of [`scp::start_curvature_excess`] by at most this [1/m] (the envelope row is
/// elastic; the warm start meets it up to its resampling).
pub const START_CURVATURE_TOLERANCE: f64 = 0.01;

/// Where the returned path came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PathSource {
    /// No path.
    #[default]
    None,
    /// The optimal control problem's solution, or its best safe iterate (see
    /// [`PlanReport::best_iteration`]).
    Optimised,
    /// The timed hybrid A* path (optimiser failed or out of time).
    SearchFallback,
}

/// What one plan did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanReport {
    /// Answer status written to the message.
    pub status: PathStatus,
    /// Source of the path.
    pub source: PathSource,
    /// Objective J of 4.2.3 of the returned path.
    pub objective: f64,
    /// Objective of the warm start (timed search path).
    pub warm_objective: f64,
    /// SCP iterations (convex subproblems).
    pub iterations: u32,
    /// SCP iteration whose (re-simulated) iterate was returned; 0: the warm start's inputs
    /// re-simulated (no optimised iterate passed the checks).
    pub best_iteration: u32,
    /// Stationarity residual of the last linearisation (relative to 1 + |J|).
    pub kkt_residual: f64,
    /// Scaled infinity norm of the last SCP step.
    pub step_norm: f64,
    /// ℓ1 constraint violation of the last iterate.
    pub violation: f64,
    /// SCP converged.
    pub converged: bool,
    /// Converged because the checked path's objective settled, not by the step or the
    /// predicted decrease (the step may still be at the trust region's bound).
    pub objective_settled: bool,
    /// The time budget cut the solve short.
    pub out_of_time: bool,
    /// Wall time of the whole plan.
    pub solve_time: Duration,
    /// Wall time of the search and warm start.
    pub search_time: Duration,
    /// The warm start is the direct connection from start to goal
    /// ([`search::direct_connection`]): the hybrid A* search was skipped.
    pub direct: bool,
    /// Wall time in Clarabel (set-up and solve of the QPs).
    pub qp_time: Duration,
    /// Wall time building the QPs (linearisation and assembly).
    pub build_time: Duration,
    /// Clarabel interior-point iterations, summed over the subproblems.
    pub qp_iterations: u32,
    /// Smallest exact footprint clearance along the returned path (dense check) [m].
    pub min_clearance: f64,
    /// Path length (travelled distance) [m].
    pub length: f64,
    /// Path duration [s].
    pub duration: f64,
    /// Intervals N of the discretised problem.
    pub intervals: u32,
    /// Points written.
    pub points: u32,
    /// Steering use ∫δ²dt of the returned path [rad² s].
    pub steering_use: f64,
    /// `Stuck` / `OffPath` requests from the same place before this one, with no motion of the
    /// truck in between ([`HighLevelPlanner::handle_request`]).
    pub repeats: u32,
    /// The first motion was restricted to this direction to break a repeated re-plan (+1
    /// forward, −1 reverse; 0: not restricted).
    pub forced_dir: f64,
}

/// Converts map obstacles to circles.
pub fn circles(obstacles: &[MapObstacle]) -> Vec<Circle> {
    obstacles
        .iter()
        .map(|o| Circle {
            x: o.x,
            y: o.y,
            r: o.radius,
        })
        .collect()
}

/// The QP backend of the SCP subproblems: [`scp::QpBackend::Ipm`] when the environment
/// variable `PLANNER_QP` is `ipm` (read when a planner is built; for experiments), else
/// Clarabel.
pub fn qp_backend_from_env() -> scp::QpBackend {
    match std::env::var("PLANNER_QP").as_deref() {
        Ok("ipm") => scp::QpBackend::Ipm,
        _ => scp::QpBackend::Clarabel,
    }
}

/// The high-level planner.
pub struct HighLevelPlanner {
    fp: Footprint,
    cover: Cover,
    bounds: Bounds,
    search_set: SearchSettings,
    ocp: OcpSettings,
    lim: ProfileLimits,
    p: config::PlannerParams,
    astar: HybridAStar,
    last: Option<Trajectory>,
    last_timed: Vec<TimedSample>,
    repeat: RepeatGuard,
    break_repeats: bool,
    /// The last warm start was the direct connection (no search).
    last_direct: bool,
}

impl HighLevelPlanner {
    /// Builds the planner for `map`.
    ///
    /// # Memory allocation
    /// The search grid: `cells × heading_bins × 8` bytes (about 8 MB for a 140 m × 100 m map at
    /// 1 m and 72 bins). Each plan allocates further (nodes, QP matrices).
    pub fn new(params: &config::Params, map: &config::MapBounds) -> Result<Self, PlannerInitError> {
        let v = &params.vehicle;
        let p = &params.planner;
        let bounds = Bounds {
            x_min: map.x_min,
            x_max: map.x_max,
            y_min: map.y_min,
            y_max: map.y_max,
        };
        if !(bounds.x_min.is_finite()
            && bounds.x_max.is_finite()
            && bounds.y_min.is_finite()
            && bounds.y_max.is_finite())
            || bounds.x_max <= bounds.x_min
            || bounds.y_max <= bounds.y_min
        {
            return Err(PlannerInitError::BadBounds);
        }
        let cells = ((bounds.x_max - bounds.x_min) / p.grid_resolution_m).ceil()
            * ((bounds.y_max - bounds.y_min) / p.grid_resolution_m).ceil()
            * p.heading_bins as f64;
        if cells > MAX_GRID_CELLS as f64 {
            return Err(PlannerInitError::GridTooLarge);
        }
        let fp = v.footprint();
        let cover = Cover::new(&fp, p.covering_circles as usize);
        let delta_max = v
            .max_steer_angle_rad
            .min((v.max_curvature_1pm * v.wheelbase_m).atan());
        let v_max = p.cruise_speed_mps.min(v.max_speed_mps);
        let v_min = if p.reverse_allowed {
            -p.reverse_speed_mps.min(-v.min_speed_mps)
        } else {
            0.0
        };
        let a_max = p.max_accel_mps2.min(v.max_drive_accel_mps2);
        let a_min = -p.max_decel_mps2.min(v.max_brake_demand_mps2);
        if v_max <= 0.0 || delta_max <= 0.0 || a_max <= 0.0 || a_min >= 0.0 {
            return Err(PlannerInitError::BadLimits);
        }
        // The search uses 90 % of the curvature limit, leaving the optimiser room to smooth.
        let search_kappa = 0.9 * delta_max.tan() / v.wheelbase_m;
        let search_set = SearchSettings {
            resolution: p.grid_resolution_m,
            heading_bins: p.heading_bins as usize,
            step: p.primitive_length_m,
            n_curvatures: p.primitive_curvatures as usize,
            max_kappa: search_kappa,
            reverse: p.reverse_allowed,
            reverse_factor: p.reverse_cost_factor,
            switch_cost: p.direction_switch_cost_m,
            max_expansions: p.max_expansions as usize,
            margin: p.margin_m,
            rear_overhang: v.rear_overhang_m,
            bound_margin: p.accept_clearance_m,
            kappa_rate: v.max_curvature_rate_1pms,
            accel: a_max,
            v_forward: v_max,
            v_reverse: -v_min,
        };
        let ocp = OcpSettings {
            wheelbase: v.wheelbase_m,
            v_min,
            v_max,
            a_min,
            a_max,
            delta_max,
            delta_rate_max: v.max_steer_rate_radps,
            kappa_rate: v.max_curvature_rate_1pms,
            start_kappa: None,
            lateral_max: p.max_lateral_accel_mps2,
            w_time: p.weight_time,
            w_distance: p.weight_distance,
            w_steering: p.weight_steering,
            w_accel: p.weight_accel,
            w_steer_rate: p.weight_steer_rate,
            w_jerk: p.weight_jerk,
            margin: p.margin_m,
            cover,
            bounds,
            bound_margin: p.accept_clearance_m,
            max_iterations: p.scp_max_iterations as usize,
            step_tolerance: p.scp_step_tolerance,
            trust_m: p.trust_region_m,
            penalty: p.penalty_weight,
            qp_backend: qp_backend_from_env(),
        };
        let lim = ProfileLimits {
            v_forward: v_max,
            v_reverse: -v_min,
            accel: a_max,
            decel: -a_min,
            lateral: p.max_lateral_accel_mps2,
        };
        Ok(Self {
            fp,
            cover,
            bounds,
            astar: HybridAStar::new(bounds, &search_set),
            search_set,
            ocp,
            lim,
            p: p.clone(),
            last: None,
            last_timed: Vec::new(),
            repeat: RepeatGuard::default(),
            break_repeats: false,
            last_direct: false,
        })
    }

    /// Switches the livelock breaker of [`Self::handle_request`] on or off (default off).
    ///
    /// Off by default because the MPC does not yet drive a path that starts in reverse: over
    /// the nine moving-obstacle scenarios and two_obstacles at seeds 1–5 under methods 1–4 and
    /// auto (250 in-process runs), the breaker on gave 245 goal_reached, 3 timeouts (oncoming,
    /// seed 5: a Method 2 yield's repeated `Stuck` requests were answered with reverse starts)
    /// and 2 collisions (busy_road seed 3 Method 4, seed 4 Method 1), against 250 goal_reached
    /// and 0 collisions with it off. Pure pursuit drives reverse starts.
    pub fn set_break_repeats(&mut self, on: bool) {
        self.break_repeats = on;
    }

    /// Selects the QP solver of the SCP subproblems (default: Clarabel, or `PLANNER_QP`).
    pub fn set_qp_backend(&mut self, backend: scp::QpBackend) {
        self.ocp.qp_backend = backend;
    }

    /// The optimal control problem's settings (weights, limits).
    pub fn ocp_settings(&self) -> &OcpSettings {
        &self.ocp
    }

    /// The trajectory (nodes and inputs) behind the last returned path, if it was optimised.
    pub fn last_trajectory(&self) -> Option<&Trajectory> {
        self.last.as_ref()
    }

    /// The footprint used for the dense checks.
    pub fn footprint(&self) -> Footprint {
        self.fp
    }

    /// The map bounds.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    fn intervals_for(&self, length: f64) -> usize {
        ((length / self.p.interval_length_m).ceil() as usize)
            .clamp(self.p.min_intervals as usize, self.p.max_intervals as usize)
    }

    /// Warm start: hybrid A* path from `start` (the truck driving the curvature
    /// `start_curvature`) to `goal`, timed with the speed profile scaled by `speed_scale` (1 =
    /// the configured limits), sampled at `intervals` (default: from the path length) intervals.
    /// Also returns the timed path.
    #[allow(clippy::too_many_arguments)]
    pub fn warm_start(
        &mut self,
        start: &Pose,
        start_curvature: f64,
        goal: &Pose,
        obstacles: &[Circle],
        speed_scale: f64,
        intervals: Option<usize>,
        deadline: Instant,
    ) -> Result<(Trajectory, Vec<TimedSample>), SearchError> {
        self.warm_start_dir(
            start,
            start_curvature,
            0.0,
            goal,
            obstacles,
            speed_scale,
            intervals,
            deadline,
        )
    }

    /// [`Self::warm_start`], the first motion restricted to `first_dir` (+1 forward, −1 reverse,
    /// 0 either) when the truck stands (a moving truck continues in its direction of travel).
    #[allow(clippy::too_many_arguments)]
    fn warm_start_dir(
        &mut self,
        start: &Pose,
        start_curvature: f64,
        first_dir: f64,
        goal: &Pose,
        obstacles: &[Circle],
        speed_scale: f64,
        intervals: Option<usize>,
        deadline: Instant,
    ) -> Result<(Trajectory, Vec<TimedSample>), SearchError> {
        let start_dir = if start.speed > STANDING_SPEED_MPS {
            1.0
        } else if start.speed < -STANDING_SPEED_MPS {
            -1.0
        } else {
            first_dir
        };
        // A truck that is already closer to an obstacle (or the map edge) than the margin — an
        // obstacle found late — must still be able to drive away: the search then runs with the
        // largest margin its start pose allows (the optimiser restores the full margin where it
        // can; the dense check accepts the start's own clearance near the start). Likewise a goal
        // that a mapped obstacle comes closer to than the margin (its estimated radius and
        // centre are off by tenths of a metre): before, the search answered `GoalBlocked` at
        // once and the run ended `no_path` (tuning field gen_9001_0403); the dense check still
        // keeps the acceptance clearance at the goal.
        let mut set = self.search_set;
        let p0 = (start.x, start.y, start.heading);
        let factors = [1.0, 0.5, 0.25, 0.0];
        let mut fi = 0;
        for (i, &f) in factors.iter().enumerate() {
            fi = i;
            set.margin = self.search_set.margin * f;
            set.bound_margin = self.search_set.bound_margin * f;
            let free = |x: f64, y: f64, psi: f64| {
                self.cover.pose_free(
                    x,
                    y,
                    psi,
                    obstacles,
                    &self.bounds,
                    set.margin,
                    set.bound_margin,
                )
            };
            if free(p0.0, p0.1, p0.2) && free(goal.x, goal.y, goal.heading) {
                break;
            }
        }
        // A truck whose footprint is inside the map but whose covering circles reach past its
        // edge (after an evasion, say) searches with the bound margin its start allows, below
        // zero; the dense check still keeps the footprint itself inside.
        let slack = self.cover.bound_slack(p0.0, p0.1, p0.2, &self.bounds);
        if slack < set.bound_margin {
            set.bound_margin = slack - 0.01;
        }
        let mut lim = self.lim;
        lim.v_forward *= speed_scale;
        lim.v_reverse *= speed_scale;
        set.v_forward = lim.v_forward;
        set.v_reverse = lim.v_reverse;
        // The optimiser's first interval (h = T / N) keeps the truck's curvature
        // (scp::START_REACTION_S), so the search holds it for h. h is known only once the path
        // is timed: the first search holds it for a guess from the distance to the goal, and a
        // second one for the timed path's h when the guess was short (or much too long).
        let dist = (goal.x - start.x).hypot(goal.y - start.y);
        if let Some(seg) = self.straight_approach(start, start_dir, goal, obstacles, &set) {
            let dense = warm::densify((start.x, start.y, start.heading), &[seg], 0.25);
            let timed = warm::speed_profile(&dense, start.speed, goal.speed, &lim);
            let n = intervals.unwrap_or_else(|| self.intervals_for(seg.length));
            let traj = warm::to_trajectory(&timed, n, self.ocp.wheelbase, self.ocp.delta_max);
            return Ok((traj, timed));
        }
        let mut hold = dist / (0.6 * lim.v_forward.max(0.1)) / self.intervals_for(dist) as f64;
        let mut best: Option<(Trajectory, Vec<TimedSample>)> = None;
        self.last_direct = false;
        for _pass in 0..2 {
            let steer = search::StartSteer {
                kappa: start_curvature,
                speed: start.speed,
                hold,
            };
            // Shortcuts (Dubins arcs of curvature at most 1 / radius) may start once the
            // steering can reach any of their curvatures from the truck's.
            let radius = SHORTCUT_RADIUS_FACTOR / set.max_kappa;
            let reach_t = hold + (start_curvature.abs() + 1.0 / radius) / set.kappa_rate.max(1e-6);
            // A collision-free direct connection makes the search unnecessary (issue 21). Its
            // arcs may start once the steering can reach their curvature from the truck's. Not
            // with margins relaxed for the start or the goal: the relaxed margins hold along the
            // whole connection (a truck partly off the map would turn round off it), while the
            // search's heuristic keeps its paths on the map's cells.
            let direct_radius = DIRECT_RADIUS_FACTOR / set.max_kappa;
            let relaxed = set.margin < self.search_set.margin
                || set.bound_margin < self.search_set.bound_margin;
            let direct = (!relaxed)
                .then(|| {
                    search::direct_connection(
                        p0,
                        start_dir,
                        steer,
                        hold + (start_curvature.abs() + 1.0 / direct_radius)
                            / set.kappa_rate.max(1e-6),
                        (goal.x, goal.y, goal.heading),
                        obstacles,
                        &self.cover,
                        &self.bounds,
                        &set,
                        direct_radius,
                    )
                })
                .flatten();
            let is_direct = direct.is_some();
            let segs = match direct {
                Some(d) => d.segments,
                None => {
                    // A start free by the margin from which no primitive is (the truck stands
                    // wedged between obstacles, each a little under the margin from the way it
                    // would move: report field gen_21001_0343, session 14) searches again with
                    // the next smaller margin, as a start inside the margin does above.
                    let found = loop {
                        match self.astar.search(
                            p0,
                            start_dir,
                            Some(steer),
                            (goal.x, goal.y, goal.heading),
                            obstacles,
                            &self.cover,
                            &set,
                            deadline,
                        ) {
                            Ok(f) => break f,
                            Err(SearchError::StartWedged) if fi + 1 < factors.len() => {
                                fi += 1;
                                set.margin = self.search_set.margin * factors[fi];
                                set.bound_margin = set
                                    .bound_margin
                                    .min(self.search_set.bound_margin * factors[fi]);
                            }
                            Err(e) => return best.ok_or(e),
                        }
                    };
                    let keep = search::ramp_prefix(&found.segments, start.speed, reach_t, &set)
                        .min(found.ramp_segments);
                    let segs = self.astar.shortcut(
                        p0,
                        &found.segments,
                        keep,
                        obstacles,
                        &self.cover,
                        &set,
                        radius,
                        SHORTCUT_TRIES,
                    );
                    // A second pass: with the ramp kept, the first pass's candidate ends fall
                    // elsewhere and can leave a stretch that a second look shortens
                    // (two_obstacles: warm J 66.9 after one pass, 63.0 without the ramp).
                    self.astar.shortcut(
                        p0,
                        &segs,
                        keep,
                        obstacles,
                        &self.cover,
                        &set,
                        radius,
                        SHORTCUT_TRIES,
                    )
                }
            };
            let dense = warm::densify((start.x, start.y, start.heading), &segs, 0.25);
            let timed = warm::speed_profile(&dense, start.speed, goal.speed, &lim);
            let length: f64 = segs.iter().map(|s| s.length).sum();
            let n = intervals.unwrap_or_else(|| self.intervals_for(length));
            let traj = warm::to_trajectory(&timed, n, self.ocp.wheelbase, self.ocp.delta_max);
            let h = traj.h;
            best = Some((traj, timed));
            self.last_direct = is_direct;
            if h <= hold + 1e-6 && hold <= 1.5 * h {
                break;
            }
            hold = 1.05 * h;
        }
        best.ok_or(SearchError::NotFound)
    }

    /// The last metres of an approach: a standing truck that stopped short of its goal or past
    /// it, within [`STRAIGHT_APPROACH_M`], in line with it (the goal's heading and its offset
    /// across the truck's heading within the planner's goal tolerances), drives straight
    /// forward or back onto it, when that stretch is free on the search's inflated map. The
    /// search cannot find such a path: its analytic expansion must hit the goal pose exactly,
    /// and a sideways offset of a few decimetres over a metre or two needs a loop; a truck that
    /// had stopped 1.2 m past a goal 7 m from the map's edge got `no_path` on every Stuck
    /// re-plan (report field gen_19501_0136, session 12).
    fn straight_approach(
        &self,
        start: &Pose,
        start_dir: f64,
        goal: &Pose,
        obstacles: &[Circle],
        set: &SearchSettings,
    ) -> Option<search::Segment> {
        let (dx, dy) = (goal.x - start.x, goal.y - start.y);
        if start.speed.abs() > STANDING_SPEED_MPS || dx.hypot(dy) > STRAIGHT_APPROACH_M {
            return None;
        }
        let (sn, cs) = start.heading.sin_cos();
        let along = dx * cs + dy * sn;
        let across = -dx * sn + dy * cs;
        let dir = if along >= 0.0 { 1.0 } else { -1.0 };
        if across.abs() > 0.95 * self.p.goal_tolerance_m
            || wrap_angle(goal.heading - start.heading).abs()
                > 0.8 * self.p.goal_heading_tolerance_rad
            || along.abs() < 0.1
            || start_dir * dir < 0.0
        {
            return None;
        }
        let steps = (along.abs() / 0.25).ceil() as usize;
        let free = (0..=steps).all(|k| {
            let t = along * k as f64 / steps as f64;
            self.cover.pose_free(
                start.x + t * cs,
                start.y + t * sn,
                start.heading,
                obstacles,
                &self.bounds,
                set.margin,
                set.bound_margin,
            )
        });
        free.then_some(search::Segment {
            dir,
            kappa: 0.0,
            length: along.abs(),
        })
    }

    /// Plans from `start` to `goal` over `obstacles`, the truck's steering straight (curvature
    /// 0, as a scenario starts), and writes the answer into `out` (`points`, `count`, `status`,
    /// `objective`, `min_clearance_m`; the header fields are the caller's).
    pub fn plan(
        &mut self,
        start: &Pose,
        goal: &Pose,
        obstacles: &[MapObstacle],
        out: &mut PathMsg,
    ) -> PlanReport {
        self.plan_from(start, 0.0, goal, obstacles, out)
    }

    /// [`Self::plan`] for a truck driving the curvature `start_curvature` [1/m]: the path's
    /// first metres are reachable from it under the steering-rate limit
    /// (`vehicle.max_curvature_rate_1pms`; see [`search`] and [`scp`]).
    pub fn plan_from(
        &mut self,
        start: &Pose,
        start_curvature: f64,
        goal: &Pose,
        obstacles: &[MapObstacle],
        out: &mut PathMsg,
    ) -> PlanReport {
        let circ = circles(obstacles);
        self.plan_inner(start, start_curvature, 0.0, goal, &circ, None, out)
    }

    /// [`Self::plan_from`] over circles, optionally from a given warm start (same start state).
    pub fn plan_circles(
        &mut self,
        start: &Pose,
        start_curvature: f64,
        goal: &Pose,
        obstacles: &[Circle],
        warm_start: Option<&Trajectory>,
        out: &mut PathMsg,
    ) -> PlanReport {
        self.plan_inner(
            start,
            start_curvature,
            0.0,
            goal,
            obstacles,
            warm_start,
            out,
        )
    }

    /// The plan proper; `first_dir` restricts a standing truck's first motion (0: either).
    #[allow(clippy::too_many_arguments)]
    fn plan_inner(
        &mut self,
        start: &Pose,
        start_curvature: f64,
        first_dir: f64,
        goal: &Pose,
        obstacles: &[Circle],
        warm_start: Option<&Trajectory>,
        out: &mut PathMsg,
    ) -> PlanReport {
        let t0 = Instant::now();
        let budget = Duration::from_secs_f64(self.p.time_budget_ms * 1e-3);
        let deadline = t0 + budget;
        let mut rep = PlanReport::default();
        out.count = 0;
        self.last = None;
        let x0: State = [start.x, start.y, start.heading, start.speed];
        let finite = |p: &Pose| {
            p.x.is_finite() && p.y.is_finite() && p.heading.is_finite() && p.speed.is_finite()
        };
        if !finite(start)
            || !finite(goal)
            || !obstacles
                .iter()
                .all(|o| o.x.is_finite() && o.y.is_finite() && o.r.is_finite())
            || !start_curvature.is_finite()
        {
            rep.status = PathStatus::NoPath;
            out.status = PathStatus::NoPath;
            rep.solve_time = t0.elapsed();
            return rep;
        }
        // Already at the goal (within the tolerances, nearly stopped): a one-point path.
        if (start.x - goal.x).hypot(start.y - goal.y) <= self.p.goal_tolerance_m
            && wrap_angle(start.heading - goal.heading).abs() <= self.p.goal_heading_tolerance_rad
            && (start.speed - goal.speed).abs() <= 0.3
        {
            out.points[0] = PathPoint {
                t: 0.0,
                x: goal.x,
                y: goal.y,
                heading: wrap_angle(goal.heading),
                speed: goal.speed,
                curvature: 0.0,
            };
            out.count = 1;
            out.status = PathStatus::NewPath;
            rep.status = PathStatus::NewPath;
            rep.source = PathSource::Optimised;
            rep.points = 1;
            rep.min_clearance = collision::exact_clearance(
                &self.fp,
                goal.x,
                goal.y,
                goal.heading,
                obstacles,
                &self.bounds,
            );
            out.min_clearance_m = rep.min_clearance;
            rep.converged = true;
            rep.solve_time = t0.elapsed();
            return rep;
        }
        self.last_direct = false;
        let (warm, timed) = match warm_start {
            Some(w) => (w.clone(), Vec::new()),
            None => {
                match self.warm_start_dir(
                    start,
                    start_curvature,
                    first_dir,
                    goal,
                    obstacles,
                    1.0,
                    None,
                    t0 + budget.mul_f64(0.6),
                ) {
                    Ok(w) => w,
                    Err(_) => {
                        rep.status = PathStatus::NoPath;
                        out.status = PathStatus::NoPath;
                        rep.solve_time = t0.elapsed();
                        rep.search_time = rep.solve_time;
                        return rep;
                    }
                }
            }
        };
        self.last_timed = timed;
        rep.search_time = t0.elapsed();
        rep.direct = self.last_direct;
        rep.intervals = warm.intervals() as u32;
        rep.warm_objective = scp::objective(&warm, &self.ocp);
        let wend = warm.nodes.last().map_or(goal.heading, |x| x[2]);
        let xg: State = [
            goal.x,
            goal.y,
            wend + wrap_angle(goal.heading - wend),
            goal.speed,
        ];
        let fp = self.fp;
        let b = self.bounds;
        let mut ocp = self.ocp;
        ocp.start_kappa = Some(start_curvature);
        // Near an obstacle found late the start itself may be closer than the acceptance
        // clearance: accept down to 80 % of the start's own clearance then (never below 0).
        let c_start = collision::exact_clearance(
            &self.fp,
            start.x,
            start.y,
            start.heading,
            obstacles,
            &self.bounds,
        );
        // A footprint partly off the map (an evasion may leave it there) is judged against the
        // obstacles alone, and the path may stay as far off the map as the start is for its
        // first `OFF_MAP_RELAX_M`; after that it keeps the acceptance clearance inside.
        let bb = b.to_array();
        let c_bnd_start = fp.box_clearance(start.x, start.y, start.heading, bb);
        let off_map = c_bnd_start <= 0.0;
        let far = Bounds {
            x_min: -1e9,
            x_max: 1e9,
            y_min: -1e9,
            y_max: 1e9,
        };
        let c_start = if off_map {
            collision::exact_clearance(&self.fp, start.x, start.y, start.heading, obstacles, &far)
        } else {
            c_start
        };
        let accept = self.p.accept_clearance_m.min(0.8 * c_start);
        if c_start <= 0.0 {
            rep.status = PathStatus::NoPath;
            out.status = PathStatus::NoPath;
            rep.solve_time = t0.elapsed();
            return rep;
        }
        let step = self.p.dense_check_step_m;
        let (gt, ght) = (self.p.goal_tolerance_m, self.p.goal_heading_tolerance_rad);
        let mut feasible = |t: &Trajectory| -> Option<f64> {
            let e = t.nodes.last()?;
            if (e[0] - xg[0]).hypot(e[1] - xg[1]) > gt
                || (e[2] - xg[2]).abs() > ght
                || (e[3] - xg[3]).abs() > 0.3
            {
                return None;
            }
            if !t.inputs.iter().all(|u| u[1].abs() <= ocp.delta_max + 1e-3) {
                return None;
            }
            // The first interval's curvature is reachable from the truck's (scp::solve).
            if scp::start_curvature_excess(t, &ocp) > START_CURVATURE_TOLERANCE {
                return None;
            }
            let d = scp::dense(t, ocp.wheelbase, 8);
            if off_map {
                let c = collision::dense_clearance(
                    &fp,
                    d.iter().map(|s| (s.1[0], s.1[1], s.1[2])),
                    obstacles,
                    &far,
                    step,
                );
                let back = back_onto_map(
                    &fp,
                    d.iter().map(|s| (s.1[0], s.1[1], s.1[2])),
                    bb,
                    c_bnd_start,
                    accept,
                );
                return (back && c >= accept).then(|| scp::objective(t, &ocp));
            }
            let c = collision::dense_clearance(
                &fp,
                d.iter().map(|s| (s.1[0], s.1[1], s.1[2])),
                obstacles,
                &b,
                step,
            );
            (c >= accept).then(|| scp::objective(t, &ocp))
        };
        let res = scp::solve(&x0, &xg, obstacles, &warm, &ocp, deadline, &mut feasible);
        rep.iterations = res.iterations as u32;
        rep.best_iteration = res.best_iteration as u32;
        rep.kkt_residual = res.kkt_residual;
        rep.step_norm = res.step_norm;
        rep.violation = res.violation;
        rep.converged = res.converged;
        rep.objective_settled = res.objective_settled;
        rep.out_of_time = res.out_of_time;
        rep.qp_time = res.qp_time;
        rep.build_time = res.build_time;
        rep.qp_iterations = res.qp_iterations as u32;
        if let Some((traj, j)) = res.best {
            rep.source = PathSource::Optimised;
            rep.objective = j;
            self.write_trajectory(&traj, obstacles, out, &mut rep);
            self.last = Some(traj);
        } else if !self.last_timed.is_empty() {
            // Fallback: the timed search path (checked on the inflated map; check it exactly too).
            // From a start off the map, by the same rule as the optimised path's: as far off
            // it as the start for the first OFF_MAP_RELAX_M, inside after that.
            let timed = std::mem::take(&mut self.last_timed);
            let poses = || timed.iter().map(|s| (s.x, s.y, s.psi));
            let c = collision::dense_clearance(
                &fp,
                poses(),
                obstacles,
                if off_map { &far } else { &b },
                step,
            );
            let back = !off_map || back_onto_map(&fp, poses(), bb, c_bnd_start, accept);
            if back && c >= accept {
                rep.source = PathSource::SearchFallback;
                rep.objective = rep.warm_objective;
                write_timed(&timed, self.p.path_spacing_m, out);
                rep.min_clearance = c;
                rep.length = path_length(&timed);
                rep.duration = timed.last().map_or(0.0, |s| s.t);
                rep.steering_use = {
                    let mut u = 0.0;
                    for w in timed.windows(2) {
                        u += (w[0].kappa * ocp.wheelbase).atan().powi(2) * (w[1].t - w[0].t);
                    }
                    u
                };
            }
            self.last_timed = timed;
        }
        rep.status = if rep.source == PathSource::None {
            PathStatus::NoPath
        } else {
            PathStatus::NewPath
        };
        out.status = rep.status;
        out.objective = rep.objective;
        out.min_clearance_m = rep.min_clearance;
        rep.points = out.count;
        rep.solve_time = t0.elapsed();
        rep
    }

    fn write_trajectory(
        &self,
        t: &Trajectory,
        obstacles: &[Circle],
        out: &mut PathMsg,
        rep: &mut PlanReport,
    ) {
        let l = self.ocp.wheelbase;
        let d = scp::dense(t, l, 16);
        rep.min_clearance = collision::dense_clearance(
            &self.fp,
            d.iter().map(|s| (s.1[0], s.1[1], s.1[2])),
            obstacles,
            &self.bounds,
            self.p.dense_check_step_m,
        );
        let timed: Vec<TimedSample> = d
            .iter()
            .map(|(tt, x, u)| TimedSample {
                t: *tt,
                x: x[0],
                y: x[1],
                psi: x[2],
                v: x[3],
                kappa: u[1].tan() / l,
            })
            .collect();
        rep.length = path_length(&timed);
        rep.duration = t.duration();
        rep.steering_use = t.inputs.iter().map(|u| u[1] * u[1] * t.h).sum();
        write_timed(&timed, self.p.path_spacing_m, out);
    }
}

/// The result of [`plan_offline`].
pub struct OfflinePlan {
    /// What the planner did.
    pub report: PlanReport,
    /// The path (boxed: about 25 kB).
    pub path: Box<PathMsg>,
    /// Nodes and inputs of the optimised trajectory (None for the search fallback).
    pub trajectory: Option<Trajectory>,
}

/// The request of [`plan_offline`]: the scenario's start and goal as poses, and its static
/// obstacles as a known map (each detected once, ids in file order).
pub fn offline_request(scenario: &config::Scenario) -> (Pose, Pose, Vec<MapObstacle>) {
    let start = Pose {
        x: scenario.start.x,
        y: scenario.start.y,
        heading: scenario.start.heading,
        speed: scenario.start.speed,
    };
    let goal = Pose {
        x: scenario.goal.x,
        y: scenario.goal.y,
        heading: scenario.goal.heading,
        speed: scenario.goal.speed,
    };
    let obs = scenario
        .static_obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| MapObstacle {
            x: o.x,
            y: o.y,
            radius: o.radius,
            id: i as u32,
            hits: 1,
        })
        .collect();
    (start, goal, obs)
}

/// `truck-sim plan`: plans once from the scenario's start to its goal with every static obstacle
/// known (the moving obstacles are the low-level planner's business).
pub fn plan_offline(
    scenario: &config::Scenario,
    params: &config::Params,
) -> Result<OfflinePlan, PlannerInitError> {
    let mut planner = HighLevelPlanner::new(params, &scenario.map)?;
    let (start, goal, obs) = offline_request(scenario);
    let mut path = Box::<PathMsg>::default();
    let report = planner.plan(&start, &goal, &obs, &mut path);
    Ok(OfflinePlan {
        report,
        path,
        trajectory: planner.last.take(),
    })
}
