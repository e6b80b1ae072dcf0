//! The JSON form of every logged message in `run.mcap` (schemas `truck.*`): the message's
//! fields with only the valid entries of its fixed-capacity arrays, SI units in the names, and
//! `t_s` (the message's sim time in seconds) first, for tools that plot against a field.
//! Values that can be infinite (no obstacle of a kind, no predicted hit) are `null`.

use ipc_types::can::CanFrame;
use ipc_types::{
    Actuation, ControllerState, ControllerTiming, EgoEstimate, MapObstacle, PathMsg, PlanRequest,
    PlannerTiming, PlantTiming, Pose, RadarScan, SensorFrame, Track, Truth,
};
use schemars::JsonSchema;
use serde::Serialize;

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A pose and speed in the map frame.
#[derive(Serialize, JsonSchema)]
pub struct PoseJson {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad], 0 = +X, counter-clockwise positive.
    pub heading: f64,
    /// Speed [m/s], negative when reversing.
    pub speed: f64,
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        Self {
            x: p.x,
            y: p.y,
            heading: p.heading,
            speed: p.speed,
        }
    }
}

/// The controller's ego estimate (EKF, 4.1.1).
#[derive(Serialize, JsonSchema)]
pub struct EstimateJson {
    /// Pose and speed.
    pub pose: PoseJson,
    /// Curvature [1/m].
    pub curvature_1pm: f64,
    /// Yaw rate [rad/s].
    pub yaw_rate_radps: f64,
    /// Position standard deviation [m].
    pub position_std_m: f64,
    /// Heading standard deviation [rad].
    pub heading_std_rad: f64,
}

impl From<&EgoEstimate> for EstimateJson {
    fn from(e: &EgoEstimate) -> Self {
        Self {
            pose: (&e.pose).into(),
            curvature_1pm: e.curvature,
            yaw_rate_radps: e.yaw_rate,
            position_std_m: e.position_std_m,
            heading_std_rad: e.heading_std_rad,
        }
    }
}

/// One GPS fix.
#[derive(Serialize, JsonSchema)]
pub struct GpsJson {
    /// Measurement time [s].
    pub t_s: f64,
    /// Latitude [deg].
    pub lat_deg: f64,
    /// Longitude [deg].
    pub lon_deg: f64,
    /// Heading [rad], local-frame convention.
    pub heading_rad: f64,
}

/// One IMU sample.
#[derive(Serialize, JsonSchema)]
pub struct ImuJson {
    /// Measurement time [s].
    pub t_s: f64,
    /// Yaw rate [rad/s].
    pub yaw_rate_radps: f64,
    /// Longitudinal acceleration [m/s²].
    pub accel_long_mps2: f64,
    /// Lateral acceleration [m/s²], left positive.
    pub accel_lat_mps2: f64,
}

/// One wheel-speed sample.
#[derive(Serialize, JsonSchema)]
pub struct WheelJson {
    /// Measurement time [s].
    pub t_s: f64,
    /// Vehicle speed [m/s].
    pub speed_mps: f64,
}

/// One radar object, polar, relative to the radar.
#[derive(Serialize, JsonSchema)]
pub struct DetectionJson {
    /// Range to the nearest point [m].
    pub range_m: f64,
    /// Bearing relative to the vehicle heading [rad].
    pub bearing_rad: f64,
    /// Range rate [m/s], positive moving away.
    pub range_rate_mps: f64,
    /// Estimated radius [m].
    pub radius_m: f64,
}

/// One radar scan.
#[derive(Serialize, JsonSchema)]
pub struct RadarJson {
    /// front, rear, left or right.
    pub radar: &'static str,
    /// Measurement time [s].
    pub t_s: f64,
    /// Objects that did not fit in the scan.
    pub overflow: u32,
    /// The objects.
    pub detections: Vec<DetectionJson>,
}

/// Radar names by index (0: the thesis's front radar).
pub const RADARS: [&str; 4] = ["front", "rear", "left", "right"];

fn radar_json(i: usize, s: &RadarScan) -> RadarJson {
    RadarJson {
        radar: RADARS[i],
        t_s: secs(s.t_ns),
        overflow: s.overflow,
        detections: s
            .detections()
            .iter()
            .map(|d| DetectionJson {
                range_m: d.range_m,
                bearing_rad: d.bearing_rad,
                range_rate_mps: d.range_rate_mps,
                radius_m: d.radius_m,
            })
            .collect(),
    }
}

