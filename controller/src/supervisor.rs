//! The safety supervisor: the last line of defence at the end of the controller's tick (DESIGN.md
//! "Defence in depth"; the role Autoware's autonomous emergency braking and predicted-path checker
//! play).
//!
//! Every tick it takes the command the controller chose and the trajectory the truck will drive
//! with it (the MPC's prediction, or, without one, the followed path ahead at the speed the
//! command gives; for a truck off that path by more than [`OFF_PATH_M`] or [`OFF_PATH_RAD`],
//! or without one, its command held: the curvature demand reached as (2.10)), samples it every [`SAMPLE_S`] over the braking horizon, and checks the exact
//! footprint rectangle ([`Footprint::circle_clearance`], not the MPC's covering circles) against
//! everything known:
//! - the mapped static obstacles,
//! - unconfirmed static candidate detections (what the radar saw but the map has not yet
//!   confirmed),
//! - the moving-obstacle tracks, each predicted with its motion model (3.11–3.13) to the
//!   sample's time.
//!
//! The braking horizon is the time to stop at `comfort_decel_mps2` plus the actuator lags and
//! `horizon_extra_s` (at most `max_horizon_s`): a hit further away leaves the controller (and a
//! re-plan) time to resolve it. When a hit is predicted, the supervisor tries stops of rising
//! deceleration (comfort, half-way, emergency), each along the same trajectory's geometry at the
//! braking speed profile, and commands the gentlest one whose footprint stays clear of every
//! hit, or the emergency stop when none does (`vRef` 0, the brake demand, the controller's own
//! curvature demand, mode [`ActuationMode::SupervisorStop`]). A stop, once started, is held until
//! the truck stands; from then on the supervisor releases as soon as the controller's trajectory
//! is clear again, else it keeps holding (and the controller's `Stuck` re-plan asks for a path
//! from where the truck stands).
//!
//! **Evasion.** A stop does not help a truck that a track will run into where it stands (a
//! crosser whose line passes through the standing truck). A standing truck looks
//! `evade_look_s` ahead for such a track; when one is predicted, the supervisor checks
//! evasions: first the two straight ones, forward and back (curvature demand 0), then, when
//! neither is clear, four arcs (forward and back, at full left and full right curvature). Each
//! is driven from standstill at [`EVADE_ACCEL_MPS2`] up to `evade_speed_mps` over the
//! look-ahead, with the truck's curvature following its demand as the steering of 2.3 does (lag
//! `t_steer_s`, rate `max_curvature_rate_1pms`, from the curvature it has now), and then stopped
//! at the comfort deceleration; it is checked against every known obstacle (tracks at their
//! predicted place). Of the clear evasions the supervisor drives the first by: the map's bounds
//! (keeps the footprint [`EVADE_BOUND_MARGIN_M`] inside them, then [`EVADE_BOUND_INSIDE_M`],
//! then the rest: a truck evaded off the map gets no path from the planner, but that is still
//! better than being hit); then where it ends (no track runs into the truck standing there
//! within another look-ahead: fleeing along a faster track's line only delays the hit); then
//! the larger clearance to the tracks (vRef ±`evade_speed_mps`, its curvature demand, mode
//! [`ActuationMode::SupervisorEvade`]). It
//! evades until the pose where the truck would stop is no longer threatened, then stops as
//! above; when no evasion is clear it stands (counted in `evasion_blocked_ticks`). An evasion
//! that neither ends out of the tracks' way nor gets the truck, anywhere along it, to a stop
//! out of their way (`Supervisor::escapes`: a track faster than the truck on its own line)
//! only delays the hit: a standing truck begins one only with [`EVADE_BEGIN_S`] to go, and
//! one under way is given up while the truck, stopping, would still stand [`EVADE_STAND_S`]
//! before the track reaches it (a truck hit while moving, or after standing under 0.5 s, is
//! at fault; the delay gains nothing when the track comes on anyway).
//!
//! # Memory allocation
//! None after [`Supervisor::new`]: the trajectory and the nearby obstacles live in fixed-size
//! arrays ([`MAX_SAMPLES`] samples, [`MAX_NEAR`] obstacles: more are counted in
//! [`Supervisor::near_overflow`] and the nearest kept).

use crate::mpc::PredictedPoint;
use crate::path::TrackedPath;
use config::{Params, SupervisorParams};
use heapless::Vec as HVec;
use ipc_types::geometry::Footprint;
use ipc_types::{
    Actuation, ActuationMode, MapSnapshot, MotionModel, SupervisorReason, SupervisorState,
    TrackList,
};

/// Time between two checked samples of the trajectory [s].
pub const SAMPLE_S: f64 = 0.05;
/// Samples of the checked trajectory (covers 12 s, the largest `max_horizon_s`).
pub const MAX_SAMPLES: usize = 241;
/// Obstacles near enough to be checked (static, candidates and tracks together).
pub const MAX_NEAR: usize = 32;
/// Speed under which the truck counts as standing [m/s].
pub const STANDING_MPS: f64 = 0.1;
/// Acceleration an evasion is checked with (the cruise controller's PI loop from standstill is
/// slower than the powertrain's 1.5 m/s²; tracks are checked against this nominal motion, static
/// obstacles along the whole line to where it would stop) [m/s²].
pub const EVADE_ACCEL_MPS2: f64 = 0.6;
/// Evasions that keep the footprint this far inside the map's bounds come first (the planner
/// keeps its covering circles `accept_clearance_m` inside them) [m].
pub const EVADE_BOUND_MARGIN_M: f64 = 1.0;
/// Next come evasions that keep the footprint this far inside the map (the truck drives a
/// little off the checked line; the planner plans from a footprint inside the map) [m].
pub const EVADE_BOUND_INSIDE_M: f64 = 0.3;
/// An evasion ends once the truck's stop is clear of every track by this much more than
/// `moving_margin_m` [m].
pub const EVADE_RELEASE_BUFFER_M: f64 = 0.5;

