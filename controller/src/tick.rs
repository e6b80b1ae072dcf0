//! The controller's tick: estimate → (re)plan requests → path following → actuation (the
//! command's limits, then the safety supervisor), in the STYLE.md shape (`new` allocates
//! everything, `step` allocates nothing); [`ControllerCore::step`] calls one private method
//! per stage.
//!
//! Plan requests follow Algorithm 3 on the controller side: an `Initial` request at the first
//! tick, `MapChanged` when the map version moved since the last request, `OffPath` when the
//! truck is further than `replan.off_path_m` from its path, `Stuck` when it has stood still for
//! `replan.stuck_s` farther than twice the goal tolerance from the goal (whatever the command:
//! a controlled stop, or an MPC answer of vRef 0); at most one request outstanding and
//! at most one per `replan.min_interval_s`. In lockstep a request made at tick k takes effect at
//! tick `k + planning_latency_s * rate` ([`PlanRequest::effective_tick`]); the runtime waits for
//! the answer there, so a run is deterministic however long the solve took in wall time.

use crate::baseline::FollowCommand;
use crate::baseline::PurePursuit;
use crate::estimator::{Estimator, EstimatorOutput, EstimatorSetup};
use crate::mpc::{LowLevelMpc, MpcInput, MpcOutput};
use crate::path::TrackedPath;
use crate::supervisor::{Supervisor, SupervisorInput};
use config::{ControllerKind, Loaded, Params};
use ipc_types::{
    Actuation, ActuationMode, ControllerState, EgoEstimate, Header, PathMsg, PathStatus,
    PlanRequest, Pose, ReplanReason, SensorFrame, Source, SupervisorReason, MAX_PREDICTION_POINTS,
};

// Every MPC prediction (horizon + 1 points) fits the published state's.
const _: () = assert!(config::mpc::MAX_MPC_HORIZON < MAX_PREDICTION_POINTS);

/// The MPC's prediction of this tick when it drives (empty when it did not solve, or does not
/// drive): what the supervisor checks and the published state carries.
fn engaged_prediction(
    mpc: &Option<(Box<LowLevelMpc>, Box<MpcOutput>)>,
    engaged: bool,
) -> &[crate::mpc::PredictedPoint] {
    match mpc {
        Some((_, mout)) if engaged => &mout.predicted[..mout.predicted_len],
        _ => &[],
    }
}

/// Before its first plan, a standing truck waits (at most the map's confirmation age) for the
/// static candidates within this distance to be confirmed on the map [m]: a first plan over an
/// empty map drives into what the radar has seen but not yet confirmed.
pub const INITIAL_LOOK_M: f64 = 25.0;

/// What can go wrong at set-up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InitError {
    /// The configured controller kind is not available in this build.
    Unsupported(&'static str),
    /// The estimator refused its parameters.
    Estimator(String),
    /// The MPC refused its parameters.
    Mpc(String),
}

impl core::fmt::Display for InitError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            InitError::Unsupported(what) => write!(f, "not available: {what}"),
            InitError::Estimator(e) => write!(f, "estimator: {e}"),
            InitError::Mpc(e) => write!(f, "mpc: {e}"),
        }
    }
}

impl std::error::Error for InitError {}

/// Outputs of one tick, written into slots that exist before the tick.
#[derive(Debug, Clone, Default)]
pub struct TickOutput {
    /// The command for the plant.
    pub actuation: Actuation,
    /// What the controller believes, for the evaluation side.
    pub state: ControllerState,
    /// A plan request, valid when `request_ready`.
    pub request: PlanRequest,
    /// True when `request` should be sent this tick.
    pub request_ready: bool,
}

/// How one tick went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickStatus {
    /// A normal command.
    Ok,
    /// No path yet (waiting for the first plan): holding still.
    WaitingForPath,
    /// A non-finite command was caught and replaced by a controlled stop.
    NonFiniteCaught,
}