/// `truck.SensorFrame`: every sensor sample of one control period (plant-sim → controller).
#[derive(Serialize, JsonSchema)]
pub struct SensorFrameJson {
    /// Sim time of the tick [s].
    pub t_s: f64,
    /// Control tick.
    pub tick: u64,
    /// The last frame of the run.
    pub end_of_run: bool,
    /// The GPS fix of this period, if any.
    pub gps: Option<GpsJson>,
    /// IMU samples.
    pub imu: Vec<ImuJson>,
    /// Wheel-speed samples.
    pub wheel: Vec<WheelJson>,
    /// The radar scans produced this period.
    pub radars: Vec<RadarJson>,
}

impl From<&SensorFrame> for SensorFrameJson {
    fn from(f: &SensorFrame) -> Self {
        Self {
            t_s: secs(f.header.sim_time_ns),
            tick: f.tick,
            end_of_run: f.end_of_run,
            gps: f.gps.valid.then(|| GpsJson {
                t_s: secs(f.gps.t_ns),
                lat_deg: f.gps.lat_deg,
                lon_deg: f.gps.lon_deg,
                heading_rad: f.gps.heading_rad,
            }),
            imu: f
                .imu()
                .iter()
                .map(|s| ImuJson {
                    t_s: secs(s.t_ns),
                    yaw_rate_radps: s.yaw_rate_radps,
                    accel_long_mps2: s.accel_long_mps2,
                    accel_lat_mps2: s.accel_lat_mps2,
                })
                .collect(),
            wheel: f
                .wheel()
                .iter()
                .map(|s| WheelJson {
                    t_s: secs(s.t_ns),
                    speed_mps: s.speed_mps,
                })
                .collect(),
            radars: (0..RADARS.len())
                .filter(|&i| f.radar_scan(i).valid)
                .map(|i| radar_json(i, f.radar_scan(i)))
                .collect(),
        }
    }
}

/// `truck.Actuation`: the three commands of one tick (controller → plant and CAN).
#[derive(Serialize, JsonSchema)]
pub struct ActuationJson {
    /// Sim time of the tick [s].
    pub t_s: f64,
    /// Control tick.
    pub tick: u64,
    /// Reference speed vRef [m/s].
    pub vref_mps: f64,
    /// Brake demand [m/s²] (deceleration, ≥ 0).
    pub brake_demand_mps2: f64,
    /// Curvature demand [1/m], left positive.
    pub curvature_demand_1pm: f64,
    /// How it was produced: Normal, Fallback, ControlledStop, Holding, SupervisorStop, NoPath,
    /// SupervisorEvade.
    pub mode: String,
}

impl From<&Actuation> for ActuationJson {
    fn from(a: &Actuation) -> Self {
        Self {
            t_s: secs(a.header.sim_time_ns),
            tick: a.tick,
            vref_mps: a.vref_mps,
            brake_demand_mps2: a.brake_demand_mps2,
            curvature_demand_1pm: a.curvature_demand_1pm,
            mode: format!("{:?}", a.mode),
        }
    }
}

/// A static obstacle of the controller's map.
#[derive(Serialize, JsonSchema)]
pub struct MapObstacleJson {
    /// Stable identifier.
    pub id: u32,
    /// Centre X [m].
    pub x: f64,
    /// Centre Y [m].
    pub y: f64,
    /// Physical radius [m].
    pub radius: f64,
    /// Detections associated so far.
    pub hits: u32,
}

fn map_json(o: &[MapObstacle]) -> Vec<MapObstacleJson> {
    o.iter()
        .map(|o| MapObstacleJson {
            id: o.id,
            x: o.x,
            y: o.y,
            radius: o.radius,
            hits: o.hits,
        })
        .collect()
}

/// `truck.PlanRequest`: the controller asks the planner for a path.
#[derive(Serialize, JsonSchema)]
pub struct PlanRequestJson {
    /// Sim time of the requesting tick [s].
    pub t_s: f64,
    /// Request id.
    pub request_id: u64,
    /// Requesting tick.
    pub tick: u64,
    /// The tick from which the answer takes effect.
    pub effective_tick: u64,
    /// Initial, MapChanged, OffPath or Stuck.
    pub reason: String,
    /// Start state.
    pub ego: EstimateJson,
    /// Goal.
    pub goal: PoseJson,
    /// Map version planned over.
    pub map_version: u32,
    /// The known static obstacles.
    pub map: Vec<MapObstacleJson>,
}

impl From<&PlanRequest> for PlanRequestJson {
    fn from(r: &PlanRequest) -> Self {
        Self {
            t_s: secs(r.header.sim_time_ns),
            request_id: r.request_id,
            tick: r.tick,
            effective_tick: r.effective_tick,
            reason: format!("{:?}", r.reason),
            ego: (&r.ego).into(),
            goal: (&r.goal).into(),
            map_version: r.map.version,
            map: map_json(r.map.obstacles()),
        }
    }
}

