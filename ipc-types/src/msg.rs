//! Message types of every iceoryx2 service (see `DESIGN.md`, "Processes and data flow").
//!
//! Streams and who writes them:
//! - [`SensorFrame`]: plant-sim → controller, one per control tick, holding every sensor sample
//!   produced during the tick's period.
//! - [`Actuation`]: controller → plant-sim and the CAN side, one per tick.
//! - [`PlanRequest`]: controller → planner, when the controller asks for a (re)plan.
//! - [`PathMsg`]: planner → controller, exactly one answer to every request.
//! - [`ControllerState`]: controller → evaluation, one per tick (estimate, map, tracks, the
//!   MPC's prediction).
//! - [`Truth`]: plant-sim → evaluation only; the controller and the planner never read it.
//! - [`ControllerTiming`] / [`PlannerTiming`] / [`PlantTiming`]: wall-clock diagnostics, kept
//!   out of the deterministic message log.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// Protocol version written in every [`Header`]; bumped when a message layout changes.
pub const PROTOCOL_VERSION: u32 = 3;
/// Inertial samples per [`SensorFrame`] (IMU at 100 Hz against a 50 Hz tick needs 2).
pub const MAX_IMU_PER_FRAME: usize = 8;
/// Wheel-speed samples per [`SensorFrame`].
pub const MAX_WHEEL_PER_FRAME: usize = 8;
/// Detections in one radar scan.
pub const MAX_RADAR_DETECTIONS: usize = 32;
/// Radars on the truck: front (the thesis's), rear, left, right.
pub const NUM_RADARS: usize = 4;
/// Static obstacles the controller's map can hold.
pub const MAX_MAP_OBSTACLES: usize = 64;
/// Moving-obstacle tracks.
pub const MAX_TRACKS: usize = 16;
/// Points of a planned path.
pub const MAX_PATH_POINTS: usize = 512;
/// Obstacles (static and moving) in the plant's world.
pub const MAX_WORLD_OBSTACLES: usize = 64;
/// Points of the MPC's predicted trajectory in a [`ControllerState`]: the longest horizon the
/// MPC accepts (`config::mpc::MAX_MPC_HORIZON`, 60 steps) plus step 0.
pub const MAX_PREDICTION_POINTS: usize = 61;

/// A truck at most this fast counts as standing still for the at-fault rule [m/s].
pub const STANDSTILL_SPEED_MPS: f64 = 0.1;
/// ... when it has been that slow for at least this long [s] (nuPlan's at-fault rule).
pub const STANDSTILL_MIN_S: f64 = 0.5;

/// Which process wrote a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum Source {
    /// Not set.
    #[default]
    Unknown = 0,
    /// The plant simulator (truth, sensors, ECU side).
    PlantSim = 1,
    /// The controller process.
    Controller = 2,
    /// The planner process.
    Planner = 3,
    /// The launcher / evaluation side.
    Launcher = 4,
}

/// First field of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    /// Per-publisher sequence number, starting at 0.
    pub seq: u64,
    /// Simulation time the message refers to, in nanoseconds since the run started.
    pub sim_time_ns: u64,
    /// Writer of the message.
    pub source: Source,
    /// [`PROTOCOL_VERSION`] of the writer.
    pub version: u32,
}

impl Header {
    /// A header from `source` with sequence number `seq` at `sim_time_ns`.
    pub const fn new(source: Source, seq: u64, sim_time_ns: u64) -> Self {
        Self {
            seq,
            sim_time_ns,
            source,
            version: PROTOCOL_VERSION,
        }
    }
}

/// A pose and speed in the local map frame (metres, radians, heading 0 = +X, CCW positive).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct Pose {
    /// X position [m].
    pub x: f64,
    /// Y position [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Longitudinal speed [m/s], negative when reversing.
    pub speed: f64,
}

/// One GPS fix (section 2.2.1): WGS84 position and heading.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct GpsFix {
    /// Measurement time [ns].
    pub t_ns: u64,
    /// Latitude [deg].
    pub lat_deg: f64,
    /// Longitude [deg].
    pub lon_deg: f64,
    /// Heading [rad], local-frame convention (0 = +X / east, CCW positive).
    pub heading_rad: f64,
    /// True when this frame carries a fix.
    pub valid: bool,
}

