//! High-level planner set-up (defaults in `config/defaults/planner.toml`, section 4.2 of the reference).

use crate::validate::Issues;
use serde::Deserialize;

/// The planner process: the optimal control problem of 4.2, its warm-starting search, the
/// sequential convex programming solver and the re-planning rule of Algorithm 3.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerParams {
    /// Safety margin added to every obstacle on top of the truck's size [m].
    pub margin_m: f64,
    /// Cruise speed of planned paths: the planner's forward speed limit [m/s].
    pub cruise_speed_mps: f64,
    /// Modelled planning latency in lockstep runs: a path answers the request's tick plus this [s].
    pub planning_latency_s: f64,
    /// Spacing of the points of the published path [m].
    pub path_spacing_m: f64,

    /// Weight of the final time T in the objective, `∫ 1 dt` of 4.2.3 [1/s].
    pub weight_time: f64,
    /// Weight of the travelled distance `∫ |v| dt` of 4.2.3 [1/m].
    pub weight_distance: f64,
    /// Weight of the steering use `∫ δ² dt` of 4.2.3 [1/(rad² s)].
    pub weight_steering: f64,
    /// Weight of the acceleration use `∫ a² dt` of 4.2.3 [s³/m²].
    pub weight_accel: f64,
    /// Weight of the wheel-angle rate `∫ δ̇² dt` (smoothness regulariser, not in 4.2.3).
    pub weight_steer_rate: f64,
    /// Weight of the jerk `∫ ȧ² dt` (smoothness regulariser, not in 4.2.3).
    pub weight_jerk: f64,

    /// Whether planned paths may reverse.
    pub reverse_allowed: bool,
    /// Largest reversing speed magnitude (also limited by the vehicle's `min_speed_mps`) [m/s].
    pub reverse_speed_mps: f64,
    /// Largest planned acceleration (also limited by the vehicle's drive limit) [m/s²].
    pub max_accel_mps2: f64,
    /// Largest planned deceleration magnitude [m/s²].
    pub max_decel_mps2: f64,
    /// Largest planned lateral acceleration `v² |κ|` [m/s²].
    pub max_lateral_accel_mps2: f64,

    /// Wall-clock budget of one plan; the best safe path so far is returned when it runs out [ms].
    pub time_budget_ms: f64,

    /// Covering circles of the footprint rectangle along its axis (obstacle inflation).
    pub covering_circles: u32,
    /// Hybrid A*: cell size of the position grid [m].
    pub grid_resolution_m: f64,
    /// Hybrid A*: heading bins over a full turn.
    pub heading_bins: u32,
    /// Hybrid A*: arc length of one motion primitive [m].
    pub primitive_length_m: f64,
    /// Hybrid A*: curvatures per direction (odd, spread evenly over ±max curvature).
    pub primitive_curvatures: u32,
    /// Hybrid A*: cost factor of reversing against driving forward.
    pub reverse_cost_factor: f64,
    /// Hybrid A*: cost of one change of direction [m].
    pub direction_switch_cost_m: f64,
    /// Hybrid A*: largest number of node expansions.
    pub max_expansions: u32,

    /// SCP: target arc length of one interval of the discretised problem [m].
    pub interval_length_m: f64,
    /// SCP: fewest intervals N.
    pub min_intervals: u32,
    /// SCP: most intervals N.
    pub max_intervals: u32,
    /// SCP: most convex subproblems per plan.
    pub scp_max_iterations: u32,
    /// SCP: convergence when the step's infinity norm falls below this (scaled units).
    pub scp_step_tolerance: f64,
    /// SCP: initial trust-region half-width on positions [m].
    pub trust_region_m: f64,
    /// SCP: exact-penalty weight of constraint violations in the merit function.
    pub penalty_weight: f64,

    /// Smallest exact footprint clearance a returned path must keep (dense check) [m].
    pub accept_clearance_m: f64,
    /// Largest distance between goal and the end of a returned path [m].
    pub goal_tolerance_m: f64,
    /// Largest heading error at the end of a returned path [rad].
    pub goal_heading_tolerance_rad: f64,
    /// Sampling step of the dense footprint check along a path [m].
    pub dense_check_step_m: f64,

    /// Algorithm 3: re-plan when the truck is farther than this from the current path [m].
    pub replan_off_path_m: f64,
    /// Algorithm 3: re-plan when the heading differs from the path's by more than this [rad].
    pub replan_heading_rad: f64,
    /// Algorithm 3: re-plan when the remaining path comes closer than this to an obstacle [m].
    pub replan_clearance_m: f64,
}