/// One point of a planned path.
#[derive(Serialize, JsonSchema)]
pub struct PathPointJson {
    /// Time along the path [s].
    pub t: f64,
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s], negative reversing.
    pub speed: f64,
    /// Curvature [1/m].
    pub curvature: f64,
}

/// `truck.Path`: the planner's answer to one request.
#[derive(Serialize, JsonSchema)]
pub struct PathJson {
    /// Sim time of the request [s].
    pub t_s: f64,
    /// The request answered.
    pub request_id: u64,
    /// The tick from which it takes effect.
    pub effective_tick: u64,
    /// Map version planned over.
    pub map_version: u32,
    /// NewPath, KeepCurrent or NoPath.
    pub status: String,
    /// Objective value.
    pub objective: f64,
    /// Smallest footprint clearance along the path [m].
    pub min_clearance_m: f64,
    /// The path (empty unless NewPath).
    pub points: Vec<PathPointJson>,
}

impl From<&PathMsg> for PathJson {
    fn from(p: &PathMsg) -> Self {
        Self {
            t_s: secs(p.header.sim_time_ns),
            request_id: p.request_id,
            effective_tick: p.effective_tick,
            map_version: p.map_version,
            status: format!("{:?}", p.status),
            objective: p.objective,
            min_clearance_m: p.min_clearance_m,
            points: p
                .points()
                .iter()
                .map(|q| PathPointJson {
                    t: q.t,
                    x: q.x,
                    y: q.y,
                    heading: q.heading,
                    speed: q.speed,
                    curvature: q.curvature,
                })
                .collect(),
        }
    }
}