/// The controller's whole per-tick state.
pub struct ControllerCore {
    params: Params,
    goal: Pose,
    lockstep: bool,
    latency_ticks: u64,
    min_interval_ticks: u64,
    /// Longest wait for a settled estimate before the first request [ticks].
    initial_wait_ticks: u64,
    /// Shortest wait before the first request: the map's confirmation age plus two radar
    /// scans [ticks].
    initial_look_ticks: u64,
    /// The first tick seen.
    first_tick: Option<u64>,
    estimator: Box<Estimator>,
    est: Box<EstimatorOutput>,
    follower: PurePursuit,
    mpc: Option<(Box<LowLevelMpc>, Box<MpcOutput>)>,
    /// The MPC drove the last tick (false while holding for a path).
    mpc_engaged: bool,
    /// Methods engaged at the last tick (bits, [`ControllerState::mpc_methods`]).
    mpc_methods: u32,
    path: Box<TrackedPath>,
    pending: Box<PathMsg>,
    pending_valid: bool,
    outstanding: Option<(u64, u64)>,
    next_request_id: u64,
    last_request_tick: Option<u64>,
    requested_map_version: u32,
    seq: u64,
    last_curvature: f64,
    /// Consecutive ticks standing still away from the goal.
    stuck_ticks: u64,
    /// `replan.stuck_s` in ticks.
    stuck_limit_ticks: u64,
    /// Wall time of the last tick's estimator step [ns] (diagnostic, not deterministic).
    estimator_ns: u64,
    /// The safety supervisor at the end of the tick.
    supervisor: Box<Supervisor>,
    /// Wall time of the last tick's supervisor [ns] (diagnostic, not deterministic).
    supervisor_ns: u64,
    /// Consecutive `NoPath` answers.
    no_path_answers: u32,
    /// Every retry after a `NoPath` answer was answered `NoPath` too: the controller holds the
    /// truck and tells the plant (mode [`ActuationMode::NoPath`]).
    gave_up: bool,
}

impl ControllerCore {
    /// Set-up for a run of `loaded`; `lockstep` selects the deterministic path hand-over.
    pub fn new(loaded: &Loaded, lockstep: bool) -> Result<Self, InitError> {
        let params = loaded.params.clone();
        let mpc = match params.controller.kind {
            ControllerKind::Mpc => Some((
                Box::new(LowLevelMpc::new(&params).map_err(|e| InitError::Mpc(format!("{e:?}")))?),
                Box::default(),
            )),
            ControllerKind::PurePursuit => None,
        };
        let s = &loaded.scenario;
        let start = Pose {
            x: s.start.x,
            y: s.start.y,
            heading: s.start.heading,
            speed: s.start.speed,
        };
        let rate = params.controller.rate_hz;
        Ok(Self {
            goal: Pose {
                x: s.goal.x,
                y: s.goal.y,
                heading: s.goal.heading,
                speed: s.goal.speed,
            },
            lockstep,
            latency_ticks: (params.planner.planning_latency_s * rate).round() as u64,
            min_interval_ticks: (params.controller.replan.min_interval_s * rate).round() as u64,
            initial_wait_ticks: (params.controller.replan.initial_max_wait_s * rate).round() as u64,
            initial_look_ticks: ((params.controller.estimator.map.confirm_min_age_s
                + 2.0 / loaded.params.sensors.radar.rate_hz.max(1.0))
                * rate)
                .ceil() as u64,
            first_tick: None,
            estimator: Box::new(
                Estimator::new(&EstimatorSetup::from_loaded(&params, s))
                    .map_err(|e| InitError::Estimator(format!("{e:?}")))?,
            ),
            est: Box::new(EstimatorOutput {
                ego: EgoEstimate {
                    pose: start,
                    ..Default::default()
                },
                ..Default::default()
            }),
            follower: PurePursuit::new(&params),
            mpc,
            path: Box::default(),
            pending: Box::default(),
            pending_valid: false,
            outstanding: None,
            next_request_id: 1,
            last_request_tick: None,
            requested_map_version: 0,
            seq: 0,
            last_curvature: 0.0,
            stuck_ticks: 0,
            stuck_limit_ticks: (params.controller.replan.stuck_s * rate).round() as u64,
            mpc_engaged: false,
            mpc_methods: 0,
            estimator_ns: 0,
            supervisor: {
                let mut sup = Box::new(Supervisor::new(&params));
                let m = &loaded.scenario.map;
                sup.set_bounds([m.x_min, m.x_max, m.y_min, m.y_max]);
                sup
            },
            supervisor_ns: 0,
            no_path_answers: 0,
            gave_up: false,
            params,
        })
    }