/// One IMU sample (section 2.2.3), vehicle frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct ImuSample {
    /// Measurement time [ns].
    pub t_ns: u64,
    /// Yaw rate [rad/s], CCW positive.
    pub yaw_rate_radps: f64,
    /// Longitudinal acceleration [m/s²].
    pub accel_long_mps2: f64,
    /// Lateral acceleration [m/s²], left positive.
    pub accel_lat_mps2: f64,
}

/// One wheel-speed sample (section 2.2.4), already converted to vehicle speed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct WheelSpeedSample {
    /// Measurement time [ns].
    pub t_ns: u64,
    /// Vehicle speed [m/s] (signed).
    pub speed_mps: f64,
}

/// One radar object (section 2.2.2), polar, relative to the radar on the ego vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct RadarDetection {
    /// Range to the object's nearest point [m].
    pub range_m: f64,
    /// Bearing [rad] relative to the vehicle heading, CCW positive.
    pub bearing_rad: f64,
    /// Range rate [m/s], positive when the object moves away.
    pub range_rate_mps: f64,
    /// Estimated object radius [m].
    pub radius_m: f64,
}

/// One radar scan: the object list inside the radar's range and field of view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct RadarScan {
    /// Measurement time [ns].
    pub t_ns: u64,
    /// Valid entries in `detections`.
    pub count: u32,
    /// Objects that did not fit in `detections`.
    pub overflow: u32,
    /// True when this frame carries a scan.
    pub valid: bool,
    /// The object list; entries past `count` are unspecified.
    #[serde(with = "BigArray")]
    pub detections: [RadarDetection; MAX_RADAR_DETECTIONS],
}

impl Default for RadarScan {
    fn default() -> Self {
        Self {
            t_ns: 0,
            count: 0,
            overflow: 0,
            valid: false,
            detections: [RadarDetection::default(); MAX_RADAR_DETECTIONS],
        }
    }
}

impl RadarScan {
    /// The valid detections.
    pub fn detections(&self) -> &[RadarDetection] {
        &self.detections[..(self.count as usize).min(MAX_RADAR_DETECTIONS)]
    }
}

/// Every sensor sample produced during one control period `(t_{k-1}, t_k]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct SensorFrame {
    /// `sim_time_ns` is `t_k`.
    pub header: Header,
    /// Control tick `k`.
    pub tick: u64,
    /// Valid entries in `imu`.
    pub imu_count: u32,
    /// Valid entries in `wheel`.
    pub wheel_count: u32,
    /// Set by the plant in the last frame of a run: the receivers shut down.
    pub end_of_run: bool,
    /// GPS fix, if one was produced in this period.
    pub gps: GpsFix,
    /// IMU samples of this period.
    pub imu: [ImuSample; MAX_IMU_PER_FRAME],
    /// Wheel-speed samples of this period.
    pub wheel: [WheelSpeedSample; MAX_WHEEL_PER_FRAME],
    /// Front radar scan (the thesis's radar), if one was produced in this period.
    pub radar: RadarScan,
    /// Scans of the rear, left and right radars (radars 1, 2, 3), if produced in this period.
    pub surround: [RadarScan; NUM_RADARS - 1],
}

impl Default for SensorFrame {
    fn default() -> Self {
        Self {
            header: Header::default(),
            tick: 0,
            imu_count: 0,
            wheel_count: 0,
            end_of_run: false,
            gps: GpsFix::default(),
            imu: [ImuSample::default(); MAX_IMU_PER_FRAME],
            wheel: [WheelSpeedSample::default(); MAX_WHEEL_PER_FRAME],
            radar: RadarScan::default(),
            surround: [RadarScan::default(); NUM_RADARS - 1],
        }
    }
}

