//! Low-level MPC of section 4.3: follows the high-level planner's path and avoids static and
//! moving obstacles, one QP per control tick.
//!
//! # Formulation
//! - **Model** ([`model`]): the 7-state truck of 2.3 / (4.6)–(4.7), inputs `vRef, c_d, b_d`,
//!   backward Euler (3.10.2) with sample time `h` (`[mpc] sample_time_s`), linearised (3.14) at
//!   every tick along a roll-out of the previous solution shifted by the elapsed time (the
//!   reference on the first tick or after a fallback). `X, Y, v, ψ, c` come from the estimate;
//!   the unmeasured `e_i` and `F_brake` are estimated inside the controller by running the
//!   saturated model forward with its own commands (the plant's cruise controller and brake are
//!   not observable from the sensors).
//! - **Move blocking** (3.6): `U = Ω_M U_M` with the block lengths of `[mpc] blocks`
//!   (default 40 steps in 8 blocks, 24 input variables); `move_blocking = false` gives one block
//!   per step. The QP is condensed: the states are eliminated, `x_k = Γ_k U_M + c_k`.
//! - **Objective** (4.3.4): for every step, lateral and longitudinal position error to the
//!   reference point, heading and speed error (heavier at the last step); for every block, input
//!   effort (vRef about the path speed, curvature demand about the path curvature, brake demand)
//!   and input rate (difference to the previous block, the first block to the last command).
//! - **Reference** (4.3.5, [`reference`]): the nearest point on the path plus a look-ahead of
//!   `lookahead_min_m + lookahead_gain_s·v`, then the path's own timing, one sample per step,
//!   all within the current direction segment (below).
//! - **Reverse and cusps**: the path is split into direction segments at its cusps. The
//!   reference follows one segment and ends standing at its cusp; once the truck stands
//!   (|v| < [`CUSP_STOPPED_MPS`]) within `cusp_tolerance_m` of the cusp, or past it in the
//!   segment's direction of travel by at most [`CUSP_OVERSHOOT_M`] (a truck that rolled over the
//!   cusp: the next segment, driven the other way, leads back over that point), the next segment
//!   is followed. In a reverse segment the same model (2.3) runs with v < 0: the kinematics
//!   `Ẋ = v cos ψ`, `ψ̇ = v c` give the reversed motion and the steering's sign, vRef ranges
//!   over `[vehicle.min_speed_mps, 0]`, the speed over the same range (soft) and the powertrain
//!   range is mirrored (reverse gear, as the plant's cruise controller). The footprint's rear is
//!   then the leading edge: Methods 1 and 3 place P1 behind the rear bumper and test "passed"
//!   with the rear circle. Static hyperplanes and the supervisor's check of [`MpcOutput::predicted`]
//!   need nothing else: they use the covering circle nearest the obstacle and the predicted
//!   poses, whichever way the truck drives.
//! - **Limits** (4.8): input ranges (vRef ∈ [0, v_max] forward, [v_min, 0] in reverse,
//!   |c_d| ≤ c_max, b_d ∈ [0, b_max]) as hard
//!   bounds; command rates as hard bounds on the first block (against the last command, per
//!   control period) and between blocks (per mean block duration); speed range, powertrain
//!   saturation of the PI cruise controller (2.8), the steering-rate limit on (2.10) and a
//!   lateral-acceleration limit (|c| ≤ a_lat / v̄² with v̄ from the linearisation) as soft state
//!   constraints sharing one heavily weighted slack.
//! - **Obstacles**: the truck's footprint is covered by `footprint_circles` circles along its
//!   length; per obstacle and step the circle nearest the obstacle (or the one most on the wrong
//!   side of a plane) must stay on the allowed side of a half-plane, linearised in ψ. Static
//!   obstacles use the single hyperplane (4.9)–(4.14) from the linearisation point, inflated by
//!   the circle radius and `static_margin_m`. Moving obstacles are predicted with the closed-form
//!   motion models of 3.7 and handled by Methods 1–4 (4.3.3 / `DESIGN.md`, [`obstacles`]), all
//!   computed in advance for every step from the predicted obstacle position:
//!   Method 1 (pass behind) is the plane from P1 tangent to the rear of the forbidden circle,
//!   P1 being the path point just before the conflict zone (the path points the obstacle's
//!   predicted positions come within the forbidden radius of); Method 3 (pass ahead) the plane
//!   from the zone's exit point tangent to the circle's front; Method 2 (yield) the plane along
//!   the obstacle's motion tangent on the truck's side; Method 4 the single hyperplane of
//!   (4.9)–(4.14) from the truck's predicted position to the obstacle's. Where a Method 1–3 plane
//!   would cut the truck where it stands, or once the truck's front has passed P1, that step
//!   falls back to the Method 4 construction. Every obstacle has its own slack (linear +
//!   quadratic penalty), so the QP is always feasible.
//! - **Re-planning logic** (4.3.6): a track needs a method when its predicted positions come
//!   within the forbidden radius plus `conflict_buffer_m` of the reference or of the current plan
//!   inside the horizon; the method then stays engaged until `release_hold_s` after the last
//!   predicted conflict. With `moving_obstacle_method = "auto"` every applicable method is tried
//!   (one extra QP per tick, so a tick never solves more than two QPs, and the extra one gets at
//!   most half the tick's iteration budget; Method 4 holds the obstacle meanwhile) when a track
//!   becomes a conflict, and the feasible one with the lowest objective wins; a method whose
//!   plane later needs slack is re-selected the same way.
//!   Method 3 is applicable only when the predicted time gap shows the truck through the
//!   conflict zone `pass_ahead_gap_s` before the obstacle (obstacle extrapolated over twice the
//!   horizon), otherwise the cheaper of 1 and 2 is used. A standing track (< 0.3 m/s) is
//!   handled by Method 4.
//! - **Always an answer**: a solver failure (iteration bound, numerical trouble) gives the shifted
//!   previous solution for up to `fallback_max_ticks` ticks ([`MpcStatus::Fallback`]), then a
//!   controlled stop; an obstacle slack above `infeasible_slack_m` (the plan cannot keep the
//!   clearance: an obstacle appearing too close) gives a controlled stop at once. A controlled
//!   stop commands vRef = 0 and `stop_brake_mps2` and keeps steering by the QP's answer when it
//!   has one. Every command is clamped to its range and rate-limited; nothing non-finite leaves
//!   the controller.
//!
//! # Solver
//! See [`qp`]: a dense Goldfarb–Idnani dual active-set method, allocation-free, bounded by
//! `max_iterations` active-set changes per tick (all solves of the tick together: that bounds
//! the tick's worst case; a final solve that runs out is a solver failure, see above) and
//! warm-started with the previous tick's active set (the method selection's solve too; its own
//! active set does not replace that hint).
//!
//! # Code
//! This file holds the types, the set-up and the tick ([`LowLevelMpc::step`]) with its output;
//! `prepare.rs` the tick's preparation (direction segment, reference, linearisation, static
//! obstacle selection), `moving.rs` the moving obstacles and the re-planning logic (4.3.3,
//! 4.3.6), `build.rs` the QP build, `tests.rs` the unit tests; the model, the obstacle planes,
//! the reference and the solver are the public modules below.
//!
//! # Memory allocation
//! [`LowLevelMpc::new`] allocates every buffer (sized from the horizon, the block count and the
//! named capacities below); [`LowLevelMpc::step`] allocates nothing.