    /// The request still waiting for its answer: `(request_id, effective_tick)`.
    pub fn outstanding_request(&self) -> Option<(u64, u64)> {
        if self.pending_valid {
            None
        } else {
            self.outstanding
        }
    }

    /// Takes the planner's answer; it takes effect at its effective tick (lockstep) or at the
    /// next tick (realtime, effective tick 0). Answers to other requests are ignored.
    pub fn on_path(&mut self, msg: &PathMsg) {
        match self.outstanding {
            Some((id, _)) if msg.request_id == id && !self.pending_valid => {
                *self.pending = *msg;
                self.pending_valid = true;
            }
            _ => {}
        }
    }

    fn apply_pending(&mut self, tick: u64) {
        if !self.pending_valid || self.pending.effective_tick > tick {
            return;
        }
        self.pending_valid = false;
        self.outstanding = None;
        match self.pending.status {
            PathStatus::NewPath => {
                self.path.install(&self.pending);
                self.no_path_answers = 0;
            }
            PathStatus::KeepCurrent => {}
            PathStatus::NoPath => {
                self.path.valid = false;
                self.no_path_answers += 1;
                if self.no_path_answers > self.params.controller.replan.no_path_retries {
                    self.gave_up = true;
                }
            }
        }
    }

    /// The path being followed.
    pub fn path(&self) -> &TrackedPath {
        &self.path
    }

    /// The MPC's output of the last tick (stage and QP wall times among it), when the MPC drove
    /// that tick; `None` with pure pursuit and on ticks holding for a path, so that a consumer
    /// of the timings never counts a stale tick twice.
    pub fn mpc_output(&self) -> Option<&MpcOutput> {
        self.mpc
            .as_ref()
            .filter(|_| self.mpc_engaged)
            .map(|(_, o)| &**o)
    }

    /// Wall time of the last tick's estimator step (EKF, map, tracker) [ns]; a diagnostic for
    /// the deadline report, not part of the deterministic output.
    pub fn estimator_ns(&self) -> u64 {
        self.estimator_ns
    }

    /// Wall time of the last tick's safety supervisor [ns] (diagnostic, not deterministic).
    pub fn supervisor_ns(&self) -> u64 {
        self.supervisor_ns
    }

    /// The safety supervisor.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// True once the controller gave up after `no_path` answers to every retry.
    pub fn gave_up(&self) -> bool {
        self.gave_up
    }

    /// One control tick on `frame`: the path hand-over, the estimator, the plan request, path
    /// following (MPC or baseline), the command's limits, the safety supervisor, then the
    /// outputs.
    pub fn step(&mut self, frame: &SensorFrame, out: &mut TickOutput) -> TickStatus {
        let tick = frame.tick;
        let t_ns = frame.header.sim_time_ns;
        self.apply_pending(tick);
        self.estimate(frame);
        self.request_plan(tick, t_ns, out);
        let cmd = self.follow(tick, t_ns);
        let mut status = if self.path.valid {
            TickStatus::Ok
        } else {
            TickStatus::WaitingForPath
        };
        let (mut a, caught) = self.limit_command(&cmd, tick, t_ns);
        if caught {
            status = TickStatus::NonFiniteCaught;
        }
        self.supervise(&mut a);
        self.count_stuck(&a);
        self.seq += 1;
        out.actuation = a;
        self.write_state(tick, t_ns, a.header.seq, &mut out.state);
        status
    }

    /// The estimator's step (EKF, map, tracker), timed.
    fn estimate(&mut self, frame: &SensorFrame) {
        let t0 = std::time::Instant::now();
        self.estimator.step(frame, &mut self.est);
        self.estimator_ns = t0.elapsed().as_nanos() as u64;
    }