impl SensorFrame {
    /// Radar `i`'s scan (0: front, 1: rear, 2: left, 3: right); panics past [`NUM_RADARS`].
    pub fn radar_scan(&self, i: usize) -> &RadarScan {
        if i == 0 {
            &self.radar
        } else {
            &self.surround[i - 1]
        }
    }
    /// Radar `i`'s scan, mutable.
    pub fn radar_scan_mut(&mut self, i: usize) -> &mut RadarScan {
        if i == 0 {
            &mut self.radar
        } else {
            &mut self.surround[i - 1]
        }
    }
    /// The valid IMU samples.
    pub fn imu(&self) -> &[ImuSample] {
        &self.imu[..(self.imu_count as usize).min(MAX_IMU_PER_FRAME)]
    }
    /// The valid wheel-speed samples.
    pub fn wheel(&self) -> &[WheelSpeedSample] {
        &self.wheel[..(self.wheel_count as usize).min(MAX_WHEEL_PER_FRAME)]
    }
}

/// How the controller produced an [`Actuation`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum ActuationMode {
    /// The selected controller's own answer.
    #[default]
    Normal = 0,
    /// The shifted previous solution (solver failed or ran out of budget).
    Fallback = 1,
    /// A controlled stop (no path, repeated failures, infeasible situation).
    ControlledStop = 2,
    /// The goal is reached; the truck holds still.
    Holding = 3,
    /// The safety supervisor overrode the controller's command with a stop: a hit was
    /// predicted on the trajectory the truck would have driven.
    SupervisorStop = 4,
    /// The planner found no path, asked again `replan.no_path_retries` times: the truck holds
    /// still and the controller gives up (the plant ends the run with outcome `no_path`).
    NoPath = 5,
    /// The safety supervisor drives the standing truck straight forward or back, out of the way
    /// of a track predicted to run into it where it stands, along a line checked clear of
    /// everything known.
    SupervisorEvade = 6,
}

/// The three commands of the low-level planner (4.3): reference speed, brake demand, curvature
/// demand.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct Actuation {
    /// `sim_time_ns` is the tick's time.
    pub header: Header,
    /// Control tick this command answers.
    pub tick: u64,
    /// Reference speed for the cruise controller, vRef [m/s].
    pub vref_mps: f64,
    /// Brake demand b_d [m/s²], deceleration, ≥ 0.
    pub brake_demand_mps2: f64,
    /// Curvature demand c_d [1/m], left positive.
    pub curvature_demand_1pm: f64,
    /// How the command was produced.
    pub mode: ActuationMode,
}

/// The ego state estimate (4.1.1).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct EgoEstimate {
    /// Pose and speed.
    pub pose: Pose,
    /// Curvature [1/m].
    pub curvature: f64,
    /// Yaw rate [rad/s].
    pub yaw_rate: f64,
    /// Position standard deviation [m] (square root of the larger eigenvalue).
    pub position_std_m: f64,
    /// Heading standard deviation [rad].
    pub heading_std_rad: f64,
}

/// A static obstacle in the controller's map (4.1.2).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct MapObstacle {
    /// Centre X [m].
    pub x: f64,
    /// Centre Y [m].
    pub y: f64,
    /// Physical radius [m] (no truck size or margin added).
    pub radius: f64,
    /// Stable identifier.
    pub id: u32,
    /// Detections associated so far.
    pub hits: u32,
}

/// The controller's map of static obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct MapSnapshot {
    /// Changes exactly when the map's content changes.
    pub version: u32,
    /// Valid entries in `obstacles`.
    pub count: u32,
    /// Obstacles that did not fit.
    pub overflow: u32,
    /// Confirmed obstacles; entries past `count` are unspecified.
    #[serde(with = "BigArray")]
    pub obstacles: [MapObstacle; MAX_MAP_OBSTACLES],
}

impl Default for MapSnapshot {
    fn default() -> Self {
        Self {
            version: 0,
            count: 0,
            overflow: 0,
            obstacles: [MapObstacle::default(); MAX_MAP_OBSTACLES],
        }
    }
}

impl MapSnapshot {
    /// The valid obstacles.
    pub fn obstacles(&self) -> &[MapObstacle] {
        &self.obstacles[..(self.count as usize).min(MAX_MAP_OBSTACLES)]
    }
}

/// Motion model of a moving obstacle (3.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum MotionModel {
    /// 3.7.1: the obstacle stands still.
    #[default]
    ConstantPosition = 0,
    /// 3.7.2: constant speed and heading.
    ConstantVelocity = 1,
    /// 3.7.3: coordinated turn, polar velocity.
    CoordinatedTurn = 2,
}

