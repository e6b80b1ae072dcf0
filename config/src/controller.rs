//! Controller set-up (defaults in `config/defaults/controller.toml`).

use crate::validate::Issues;
use serde::Deserialize;

/// Which low-level controller drives the truck.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Pure-pursuit steering and a PI speed profile (the baseline).
    PurePursuit,
    /// The low-level MPC of 4.3.
    Mpc,
}

impl ControllerKind {
    /// The setting as written in a scenario or on a command line: `"pure_pursuit"` or `"mpc"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::PurePursuit => "pure_pursuit",
            Self::Mpc => "mpc",
        }
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    /// `pure_pursuit` or `mpc`, as on a command line (`--controller`).
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pure_pursuit" => Ok(Self::PurePursuit),
            "mpc" => Ok(Self::Mpc),
            other => Err(format!(
                "controller kind {other:?}: allowed \"mpc\" or \"pure_pursuit\""
            )),
        }
    }
}

/// Moving-obstacle method of 4.3.3 (`1 | 2 | 3 | 4 | "auto"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "MethodRepr")]
pub enum MovingObstacleMethod {
    /// Method 1: pass behind.
    PassBehind,
    /// Method 2: yield / stop.
    Yield,
    /// Method 3: pass ahead.
    PassAhead,
    /// Method 4: time-varying planes.
    TimeVarying,
    /// Choose by feasibility and cost.
    Auto,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum MethodRepr {
    Number(i64),
    Name(String),
}

impl TryFrom<MethodRepr> for MovingObstacleMethod {
    type Error = String;
    fn try_from(r: MethodRepr) -> Result<Self, String> {
        match r {
            MethodRepr::Number(1) => Ok(Self::PassBehind),
            MethodRepr::Number(2) => Ok(Self::Yield),
            MethodRepr::Number(3) => Ok(Self::PassAhead),
            MethodRepr::Number(4) => Ok(Self::TimeVarying),
            MethodRepr::Name(s) if s == "auto" => Ok(Self::Auto),
            MethodRepr::Number(n) => Err(format!(
                "moving_obstacle_method {n}: allowed 1, 2, 3, 4 or \"auto\""
            )),
            MethodRepr::Name(s) => Err(format!(
                "moving_obstacle_method \"{s}\": allowed 1, 2, 3, 4 or \"auto\""
            )),
        }
    }
}

impl MovingObstacleMethod {
    /// The setting as written in a scenario or on a command line: `"1"` … `"4"` or `"auto"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::PassBehind => "1",
            Self::Yield => "2",
            Self::PassAhead => "3",
            Self::TimeVarying => "4",
            Self::Auto => "auto",
        }
    }
}

impl std::str::FromStr for MovingObstacleMethod {
    type Err = String;
    /// `1`, `2`, `3`, `4` or `auto`, as on a command line (`--method`).
    fn from_str(s: &str) -> Result<Self, String> {
        match s.parse::<i64>() {
            Ok(n) => Self::try_from(MethodRepr::Number(n)),
            Err(_) => Self::try_from(MethodRepr::Name(s.to_string())),
        }
    }
}

/// When the truck counts as arrived.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalTolerance {
    /// Position error [m].
    pub position_m: f64,
    /// Heading error [rad].
    pub heading_rad: f64,
    /// Speed magnitude [m/s].
    pub speed_mps: f64,
}

/// Pure-pursuit baseline.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PurePursuitParams {
    /// Smallest look-ahead distance [m].
    pub lookahead_min_m: f64,
    /// Look-ahead growth with speed [s].
    pub lookahead_gain_s: f64,
    /// Cruise speed when the path gives none [m/s].
    pub cruise_speed_mps: f64,
    /// Planned deceleration towards the goal [m/s²].
    pub stop_decel_mps2: f64,
    /// Proportional gain on the speed error added to vRef [-].
    pub speed_kp: f64,
    /// Integral gain on the speed error added to vRef [1/s].
    pub speed_ki: f64,
}

/// Realtime-mode set-up.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeParams {
    /// SCHED_FIFO priority of the controller (1..99); 0 disables.
    pub fifo_priority: u32,
    /// CPU to pin the controller to; negative: no pinning.
    pub cpu: i32,
    /// Lock all memory (mlockall).
    pub mlockall: bool,
}

/// Re-planning triggers of Algorithm 3 on the controller side.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplanParams {
    /// Distance from the path above which a new plan is requested [m].
    pub off_path_m: f64,
    /// Shortest sim time between two requests [s].
    pub min_interval_s: f64,
    /// The first plan is requested once the position estimate's standard deviation is at most
    /// this [m]: a plan that starts where the truck is not is a lateral error from the start.
    pub initial_position_std_m: f64,
    /// ...or at the latest this long after the first tick [s], whatever the estimate.
    pub initial_max_wait_s: f64,
    /// A truck that has stood still this long, away from the goal, asks for a new plan from
    /// where it stands (`ReplanReason::Stuck`) [s].
    pub stuck_s: f64,
    /// After a `no_path` answer the controller asks again this many times, `min_interval_s`
    /// apart at the earliest and `no_path_retry_s` apart at the latest; when every answer was
    /// `no_path` the run ends with outcome `no_path`.
    pub no_path_retries: u32,
    /// Longest wait between two requests after a `no_path` answer [s].
    pub no_path_retry_s: f64,
}