/// Without an MPC prediction, a truck farther than this across its followed path is checked
/// along its command held rather than along the path [m].
pub const OFF_PATH_M: f64 = 1.0;
/// An evasion that only delays a track's hit (see `Supervisor::escapes`) is given up while the
/// truck can still stand this long before it [s] (twice the 0.5 s a standing truck needs for a
/// hit not to be its fault).
pub const EVADE_STAND_S: f64 = 1.0;
/// A standing truck begins an evasion that only delays a track's hit only when the track is
/// this far off [s] (the evasion must have time to help before it is given up).
pub const EVADE_BEGIN_S: f64 = 2.0;
/// Along an evasion, the points where `Supervisor::escapes` tries a stop are this far apart
/// [s].
pub const ESCAPE_STEP_S: f64 = 0.5;
/// `Supervisor::escapes` follows an evasion this many look-aheads on (an evasion goes on for
/// as long as its stop would be threatened and it stays clear, often longer than one).
pub const ESCAPE_LOOKS: f64 = 2.0;
/// … or with its heading this far from the path's [rad].
pub const OFF_PATH_RAD: f64 = 0.35;

/// One checked sample: pose, time and arc length along the trajectory.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    t: f64,
    s: f64,
    x: f64,
    y: f64,
    /// sin and cos of the heading, once per sample.
    sin: f64,
    cos: f64,
}

impl Sample {
    fn new(t: f64, s: f64, x: f64, y: f64, heading: f64) -> Self {
        let (sin, cos) = heading.sin_cos();
        Self {
            t,
            s,
            x,
            y,
            sin,
            cos,
        }
    }
}

/// Pose and curvature along a checked evasion.
#[derive(Debug, Clone, Copy)]
struct EvadePose {
    x: f64,
    y: f64,
    psi: f64,
    c: f64,
}

impl EvadePose {
    /// The truck's pose and curvature now (0 when the estimate's curvature is not finite).
    fn now(inp: &SupervisorInput<'_>) -> Self {
        EvadePose {
            x: inp.x,
            y: inp.y,
            psi: inp.heading,
            c: if inp.curvature.is_finite() {
                inp.curvature
            } else {
                0.0
            },
        }
    }

    /// The pose as a checked sample `s` metres along.
    fn sample(&self, s: f64) -> Sample {
        Sample::new(0.0, s, self.x, self.y, self.psi)
    }
}

/// An obstacle near the trajectory.
#[derive(Debug, Clone, Copy)]
struct Near {
    x: f64,
    y: f64,
    r: f64,
    /// Distance from the truck to the centre, for keeping the nearest on overflow.
    d: f64,
    kind: SupervisorReason,
    /// Track motion (zero for static ones): speed, heading, turn rate, model.
    v: f64,
    heading: f64,
    turn_rate: f64,
    model: MotionModel,
    /// Margin-reduced clearance now (sample 0), see [`Supervisor::is_hit`].
    c0: f64,
}

impl Near {
    /// Centre at time `t` from now (3.11–3.13).
    fn at(&self, t: f64) -> (f64, f64) {
        if self.kind != SupervisorReason::Moving || self.model == MotionModel::ConstantPosition {
            return (self.x, self.y);
        }
        let w = if self.model == MotionModel::CoordinatedTurn {
            self.turn_rate
        } else {
            0.0
        };
        if w.abs() < 1e-6 {
            let (s, c) = self.heading.sin_cos();
            (self.x + self.v * c * t, self.y + self.v * s * t)
        } else {
            let h1 = self.heading + w * t;
            (
                self.x + self.v / w * (h1.sin() - self.heading.sin()),
                self.y - self.v / w * (h1.cos() - self.heading.cos()),
            )
        }
    }
}

/// What the truck is doing and what it knows, for one check.
pub struct SupervisorInput<'a> {
    /// Estimated pose (speed signed: negative in reverse).
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Curvature [1/m] (the estimate's; where an evasion's steering starts from).
    pub curvature: f64,
    /// The MPC's prediction of this tick (step 0 = now, `mpc_step_s` apart), or empty.
    pub prediction: &'a [PredictedPoint],
    /// Step of `prediction` [s].
    pub mpc_step_s: f64,
    /// The followed path (used when there is no prediction).
    pub path: &'a TrackedPath,
    /// Mapped static obstacles.
    pub map: &'a MapSnapshot,
    /// Moving-obstacle tracks.
    pub tracks: &'a TrackList,
}

/// The safety supervisor (see the module doc).
#[derive(Debug, Clone)]
pub struct Supervisor {
    p: SupervisorParams,
    footprint: Footprint,
    reach_pad: f64,
    lag_s: f64,
    max_decel: f64,
    samples: [Sample; MAX_SAMPLES],
    n_samples: usize,
    near: HVec<Near, MAX_NEAR>,
    /// The stop being held (`None`: not intervening).
    holding: SupervisorReason,
    hold_decel: f64,
    /// Direction of the evasion being driven (+1 forward, −1 back, 0 none).
    evading: f64,
    /// Curvature demand of the evasion being driven [1/m].
    evade_kappa: f64,
    /// Steering of 2.3 for the evasion check: lag T_steer [s], rate limit [1/(m s)], largest
    /// curvature [1/m].
    t_steer: f64,
    kappa_rate: f64,
    kappa_max: f64,
    /// Controller period: a command reaches the plant one period later [s].
    period_s: f64,
    /// The map's bounds `[x_min, x_max, y_min, y_max]` evasions are ranked by (none: no
    /// bound, see [`Self::set_bounds`]).
    bounds: Option<[f64; 4]>,
    state: SupervisorState,
    near_overflow: u64,
}