impl PlannerParams {
    pub(crate) fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        iss.non_negative(&f("margin_m"), self.margin_m);
        iss.range(&f("cruise_speed_mps"), self.cruise_speed_mps, 0.1, 30.0);
        iss.range(&f("planning_latency_s"), self.planning_latency_s, 0.0, 10.0);
        iss.range(&f("path_spacing_m"), self.path_spacing_m, 0.05, 10.0);
        iss.non_negative(&f("weight_time"), self.weight_time);
        iss.non_negative(&f("weight_distance"), self.weight_distance);
        iss.non_negative(&f("weight_steering"), self.weight_steering);
        iss.non_negative(&f("weight_accel"), self.weight_accel);
        iss.non_negative(&f("weight_steer_rate"), self.weight_steer_rate);
        iss.non_negative(&f("weight_jerk"), self.weight_jerk);
        if self.weight_time + self.weight_distance <= 0.0 {
            iss.push(
                f("weight_time"),
                self.weight_time.to_string(),
                "weight_time + weight_distance > 0 (otherwise the final time is unbounded)",
            );
        }
        iss.range(&f("reverse_speed_mps"), self.reverse_speed_mps, 0.1, 20.0);
        iss.range(&f("max_accel_mps2"), self.max_accel_mps2, 0.05, 10.0);
        iss.range(&f("max_decel_mps2"), self.max_decel_mps2, 0.05, 10.0);
        iss.range(
            &f("max_lateral_accel_mps2"),
            self.max_lateral_accel_mps2,
            0.1,
            10.0,
        );
        iss.range(&f("time_budget_ms"), self.time_budget_ms, 1.0, 60_000.0);
        iss.int_range(&f("covering_circles"), self.covering_circles as u64, 1, 8);
        iss.range(&f("grid_resolution_m"), self.grid_resolution_m, 0.1, 5.0);
        iss.int_range(&f("heading_bins"), self.heading_bins as u64, 8, 360);
        iss.range(&f("primitive_length_m"), self.primitive_length_m, 0.2, 20.0);
        iss.int_range(
            &f("primitive_curvatures"),
            self.primitive_curvatures as u64,
            1,
            15,
        );
        if self.primitive_curvatures.is_multiple_of(2) {
            iss.push(
                f("primitive_curvatures"),
                self.primitive_curvatures.to_string(),
                "an odd number (so that straight driving is a primitive)",
            );
        }
        iss.range(
            &f("reverse_cost_factor"),
            self.reverse_cost_factor,
            1.0,
            100.0,
        );
        iss.non_negative(&f("direction_switch_cost_m"), self.direction_switch_cost_m);
        iss.int_range(
            &f("max_expansions"),
            self.max_expansions as u64,
            10,
            10_000_000,
        );
        iss.range(&f("interval_length_m"), self.interval_length_m, 0.2, 20.0);
        iss.int_range(&f("min_intervals"), self.min_intervals as u64, 4, 1000);
        iss.int_range(
            &f("max_intervals"),
            self.max_intervals as u64,
            self.min_intervals.max(4) as u64,
            1000,
        );
        iss.int_range(
            &f("scp_max_iterations"),
            self.scp_max_iterations as u64,
            0,
            1000,
        );
        iss.range(&f("scp_step_tolerance"), self.scp_step_tolerance, 1e-9, 1.0);
        iss.range(&f("trust_region_m"), self.trust_region_m, 0.01, 100.0);
        iss.range(&f("penalty_weight"), self.penalty_weight, 1.0, 1e9);
        iss.range(
            &f("accept_clearance_m"),
            self.accept_clearance_m,
            0.0,
            self.margin_m.max(0.0),
        );
        iss.range(&f("goal_tolerance_m"), self.goal_tolerance_m, 0.001, 10.0);
        iss.range(
            &f("goal_heading_tolerance_rad"),
            self.goal_heading_tolerance_rad,
            0.001,
            1.0,
        );
        iss.range(&f("dense_check_step_m"), self.dense_check_step_m, 0.01, 1.0);
        iss.range(&f("replan_off_path_m"), self.replan_off_path_m, 0.1, 50.0);
        iss.range(&f("replan_heading_rad"), self.replan_heading_rad, 0.05, 3.2);
        iss.range(&f("replan_clearance_m"), self.replan_clearance_m, 0.0, 10.0);
    }
}