/// A moving-obstacle track (3.7, 4.1.2).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct Track {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading of motion [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Turn rate [rad/s].
    pub turn_rate: f64,
    /// Radius [m].
    pub radius: f64,
    /// Time since the track was started [s].
    pub age_s: f64,
    /// Stable identifier.
    pub id: u32,
    /// The most likely motion model.
    pub model: MotionModel,
}

/// All moving-obstacle tracks.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct TrackList {
    /// Valid entries in `tracks`.
    pub count: u32,
    /// Tracks that did not fit.
    pub overflow: u32,
    /// The tracks; entries past `count` are unspecified.
    pub tracks: [Track; MAX_TRACKS],
}

impl TrackList {
    /// The valid tracks.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks[..(self.count as usize).min(MAX_TRACKS)]
    }
}

/// Why the controller asks for a plan (Algorithm 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum ReplanReason {
    /// The first plan of a run.
    #[default]
    Initial = 0,
    /// The map changed in a way that may matter.
    MapChanged = 1,
    /// The truck is far off the current path.
    OffPath = 2,
    /// The truck has stood still, away from the goal, for `[controller.replan] stuck_s`: plan
    /// again from where it stands (the planner always re-plans for this reason).
    Stuck = 3,
}

/// Controller → planner: plan from `ego` to `goal` over `map`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct PlanRequest {
    /// `sim_time_ns` is the requesting tick's time.
    pub header: Header,
    /// Increases by one with each request.
    pub request_id: u64,
    /// The requesting control tick.
    pub tick: u64,
    /// The tick from which the answer takes effect (lockstep determinism).
    pub effective_tick: u64,
    /// Why the plan is wanted.
    pub reason: ReplanReason,
    /// Start state of the plan.
    pub ego: EgoEstimate,
    /// Goal state.
    pub goal: Pose,
    /// The known map.
    pub map: MapSnapshot,
}

impl Default for PlanRequest {
    fn default() -> Self {
        Self {
            header: Header::default(),
            request_id: 0,
            tick: 0,
            effective_tick: 0,
            reason: ReplanReason::Initial,
            ego: EgoEstimate::default(),
            goal: Pose::default(),
            map: MapSnapshot::default(),
        }
    }
}

/// One point of a planned path.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct PathPoint {
    /// Time along the path from its start [s].
    pub t: f64,
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s], negative when reversing.
    pub speed: f64,
    /// Curvature [1/m].
    pub curvature: f64,
}

/// Planner's answer status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum PathStatus {
    /// A new path in `points`.
    #[default]
    NewPath = 0,
    /// The current path is still good (Algorithm 3: no replan needed); `points` is empty.
    KeepCurrent = 1,
    /// No safe path was found; `points` is empty and the controller stops.
    NoPath = 2,
}

/// Planner → controller: the answer to one [`PlanRequest`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct PathMsg {
    /// `sim_time_ns` is the request's time.
    pub header: Header,
    /// The request this answers.
    pub request_id: u64,
    /// The tick from which the path takes effect (copied from the request).
    pub effective_tick: u64,
    /// The map version the path was planned over.
    pub map_version: u32,
    /// Valid entries in `points`.
    pub count: u32,
    /// What the answer is.
    pub status: PathStatus,
    /// Objective value of the plan.
    pub objective: f64,
    /// Smallest clearance of the truck footprint to an inflated-free obstacle boundary [m].
    pub min_clearance_m: f64,
    /// The path; entries past `count` are unspecified.
    #[serde(with = "BigArray")]
    pub points: [PathPoint; MAX_PATH_POINTS],
}

impl Default for PathMsg {
    fn default() -> Self {
        Self {
            header: Header::default(),
            request_id: 0,
            effective_tick: 0,
            map_version: 0,
            count: 0,
            status: PathStatus::NoPath,
            objective: 0.0,
            min_clearance_m: 0.0,
            points: [PathPoint::default(); MAX_PATH_POINTS],
        }
    }
}

impl PathMsg {
    /// The valid points.
    pub fn points(&self) -> &[PathPoint] {
        &self.points[..(self.count as usize).min(MAX_PATH_POINTS)]
    }
}