// Index loops mirror the matrix notation of the equations; NaN-rejecting negated comparisons
// (`!(x > 0.0)` is true for NaN) are intended.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

mod build;
pub mod model;
mod moving;
pub mod obstacles;
mod prepare;
pub mod qp;
pub mod reference;

use crate::mpc::model::{iu, ix, EulerFactors, Input, MatA, State, TruckModel, NX};
use crate::mpc::qp::{ActiveSetSolver, DenseQp, QpStatus};
use crate::mpc::reference::{PathCache, RefPoint, Segment};
use config::controller::MovingObstacleMethod;
use config::mpc::{MpcParams, MAX_MPC_HORIZON};
use heapless::Vec as HVec;
use ipc_types::{
    Actuation, ActuationMode, EgoEstimate, MapSnapshot, PathMsg, PathStatus, TrackList, MAX_TRACKS,
};
use moving::TrackSlot;

/// Largest number of static obstacles in one QP.
pub const MAX_QP_STATIC: usize = 16;
/// Largest number of moving obstacles (with an engaged method) in one QP.
pub const MAX_QP_MOVING: usize = 4;
/// Slack variables: one for the state limits, one per obstacle.
pub const MAX_SLACKS: usize = 1 + MAX_QP_STATIC + MAX_QP_MOVING;
/// Largest number of footprint circles.
pub const MAX_CIRCLES: usize = 4;
/// Columns summed side by side in the tracking Hessian (`build_tracking_cost`): one AVX-512
/// register, two AVX2 ones.
pub(crate) const LANES: usize = 8;
/// Soft state-limit rows per step (speed ×2, powertrain ×2, steering rate ×2, lateral
/// acceleration ×2).
pub const STATE_ROWS_PER_STEP: usize = 8;
/// Tracks slower than this are treated as standing (Method 4) [m/s].
pub const STANDING_SPEED_MPS: f64 = 0.3;
/// The truck counts as stopped at a cusp below this speed, and the MPC moves on to the next
/// direction segment [m/s] (the supervisor's standing speed).
pub const CUSP_STOPPED_MPS: f64 = 0.1;
/// A truck standing past the cusp (in the segment's direction of travel) by up to this much has
/// reached it: the next segment turns back over the overshoot [m]. Before, a truck that rolled
/// 0.9 m over a cusp crept on forward, away from the reference, until a re-plan (known failure
/// `no_path_at_map_edge`, now the scenario `cusp_overshoot_at_map_edge`).
pub const CUSP_OVERSHOOT_M: f64 = 3.0;
/// Obstacle slack (m) above which a candidate method counts as infeasible in the selection.
const METHOD_SLACK_TOL: f64 = 0.05;

/// A moving-obstacle method of 4.3.3 / `DESIGN.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Method 1: pass behind.
    PassBehind = 1,
    /// Method 2: yield / stop.
    Yield = 2,
    /// Method 3: pass ahead.
    PassAhead = 3,
    /// Method 4: time-varying planes.
    TimeVarying = 4,
}

/// The method applied to one track at this tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackMethod {
    /// Track id.
    pub id: u32,
    /// Engaged method (`None`: no predicted conflict, no constraint).
    pub method: Option<Method>,
    /// A conflict is predicted at this tick.
    pub conflict: bool,
}