/// The safety supervisor at the end of the controller's tick (the last line of defence, like
/// an autonomous emergency brake): checks the trajectory the truck will drive with the exact
/// footprint against mapped obstacles, unconfirmed candidates and predicted tracks within the
/// braking horizon, and commands the stop that avoids a predicted hit.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorParams {
    /// Off: the supervisor only checks and counts, never overrides (for comparisons).
    pub enabled: bool,
    /// A predicted footprint clearance to a static obstacle (or candidate) below this is a
    /// hit [m].
    pub static_margin_m: f64,
    /// The same for predicted tracks [m].
    pub moving_margin_m: f64,
    /// The deceleration the horizon is sized for and the first stop tried [m/s²].
    pub comfort_decel_mps2: f64,
    /// The strongest stop [m/s²] (at most `vehicle.max_brake_demand_mps2`).
    pub emergency_decel_mps2: f64,
    /// Added to the braking time when sizing the horizon [s].
    pub horizon_extra_s: f64,
    /// Longest look-ahead [s].
    pub max_horizon_s: f64,
    /// Unconfirmed static candidates with at least this many detections count as obstacles.
    pub candidate_min_hits: u32,
    /// Speed of an evasion: a standing truck that a track will run into where it stands is
    /// driven straight forward or back at this speed, when that line is clear [m/s] (0: never).
    pub evade_speed_mps: f64,
    /// How far ahead a standing truck looks for a track that will run into it [s].
    pub evade_look_s: f64,
}

/// The controller process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerParams {
    /// Low-level controller.
    pub kind: ControllerKind,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Moving-obstacle method (MPC only).
    pub moving_obstacle_method: MovingObstacleMethod,
    /// Arrival tolerance.
    pub goal: GoalTolerance,
    /// Baseline controller.
    pub pure_pursuit: PurePursuitParams,
    /// Realtime-mode set-up.
    pub realtime: RealtimeParams,
    /// Re-planning triggers.
    pub replan: ReplanParams,
    /// State and map estimator (4.1).
    pub estimator: crate::estimator::EstimatorParams,
    /// Low-level MPC (4.3).
    pub mpc: crate::mpc::MpcParams,
    /// Safety supervisor.
    pub supervisor: SupervisorParams,
}

impl ControllerParams {
    /// Control period [ns].
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    pub(crate) fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        iss.range(&f("rate_hz"), self.rate_hz, 1.0, 1000.0);
        if self.rate_hz.is_finite() && self.rate_hz > 0.0 {
            // The plant integrates whole periods in nanoseconds.
            let ns = 1e9 / self.rate_hz;
            if (ns - ns.round()).abs() > 1e-6 {
                iss.push(
                    f("rate_hz"),
                    self.rate_hz,
                    "a rate whose period is a whole number of nanoseconds (e.g. 25, 50, 100)",
                );
            }
        }
        iss.positive(&f("goal.position_m"), self.goal.position_m);
        iss.positive(&f("goal.heading_rad"), self.goal.heading_rad);
        iss.positive(&f("goal.speed_mps"), self.goal.speed_mps);
        let pp = &self.pure_pursuit;
        iss.positive(&f("pure_pursuit.lookahead_min_m"), pp.lookahead_min_m);
        iss.non_negative(&f("pure_pursuit.lookahead_gain_s"), pp.lookahead_gain_s);
        iss.positive(&f("pure_pursuit.cruise_speed_mps"), pp.cruise_speed_mps);
        iss.positive(&f("pure_pursuit.stop_decel_mps2"), pp.stop_decel_mps2);
        iss.non_negative(&f("pure_pursuit.speed_kp"), pp.speed_kp);
        iss.non_negative(&f("pure_pursuit.speed_ki"), pp.speed_ki);
        iss.int_range(
            &f("realtime.fifo_priority"),
            self.realtime.fifo_priority as u64,
            0,
            99,
        );
        iss.positive(&f("replan.off_path_m"), self.replan.off_path_m);
        iss.non_negative(&f("replan.min_interval_s"), self.replan.min_interval_s);
        iss.positive(
            &f("replan.initial_position_std_m"),
            self.replan.initial_position_std_m,
        );
        iss.non_negative(
            &f("replan.initial_max_wait_s"),
            self.replan.initial_max_wait_s,
        );
        iss.positive(&f("replan.stuck_s"), self.replan.stuck_s);
        iss.int_range(
            &f("replan.no_path_retries"),
            self.replan.no_path_retries as u64,
            0,
            100,
        );
        iss.range(
            &f("replan.no_path_retry_s"),
            self.replan.no_path_retry_s,
            0.0,
            600.0,
        );
        let sv = &self.supervisor;
        iss.range(
            &f("supervisor.static_margin_m"),
            sv.static_margin_m,
            0.0,
            2.0,
        );
        iss.range(
            &f("supervisor.moving_margin_m"),
            sv.moving_margin_m,
            0.0,
            3.0,
        );
        iss.range(
            &f("supervisor.comfort_decel_mps2"),
            sv.comfort_decel_mps2,
            0.5,
            10.0,
        );
        iss.range(
            &f("supervisor.emergency_decel_mps2"),
            sv.emergency_decel_mps2,
            sv.comfort_decel_mps2.max(0.5),
            10.0,
        );
        iss.range(
            &f("supervisor.horizon_extra_s"),
            sv.horizon_extra_s,
            0.0,
            5.0,
        );
        iss.range(&f("supervisor.max_horizon_s"), sv.max_horizon_s, 0.5, 12.0);
        iss.int_range(
            &f("supervisor.candidate_min_hits"),
            sv.candidate_min_hits as u64,
            1,
            1000,
        );
        iss.range(
            &f("supervisor.evade_speed_mps"),
            sv.evade_speed_mps,
            0.0,
            3.0,
        );
        iss.range(&f("supervisor.evade_look_s"), sv.evade_look_s, 0.5, 12.0);
        self.estimator.validate(iss, &f("estimator"));
        self.mpc.validate(iss, &f("mpc"));
    }
}