/// Controller → evaluation, every tick: what the controller believes (deterministic; logged).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct ControllerState {
    /// `sim_time_ns` is the tick's time.
    pub header: Header,
    /// Control tick.
    pub tick: u64,
    /// Ego estimate after this tick's updates.
    pub estimate: EgoEstimate,
    /// Map version.
    pub map_version: u32,
    /// Confirmed static obstacles in the map.
    pub map_count: u32,
    /// Request id of the path being followed (0: none yet).
    pub path_request_id: u64,
    /// Sensor values rejected as NaN / infinite so far.
    pub rejected_non_finite: u32,
    /// GPS fixes rejected by the innovation gate so far.
    pub rejected_gps: u32,
    /// Moving-obstacle tracks.
    pub tracks: TrackList,
    /// Lateral deviation from the path being followed [m].
    pub lateral_error_m: f64,
    /// Moving-obstacle methods (4.3.3) engaged this tick, as bits: bit m − 1 for Method m
    /// (0 with the baseline controller or without a conflict).
    pub mpc_methods: u32,
    /// The map after this tick's updates.
    pub map: MapSnapshot,
    /// The safety supervisor this tick.
    pub supervisor: SupervisorState,
    /// The MPC's predicted trajectory of this tick (empty when the MPC did not solve it).
    pub prediction: MpcPrediction,
}

/// The MPC's predicted trajectory of one tick (4.3): point `k` is the predicted state `k`
/// MPC steps after the tick (point 0: the state the MPC started from), in the map frame.
///
/// Empty (`count` 0) on a tick the MPC did not solve: the pure-pursuit baseline, holding for a
/// path, a failed solve (fallback or controlled stop without a solution).
///
/// The log (postcard) holds `step_s` and the valid points only; entries past `count` are
/// neither written nor read, and read back as zeros.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MpcPrediction {
    /// Time between two points: the MPC's sample time [s] (0 when empty).
    pub step_s: f64,
    /// Valid entries in `points`.
    pub count: u32,
    /// The predicted poses and speeds; entries past `count` are unspecified.
    pub points: [Pose; MAX_PREDICTION_POINTS],
}

impl Default for MpcPrediction {
    fn default() -> Self {
        Self {
            step_s: 0.0,
            count: 0,
            points: [Pose::default(); MAX_PREDICTION_POINTS],
        }
    }
}

impl MpcPrediction {
    /// The valid points.
    pub fn points(&self) -> &[Pose] {
        &self.points[..(self.count as usize).min(MAX_PREDICTION_POINTS)]
    }
    /// Empties it.
    pub fn clear(&mut self) {
        self.step_s = 0.0;
        self.count = 0;
    }
}

impl Serialize for MpcPrediction {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("MpcPrediction", 2)?;
        st.serialize_field("step_s", &self.step_s)?;
        st.serialize_field("points", self.points())?;
        st.end()
    }
}

impl<'de> Deserialize<'de> for MpcPrediction {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        /// The valid points as a sequence, into the fixed array (no heap).
        struct Points([Pose; MAX_PREDICTION_POINTS], u32);
        impl<'de> Deserialize<'de> for Points {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> serde::de::Visitor<'de> for V {
                    type Value = Points;
                    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
                        write!(f, "at most {MAX_PREDICTION_POINTS} predicted points")
                    }
                    fn visit_seq<A: serde::de::SeqAccess<'de>>(
                        self,
                        mut seq: A,
                    ) -> Result<Points, A::Error> {
                        let mut p = Points([Pose::default(); MAX_PREDICTION_POINTS], 0);
                        while let Some(q) = seq.next_element::<Pose>()? {
                            let i = p.1 as usize;
                            if i == MAX_PREDICTION_POINTS {
                                return Err(serde::de::Error::invalid_length(i + 1, &self));
                            }
                            p.0[i] = q;
                            p.1 += 1;
                        }
                        Ok(p)
                    }
                }
                d.deserialize_seq(V)
            }
        }
        #[derive(Deserialize)]
        #[serde(rename = "MpcPrediction")]
        struct Wire {
            step_s: f64,
            points: Points,
        }
        let w = Wire::deserialize(d)?;
        Ok(Self {
            step_s: w.step_s,
            count: w.points.1,
            points: w.points.0,
        })
    }
}