/// What the controller hands the MPC each tick.
#[derive(Debug, Clone, Copy)]
pub struct MpcInput<'a> {
    /// Ego estimate (4.1.1).
    pub estimate: EgoEstimate,
    /// The path being followed (the last `NewPath` answer; `KeepCurrent` answers carry no
    /// points, so pass the path they keep).
    pub path: &'a PathMsg,
    /// Static map (physical radii).
    pub map: &'a MapSnapshot,
    /// Moving-obstacle tracks, current at `time_s`.
    pub tracks: &'a TrackList,
    /// Control tick.
    pub tick: u64,
    /// Sim time of the tick [s].
    pub time_s: f64,
}

/// Outcome of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MpcStatus {
    /// The QP's answer.
    #[default]
    Solved,
    /// The shifted previous solution (solver failed this tick).
    Fallback,
    /// A controlled stop (see [`StopReason`]).
    ControlledStop,
}

/// Why the MPC stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StopReason {
    /// Not stopping.
    #[default]
    None,
    /// No usable path.
    NoPath,
    /// The best plan cannot keep an obstacle's clearance.
    Infeasible,
    /// The solver failed longer than the fallback may last.
    SolverFailure,
    /// The estimate is not finite.
    BadInput,
}

/// One predicted state of the MPC's plan.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PredictedPoint {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
}

/// Everything one tick produces.
#[derive(Debug, Clone, Copy)]
pub struct MpcOutput {
    /// The command (header left to the caller; `tick` and `mode` set).
    pub actuation: Actuation,
    /// Outcome.
    pub status: MpcStatus,
    /// Why a controlled stop, if one.
    pub stop_reason: StopReason,
    /// Status of the final QP solve.
    pub qp_status: QpStatus,
    /// Solver iterations this tick (all solves, including the method selection).
    pub iterations: u32,
    /// QP solves this tick.
    pub solves: u32,
    /// Objective of the final QP.
    pub objective: f64,
    /// Largest obstacle slack of the final QP [m].
    pub max_obstacle_slack_m: f64,
    /// Methods per track (`method_count` valid).
    pub methods: [TrackMethod; MAX_TRACKS],
    /// Valid entries in `methods`.
    pub method_count: usize,
    /// Predicted plan, `predicted_len` valid (step 0 = now).
    pub predicted: [PredictedPoint; MAX_MPC_HORIZON + 1],
    /// Valid entries in `predicted`.
    pub predicted_len: usize,
    /// Signed lateral deviation from the path [m].
    pub lateral_error_m: f64,
    /// Variables of the final QP.
    pub qp_vars: u32,
    /// Rows of the final QP.
    pub qp_rows: u32,
    /// Obstacle rows that did not fit (counted, not a panic).
    pub row_overflow: u32,
    /// Wall time of this tick's preparation [ns]: reference, linearisation, static obstacle
    /// selection and track update (diagnostic, not deterministic).
    pub prepare_ns: u64,
    /// Wall time of this tick's method selection (4.3.6) [ns], 0 on ticks without one
    /// (diagnostic, not deterministic).
    pub select_ns: u64,
    /// Wall time of the final QP build this tick [ns] (diagnostic, not deterministic).
    pub build_ns: u64,
    /// Wall time of the final QP solve this tick [ns] (diagnostic, not deterministic).
    pub solve_ns: u64,
}

impl Default for MpcOutput {
    fn default() -> Self {
        Self {
            actuation: Actuation::default(),
            status: MpcStatus::Solved,
            stop_reason: StopReason::None,
            qp_status: QpStatus::Optimal,
            iterations: 0,
            solves: 0,
            objective: 0.0,
            max_obstacle_slack_m: 0.0,
            methods: [TrackMethod::default(); MAX_TRACKS],
            method_count: 0,
            predicted: [PredictedPoint::default(); MAX_MPC_HORIZON + 1],
            predicted_len: 0,
            lateral_error_m: 0.0,
            qp_vars: 0,
            qp_rows: 0,
            row_overflow: 0,
            prepare_ns: 0,
            select_ns: 0,
            build_ns: 0,
            solve_ns: 0,
        }
    }
}

/// Set-up errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MpcInitError {
    /// The horizon exceeds [`MAX_MPC_HORIZON`] or the blocks do not cover it.
    BadHorizon,
    /// More static obstacles requested than [`MAX_QP_STATIC`].
    TooManyObstacles,
    /// More footprint circles than [`MAX_CIRCLES`].
    TooManyCircles,
    /// A parameter is not finite or not positive where it must be.
    BadParameter,
}

impl core::fmt::Display for MpcInitError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = match self {
            Self::BadHorizon => "horizon/blocks invalid (see [mpc] horizon_steps, blocks)",
            Self::TooManyObstacles => "[mpc] max_static_obstacles exceeds MAX_QP_STATIC",
            Self::TooManyCircles => "[mpc] footprint_circles exceeds MAX_CIRCLES",
            Self::BadParameter => "a controller/vehicle parameter is not usable by the MPC",
        };
        f.write_str(s)
    }
}

impl std::error::Error for MpcInitError {}