    /// Algorithm 3, controller side: asks for a plan (into `out.request`) when one is due.
    fn request_plan(&mut self, tick: u64, t_ns: u64, out: &mut TickOutput) {
        out.request_ready = false;
        if self.outstanding.is_some() {
            return;
        }
        let Some(reason) = self.replan_reason(tick) else {
            return;
        };
        let id = self.next_request_id;
        self.next_request_id += 1;
        let effective = if self.lockstep {
            tick + self.latency_ticks.max(1)
        } else {
            0
        };
        out.request.header = Header::new(Source::Controller, id - 1, t_ns);
        out.request.request_id = id;
        out.request.tick = tick;
        out.request.effective_tick = effective;
        out.request.reason = reason;
        out.request.ego = self.est.ego;
        out.request.goal = self.goal;
        out.request.map = self.est.map;
        out.request_ready = true;
        self.outstanding = Some((id, effective));
        self.last_request_tick = Some(tick);
        self.requested_map_version = self.est.map.version;
        self.stuck_ticks = 0;
    }

    /// Why a plan is due at `tick` with no request outstanding, if one is.
    fn replan_reason(&mut self, tick: u64) -> Option<ReplanReason> {
        let interval_ok = self
            .last_request_tick
            .is_none_or(|t| tick >= t + self.min_interval_ticks);
        if self.last_request_tick.is_none() {
            // Localised first: the plan starts at the estimate. And the radar has looked
            // long enough for everything in view at the start to be confirmed on the map
            // (a first plan over candidates not yet mapped drives into them).
            let settled =
                self.est.ego.position_std_m <= self.params.controller.replan.initial_position_std_m;
            let first = *self.first_tick.get_or_insert(tick);
            // Looked long enough: no static-looking candidate near the truck is still
            // waiting for its confirmation, or the confirmation age has passed. (A truck
            // that starts at speed cannot stand and look: it plans at once.)
            let e = self.est.ego.pose;
            let mut pending = false;
            self.estimator.map().for_each_static_candidate(
                self.params.controller.supervisor.candidate_min_hits,
                |x, y, r| {
                    pending |= (x - e.x).hypot(y - e.y) - r < INITIAL_LOOK_M;
                },
            );
            let looked = !pending
                || tick >= first + self.initial_look_ticks
                || e.speed.abs() >= crate::mpc::STANDING_SPEED_MPS;
            ((settled && looked) || tick >= first + self.initial_wait_ticks)
                .then_some(ReplanReason::Initial)
        } else if !interval_ok || self.gave_up {
            None
        } else if self.no_path_answers > 0
            && !self.path.valid
            && tick
                >= self.last_request_tick.unwrap_or(0)
                    + (self.params.controller.replan.no_path_retry_s
                        * self.params.controller.rate_hz)
                        .round() as u64
        {
            // No path: ask again from where the truck stands (the map may have grown).
            Some(ReplanReason::Stuck)
        } else if self.est.map.version != self.requested_map_version {
            Some(ReplanReason::MapChanged)
        } else if self.path.valid
            && self
                .path
                .lateral_error(self.est.ego.pose.x, self.est.ego.pose.y)
                .abs()
                > self.params.controller.replan.off_path_m
        {
            Some(ReplanReason::OffPath)
        } else if self.path.valid && self.stuck_ticks >= self.stuck_limit_ticks {
            Some(ReplanReason::Stuck)
        } else {
            None
        }
    }