impl Supervisor {
    /// Set-up from the controller's parameters.
    ///
    /// # Memory allocation
    /// None beyond the value itself (about 12 kB of fixed arrays).
    pub fn new(params: &Params) -> Self {
        let v = &params.vehicle;
        let footprint = v.footprint();
        Self {
            p: params.controller.supervisor.clone(),
            reach_pad: footprint.centre_offset().abs() + footprint.bounding_radius(),
            footprint,
            // The command reaches the plant one period later; the brake builds up with T_b.
            lag_s: 1.0 / params.controller.rate_hz + v.t_b_s,
            max_decel: params
                .controller
                .supervisor
                .emergency_decel_mps2
                .min(v.max_brake_demand_mps2),
            samples: [Sample::default(); MAX_SAMPLES],
            n_samples: 0,
            near: HVec::new(),
            holding: SupervisorReason::None,
            hold_decel: 0.0,
            evading: 0.0,
            evade_kappa: 0.0,
            t_steer: v.t_steer_s.max(1e-3),
            kappa_rate: v.max_curvature_rate_1pms,
            kappa_max: v.max_curvature_1pm,
            period_s: 1.0 / params.controller.rate_hz,
            bounds: None,
            state: SupervisorState {
                time_to_hit_s: f64::INFINITY,
                min_predicted_clearance_m: f64::INFINITY,
                ..Default::default()
            },
            near_overflow: 0,
        }
    }

    /// The map's bounds `[x_min, x_max, y_min, y_max]`: evasions that keep the footprint
    /// [`EVADE_BOUND_MARGIN_M`] inside them (or no closer than where it starts) come first.
    pub fn set_bounds(&mut self, b: [f64; 4]) {
        self.bounds = Some(b);
    }

    /// Clearance of the footprint at `pose` inside the map's bounds (infinite without them).
    fn bound_clearance(&self, pose: &Sample) -> f64 {
        self.bounds.map_or(f64::INFINITY, |b| {
            self.footprint
                .box_clearance_sc(pose.x, pose.y, pose.sin, pose.cos, b)
        })
    }

    /// The state after the last [`Self::step`].
    pub fn state(&self) -> &SupervisorState {
        &self.state
    }

    /// Ticks on which more obstacles were near than [`MAX_NEAR`] (the nearest were checked).
    pub fn near_overflow(&self) -> u64 {
        self.near_overflow
    }

    /// Checks `cmd` (the controller's command, already limited) and overrides it with a stop
    /// when a hit is predicted; `candidates` calls its argument with `(x, y, radius)` for each
    /// unconfirmed static candidate. Returns the reason of the override (`None`: `cmd` left as
    /// it was).
    pub fn step(
        &mut self,
        inp: &SupervisorInput<'_>,
        candidates: impl FnOnce(&mut dyn FnMut(f64, f64, f64)),
        cmd: &mut Actuation,
    ) -> SupervisorReason {
        let st = &mut self.state;
        st.active = SupervisorReason::None;
        st.time_to_hit_s = f64::INFINITY;
        st.min_predicted_clearance_m = f64::INFINITY;
        st.stop_decel_mps2 = 0.0;
        let finite = [inp.x, inp.y, inp.heading, inp.speed]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            // Nothing to check against; the tick's own non-finite guard stops the truck.
            self.holding = SupervisorReason::None;
            return SupervisorReason::None;
        }
        let v0 = inp.speed.abs();
        // Sized by the fastest the truck is or is about to be (a standing truck that is told
        // to drive off looks as far as it would need to stop from the speed it will reach).
        let v_plan = inp
            .prediction
            .iter()
            .fold(v0.max(cmd.vref_mps.abs()), |m, q| m.max(q.speed.abs()));
        let horizon = (self.lag_s + v_plan / self.p.comfort_decel_mps2 + self.p.horizon_extra_s)
            .min(self.p.max_horizon_s);
        self.build_trajectory(inp, cmd, horizon);
        let standing = v0 < STANDING_MPS;
        let may_evade =
            self.p.enabled && self.p.evade_speed_mps > 0.0 && (standing || self.evading != 0.0);
        let (look, reach) = if may_evade {
            let ve = self.p.evade_speed_mps;
            (
                self.p.evade_look_s,
                ve * self.p.evade_look_s + ve * ve / (2.0 * self.p.comfort_decel_mps2) + 1.0,
            )
        } else {
            (0.0, 0.0)
        };
        self.collect_near(inp, candidates, look, reach);
        let hit = self.first_hit();
        if may_evade {
            if let Some(r) = self.evade(inp, cmd) {
                return r;
            }
        }