/// The low-level MPC (4.3). See the module documentation.
pub struct LowLevelMpc {
    model: TruckModel,
    p: MpcParams,
    method_cfg: MovingObstacleMethod,
    n: usize,
    h: f64,
    dt: f64,
    nb: usize,
    block_len: [usize; MAX_MPC_HORIZON],
    block_start: [usize; MAX_MPC_HORIZON],
    block_of: [usize; MAX_MPC_HORIZON],
    /// Offsets of the footprint's covering circles ahead of the rear axle [m], rear first.
    circle_off: HVec<f64, MAX_CIRCLES>,
    circle_r: f64,
    front_m: f64,
    rear_m: f64,
    qp: DenseQp,
    solver: ActiveSetSolver,
    /// The elimination of each step's backward-Euler matrix (the condensing applies it).
    euler: Vec<EulerFactors>,
    a_mats: Vec<MatA>,
    d_vecs: Vec<State>,
    xbar: Vec<State>,
    xbar_sc: Vec<(f64, f64)>,
    /// `(sin, cos)` of every reference heading, set with the reference.
    refs_sc: Vec<(f64, f64)>,
    ubar: Vec<Input>,
    gmat: Vec<f64>,
    /// `(nz, ns)` of the last condensing: with the same widths, the columns of `gmat` that stay
    /// zero (the slacks', the blocks' after each step's) are zero already.
    gmat_layout: (usize, usize),
    cvec: Vec<State>,
    /// The four tracking rows of every step (lateral, longitudinal, heading, speed; row
    /// `4k + t`, the input columns only, stride `build::qterm_stride`, zero past the step's
    /// reach).
    qterms: Vec<f64>,
    /// The tracking weights and offsets `e₀` of every step's four terms.
    track_w: Vec<[f64; 4]>,
    track_e0: Vec<[f64; 4]>,
    sol: Vec<f64>,
    refs: Vec<RefPoint>,
    prev_u: Vec<Input>,
    prev_valid: bool,
    prev_time: f64,
    u_last: Input,
    e_i: f64,
    a_b: f64,
    /// `(v, e_i, a_b, dt)` of the last emitted tick, before its internal-state update.
    internal_before: (f64, f64, f64, f64),
    fallback_ticks: u32,
    stopping: bool,
    path: PathCache,
    slots: [TrackSlot; MAX_TRACKS],
    /// The nearest static obstacles `(x, y, inflated radius)`, nearest first
    /// ([`Self::select_static`]).
    static_sel: HVec<(f64, f64, f64), MAX_QP_STATIC>,
    /// The selected static obstacles that get rows in the QP being built (and a slack each):
    /// those within `activation_m` of the plan at some step ([`Self::select_qp_static`]).
    qp_static: HVec<(f64, f64, f64), MAX_QP_STATIC>,
    /// Obstacle slacks that some row of the QP being built refers to.
    slack_used: [bool; MAX_SLACKS],
    /// Slots of the tracks with planes in the QP being built, nearest first
    /// ([`Self::select_moving`]).
    moving_sel: HVec<usize, MAX_QP_MOVING>,
    row_overflow: u32,
    near_s: f64,
    /// Index of the direction segment being followed (see [`reference`]).
    seg_index: usize,
    /// That segment: the reference runs only along it, and its direction sets the sign of the
    /// speed and of vRef.
    seg: Segment,
    /// The point ending that segment (a cusp, or the goal for the last one).
    cusp: (f64, f64),
}

/// Kinds of QP rows, in the order `build_qp` pushes them (see [`row_key`]).
#[derive(Clone, Copy)]
enum RowKind {
    Slack = 0,
    Input = 1,
    State = 2,
    Obstacle = 3,
}

/// The key of a QP row ([`DenseQp::key`]): kind, then the major index (input column, step or
/// obstacle), then the minor one. Increasing in the order `build_qp` pushes the rows.
fn row_key(kind: RowKind, major: usize, minor: usize) -> u32 {
    ((kind as u32) << 24) | ((major as u32 & 0xfff) << 12) | (minor as u32 & 0xfff)
}

fn finite(x: f64) -> bool {
    x.is_finite()
}

/// Inserts `item`, at distance `d`, into `list` kept sorted by `dist` (its items' distances,
/// nearest first, ties in arrival order) and at most `cap ≤ N` long: into a full list only when
/// nearer than its farthest, which then drops out.
fn insert_nearest<T, const N: usize>(
    list: &mut HVec<T, N>,
    dist: &mut HVec<f64, N>,
    cap: usize,
    d: f64,
    item: T,
) {
    let mut pos = list.len();
    while pos > 0 && dist[pos - 1] > d {
        pos -= 1;
    }
    if pos >= cap {
        return;
    }
    if list.len() >= cap {
        list.pop();
        dist.pop();
    }
    // Shorter than `cap ≤ N` now: neither insert can fail.
    let _ = list.insert(pos, item);
    let _ = dist.insert(pos, d);
}