/// Why the safety supervisor stopped the truck: the kind of the first predicted hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum SupervisorReason {
    /// Not intervening.
    #[default]
    None = 0,
    /// A mapped static obstacle.
    Static = 1,
    /// An unconfirmed static candidate detection.
    Candidate = 2,
    /// A predicted moving-obstacle track.
    Moving = 3,
}

impl SupervisorReason {
    /// Index into [`SupervisorState::by_reason`] (0 for `None`).
    pub const fn index(self) -> usize {
        self as usize
    }
    /// The `report.json` spelling.
    pub const fn as_str(self) -> &'static str {
        match self {
            SupervisorReason::None => "none",
            SupervisorReason::Static => "static",
            SupervisorReason::Candidate => "candidate",
            SupervisorReason::Moving => "moving",
        }
    }
}

/// The safety supervisor's state after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct SupervisorState {
    /// Why it overrides the command this tick (`None`: the controller's command went out).
    pub active: SupervisorReason,
    /// Interventions so far (a stop that started; the ticks it lasted are not counted again).
    pub interventions: u32,
    /// Interventions so far by reason, indexed by [`SupervisorReason::index`].
    pub by_reason: [u32; 4],
    /// Ticks so far with a hit predicted while disabled (`supervisor.enabled = false`).
    pub predicted_while_disabled: u32,
    /// Predicted time to the first hit this tick (infinite without one) [s].
    pub time_to_hit_s: f64,
    /// Smallest predicted footprint clearance over the checked horizon this tick, less the
    /// supervisor's margin of the obstacle's kind (negative: inside the margin) [m].
    pub min_predicted_clearance_m: f64,
    /// Deceleration of the commanded stop this tick (0 without one) [m/s²].
    pub stop_decel_mps2: f64,
    /// Evasions so far (a standing truck driven out of a track's way; each counted once).
    pub evasions: u32,
    /// Ticks so far on which a standing truck was threatened by a track and no evasion was
    /// clear (it stood, braked).
    pub evasion_blocked_ticks: u32,
}

/// Outcome of a run (`report.json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u32)]
pub enum Outcome {
    /// Still running.
    #[default]
    Running = 0,
    /// At the goal within tolerance, stopped.
    GoalReached = 1,
    /// `duration_s` elapsed first.
    Timeout = 2,
    /// The true footprint touched an obstacle.
    Collision = 3,
    /// A process died or the user interrupted the run.
    Aborted = 4,
    /// The planner found no path (after the controller's retries); the truck stood still.
    NoPath = 5,
}

impl Outcome {
    /// The `report.json` spelling.
    pub const fn as_str(self) -> &'static str {
        match self {
            Outcome::Running => "running",
            Outcome::GoalReached => "goal_reached",
            Outcome::Timeout => "timeout",
            Outcome::Collision => "collision",
            Outcome::Aborted => "aborted",
            Outcome::NoPath => "no_path",
        }
    }
}

/// Where and how a collision happened: the truth at the sub-step the footprint first touched
/// an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct CollisionInfo {
    /// Sim time [ns].
    pub t_ns: u64,
    /// Index of the obstacle in the scenario's world (static ones first, then moving ones).
    pub obstacle: u32,
    /// The obstacle moves.
    pub moving: bool,
    /// The truck was at fault (see [`Truth::collisions_at_fault`]).
    pub at_fault: bool,
    /// True when a collision happened.
    pub valid: bool,
    /// Truck pose and speed at contact.
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Obstacle centre and radius at contact [m].
    pub obstacle_x: f64,
    /// Y [m].
    pub obstacle_y: f64,
    /// Radius [m].
    pub obstacle_radius: f64,
}

/// The truck's true state: the 7 states of section 2.3.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct TruckState {
    /// X [m] (rear-axle reference point).
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Speed v [m/s].
    pub v: f64,
    /// Heading ψ [rad].
    pub psi: f64,
    /// Curvature c [1/m].
    pub c: f64,
    /// Integral of the cruise controller's speed error, e_i [m].
    pub e_i: f64,
    /// Brake force F_brake [N].
    pub f_brake: f64,
}

/// A world obstacle's true state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct ObstacleTruth {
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
    /// Index in the scenario (static first, then moving).
    pub id: u32,
    /// True for a moving obstacle.
    pub moving: bool,
    /// False before its `start_time_s`.
    pub active: bool,
}