    /// Path following: the MPC's command (or the hold while there is no path), or the
    /// baseline's.
    fn follow(&mut self, tick: u64, t_ns: u64) -> FollowCommand {
        match &mut self.mpc {
            None => self.follower.step(&self.est.ego, &mut self.path),
            Some((mpc, mout)) => {
                if self.path.valid {
                    let p = self.est.ego.pose;
                    if !self.mpc_engaged {
                        // Taking over from the hold: the cruise set point starts at the
                        // current speed (not at the hold's 0, which the vRef rate limit would
                        // turn into seconds of braking from speed; the MPC keeps it on its
                        // direction segment's side of zero) and the steering where the wheels
                        // are.
                        let seed = Actuation {
                            vref_mps: p.speed,
                            curvature_demand_1pm: self.est.ego.curvature,
                            ..Default::default()
                        };
                        mpc.set_last_command(&seed, 0.0, 0.0);
                        self.mpc_engaged = true;
                    }
                    self.path.update_nearest(p.x, p.y);
                    let inp = MpcInput {
                        estimate: self.est.ego,
                        path: &self.path.msg,
                        map: &self.est.map,
                        tracks: &self.est.tracks,
                        tick,
                        time_s: t_ns as f64 * 1e-9,
                    };
                    mpc.step(&inp, mout);
                    // The MPC moved on past a cusp: so does the followed path's nearest point
                    // (its lateral error, the off-path re-plan and the supervisor use it). The
                    // followed path counts a cusp point by the sign of its speed, which may be
                    // a rounding error's: it steps on to the MPC's direction.
                    let seg = mpc.segment();
                    let d = f64::from(seg.dir);
                    let hi = seg.hi.min(self.path.len().saturating_sub(1));
                    self.path.nearest = self.path.nearest.max(seg.lo.min(hi));
                    while self.path.nearest < hi && self.path.direction(self.path.nearest) != d {
                        self.path.nearest += 1;
                    }
                    self.mpc_methods = mout.methods[..mout.method_count]
                        .iter()
                        .filter_map(|m| m.method)
                        .fold(0, |mask, m| mask | 1 << (m as u32 - 1));
                    FollowCommand {
                        vref_mps: mout.actuation.vref_mps,
                        brake_demand_mps2: mout.actuation.brake_demand_mps2,
                        curvature_demand_1pm: mout.actuation.curvature_demand_1pm,
                        mode: mout.actuation.mode,
                    }
                } else {
                    // No path yet: hold still (the same hold as the baseline's).
                    self.mpc_engaged = false;
                    self.mpc_methods = 0;
                    self.follower.step(&self.est.ego, &mut self.path)
                }
            }
        }
    }

    /// The command within the vehicle's limits: ranges, the steering rate, a non-finite
    /// command caught (true) and replaced by a controlled stop, and the hold after giving up.
    fn limit_command(&self, cmd: &FollowCommand, tick: u64, t_ns: u64) -> (Actuation, bool) {
        let mut caught = false;
        let v = &self.params.vehicle;
        let dt = 1.0 / self.params.controller.rate_hz;
        let mut a = Actuation {
            header: Header::new(Source::Controller, self.seq, t_ns),
            tick,
            vref_mps: cmd.vref_mps.clamp(v.min_speed_mps, v.max_speed_mps),
            brake_demand_mps2: cmd.brake_demand_mps2.clamp(0.0, v.max_brake_demand_mps2),
            curvature_demand_1pm: cmd.curvature_demand_1pm,
            mode: cmd.mode,
        };
        // Rate-limit the curvature demand to what the steering can follow.
        let dc = v.max_curvature_rate_1pms * dt;
        a.curvature_demand_1pm = a
            .curvature_demand_1pm
            .clamp(self.last_curvature - dc, self.last_curvature + dc)
            .clamp(-v.max_curvature_1pm, v.max_curvature_1pm);
        if !(a.vref_mps.is_finite()
            && a.brake_demand_mps2.is_finite()
            && a.curvature_demand_1pm.is_finite())
        {
            a.vref_mps = 0.0;
            a.brake_demand_mps2 = 2.0_f64.min(v.max_brake_demand_mps2);
            a.curvature_demand_1pm = if self.last_curvature.is_finite() {
                self.last_curvature
            } else {
                0.0
            };
            a.mode = ActuationMode::ControlledStop;
            caught = true;
        }
        if self.gave_up {
            // No path after every retry: hold still, and say so once standing.
            a.vref_mps = 0.0;
            a.brake_demand_mps2 = self
                .params
                .controller
                .supervisor
                .comfort_decel_mps2
                .min(v.max_brake_demand_mps2);
            a.mode = if self.est.ego.pose.speed.abs() < crate::supervisor::STANDING_MPS {
                ActuationMode::NoPath
            } else {
                ActuationMode::ControlledStop
            };
        }
        (a, caught)
    }