        if self.holding != SupervisorReason::None && standing && hit.is_none() {
            // Stopped, and the controller's trajectory is clear again: release.
            self.holding = SupervisorReason::None;
        }
        let reason = match (hit, self.holding) {
            (Some((k, kind)), SupervisorReason::None) => {
                let t = self.samples[k].t;
                self.state.time_to_hit_s = t;
                if !self.p.enabled {
                    self.state.predicted_while_disabled += 1;
                    return SupervisorReason::None;
                }
                let decel = self.choose_decel(k, v0);
                if cmd.brake_demand_mps2 >= decel - 1e-9 && cmd.vref_mps.abs() <= v0 + 0.05 {
                    // The controller already commands a stop at least this strong (the MPC's
                    // controlled stop): nothing to override.
                    return SupervisorReason::None;
                }
                self.hold_decel = decel;
                self.holding = kind;
                self.state.interventions += 1;
                self.state.by_reason[kind.index()] += 1;
                kind
            }
            (hit, held) if held != SupervisorReason::None => {
                if let Some((k, _)) = hit {
                    self.state.time_to_hit_s = self.samples[k].t;
                    // A new hit nearer than the held stop allows: brake harder.
                    let d = self.choose_decel(k, v0);
                    self.hold_decel = self.hold_decel.max(d);
                }
                held
            }
            _ => SupervisorReason::None,
        };
        if reason == SupervisorReason::None {
            return reason;
        }
        // The stop: vRef 0, the brake, the controller's own steering (it keeps the truck on
        // the trajectory whose geometry the stop was checked along).
        let decel = if standing {
            self.p.comfort_decel_mps2.min(self.max_decel)
        } else {
            self.hold_decel
        };
        if cmd.brake_demand_mps2 >= decel - 1e-9 && cmd.vref_mps.abs() <= v0 + 0.05 {
            // The controller's own stop is at least as strong: it goes out as it is.
            return SupervisorReason::None;
        }
        cmd.vref_mps = 0.0;
        cmd.brake_demand_mps2 = decel;
        cmd.mode = ActuationMode::SupervisorStop;
        self.state.active = reason;
        self.state.stop_decel_mps2 = decel;
        reason
    }

    /// Samples the trajectory the truck will drive under `cmd` over `horizon` seconds.
    fn build_trajectory(&mut self, inp: &SupervisorInput<'_>, cmd: &Actuation, horizon: f64) {
        let n = ((horizon / SAMPLE_S).ceil() as usize + 1).min(MAX_SAMPLES);
        let pred = inp.prediction;
        let h = inp.mpc_step_s;
        if pred.len() >= 2 && h > 0.0 {
            // The MPC's prediction, interpolated; beyond its end, straight on at its last speed.
            let mut s = 0.0;
            let mut prev = (inp.x, inp.y);
            for k in 0..n {
                let t = k as f64 * SAMPLE_S;
                let f = t / h;
                let i = (f.floor() as usize).min(pred.len() - 1);
                let (x, y, heading) = if i + 1 < pred.len() {
                    let a = &pred[i];
                    let b = &pred[i + 1];
                    let w = f - i as f64;
                    let dh = ipc_types::geometry::wrap_angle(b.heading - a.heading);
                    (
                        a.x + w * (b.x - a.x),
                        a.y + w * (b.y - a.y),
                        a.heading + w * dh,
                    )
                } else {
                    let a = &pred[pred.len() - 1];
                    let dt = t - (pred.len() - 1) as f64 * h;
                    let (sn, cs) = a.heading.sin_cos();
                    (a.x + a.speed * cs * dt, a.y + a.speed * sn * dt, a.heading)
                };
                s += (x - prev.0).hypot(y - prev.1);
                prev = (x, y);
                self.samples[k] = Sample::new(t, s, x, y, heading);
            }
            self.n_samples = n;
            return;
        }
        // No prediction: along the followed path ahead (the baseline follows it), at the speed
        // the command gives (towards vRef at the powertrain's rate, or braking), up to the end
        // of the current segment (a cusp or the goal, where the truck stops). A truck off that
        // path (more than [`OFF_PATH_M`] across it or [`OFF_PATH_RAD`] from its heading) or
        // without one drives the command it has: its curvature demand held, reached as
        // (2.10) from the curvature now (a pure-pursuit truck 4.4 m off its path after a goal
        // overshoot swept into an obstacle the path kept clear of; report field
        // gen_20001_0402 of session 13, pure pursuit, 0 interventions).
        let mut v = inp.speed.abs();
        let vref = cmd.vref_mps.abs();
        let brake = cmd.brake_demand_mps2.max(0.0);
        let path = inp.path;
        let usable = path.valid && path.len() >= 2;
        let (mut i, end) = if usable {
            let i = path.nearest.min(path.len() - 1);
            (i, path.segment_end(i))
        } else {
            (0, 0)
        };
        let follow = usable && {
            let q = path.point(i);
            let (sn, cs) = q.heading.sin_cos();
            let across = -(inp.x - q.x) * sn + (inp.y - q.y) * cs;
            across.abs() <= OFF_PATH_M
                && ipc_types::geometry::wrap_angle(inp.heading - q.heading).abs() <= OFF_PATH_RAD
        };
        let dir = if cmd.vref_mps < 0.0 || (cmd.vref_mps == 0.0 && inp.speed < 0.0) {
            -1.0
        } else {
            1.0
        };
        let mut held = EvadePose::now(inp);
        let s0 = if usable { path.s[i] } else { 0.0 };
        let mut s = 0.0;
        let mut s_prev = 0.0;
        for k in 0..n {
            let t = k as f64 * SAMPLE_S;
            let (x, y, heading) = if follow {
                while i < end && path.s[i + 1] - s0 <= s {
                    i += 1;
                }
                if i >= end {
                    let q = path.point(end);
                    (q.x, q.y, q.heading)
                } else {
                    let a = path.point(i);
                    let b = path.point(i + 1);
                    let ds = (path.s[i + 1] - path.s[i]).max(1e-9);
                    let w = ((s - (path.s[i] - s0)) / ds).clamp(0.0, 1.0);
                    let dh = ipc_types::geometry::wrap_angle(b.heading - a.heading);
                    (
                        a.x + w * (b.x - a.x),
                        a.y + w * (b.y - a.y),
                        a.heading + w * dh,
                    )
                }
            } else {
                if k > 0 {
                    let kappa = cmd.curvature_demand_1pm;
                    self.advance_evasion(&mut held, dir, kappa, s - s_prev, SAMPLE_S, t);
                }
                (held.x, held.y, held.psi)
            };
            s_prev = s;
            self.samples[k] = Sample::new(t, s, x, y, heading);
            let a = if brake > 0.0 || vref < v {
                -(brake.max(0.5))
            } else {
                (vref - v).min(1.0)
            };
            v = (v + a * SAMPLE_S).max(0.0);
            s += v * SAMPLE_S;
        }
        self.n_samples = n;
    }

    /// The obstacles that the trajectory can reach within the horizon (and, for an evasion,
    /// those within `reach_min` of the truck, tracks moving for `look_min` seconds).
    fn collect_near(
        &mut self,
        inp: &SupervisorInput<'_>,
        candidates: impl FnOnce(&mut dyn FnMut(f64, f64, f64)),
        look_min: f64,
        reach_min: f64,
    ) {
        self.near.clear();
        let travel = self.samples[self.n_samples - 1].s.max(reach_min);
        let horizon = self.samples[self.n_samples - 1].t.max(look_min);
        let (x0, y0) = (inp.x, inp.y);
        let reach = travel + self.reach_pad;
        let mut overflow = false;
        let mut push = |near: &mut HVec<Near, MAX_NEAR>, o: Near| {
            if let Err(o) = near.push(o) {
                overflow = true;
                // Keep the nearest: replace the farthest when this one is nearer.
                let (fi, fd) =
                    near.iter()
                        .enumerate()
                        .fold((0, f64::NEG_INFINITY), |acc, (i, n)| {
                            if n.d > acc.1 {
                                (i, n.d)
                            } else {
                                acc
                            }
                        });
                if o.d < fd {
                    near[fi] = o;
                }
            }
        };
        let margin = self.p.static_margin_m;
        let stat = |x: f64, y: f64, r: f64, kind| Near {
            x,
            y,
            r,
            d: (x - x0).hypot(y - y0) - r,
            kind,
            v: 0.0,
            heading: 0.0,
            turn_rate: 0.0,
            model: MotionModel::ConstantPosition,
            c0: f64::INFINITY,
        };
        for o in inp.map.obstacles() {
            let n = stat(o.x, o.y, o.radius, SupervisorReason::Static);
            if n.d <= reach + margin {
                push(&mut self.near, n);
            }
        }
        {
            let near = &mut self.near;
            let map = inp.map;
            let mut f = |x: f64, y: f64, r: f64| {
                if !(x.is_finite() && y.is_finite() && r.is_finite()) {
                    return;
                }
                // A candidate that is a mapped obstacle seen again adds nothing.
                let known = map
                    .obstacles()
                    .iter()
                    .any(|o| (o.x - x).hypot(o.y - y) + r <= o.radius + 0.2);
                let n = stat(x, y, r, SupervisorReason::Candidate);
                if !known && n.d <= reach + margin {
                    push(near, n);
                }
            };
            candidates(&mut f);
        }
        for t in inp.tracks.tracks() {
            let travel_obstacle = t.speed.abs() * horizon;
            let n = Near {
                x: t.x,
                y: t.y,
                r: t.radius,
                d: (t.x - x0).hypot(t.y - y0) - t.radius,
                kind: SupervisorReason::Moving,
                v: t.speed,
                heading: t.heading,
                turn_rate: t.turn_rate,
                model: t.model,
                c0: f64::INFINITY,
            };
            let finite = [t.x, t.y, t.radius, t.speed, t.heading, t.turn_rate]
                .iter()
                .all(|v| v.is_finite());
            if finite && n.d <= reach + travel_obstacle + self.p.moving_margin_m {
                push(&mut self.near, n);
            }
        }
        if overflow {
            self.near_overflow += 1;
        }
    }

    /// Evasion (see the module doc): `Some` when it commands one this tick.
    fn evade(
        &mut self,
        inp: &SupervisorInput<'_>,
        cmd: &mut Actuation,
    ) -> Option<SupervisorReason> {
        if !self.near.iter().any(|o| o.kind == SupervisorReason::Moving) {
            if self.evading != 0.0 {
                self.stop_evading();
            }
            return None;
        }
        let v_signed = inp.speed;
        // Hysteresis: an evasion under way goes on until the stop is clear by a further
        // [`EVADE_RELEASE_BUFFER_M`] (a track's prediction a few seconds ahead is off by tenths
        // of a metre; ended at the bare margin, the truck stopped where the track then hit it).
        let buffer = if self.evading != 0.0 {
            EVADE_RELEASE_BUFFER_M
        } else {
            0.0
        };
        let Some(t_threat) = self.threatened(inp, v_signed, buffer) else {
            if self.evading != 0.0 {
                self.stop_evading();
            }
            return None;
        };
        // An evasion under way keeps its direction and curvature; a new one tries back, then
        // forward, straight, and the four arcs when neither is clear inside the map and out of
        // the tracks' way where it ends. Ranked by the map's bounds (keeps
        // `EVADE_BOUND_MARGIN_M`; keeps the footprint inside the map; leaves it: the planner has
        // no path from there, but a collision is worse), then by where it ends (out of every
        // track's way for another look-ahead first; an evasion under way goes on while its
        // stop would be threatened, so this only orders them), then by the clearance to the
        // tracks.
        let k = self.kappa_max;
        let under_way = [(self.evading, self.evade_kappa)];
        let straight = [(-1.0, 0.0), (1.0, 0.0)];
        let arcs = [(-1.0, k), (-1.0, -k), (1.0, k), (1.0, -k)];
        let sets: [&[(f64, f64)]; 2] = if self.evading != 0.0 {
            [&under_way, &[]]
        } else {
            [&straight, &arcs]
        };
        let mut best: Option<(f64, f64, f64)> = None;
        let mut best_tier = u8::MAX;
        let mut later: Option<(f64, f64, f64)> = None;
        for set in sets {
            for &(dir, kappa) in set {
                match self.evasion_clear(inp, dir, kappa, v_signed) {
                    Ok((c, tier)) => {
                        if tier < best_tier
                            || (tier == best_tier && best.is_none_or(|(_, _, b)| c > b))
                        {
                            best = Some((dir, kappa, c));
                            best_tier = tier;
                        }
                    }
                    Err(t_hit) => {
                        if later.is_none_or(|(_, _, t)| t_hit > t) {
                            later = Some((dir, kappa, t_hit));
                        }
                    }
                }
            }
            if best_tier == 0 {
                break;
            }
        }
        // An evasion that does not end out of the tracks' way (an odd tier) only delays the
        // hit, and so does one under way that is no longer clear: it is driven only while the
        // truck, stopping from it, would still stand [`EVADE_STAND_S`] before the track reaches
        // where it stands; a standing truck begins one only with [`EVADE_BEGIN_S`] to go.
        let t_stop = self.lag_s + v_signed.abs() / self.p.comfort_decel_mps2.min(self.max_decel);
        let delay_ok = if self.evading != 0.0 {
            t_threat >= t_stop + EVADE_STAND_S
        } else {
            t_threat >= EVADE_BEGIN_S
        };
        if !delay_ok && best_tier % 2 == 1 {
            if let Some((dir, kappa, _)) = best {
                if !self.escapes(inp, dir, kappa, v_signed) {
                    best = None;
                }
            }
        }
        // No clear evasion: one already under way goes on while it meets the track later than
        // stopping where the truck would stand does (the lesser harm).
        if best.is_none() && self.evading != 0.0 && delay_ok {
            if let Some((dir, kappa, t_hit)) = later {
                if t_hit > t_threat + 0.5 {
                    best = Some((dir, kappa, f64::NEG_INFINITY));
                }
            }
        }
        let Some((dir, kappa, _)) = best else {
            self.state.evasion_blocked_ticks += 1;
            if self.evading != 0.0 {
                self.stop_evading();
            }
            return None;
        };
        if self.evading == 0.0 {
            self.state.evasions += 1;
            self.state.interventions += 1;
            self.state.by_reason[SupervisorReason::Moving.index()] += 1;
        }
        self.evading = dir;
        self.evade_kappa = kappa;
        self.holding = SupervisorReason::None;
        cmd.vref_mps = dir * self.p.evade_speed_mps;
        cmd.brake_demand_mps2 = 0.0;
        cmd.curvature_demand_1pm = kappa;
        cmd.mode = ActuationMode::SupervisorEvade;
        self.state.active = SupervisorReason::Moving;
        Some(SupervisorReason::Moving)
    }

    /// Ends an evasion with a held comfort stop (released once standing and clear).
    fn stop_evading(&mut self) {
        self.evading = 0.0;
        self.evade_kappa = 0.0;
        self.holding = SupervisorReason::Moving;
        self.hold_decel = self.p.comfort_decel_mps2.min(self.max_decel);
    }

    /// The time at which a track will run into the truck where it would stand (at its pose now,
    /// or, moving at `v_signed`, anywhere between where an emergency stop and a comfort stop
    /// along the heading end: the controller may stop harder than the supervisor assumes);
    /// `None` when none does within the look-ahead. `buffer` is added to the margin.
    fn threatened(&self, inp: &SupervisorInput<'_>, v_signed: f64, buffer: f64) -> Option<f64> {
        self.stop_threatened(inp.x, inp.y, inp.heading, v_signed, 0.0, buffer)
    }

    /// [`Self::threatened`] for a truck at `(x, y, heading)` moving at `v_signed` `t0` seconds
    /// from now; the time is counted from `t0`.
    fn stop_threatened(
        &self,
        x: f64,
        y: f64,
        heading: f64,
        v_signed: f64,
        t0: f64,
        buffer: f64,
    ) -> Option<f64> {
        let v = v_signed.abs();
        let (sn, cs) = heading.sin_cos();
        let lo = self.p.comfort_decel_mps2.min(self.max_decel);
        let decels = [lo, 0.5 * (lo + self.max_decel), self.max_decel];
        let n_poses = if v < STANDING_MPS { 1 } else { decels.len() };
        let steps = (self.p.evade_look_s / SAMPLE_S).ceil() as usize;
        decels[..n_poses]
            .iter()
            .filter_map(|&a| {
                let d_stop = (v * self.lag_s + v * v / (2.0 * a)) * v_signed.signum();
                let pose = Sample::new(0.0, 0.0, x + d_stop * cs, y + d_stop * sn, heading);
                (0..=steps).map(|k| k as f64 * SAMPLE_S).find(|&t| {
                    self.near
                        .iter()
                        .filter(|o| o.kind == SupervisorReason::Moving)
                        .any(|o| {
                            Self::is_hit(self.clearance(&pose, t0 + t, o) - buffer, o.c0 - buffer)
                        })
                })
            })
            .reduce(f64::min)
    }

    /// Whether the evasion in direction `dir` with curvature demand `kappa` (driven as in
    /// [`Self::evasion_clear`]) gets the truck, at one of its points [`ESCAPE_STEP_S`] apart,
    /// to where a stop from there would stand out of every track's way (by
    /// [`EVADE_RELEASE_BUFFER_M`], as the evasion is released) for a look-ahead. One that never
    /// does only delays the hit: the track runs into the truck wherever it stops (a track
    /// faster than the evasion on the truck's own line).
    fn escapes(&self, inp: &SupervisorInput<'_>, dir: f64, kappa: f64, v_signed: f64) -> bool {
        let v0 = if v_signed * dir > 0.0 {
            v_signed.abs()
        } else {
            0.0
        };
        let steps = (ESCAPE_LOOKS * self.p.evade_look_s / SAMPLE_S).ceil() as usize;
        let every = ((ESCAPE_STEP_S / SAMPLE_S).round() as usize).max(1);
        let mut p = EvadePose::now(inp);
        let mut s_prev = 0.0;
        for k in 1..=steps {
            let t = k as f64 * SAMPLE_S;
            let s_now = self.evade_s(t, v0);
            self.advance_evasion(&mut p, dir, kappa, s_now - s_prev, SAMPLE_S, t);
            let v = (s_now - s_prev) / SAMPLE_S;
            s_prev = s_now;
            if k % every == 0
                && self
                    .stop_threatened(p.x, p.y, p.psi, dir * v, t, EVADE_RELEASE_BUFFER_M)
                    .is_none()
            {
                return true;
            }
        }
        false
    }

    /// Distance along an evasion `t` seconds in, from `v0` (in the evasion's direction, ≥ 0):
    /// the command lag, then [`EVADE_ACCEL_MPS2`] up to the evasion speed.
    fn evade_s(&self, t: f64, v0: f64) -> f64 {
        let ve = self.p.evade_speed_mps.max(v0);
        let tl = (t - self.lag_s).max(0.0);
        let t_acc = (ve - v0) / EVADE_ACCEL_MPS2;
        let s_lag = v0 * t.min(self.lag_s);
        if tl <= t_acc {
            s_lag + v0 * tl + 0.5 * EVADE_ACCEL_MPS2 * tl * tl
        } else {
            s_lag + v0 * t_acc + 0.5 * EVADE_ACCEL_MPS2 * t_acc * t_acc + ve * (tl - t_acc)
        }
    }

    /// The smallest margin-reduced clearance to the tracks along the evasion in direction `dir`
    /// (+1 forward, −1 back) with curvature demand `kappa`, with its tier: by the map's bounds
    /// (0: keeps [`EVADE_BOUND_MARGIN_M`], or no less than where the truck is; 1: keeps
    /// [`EVADE_BOUND_INSIDE_M`]; 2: the rest, out to leaving the map) times two, plus one when
    /// a track runs into the truck stopping or standing where the evasion ends within another
    /// look-ahead; or `Err` when it hits anything:
    /// tracks at their predicted place along the nominal motion, static obstacles and
    /// candidates anywhere on it up to where a comfort stop at the end of the look-ahead would
    /// end. `Err` holds the time of the first hit (0 for a static one: never the lesser harm).
    fn evasion_clear(
        &self,
        inp: &SupervisorInput<'_>,
        dir: f64,
        kappa: f64,
        v_signed: f64,
    ) -> Result<(f64, u8), f64> {
        let v0 = if v_signed * dir > 0.0 {
            v_signed.abs()
        } else {
            0.0
        };
        let look = self.p.evade_look_s;
        let steps = (look / SAMPLE_S).ceil() as usize;
        let mut min_c = f64::INFINITY;
        let mut p = EvadePose::now(inp);
        let mut s_prev = 0.0;
        let b0 = self.bound_clearance(&p.sample(0.0));
        let mut b_min = f64::INFINITY;
        for k in 0..=steps {
            let t = k as f64 * SAMPLE_S;
            let s_now = self.evade_s(t, v0);
            if k > 0 {
                self.advance_evasion(&mut p, dir, kappa, s_now - s_prev, SAMPLE_S, t);
            }
            s_prev = s_now;
            let pose = p.sample(s_now);
            b_min = b_min.min(self.bound_clearance(&pose));
            for o in &self.near {
                let cl = self.clearance(&pose, t, o);
                if Self::is_hit(cl, o.c0) {
                    return Err(if o.kind == SupervisorReason::Moving {
                        t
                    } else {
                        0.0
                    });
                }
                if o.kind == SupervisorReason::Moving {
                    min_c = min_c.min(cl);
                }
            }
        }
        // The static check on to where the stop after the look-ahead ends (0.25 m apart).
        let ve = self.p.evade_speed_mps;
        let s_look = s_prev;
        let s_end = s_look + ve * self.lag_s + ve * ve / (2.0 * self.p.comfort_decel_mps2);
        let mut s = s_look;
        let mut t = look;
        let mut ends_clear = true;
        while s <= s_end + 0.25 {
            let dt = 0.25 / ve.max(0.1);
            t += dt;
            self.advance_evasion(&mut p, dir, kappa, 0.25, dt, t);
            s += 0.25;
            let pose = p.sample(s);
            b_min = b_min.min(self.bound_clearance(&pose));
            for o in &self.near {
                let moving = o.kind == SupervisorReason::Moving;
                if Self::is_hit(self.clearance(&pose, if moving { t } else { 0.0 }, o), o.c0) {
                    if !moving {
                        return Err(0.0);
                    }
                    ends_clear = false;
                }
            }
        }
        // Where it then stands: clear of the tracks for another look-ahead? (A faster track
        // running the same way catches a truck that flees along its line; such an evasion
        // ranks after every one that ends out of the track's way.)
        let end = p.sample(s);
        let stand_steps = (look / SAMPLE_S).ceil() as usize;
        let ends_clear = ends_clear
            && (0..=stand_steps).all(|k| {
                let tk = t + k as f64 * SAMPLE_S;
                self.near
                    .iter()
                    .filter(|o| o.kind == SupervisorReason::Moving)
                    .all(|o| !Self::is_hit(self.clearance(&end, tk, o), o.c0))
            });
        let tier = if b_min >= EVADE_BOUND_MARGIN_M.min(b0 - 0.02) {
            0
        } else if b_min >= EVADE_BOUND_INSIDE_M.min(b0 - 0.02) {
            1
        } else {
            2
        };
        Ok((min_c, 2 * tier + u8::from(!ends_clear)))
    }

    /// Moves `p` on by `ds` along an evasion in direction `dir` over `dt` ending `t` into it:
    /// the curvature follows the demand `kappa` as (2.10) once the command has arrived (one
    /// period), the heading turns by `dir·c·ds`.
    fn advance_evasion(&self, p: &mut EvadePose, dir: f64, kappa: f64, ds: f64, dt: f64, t: f64) {
        if t > self.period_s {
            let dc = ((kappa - p.c) / self.t_steer).clamp(-self.kappa_rate, self.kappa_rate);
            p.c += dc * dt;
        }
        let mid = p.psi + 0.5 * dir * p.c * ds;
        p.x += dir * ds * mid.cos();
        p.y += dir * ds * mid.sin();
        p.psi += dir * p.c * ds;
    }

    /// Clearance of sample `k`'s footprint (at time `t` for tracks) to obstacle `o`, minus the
    /// obstacle kind's margin: negative is a hit.
    fn clearance(&self, pose: &Sample, t: f64, o: &Near) -> f64 {
        let (cx, cy) = o.at(t);
        let margin = if o.kind == SupervisorReason::Moving {
            self.p.moving_margin_m
        } else {
            self.p.static_margin_m
        };
        // Far apart (centre of the rectangle to the circle beyond the bounding radius): a
        // lower bound is enough, and it costs no trigonometry.
        let fc = &self.footprint;
        let off = fc.centre_offset();
        let dx = cx - (pose.x + off * pose.cos);
        let dy = cy - (pose.y + off * pose.sin);
        let far = fc.bounding_radius() + o.r + margin + 1.0;
        let d2 = dx * dx + dy * dy;
        if d2 > far * far {
            return d2.sqrt() - fc.bounding_radius() - o.r - margin;
        }
        // Footprint::circle_clearance with the sample's sin/cos.
        let lx = pose.cos * dx + pose.sin * dy;
        let ly = -pose.sin * dx + pose.cos * dy;
        let hx = 0.5 * (fc.front_m + fc.rear_m);
        let qx = lx.abs() - hx;
        let qy = ly.abs() - fc.half_width_m;
        let outside = (qx.max(0.0).powi(2) + qy.max(0.0).powi(2)).sqrt();
        let inside = qx.max(qy).min(0.0);
        outside + inside - o.r - margin
    }

    /// A sample hits an obstacle when its margin-reduced clearance `c` is negative and deeper
    /// than where the truck is now (`c0`): a truck that already stands within the margin (or
    /// drives out of it) is not stopped there for good.
    fn is_hit(c: f64, c0: f64) -> bool {
        c < 0.0 && c < c0 - 0.02
    }

    /// The first sample of the trajectory that hits something, with the kind it hits.
    fn first_hit(&mut self) -> Option<(usize, SupervisorReason)> {
        let p0 = self.samples[0];
        for i in 0..self.near.len() {
            let c0 = self.clearance(&p0, 0.0, &self.near[i]);
            self.near[i].c0 = c0;
        }
        let mut min_c = f64::INFINITY;
        let mut hit = None;
        'samples: for k in 0..self.n_samples {
            let p = self.samples[k];
            for o in &self.near {
                let c = self.clearance(&p, p.t, o);
                min_c = min_c.min(c);
                if Self::is_hit(c, o.c0) {
                    hit = Some((k, o.kind));
                    break 'samples;
                }
            }
        }
        self.state.min_predicted_clearance_m = min_c;
        hit
    }

    /// The gentlest deceleration (comfort, half-way, emergency) whose stop along the
    /// trajectory's geometry keeps clear of every obstacle, the emergency one when none does.
    fn choose_decel(&self, k_hit: usize, v0: f64) -> f64 {
        let lo = self.p.comfort_decel_mps2.min(self.max_decel);
        let hi = self.max_decel;
        // Samples before `k_hit` hit nothing (it is the first hit): the stop must end before
        // it only when a static obstacle or candidate is hit there, whatever `a` is.
        let p = self.samples[k_hit];
        let static_hit = self
            .near
            .iter()
            .filter(|o| o.kind != SupervisorReason::Moving)
            .any(|o| Self::is_hit(self.clearance(&p, p.t, o), o.c0));
        for a in [lo, 0.5 * (lo + hi), hi] {
            if self.stop_is_clear(a, v0, k_hit, static_hit) {
                return a;
            }
        }
        hi
    }

    /// True when braking at `a` from `v0` (after the command and brake lags) stops before the
    /// static hit at sample `k_hit` (when `static_hit`) and stays clear of every track on the way.
    fn stop_is_clear(&self, a: f64, v0: f64, k_hit: usize, static_hit: bool) -> bool {
        // Distance to standstill: the lag at v0, then v0² / 2a.
        let d_stop = v0 * self.lag_s + v0 * v0 / (2.0 * a);
        // The last sample known clear of everything static.
        let s_clear = if k_hit == 0 {
            0.0
        } else {
            self.samples[k_hit - 1].s
        };
        if static_hit && d_stop > s_clear {
            return false;
        }
        // Tracks: walk the stop in time along the geometry.
        if !self.near.iter().any(|o| o.kind == SupervisorReason::Moving) {
            return true;
        }
        let t_stop = self.lag_s + v0 / a;
        let mut j = 0;
        let mut t = 0.0;
        while t <= t_stop + 1.0 {
            let s = if t < self.lag_s {
                v0 * t
            } else {
                let tb = (t - self.lag_s).min(v0 / a);
                v0 * self.lag_s + v0 * tb - 0.5 * a * tb * tb
            };
            while j + 1 < self.n_samples && self.samples[j + 1].s <= s {
                j += 1;
            }
            let pose = self.samples[j];
            for o in self
                .near
                .iter()
                .filter(|o| o.kind == SupervisorReason::Moving)
            {
                if Self::is_hit(self.clearance(&pose, t, o), o.c0) {
                    return false;
                }
            }
            t += SAMPLE_S;
        }
        true
    }
}