/// Plant → evaluation only: the truth at the end of a tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct Truth {
    /// `sim_time_ns` is `t_k`.
    pub header: Header,
    /// Control tick.
    pub tick: u64,
    /// True truck state.
    pub truck: TruckState,
    /// Smallest footprint clearance over the run so far, checked at every integration step [m].
    pub min_clearance_m: f64,
    /// The same, to static obstacles only (infinite without one) [m].
    pub min_clearance_static_m: f64,
    /// The same, to moving obstacles only (infinite without one) [m].
    pub min_clearance_moving_m: f64,
    /// Path length of the true trajectory so far [m].
    pub path_length_m: f64,
    /// Collision events so far.
    pub collisions: u32,
    /// Of those, the ones the truck is at fault for (nuPlan's rule): all but a moving obstacle
    /// running into a truck that had stood still (|v| ≤ [`STANDSTILL_SPEED_MPS`] for at least
    /// [`STANDSTILL_MIN_S`]).
    pub collisions_at_fault: u32,
    /// The first collision of the run (`valid` false before one).
    pub first_collision: CollisionInfo,
    /// Valid entries in `obstacles`.
    pub obstacle_count: u32,
    /// Outcome so far; not `Running` in the last message of a run.
    pub outcome: Outcome,
    /// Actuation commands that were late or missing when the plant needed them.
    pub stale_commands: u32,
    /// True obstacles.
    #[serde(with = "BigArray")]
    pub obstacles: [ObstacleTruth; MAX_WORLD_OBSTACLES],
}

impl Default for Truth {
    fn default() -> Self {
        Self {
            header: Header::default(),
            tick: 0,
            truck: TruckState::default(),
            min_clearance_m: f64::INFINITY,
            min_clearance_static_m: f64::INFINITY,
            min_clearance_moving_m: f64::INFINITY,
            path_length_m: 0.0,
            collisions: 0,
            collisions_at_fault: 0,
            first_collision: CollisionInfo::default(),
            obstacle_count: 0,
            outcome: Outcome::Running,
            stale_commands: 0,
            obstacles: [ObstacleTruth::default(); MAX_WORLD_OBSTACLES],
        }
    }
}

impl Truth {
    /// The valid obstacles.
    pub fn obstacles(&self) -> &[ObstacleTruth] {
        &self.obstacles[..(self.obstacle_count as usize).min(MAX_WORLD_OBSTACLES)]
    }
}

/// Controller wall-clock diagnostics, one per tick (not part of the deterministic log).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct ControllerTiming {
    /// `sim_time_ns` is the tick's time.
    pub header: Header,
    /// Control tick.
    pub tick: u64,
    /// Wall time of this tick's step [ns].
    pub step_ns: u64,
    /// Deadline misses so far (realtime mode).
    pub deadline_misses: u64,
    /// Heap allocations in the controller process since the end of init.
    pub allocations_after_init: u64,
    /// Samples the controller published since the end of init.
    pub samples_published: u64,
    /// Blocks the controller process took from its iceoryx2 pool since the end of init
    /// (`pool_service`: one per loaned sample, in static memory, not the heap).
    pub pool_takes_after_init: u64,
    /// Realtime: how late this tick's wake-up was against its absolute deadline [ns]
    /// (0 in lockstep, which has no deadline).
    pub wakeup_latency_ns: u64,
    /// Wall time of the MPC's QP build this tick [ns] (0 with the baseline controller).
    pub qp_build_ns: u64,
    /// Wall time of the MPC's QP solve this tick [ns] (0 on ticks without a solve).
    pub qp_solve_ns: u64,
    /// Wall time of this tick's estimator step (EKF, map, tracker) [ns].
    pub estimator_ns: u64,
    /// Wall time of the MPC's preparation this tick (reference, linearisation, obstacle
    /// selection, track update) [ns] (0 on ticks without a solve).
    pub mpc_prepare_ns: u64,
    /// Wall time of the MPC's method selection this tick (4.3.6) [ns] (0 on ticks without one).
    pub mpc_select_ns: u64,
    /// Wall time of this tick's safety supervisor [ns].
    pub supervisor_ns: u64,
}