impl LowLevelMpc {
    /// Builds the MPC for `params` (vehicle limits, control rate, `[controller.mpc]`).
    ///
    /// # Memory allocation
    /// All buffers: the QP (`n_z ≤ MAX_SLACKS + 3·blocks` variables,
    /// `m ≤ 13·blocks + MAX_SLACKS + N·(6 + MAX_QP_STATIC + MAX_QP_MOVING)` rows), the solver work
    /// space and the condensed prediction matrices (`(N+1)·7·n_z`).
    pub fn new(params: &config::Params) -> Result<Self, MpcInitError> {
        let p = params.controller.mpc.clone();
        let v = &params.vehicle;
        let n = p.horizon_steps;
        if !(2..=MAX_MPC_HORIZON).contains(&n) {
            return Err(MpcInitError::BadHorizon);
        }
        let mut block_len = [0usize; MAX_MPC_HORIZON];
        let nb = if p.move_blocking {
            if p.blocks.is_empty()
                || p.blocks.len() > MAX_MPC_HORIZON
                || p.blocks.iter().sum::<usize>() != n
                || p.blocks.contains(&0)
            {
                return Err(MpcInitError::BadHorizon);
            }
            block_len[..p.blocks.len()].copy_from_slice(&p.blocks);
            p.blocks.len()
        } else {
            block_len[..n].fill(1);
            n
        };
        let mut block_start = [0usize; MAX_MPC_HORIZON];
        let mut block_of = [0usize; MAX_MPC_HORIZON];
        let mut k = 0;
        for j in 0..nb {
            block_start[j] = k;
            for _ in 0..block_len[j] {
                block_of[k] = j;
                k += 1;
            }
        }
        if p.max_static_obstacles > MAX_QP_STATIC {
            return Err(MpcInitError::TooManyObstacles);
        }
        if p.footprint_circles == 0 || p.footprint_circles > MAX_CIRCLES {
            return Err(MpcInitError::TooManyCircles);
        }
        let rate = params.controller.rate_hz;
        if !(rate > 0.0 && rate.is_finite() && p.sample_time_s > 0.0) {
            return Err(MpcInitError::BadParameter);
        }
        // Covering circles along the footprint (rear end to front bumper).
        let fp = v.footprint();
        let len = fp.front_m + fp.rear_m;
        let seg = len / p.footprint_circles as f64;
        let mut circle_off = HVec::new();
        for i in 0..p.footprint_circles {
            // At most MAX_CIRCLES (checked above).
            let _ = circle_off.push(-fp.rear_m + seg * (i as f64 + 0.5));
        }
        let circle_r = (0.5 * seg).hypot(fp.half_width_m);

        let cap_n = MAX_SLACKS + 3 * nb;
        let cap_m =
            13 * nb + MAX_SLACKS + n * (STATE_ROWS_PER_STEP + MAX_QP_STATIC + MAX_QP_MOVING);
        let model = TruckModel::new(v);
        Ok(Self {
            model,
            method_cfg: params.controller.moving_obstacle_method,
            n,
            h: p.sample_time_s,
            dt: 1.0 / rate,
            nb,
            block_len,
            block_start,
            block_of,
            circle_off,
            circle_r,
            front_m: fp.front_m,
            rear_m: fp.rear_m,
            qp: DenseQp::new(cap_n, cap_m),
            solver: ActiveSetSolver::new(cap_n, cap_m),
            euler: vec![EulerFactors::identity(); n],
            a_mats: vec![MatA::zeros(); n],
            d_vecs: vec![State::zeros(); n],
            xbar: vec![State::zeros(); n + 1],
            xbar_sc: vec![(0.0, 1.0); n + 1],
            refs_sc: vec![(0.0, 1.0); n + 1],
            ubar: vec![Input::zeros(); n],
            gmat: vec![0.0; (n + 1) * NX * cap_n],
            gmat_layout: (usize::MAX, usize::MAX),
            cvec: vec![State::zeros(); n + 1],
            qterms: vec![0.0; (n + 1) * 4 * build::qterm_stride(nb)],
            track_w: vec![[0.0; 4]; n + 1],
            track_e0: vec![[0.0; 4]; n + 1],
            sol: vec![0.0; cap_n],
            refs: vec![RefPoint::default(); n + 1],
            prev_u: vec![Input::zeros(); n],
            prev_valid: false,
            prev_time: 0.0,
            u_last: Input::zeros(),
            e_i: 0.0,
            a_b: 0.0,
            internal_before: (0.0, 0.0, 0.0, 0.0),
            fallback_ticks: 0,
            stopping: false,
            path: PathCache::default(),
            slots: [TrackSlot::default(); MAX_TRACKS],
            static_sel: HVec::new(),
            qp_static: HVec::new(),
            slack_used: [false; MAX_SLACKS],
            moving_sel: HVec::new(),
            row_overflow: 0,
            near_s: 0.0,
            seg_index: 0,
            seg: Segment {
                lo: 0,
                hi: 0,
                dir: 1,
                last: true,
            },
            cusp: (0.0, 0.0),
            p,
        })
    }

    /// Forgets the previous solution, the internal cruise/brake states and all track methods.
    pub fn reset(&mut self) {
        self.prev_valid = false;
        self.u_last = Input::zeros();
        self.e_i = 0.0;
        self.a_b = 0.0;
        self.fallback_ticks = 0;
        self.stopping = false;
        self.slots = [TrackSlot::default(); MAX_TRACKS];
        self.solver.clear_hint();
    }

    /// Overrides the solver's iteration bound (`[mpc] max_iterations`), e.g. to exercise the
    /// fallback.
    pub fn set_max_iterations(&mut self, n: usize) {
        self.p.max_iterations = n.max(1);
    }

    /// Number of input blocks (`N` without move blocking).
    pub fn block_count(&self) -> usize {
        self.nb
    }

    /// The last QP built (for tests against a reference solver and for benches).
    pub fn qp(&self) -> &DenseQp {
        &self.qp
    }

    /// Overrides the QP solver's candidate list length ([`qp::ActiveSetSolver::candidates`]),
    /// e.g. to compare it with the plain most-violated rule (`0`) on the same ticks.
    pub fn set_qp_candidates(&mut self, k: usize) {
        self.solver.candidates = k;
    }