/// A moving-obstacle track.
#[derive(Serialize, JsonSchema)]
pub struct TrackJson {
    /// Stable identifier.
    pub id: u32,
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading of motion [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Turn rate [rad/s].
    pub turn_rate_radps: f64,
    /// Radius [m].
    pub radius: f64,
    /// Age [s].
    pub age_s: f64,
    /// ConstantPosition, ConstantVelocity or CoordinatedTurn.
    pub model: String,
}

fn track_json(t: &Track) -> TrackJson {
    TrackJson {
        id: t.id,
        x: t.x,
        y: t.y,
        heading: t.heading,
        speed: t.speed,
        turn_rate_radps: t.turn_rate,
        radius: t.radius,
        age_s: t.age_s,
        model: format!("{:?}", t.model),
    }
}

/// The safety supervisor after a tick.
#[derive(Serialize, JsonSchema)]
pub struct SupervisorJson {
    /// Why it overrides the command: None, Static, Candidate or Moving.
    pub active: String,
    /// Interventions so far.
    pub interventions: u32,
    /// Predicted time to the first hit [s] (null: none).
    pub time_to_hit_s: Option<f64>,
    /// Smallest predicted clearance less the margin [m] (null: nothing in range).
    pub min_predicted_clearance_m: Option<f64>,
    /// Deceleration of the commanded stop [m/s²].
    pub stop_decel_mps2: f64,
    /// Evasions so far.
    pub evasions: u32,
}

/// `truck.ControllerState`: what the controller believes after a tick (the map is on `/map`).
#[derive(Serialize, JsonSchema)]
pub struct ControllerStateJson {
    /// Sim time of the tick [s].
    pub t_s: f64,
    /// Control tick.
    pub tick: u64,
    /// Ego estimate.
    pub estimate: EstimateJson,
    /// Map version.
    pub map_version: u32,
    /// Confirmed static obstacles in the map.
    pub map_count: u32,
    /// Request id of the path followed (0: none).
    pub path_request_id: u64,
    /// Lateral deviation of the estimate from the followed path [m].
    pub lateral_error_m: f64,
    /// Moving-obstacle methods (4.3.3) engaged this tick, as bits: bit m − 1 for Method m.
    pub mpc_methods: u32,
    /// Sensor values rejected as non-finite so far.
    pub rejected_non_finite: u32,
    /// GPS fixes rejected by the innovation gate so far.
    pub rejected_gps: u32,
    /// Moving-obstacle tracks.
    pub tracks: Vec<TrackJson>,
    /// The safety supervisor.
    pub supervisor: SupervisorJson,
}

impl From<&ControllerState> for ControllerStateJson {
    fn from(s: &ControllerState) -> Self {
        let v = &s.supervisor;
        Self {
            t_s: secs(s.header.sim_time_ns),
            tick: s.tick,
            estimate: (&s.estimate).into(),
            map_version: s.map_version,
            map_count: s.map_count,
            path_request_id: s.path_request_id,
            lateral_error_m: s.lateral_error_m,
            mpc_methods: s.mpc_methods,
            rejected_non_finite: s.rejected_non_finite,
            rejected_gps: s.rejected_gps,
            tracks: s.tracks.tracks().iter().map(track_json).collect(),
            supervisor: SupervisorJson {
                active: format!("{:?}", v.active),
                interventions: v.interventions,
                time_to_hit_s: finite(v.time_to_hit_s),
                min_predicted_clearance_m: finite(v.min_predicted_clearance_m),
                stop_decel_mps2: v.stop_decel_mps2,
                evasions: v.evasions,
            },
        }
    }
}

/// A world obstacle's true state.
#[derive(Serialize, JsonSchema)]
pub struct ObstacleTruthJson {
    /// Index in the scenario (static first, then moving).
    pub id: u32,
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Radius [m].
    pub radius: f64,
    /// A moving obstacle.
    pub moving: bool,
    /// In the world yet (false before its start time).
    pub active: bool,
}

/// `truck.Truth`: the plant's true state at the end of a tick (evaluation only).
#[derive(Serialize, JsonSchema)]
pub struct TruthJson {
    /// Sim time [s].
    pub t_s: f64,
    /// Control tick.
    pub tick: u64,
    /// X [m] (rear axle).
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Speed [m/s].
    pub v_mps: f64,
    /// Heading [rad].
    pub psi_rad: f64,
    /// Curvature [1/m].
    pub c_1pm: f64,
    /// Integral of the cruise controller's speed error [m].
    pub e_i_m: f64,
    /// Brake force [N].
    pub f_brake_n: f64,
    /// Smallest footprint clearance over the run so far [m] (null: no obstacle).
    pub min_clearance_m: Option<f64>,
    /// The same, static obstacles only [m].
    pub min_clearance_static_m: Option<f64>,
    /// The same, moving obstacles only [m].
    pub min_clearance_moving_m: Option<f64>,
    /// Length of the true trajectory so far [m].
    pub path_length_m: f64,
    /// Collisions so far.
    pub collisions: u32,
    /// Of those, at fault.
    pub collisions_at_fault: u32,
    /// Running, GoalReached, Timeout, Collision, Aborted or NoPath.
    pub outcome: String,
    /// Commands late or missing when the plant needed them, so far.
    pub stale_commands: u32,
    /// The true obstacles.
    pub obstacles: Vec<ObstacleTruthJson>,
}

impl From<&Truth> for TruthJson {
    fn from(t: &Truth) -> Self {
        let k = &t.truck;
        Self {
            t_s: secs(t.header.sim_time_ns),
            tick: t.tick,
            x: k.x,
            y: k.y,
            v_mps: k.v,
            psi_rad: k.psi,
            c_1pm: k.c,
            e_i_m: k.e_i,
            f_brake_n: k.f_brake,
            min_clearance_m: finite(t.min_clearance_m),
            min_clearance_static_m: finite(t.min_clearance_static_m),
            min_clearance_moving_m: finite(t.min_clearance_moving_m),
            path_length_m: t.path_length_m,
            collisions: t.collisions,
            collisions_at_fault: t.collisions_at_fault,
            outcome: format!("{:?}", t.outcome),
            stale_commands: t.stale_commands,
            obstacles: t
                .obstacles()
                .iter()
                .map(|o| ObstacleTruthJson {
                    id: o.id,
                    x: o.x,
                    y: o.y,
                    heading: o.heading,
                    speed: o.speed,
                    radius: o.radius,
                    moving: o.moving,
                    active: o.active,
                })
                .collect(),
        }
    }
}

/// `truck.CanFrame`: one raw CAN frame as sent (the candump log's line).
#[derive(Serialize, JsonSchema)]
pub struct CanFrameJson {
    /// Sim time of the command it carries [s].
    pub t_s: f64,
    /// Identifier (29 bits when `extended`).
    pub id: u32,
    /// Identifier as hexadecimal, as candump prints it.
    pub id_hex: String,
    /// Extended (29-bit) identifier.
    pub extended: bool,
    /// Payload bytes.
    pub data: Vec<u8>,
}

impl CanFrameJson {
    /// The frame `f` sent at `t_ns`.
    pub fn new(t_ns: u64, f: &CanFrame) -> Self {
        let extended = f.flags & ipc_types::can::CAN_FLAG_EXTENDED != 0;
        let len = (f.len as usize).min(f.data.len());
        Self {
            t_s: secs(t_ns),
            id: f.id,
            id_hex: if extended {
                format!("{:08X}", f.id)
            } else {
                format!("{:03X}", f.id)
            },
            extended,
            data: f.data[..len].to_vec(),
        }
    }
}

/// `truck.ControllerTiming`: the controller's wall-clock figures of one tick [µs].
#[derive(Serialize, JsonSchema)]
pub struct ControllerTimingJson {
    /// Sim time of the tick [s].
    pub t_s: f64,
    /// Control tick.
    pub tick: u64,
    /// Wall time of the tick's step [µs].
    pub step_us: f64,
    /// Of it: estimator (EKF, map, tracker) [µs].
    pub estimator_us: f64,
    /// Of it: MPC preparation [µs].
    pub mpc_prepare_us: f64,
    /// Of it: MPC QP build [µs].
    pub qp_build_us: f64,
    /// Of it: MPC QP solve [µs].
    pub qp_solve_us: f64,
    /// Of it: method selection (4.3.6) [µs].
    pub method_selection_us: f64,
    /// Of it: safety supervisor [µs].
    pub supervisor_us: f64,
    /// Wake-up latency against the absolute deadline (realtime) [µs].
    pub wakeup_latency_us: f64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Heap allocations since init.
    pub allocations_after_init: u64,
    /// iceoryx2 pool blocks taken since init.
    pub pool_takes_after_init: u64,
}

fn us(ns: u64) -> f64 {
    ns as f64 * 1e-3
}

impl From<&ControllerTiming> for ControllerTimingJson {
    fn from(t: &ControllerTiming) -> Self {
        Self {
            t_s: secs(t.header.sim_time_ns),
            tick: t.tick,
            step_us: us(t.step_ns),
            estimator_us: us(t.estimator_ns),
            mpc_prepare_us: us(t.mpc_prepare_ns),
            qp_build_us: us(t.qp_build_ns),
            qp_solve_us: us(t.qp_solve_ns),
            method_selection_us: us(t.mpc_select_ns),
            supervisor_us: us(t.supervisor_ns),
            wakeup_latency_us: us(t.wakeup_latency_ns),
            deadline_misses: t.deadline_misses,
            allocations_after_init: t.allocations_after_init,
            pool_takes_after_init: t.pool_takes_after_init,
        }
    }
}

/// `truck.PlannerTiming`: the planner's wall-clock figures of one answer [ms].
#[derive(Serialize, JsonSchema)]
pub struct PlannerTimingJson {
    /// Sim time of the request [s].
    pub t_s: f64,
    /// The request answered.
    pub request_id: u64,
    /// NewPath, KeepCurrent or NoPath.
    pub status: String,
    /// Wall time of the solve [ms].
    pub solve_ms: f64,
    /// Of it: hybrid A* search and warm start [ms].
    pub search_ms: f64,
    /// Of it: SCP QP build [ms].
    pub scp_build_ms: f64,
    /// Of it: clarabel [ms].
    pub scp_qp_ms: f64,
    /// Heap allocations since init.
    pub allocations_after_init: u64,
}

impl From<&PlannerTiming> for PlannerTimingJson {
    fn from(t: &PlannerTiming) -> Self {
        Self {
            t_s: secs(t.header.sim_time_ns),
            request_id: t.request_id,
            status: format!("{:?}", t.status),
            solve_ms: t.solve_ns as f64 * 1e-6,
            search_ms: t.search_ns as f64 * 1e-6,
            scp_build_ms: t.scp_build_ns as f64 * 1e-6,
            scp_qp_ms: t.scp_qp_ns as f64 * 1e-6,
            allocations_after_init: t.allocations_after_init,
        }
    }
}

/// `truck.PlantTiming`: plant-sim's wall-clock figures of one period [µs].
#[derive(Serialize, JsonSchema)]
pub struct PlantTimingJson {
    /// Sim time of the tick [s].
    pub t_s: f64,
    /// Plant tick.
    pub tick: u64,
    /// Wall time of the period's step [µs].
    pub step_us: f64,
    /// Wake-up latency against the absolute deadline (realtime) [µs].
    pub wakeup_latency_us: f64,
    /// Heap allocations since its first period.
    pub allocations_after_init: u64,
}

impl From<&PlantTiming> for PlantTimingJson {
    fn from(t: &PlantTiming) -> Self {
        Self {
            t_s: secs(t.header.sim_time_ns),
            tick: t.tick,
            step_us: us(t.step_ns),
            wakeup_latency_us: us(t.wakeup_latency_ns),
            allocations_after_init: t.allocations_after_init,
        }
    }
}