/// Plant-sim wall-clock diagnostics, one per period (not part of the deterministic log).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct PlantTiming {
    /// `sim_time_ns` is the tick's time.
    pub header: Header,
    /// Plant tick.
    pub tick: u64,
    /// How late this period's wake-up was against its absolute deadline [ns].
    pub wakeup_latency_ns: u64,
    /// Wall time of this period's step (model, sensors, publishing) [ns].
    pub step_ns: u64,
    /// Heap allocations in the plant-sim process since the end of its first period.
    pub allocations_after_init: u64,
}

/// Planner wall-clock diagnostics, one per answered request (not part of the deterministic log).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct PlannerTiming {
    /// Copied from the request.
    pub header: Header,
    /// The request answered.
    pub request_id: u64,
    /// Wall time of the solve [ns].
    pub solve_ns: u64,
    /// The answer's status.
    pub status: PathStatus,
    /// Of `solve_ns`: the hybrid A* search and warm start [ns] (0 for a kept path).
    pub search_ns: u64,
    /// Of `solve_ns`: building the SCP's QPs (linearisation and assembly) [ns].
    pub scp_build_ns: u64,
    /// Of `solve_ns`: clarabel's set-up and solves of the SCP's QPs [ns].
    pub scp_qp_ns: u64,
    /// Heap allocations in the planner process since the end of its init (its solves may
    /// allocate: clarabel, the search).
    pub allocations_after_init: u64,
    /// Of those, inside the solves (the rest fell between requests).
    pub allocations_in_solves: u64,
}

// SAFETY: fieldless `repr(u32)` enums with the same layout in every process of this workspace;
// only our own processes write them.
unsafe impl ZeroCopySend for Source {}
unsafe impl ZeroCopySend for ActuationMode {}
unsafe impl ZeroCopySend for MotionModel {}
unsafe impl ZeroCopySend for ReplanReason {}
unsafe impl ZeroCopySend for PathStatus {}
unsafe impl ZeroCopySend for Outcome {}
unsafe impl ZeroCopySend for SupervisorReason {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_fixed_size_and_round_trip_through_postcard() {
        // Size guards: a layout change must be deliberate (bump PROTOCOL_VERSION).
        assert_eq!(core::mem::size_of::<Header>(), 24);
        assert!(core::mem::size_of::<PathMsg>() < 64 * 1024);
        let mut f = SensorFrame {
            tick: 7,
            ..Default::default()
        };
        f.radar.count = 1;
        f.radar.detections[0].range_m = 12.5;
        let bytes = postcard::to_stdvec(&f).unwrap();
        let back: SensorFrame = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.radar.detections().len(), 1);
    }

    #[test]
    fn a_prediction_logs_its_valid_points_only() {
        let mut s = ControllerState::default();
        let empty = postcard::to_stdvec(&s).unwrap();
        s.prediction.step_s = 0.2;
        s.prediction.count = 3;
        for (k, p) in s.prediction.points.iter_mut().enumerate() {
            *p = Pose {
                x: k as f64,
                y: -(k as f64),
                heading: 0.1 * k as f64,
                speed: 2.0,
            };
        }
        let bytes = postcard::to_stdvec(&s).unwrap();
        // Three points of four f64, the step's f64 was there (0.0) already.
        assert_eq!(bytes.len(), empty.len() + 3 * 32);
        let back: ControllerState = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back.prediction.step_s, 0.2);
        assert_eq!(back.prediction.points(), &s.prediction.points[..3]);
        // Past `count`: not logged, read back as zeros.
        assert_eq!(back.prediction.points[3], Pose::default());
        let full = MpcPrediction {
            step_s: 0.2,
            count: MAX_PREDICTION_POINTS as u32,
            points: s.prediction.points,
        };
        let back: MpcPrediction =
            postcard::from_bytes(&postcard::to_stdvec(&full).unwrap()).unwrap();
        assert_eq!(back, full);
        // More points than fit: an error, not a panic.
        let too_many = postcard::to_stdvec(&(
            0.2f64,
            [Pose::default(); MAX_PREDICTION_POINTS + 1].as_slice(),
        ))
        .unwrap();
        assert!(postcard::from_bytes::<MpcPrediction>(&too_many).is_err());
    }
}