    /// Where the last QP solve of the last tick spent its work.
    pub fn solver_stats(&self) -> qp::SolveStats {
        self.solver.stats()
    }

    /// Radius of each footprint circle [m] and their offsets ahead of the rear axle [m].
    pub fn footprint_circles(&self) -> (f64, &[f64]) {
        (self.circle_r, &self.circle_off)
    }

    /// The direction segment of the path being followed (forward or reverse, up to a cusp or
    /// the goal).
    pub fn segment(&self) -> Segment {
        self.seg
    }

    /// The internal estimate of the unmeasured states `(e_i, a_b = F_brake / m)`.
    pub fn internal_states(&self) -> (f64, f64) {
        (self.e_i, self.a_b)
    }

    /// Sets the last command and the internal states, e.g. when taking over from another
    /// controller.
    pub fn set_last_command(&mut self, a: &Actuation, e_i: f64, a_b: f64) {
        self.u_last = Input::from([a.vref_mps, a.curvature_demand_1pm, a.brake_demand_mps2]);
        self.e_i = e_i;
        self.a_b = a_b;
    }

    /// The command actually sent this tick differs from the MPC's own (the safety supervisor
    /// overrode it): the next tick starts from it, and the internal model of `(e_i, a_b)` is
    /// advanced over this tick with it instead.
    pub fn command_applied(&mut self, a: &Actuation) {
        self.u_last = Input::from([a.vref_mps, a.curvature_demand_1pm, a.brake_demand_mps2]);
        let (v, e_i, a_b, dt) = self.internal_before;
        let u = self.u_last;
        let (e_i, a_b) = self.advance_internal(v, e_i, a_b, &u, dt);
        self.e_i = e_i;
        self.a_b = a_b;
    }

    /// `(e_i, a_b)` after `dt` from speed `v` and `(e_i, a_b)` under command `cmd`
    /// (non-finite results reset to 0).
    fn advance_internal(&self, v: f64, e_i: f64, a_b: f64, cmd: &Input, dt: f64) -> (f64, f64) {
        let x = State::from([
            0.0,
            0.0,
            if v.is_finite() { v } else { 0.0 },
            0.0,
            0.0,
            e_i,
            a_b,
        ]);
        let xn = self.model.integrate_plant(&x, cmd, dt, 1);
        let e_i = if xn[ix::EI].is_finite() {
            xn[ix::EI].clamp(-1e3, 1e3)
        } else {
            0.0
        };
        let a_b = if xn[ix::AB].is_finite() {
            xn[ix::AB].clamp(0.0, self.model.max_brake)
        } else {
            0.0
        };
        (e_i, a_b)
    }

    /// Bench and test hook: everything a tick does before the solve (reference, linearisation,
    /// obstacle selection, re-planning logic, QP build) without solving, selecting a method or
    /// emitting a command; [`Self::qp`] then holds the QP. False when the input is unusable.
    pub fn build_only(&mut self, input: &MpcInput<'_>) -> bool {
        let e = &input.estimate;
        let changed = self.path.update(input.path);
        let pose_ok = finite(e.pose.x) && finite(e.pose.y) && finite(e.pose.speed);
        if !self.path.valid || !pose_ok {
            return false;
        }
        self.follow_segment(input.path, changed, e);
        let x0 = State::from([
            e.pose.x,
            e.pose.y,
            e.pose.speed,
            e.pose.heading,
            e.curvature
                .clamp(-self.model.max_curvature, self.model.max_curvature),
            self.e_i,
            self.a_b,
        ]);
        self.build_reference(input.path, &x0);
        self.linearise(&x0, input.time_s);
        self.select_static(input.map, &x0);
        self.update_tracks(input, &x0);
        self.build_qp(&x0);
        true
    }