    /// The safety supervisor, timed: the last word on the command `a`; the MPC is told a
    /// command it did not choose.
    fn supervise(&mut self, a: &mut Actuation) {
        let t_sup = std::time::Instant::now();
        let mpc_step_s = self.params.controller.mpc.sample_time_s;
        let prediction = engaged_prediction(&self.mpc, self.mpc_engaged);
        let e = &self.est.ego.pose;
        let sin = SupervisorInput {
            x: e.x,
            y: e.y,
            heading: e.heading,
            speed: e.speed,
            curvature: self.est.ego.curvature,
            prediction,
            mpc_step_s,
            path: &self.path,
            map: &self.est.map,
            tracks: &self.est.tracks,
        };
        let min_hits = self.params.controller.supervisor.candidate_min_hits;
        let map_builder = self.estimator.map();
        let overridden = self.supervisor.step(
            &sin,
            |f| map_builder.for_each_static_candidate(min_hits, f),
            a,
        ) != SupervisorReason::None;
        if overridden {
            if let Some((mpc, _)) = &mut self.mpc {
                // The MPC's next tick starts from the command that was really sent, and its
                // model of the cruise controller's integral and the brake is advanced with that
                // command, not its own (after a 6 s evasion at 2.5 m/s the MPC's integral had
                // run far negative: it predicted the truck would reverse with vRef 0 and the
                // truck stood through 73 re-plans, tuning field gen_9501_0452).
                mpc.command_applied(a);
            }
        }
        self.supervisor_ns = t_sup.elapsed().as_nanos() as u64;
    }

    /// The command's curvature (the next tick's steering-rate limit) and the count of ticks
    /// standing still away from the goal (the `Stuck` re-plan).
    fn count_stuck(&mut self, a: &Actuation) {
        self.last_curvature = a.curvature_demand_1pm;
        let p = self.est.ego.pose;
        let standing = p.speed.abs() < crate::mpc::STANDING_SPEED_MPS;
        // Not arrived: outside the goal's position or heading tolerance (a truck that stopped
        // 1.2 m short of a 1 m tolerance must approach again, not wait for the timeout).
        let g = &self.params.controller.goal;
        let away = (p.x - self.goal.x).hypot(p.y - self.goal.y) > g.position_m
            || ipc_types::geometry::wrap_angle(p.heading - self.goal.heading).abs() > g.heading_rad;
        self.stuck_ticks = if standing && away {
            self.stuck_ticks + 1
        } else {
            0
        };
    }

    /// What the controller believes, for the evaluation side.
    fn write_state(&self, tick: u64, t_ns: u64, seq: u64, st: &mut ControllerState) {
        st.header = Header::new(Source::Controller, seq, t_ns);
        st.tick = tick;
        self.est.write_state(st);
        st.path_request_id = if self.path.valid {
            self.path.msg.request_id
        } else {
            0
        };
        st.lateral_error_m = if self.path.valid {
            self.path
                .lateral_error(self.est.ego.pose.x, self.est.ego.pose.y)
        } else {
            0.0
        };
        st.mpc_methods = self.mpc_methods;
        st.map = self.est.map;
        st.supervisor = *self.supervisor.state();
        // The prediction the supervisor checked this tick (`supervise`): the MPC's, when it
        // drove and solved this tick; empty after a tick it did not solve.
        let pred = &mut st.prediction;
        let from = engaged_prediction(&self.mpc, self.mpc_engaged);
        if from.is_empty() {
            pred.clear();
        } else {
            let n = from.len().min(MAX_PREDICTION_POINTS);
            for (to, p) in pred.points[..n].iter_mut().zip(&from[..n]) {
                *to = Pose {
                    x: p.x,
                    y: p.y,
                    heading: p.heading,
                    speed: p.speed,
                };
            }
            pred.count = n as u32;
            pred.step_s = self.params.controller.mpc.sample_time_s;
        }
    }
}