    /// One control tick. Allocation-free.
    pub fn step(&mut self, input: &MpcInput<'_>, out: &mut MpcOutput) -> MpcStatus {
        out.iterations = 0;
        out.solves = 0;
        out.objective = 0.0;
        out.max_obstacle_slack_m = 0.0;
        out.predicted_len = 0;
        out.stop_reason = StopReason::None;
        out.qp_status = QpStatus::Optimal;
        out.method_count = 0;
        out.lateral_error_m = 0.0;
        out.qp_vars = 0;
        out.qp_rows = 0;
        out.prepare_ns = 0;
        out.select_ns = 0;
        out.build_ns = 0;
        out.solve_ns = 0;
        self.row_overflow = 0;
        out.actuation.tick = input.tick;

        let e = &input.estimate;
        let pose_ok = finite(e.pose.x)
            && finite(e.pose.y)
            && finite(e.pose.heading)
            && finite(e.pose.speed)
            && finite(e.curvature)
            && finite(input.time_s);
        if !pose_ok {
            return self.controlled_stop(out, StopReason::BadInput, None, e);
        }
        let changed = self.path.update(input.path);
        if input.path.status == PathStatus::NoPath && input.path.count < 2 || !self.path.valid {
            self.prev_valid = false;
            return self.controlled_stop(out, StopReason::NoPath, None, e);
        }
        self.follow_segment(input.path, changed, e);
        if !(finite(self.e_i) && finite(self.a_b)) {
            self.e_i = 0.0;
            self.a_b = 0.0;
        }
        let x0 = State::from([
            e.pose.x,
            e.pose.y,
            e.pose.speed,
            e.pose.heading,
            e.curvature
                .clamp(-self.model.max_curvature, self.model.max_curvature),
            self.e_i,
            self.a_b,
        ]);

        let tp = std::time::Instant::now();
        out.lateral_error_m = self.build_reference(input.path, &x0);
        self.linearise(&x0, input.time_s);
        self.select_static(input.map, &x0);
        self.update_tracks(input, &x0);
        let ts = std::time::Instant::now();
        out.prepare_ns = (ts - tp).as_nanos() as u64;

        // Method selection for tracks that just became a conflict (4.3.6).
        if let Some(si) = (0..MAX_TRACKS).find(|&i| self.slots[i].used && self.slots[i].pending) {
            self.select_method(si, &x0, out);
            out.select_ns = (ts.elapsed().as_nanos() as u64).max(1);
        }

        let t0 = std::time::Instant::now();
        self.build_qp(&x0);
        let t1 = std::time::Instant::now();
        // One iteration budget for all solves of the tick bounds its worst case; what the
        // method selection used is not available to the final solve.
        let remaining = (self.p.max_iterations as u32)
            .saturating_sub(out.iterations)
            .max(1);
        let res = self.solver.solve(&self.qp, remaining, true);
        out.build_ns = (t1 - t0).as_nanos() as u64;
        out.solve_ns = t1.elapsed().as_nanos() as u64;
        out.iterations += res.iterations;
        out.solves += 1;
        out.qp_status = res.status;
        out.objective = res.objective;
        out.qp_vars = self.qp.n as u32;
        out.qp_rows = self.qp.m as u32;
        out.row_overflow = self.row_overflow;
        let ok = res.status == QpStatus::Optimal;
        if ok {
            self.sol[..self.qp.n].copy_from_slice(&self.solver.solution()[..self.qp.n]);
        }
        let max_slack = if ok { self.max_obstacle_slack() } else { 0.0 };
        out.max_obstacle_slack_m = max_slack;

        if ok {
            self.flag_reselection(input.time_s);
        }
        self.fill_methods(out);

        if ok {
            self.fill_prediction(out);
            self.store_solution(input.time_s);
            self.fallback_ticks = 0;
            if max_slack > self.p.infeasible_slack_m {
                self.stopping = true;
            } else if self.stopping && max_slack <= 0.5 * self.p.infeasible_slack_m {
                self.stopping = false;
            }
            let base = self.sol_input(0);
            if self.stopping {
                return self.controlled_stop(out, StopReason::Infeasible, Some(base[iu::CD]), e);
            }
            return self.emit(out, base, ActuationMode::Normal, e, MpcStatus::Solved);
        }
        // Solver failure: the shifted previous solution, then a controlled stop.
        self.fallback_ticks += 1;
        if self.prev_valid && self.fallback_ticks <= self.p.fallback_max_ticks && !self.stopping {
            let idx = ((input.time_s - self.prev_time) / self.h + 1e-9).floor();
            if idx >= 0.0 && (idx as usize) < self.n {
                let u = self.prev_u[idx as usize];
                return self.emit(out, u, ActuationMode::Fallback, e, MpcStatus::Fallback);
            }
        }
        self.controlled_stop(out, StopReason::SolverFailure, None, e)
    }

    /// `v` inside the sign of the segment's direction (≥ 0 forward, ≤ 0 in reverse).
    #[inline]
    fn along_segment(&self, v: f64) -> f64 {
        if self.seg.dir < 0 {
            v.min(0.0)
        } else {
            v.max(0.0)
        }
    }

    /// The vRef range of the segment: `[0, v_max]` forward, `[v_min, 0]` in reverse (2.8 in
    /// reverse gear; `vehicle.min_speed_mps`).
    fn vref_range(&self) -> (f64, f64) {
        if self.seg.dir < 0 {
            (self.model.v_min.min(0.0), 0.0)
        } else {
            (0.0, self.model.v_max.max(0.0))
        }
    }

    fn sol_input(&self, block: usize) -> Input {
        let ns = self.ns();
        let b = ns + 3 * block;
        Input::from([self.sol[b], self.sol[b + 1], self.sol[b + 2]])
    }

    fn ns(&self) -> usize {
        1 + self.qp_static.len() + self.moving_sel.len()
    }

    fn max_obstacle_slack(&self) -> f64 {
        let ns = self.ns();
        let mut m: f64 = 0.0;
        for i in 1..ns {
            m = m.max(self.sol[i]);
        }
        m
    }

    fn fill_methods(&self, out: &mut MpcOutput) {
        let mut c = 0;
        for s in self.slots.iter().filter(|s| s.used) {
            if c < MAX_TRACKS {
                out.methods[c] = TrackMethod {
                    id: s.id,
                    method: s.method,
                    conflict: s.conflict,
                };
                c += 1;
            }
        }
        out.method_count = c;
    }

    fn fill_prediction(&self, out: &mut MpcOutput) {
        let cn = self.qp.n;
        let ns = self.ns();
        for k in 0..=self.n {
            let mut x = self.cvec[k];
            // Step k's row of G is zero outside the inputs of its block and the blocks before
            // (no slack, no later block; all zero at k = 0), and zero terms leave the sum's
            // bits as they are: the sum runs over the columns in use only.
            let hi = if k == 0 {
                ns
            } else {
                ns + 3 * (self.block_of[k - 1] + 1)
            };
            // Only the states the output carries: four sums side by side (each in its own
            // order, the same as one after the other), so they do not wait on each other.
            let rows = [ix::X, ix::Y, ix::V, ix::PSI].map(|i| {
                let off = (k * NX + i) * cn;
                &self.gmat[off + ns..off + hi]
            });
            let mut s = [0.0f64; 4];
            for (j, &z) in self.sol[ns..hi].iter().enumerate() {
                for (sl, row) in s.iter_mut().zip(&rows) {
                    *sl += row[j] * z;
                }
            }
            x[ix::X] += s[0];
            x[ix::Y] += s[1];
            x[ix::V] += s[2];
            x[ix::PSI] += s[3];
            out.predicted[k] = PredictedPoint {
                x: x[ix::X],
                y: x[ix::Y],
                heading: x[ix::PSI],
                speed: x[ix::V],
            };
        }
        out.predicted_len = self.n + 1;
    }

    fn store_solution(&mut self, time_s: f64) {
        for k in 0..self.n {
            self.prev_u[k] = self.sol_input(self.block_of[k]);
        }
        self.prev_valid = true;
        self.prev_time = time_s;
    }

    /// Clamps, rate-limits and publishes `u`; advances the internal model.
    fn emit(
        &mut self,
        out: &mut MpcOutput,
        u: Input,
        mode: ActuationMode,
        e: &EgoEstimate,
        status: MpcStatus,
    ) -> MpcStatus {
        let m = &self.model;
        let dt = self.dt;
        let last = self.u_last;
        let mut u = u;
        for i in 0..3 {
            if !u[i].is_finite() {
                u[i] = last[i];
            }
        }
        let stop = mode == ActuationMode::ControlledStop;
        let (vmin, vmax) = self.vref_range();
        let mut vref = u[iu::VREF].clamp(vmin, vmax);
        let mut bd = u[iu::BD].clamp(0.0, m.max_brake);
        if !stop {
            let dv = self.p.vref_rate_mps2 * dt;
            vref = vref.clamp(last[iu::VREF] - dv, last[iu::VREF] + dv);
            let db = self.p.brake_rate_mps3 * dt;
            bd = bd.clamp(last[iu::BD] - db, last[iu::BD] + db);
        }
        let dc = m.max_curvature_rate * dt;
        let cd = u[iu::CD]
            .clamp(last[iu::CD] - dc, last[iu::CD] + dc)
            .clamp(-m.max_curvature, m.max_curvature);
        let cmd = Input::from([vref, cd, bd]);
        let cmd = if cmd.iter().all(|v| v.is_finite()) {
            cmd
        } else {
            Input::from([0.0, 0.0, self.p.stop_brake_mps2.min(m.max_brake)])
        };
        self.u_last = cmd;
        out.actuation.vref_mps = cmd[iu::VREF];
        out.actuation.curvature_demand_1pm = cmd[iu::CD];
        out.actuation.brake_demand_mps2 = cmd[iu::BD];
        out.actuation.mode = mode;
        out.status = status;
        // Internal model of the unmeasured e_i and F_brake / m (kept from before this tick
        // for `command_applied`).
        self.internal_before = (e.pose.speed, self.e_i, self.a_b, dt);
        let (e_i, a_b) = self.advance_internal(e.pose.speed, self.e_i, self.a_b, &cmd, dt);
        self.e_i = e_i;
        self.a_b = a_b;
        status
    }

    fn controlled_stop(
        &mut self,
        out: &mut MpcOutput,
        reason: StopReason,
        steer: Option<f64>,
        e: &EgoEstimate,
    ) -> MpcStatus {
        out.stop_reason = reason;
        let cd = steer.unwrap_or(self.u_last[iu::CD]);
        let u = Input::from([0.0, cd, self.p.stop_brake_mps2.min(self.model.max_brake)]);
        self.emit(
            out,
            u,
            ActuationMode::ControlledStop,
            e,
            MpcStatus::ControlledStop,
        )
    }

    /// The covering circle nearest to `(ox, oy)` at the linearisation point of step `k`, and
    /// its squared distance: the reach test of [`Self::push_obstacle_hyperplane`] and
    /// [`Self::select_qp_static`].
    fn nearest_circle_at_lin(&self, k: usize, ox: f64, oy: f64) -> (usize, f64) {
        let mut best = 0;
        let mut best_d2 = f64::INFINITY;
        for c in 0..self.circle_off.len() {
            let p = self.circle_at_lin(k, c);
            let d2 = (p.0 - ox).powi(2) + (p.1 - oy).powi(2);
            if d2 < best_d2 {
                best_d2 = d2;
                best = c;
            }
        }
        (best, best_d2)
    }

    /// Circle centre `i` at the linearisation point of step `k` (cached sin / cos).
    #[inline]
    fn circle_at_lin(&self, k: usize, i: usize) -> (f64, f64) {
        let (s, c) = self.xbar_sc[k];
        let o = self.circle_off[i];
        (self.xbar[k][ix::X] + o * c, self.xbar[k][ix::Y] + o * s)
    }

    /// Circle centre `i` at the reference point of step `k` (cached sin / cos: the method
    /// selection's overlap test alone asks for 81 × 41 × 3 of them).
    #[inline]
    fn circle_at_ref(&self, k: usize, i: usize) -> (f64, f64) {
        let (s, c) = self.refs_sc[k];
        let r = &self.refs[k];
        let o = self.circle_off[i];
        (r.x + o * c, r.y + o * s)
    }
}

#[cfg(test)]
mod tests;
