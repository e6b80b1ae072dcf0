//! Sequential convex programming for the optimal control problem of 4.2.
//!
//! Decision variables: the nodes `x_0..x_N` (`[X, Y, ψ, v]`), the inputs `u_0..u_{N−1}`
//! (`[a, δ]`, held over each interval) and the interval length `h = T / N` (free final time).
//! Objective (4.2.3), every term weighted from config:
//! `J = w_t T + w_d ∫|v|dt + w_s ∫δ²dt + w_a ∫a²dt + w_δ̇ ∫δ̇²dt + w_ȧ ∫ȧ²dt`.
//! Constraints: the start state, the dynamics (4.4) as interval maps (multiple shooting), the goal
//! state (position, heading, speed), speed limits (negative speeds when reversing is allowed),
//! input limits (4.5) and wheel-angle rate limit, lateral acceleration, the map bounds and the
//! obstacle circles (4.2) inflated by the footprint's covering circles and the margin.
//!
//! The model (4.3)–(4.4) has no steering state, so the first interval's wheel angle would be
//! free. With [`OcpSettings::start_kappa`] (the truck's curvature κ₀) it is tied to the truck's
//! steering: `|tan δ₀ / l − κ₀| ≤ κ̇ t_r` with κ̇ the steering-rate limit and t_r =
//! [`START_REACTION_S`] ([`start_curvature_excess`]), and the wheel-angle rate rows carry the
//! envelope `|κ(t) − κ₀| ≤ κ̇ t` on from there. The first interval is held for h = T / N
//! seconds, so a looser row (the heading a ramp from κ₀ reaches over the interval, κ̇ t̄ with
//! t̄ ≈ h/2) would let the published path's first metres lie up to κ̇ h / 2 from κ₀, which the
//! truck cannot follow point by point (up to a metre of lateral error at 3 m/s). A standing
//! truck loses little: its first interval covers about a h² / 2 metres, or none when the
//! optimiser lets it stand while the steering turns (a standing interval's wheel angle moves
//! nothing, and the next one may differ by the rate limit).
//!
//! Each iteration linearises the dynamics about the current iterate, replaces each circle by a
//! half-plane through the closest point of the chord between two consecutive covering-circle
//! centres (both nodes of an interval must lie on the safe side of the same plane, so the
//! straight chord between them is safe too, not only the samples), convexifies the objective
//! (terms `h·δ²` become `h̄·δ² + (h − h̄)·δ̄²`), and solves the resulting QP with Clarabel inside a
//! box trust region. Obstacle, bound, lateral and goal constraints are elastic (ℓ1 exact penalty);
//! steps are accepted on the ℓ1 merit function with the usual ratio test.
//!
//! The QP solver is [`OcpSettings::qp_backend`]: Clarabel (default), or [`crate::ipm`], an
//! interior-point solver that factors the reduced KKT system (the inequality rows eliminated
//! into the Hessian); `PLANNER_QP=ipm` selects it when a planner is built
//! ([`crate::qp_backend_from_env`]).
// Index loops mirror the equations' subscripts.
#![allow(clippy::needless_range_loop)]

use super::collision::{Bounds, Circle, Cover};
use super::ipm::{IpmSettings, IpmSolver};
use super::model::{interval, interval_jacobians, Input, State};
use super::warm::Trajectory;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use std::time::Instant;

/// Weights and limits of the problem.
#[derive(Debug, Clone, Copy)]
pub struct OcpSettings {
    /// Wheelbase l [m].
    pub wheelbase: f64,
    /// Lowest speed (negative: reversing) [m/s].
    pub v_min: f64,
    /// Highest speed [m/s].
    pub v_max: f64,
    /// Lowest acceleration [m/s²].
    pub a_min: f64,
    /// Highest acceleration [m/s²].
    pub a_max: f64,
    /// Largest wheel angle [rad].
    pub delta_max: f64,
    /// Largest wheel-angle rate [rad/s].
    pub delta_rate_max: f64,
    /// Steering-rate limit as a curvature rate [1/(m s)] (the start row).
    pub kappa_rate: f64,
    /// The truck's curvature at the start [1/m]; `None`: the first wheel angle is free.
    pub start_kappa: Option<f64>,
    /// Largest lateral acceleration [m/s²].
    pub lateral_max: f64,
    /// Weight of T.
    pub w_time: f64,
    /// Weight of ∫|v|dt.
    pub w_distance: f64,
    /// Weight of ∫δ²dt.
    pub w_steering: f64,
    /// Weight of ∫a²dt.
    pub w_accel: f64,
    /// Weight of ∫δ̇²dt.
    pub w_steer_rate: f64,
    /// Weight of ∫ȧ²dt.
    pub w_jerk: f64,
    /// Safety margin [m].
    pub margin: f64,
    /// Covering circles.
    pub cover: Cover,
    /// Map bounds.
    pub bounds: Bounds,
    /// Clearance kept from the map bounds [m].
    pub bound_margin: f64,
    /// SCP iterations.
    pub max_iterations: usize,
    /// Scaled step tolerance.
    pub step_tolerance: f64,
    /// Trust-region position half-width at ratio 1 [m].
    pub trust_m: f64,
    /// ℓ1 penalty weight.
    pub penalty: f64,
    /// Solver of the convex subproblems.
    pub qp_backend: QpBackend,
}

/// The QP solver of the subproblems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpBackend {
    /// Clarabel's interior-point solver (KKT system of all rows).
    #[default]
    Clarabel,
    /// [`crate::ipm`]: the inequality rows eliminated into the Hessian (reduced KKT system).
    Ipm,
}

/// One QP solver of either backend, used the same way by [`solve`].
enum QpSolver {
    Clarabel(Box<DefaultSolver<f64>>),
    Ipm(Box<IpmSolver>),
}

fn ipm_settings(s: &DefaultSettings<f64>) -> IpmSettings {
    IpmSettings {
        tol_gap_abs: s.tol_gap_abs,
        tol_gap_rel: s.tol_gap_rel,
        tol_feas: s.tol_feas,
        max_iter: s.max_iter,
        time_limit: s.time_limit,
        ..IpmSettings::default()
    }
}

impl QpSolver {
    /// A solver of `backend` for the data; `neq` equality rows first, the others `≤`.
    fn new(
        backend: QpBackend,
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
        neq: usize,
        settings: &DefaultSettings<f64>,
    ) -> Option<Self> {
        match backend {
            QpBackend::Clarabel => {
                let cones = [
                    SupportedConeT::ZeroConeT(neq),
                    SupportedConeT::NonnegativeConeT(b.len() - neq),
                ];
                DefaultSolver::new(p, q, a, b, &cones, settings.clone())
                    .ok()
                    .map(|s| Self::Clarabel(Box::new(s)))
            }
            QpBackend::Ipm => IpmSolver::new(p, q, a, b, neq, ipm_settings(settings))
                .ok()
                .map(|s| Self::Ipm(Box::new(s))),
        }
    }

    /// New settings and values (same pattern); `false` when the solver refuses them.
    // `&Vec`: Clarabel's update_data takes the vectors as sized data types.
    #[allow(clippy::ptr_arg)]
    fn update(
        &mut self,
        settings: &DefaultSettings<f64>,
        p_values: &Vec<f64>,
        q: &Vec<f64>,
        a_values: &Vec<f64>,
        b: &Vec<f64>,
    ) -> bool {
        match self {
            Self::Clarabel(sv) => {
                sv.update_settings(settings.clone()).is_ok()
                    && sv.update_data(p_values, q, a_values, b).is_ok()
            }
            Self::Ipm(sv) => {
                sv.settings = ipm_settings(settings);
                sv.update_data(p_values, q, a_values, b).is_ok()
            }
        }
    }

    fn solve(&mut self) {
        match self {
            Self::Clarabel(sv) => sv.solve(),
            Self::Ipm(sv) => sv.solve(),
        }
    }

    fn x(&self) -> &[f64] {
        match self {
            Self::Clarabel(sv) => &sv.solution.x,
            Self::Ipm(sv) => &sv.solution.x,
        }
    }

    /// Duals (Clarabel's sign convention: `P x + q + Aᵀ z = 0`).
    fn z(&self) -> &[f64] {
        match self {
            Self::Clarabel(sv) => &sv.solution.z,
            Self::Ipm(sv) => &sv.solution.z,
        }
    }

    fn status(&self) -> SolverStatus {
        match self {
            Self::Clarabel(sv) => sv.solution.status,
            Self::Ipm(sv) => sv.solution.status,
        }
    }

    fn iterations(&self) -> u32 {
        match self {
            Self::Clarabel(sv) => sv.solution.iterations,
            Self::Ipm(sv) => sv.solution.iterations,
        }
    }

    fn obj_val(&self) -> f64 {
        match self {
            Self::Clarabel(sv) => sv.solution.obj_val,
            Self::Ipm(sv) => sv.solution.obj_val,
        }
    }
}

/// Outcome of one SCP run.
#[derive(Debug, Clone)]
pub struct ScpOutcome {
    /// Last accepted iterate (nodes from the optimiser).
    pub last: Trajectory,
    /// Latest accepted iterate that passed the caller's feasibility check (lowest merit), with
    /// its objective.
    pub best: Option<(Trajectory, f64)>,
    /// Iteration that produced `best` (0: the re-simulated warm start itself).
    pub best_iteration: usize,
    /// Convex subproblems solved.
    pub iterations: usize,
    /// Scaled infinity norm of the last step.
    pub step_norm: f64,
    /// Stationarity residual of the last linearisation with the QP's multipliers.
    pub kkt_residual: f64,
    /// ℓ1 constraint violation (defects, goal, obstacles, bounds) of the last iterate.
    pub violation: f64,
    /// Step below tolerance with negligible violation, or the checked path's objective settled.
    pub converged: bool,
    /// Converged only because the checked path's objective settled ([`OBJECTIVE_TOLERANCE`]);
    /// the step may still be at the trust region's bound.
    pub objective_settled: bool,
    /// The deadline stopped the iterations.
    pub out_of_time: bool,
    /// Wall time spent building and solving the QPs (the QP solver's set-up and solve).
    pub qp_time: std::time::Duration,
    /// Wall time spent building the subproblems (linearisation, assembly).
    pub build_time: std::time::Duration,
    /// The QP solver's interior-point iterations, summed over the subproblems.
    pub qp_iterations: usize,
}

// Scales of the trust region at ratio 1 (also the units of the step norm).
const TR_PSI: f64 = 0.3;
const TR_V: f64 = 1.5;
const TR_A: f64 = 0.6;
const TR_DELTA: f64 = 0.2;
const TR_H: f64 = 0.1; // relative to h̄: h multiplies every interval, keep its step small
const TERM_W: [f64; 4] = [1.0, 1.0, 5.0, 1.0];

/// The SCP stops when the objective of an accepted iterate that passes the caller's checks
/// (re-simulated, safe, at the goal) differs from that of the previous such iterate by less than
/// this, relative. Later iterations mostly move the nodes onto the re-simulated ones (the
/// multiple-shooting defects), which the published path (re-simulated itself) does not need.
/// Measured on the six scenarios (default parameters) against 40 iterations without this stop:
/// every returned objective within 0.1 % of that one (free_space -0.02 %, one_obstacle
/// +0.004 %, two_obstacles +0.10 %, narrow_passage +0.03 %, u_turn +0.05 %, parking_lot
/// -0.05 %), after 3/4/4/3/5/4 subproblems; 1e-3 took 3/4/4/4/6/6 for objectives as close
/// (within 0.10 %); 3e-3 and 5e-3 stop where 2e-3 does.
pub const OBJECTIVE_TOLERANCE: f64 = 2e-3;

/// Trust-region shrink factor after a rejected step (measured: 0.3 needed up to two more
/// subproblems to recover on one_obstacle, u_turn and parking_lot than 0.4; 0.5-0.6 are not
/// better).
const REJECT_SHRINK: f64 = 0.4;

/// The true objective `J` of 4.2.3 for a trajectory.
pub fn objective(t: &Trajectory, s: &OcpSettings) -> f64 {
    let n = t.inputs.len();
    let h = t.h;
    let mut j = s.w_time * n as f64 * h;
    for k in 0..=n {
        let c = if k == 0 || k == n { 0.5 } else { 1.0 };
        j += s.w_distance * c * h * t.nodes[k][3].abs();
    }
    for k in 0..n {
        let u = t.inputs[k];
        j += h * (s.w_steering * u[1] * u[1] + s.w_accel * u[0] * u[0]);
        if k + 1 < n {
            let v = t.inputs[k + 1];
            j += (s.w_steer_rate * (v[1] - u[1]).powi(2) + s.w_jerk * (v[0] - u[0]).powi(2)) / h;
        }
    }
    j
}

/// Time [s] the steering is given to reach the first interval's curvature from the truck's
/// (about its actuator lag, `vehicle.t_steer_s` = 0.3 s): 0.2 s at 0.19 1/(m s) is 0.038 1/m.
pub const START_REACTION_S: f64 = 0.2;

/// How far [1/m] the first interval's curvature of `t` lies outside what the truck reaches from
/// [`OcpSettings::start_kappa`]: `|tan δ₀ / l − κ₀| − κ̇ t_r` (module documentation); negative
/// inside, 0 without a start curvature.
pub fn start_curvature_excess(t: &Trajectory, s: &OcpSettings) -> f64 {
    match (s.start_kappa, t.inputs.first()) {
        (Some(k0), Some(u)) => {
            (u[1].tan() / s.wheelbase - k0).abs() - s.kappa_rate * START_REACTION_S
        }
        _ => 0.0,
    }
}

fn chord_dist(ax: f64, ay: f64, bx: f64, by: f64, o: &Circle) -> (f64, f64, f64) {
    // Closest point q of the chord a–b to the centre; returns (distance, nx, ny).
    let (dx, dy) = (bx - ax, by - ay);
    let l2 = dx * dx + dy * dy;
    let f = if l2 > 1e-12 {
        (((o.x - ax) * dx + (o.y - ay) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let qx = ax + f * dx - o.x;
    let qy = ay + f * dy - o.y;
    let d = qx.hypot(qy);
    if d > 1e-9 {
        (d, qx / d, qy / d)
    } else {
        (d, 1.0, 0.0)
    }
}

/// Distance [m] beyond an obstacle's (or a bound's) inflated limit within which its rows may
/// become active under the trust region of `ratio`.
fn obstacle_reach(ratio: f64, trust_m: f64) -> f64 {
    2.0 * ratio * trust_m + 5.0 * ratio * TR_PSI + 1.0
}

/// The lateral-acceleration rows of a node (value `g`, gradients `gv`, `gd`) may bind under the
/// trust region of `ratio`.
fn lateral_may_bind(g: f64, gv: f64, gd: f64, ratio: f64, lateral_max: f64) -> bool {
    g.abs() >= 0.3 * lateral_max
        || gv.abs() * ratio * TR_V + gd.abs() * ratio * TR_DELTA >= 0.5 * lateral_max
}

/// The speed `v` may change sign under the trust region of `ratio` (|v| needs its epigraph).
fn near_stop(v: f64, ratio: f64) -> bool {
    v.abs() <= ratio * TR_V + 0.05
}

/// Trust-region widening for the rows entered when the solver is (re)built (see [`solve`]):
/// the trust region at most doubles per iteration.
const ENTER_WIDENING: f64 = 2.0;

/// `true` when a row that is not yet in the subproblem (obstacle, bound, lateral acceleration,
/// |v| epigraph) may become active under the trust region of `ratio` about `t`.
#[allow(clippy::too_many_arguments)]
fn new_rows_needed(
    t: &Trajectory,
    obs: &[Circle],
    s: &OcpSettings,
    ratio: f64,
    obs_row: &[bool],
    bound_row: &[bool],
    lat_row: &[bool],
    epigraph: &[bool],
) -> bool {
    let n = t.inputs.len();
    let cv = &s.cover;
    let reach = obstacle_reach(ratio, s.trust_m);
    if (0..=n).any(|k| !epigraph[k] && near_stop(t.nodes[k][3], ratio)) {
        return true;
    }
    for k in 0..n {
        let (x0, x1) = (t.nodes[k], t.nodes[k + 1]);
        for j in 0..cv.n {
            let (ax, ay) = cv.centre(j, x0[0], x0[1], x0[2]);
            let (bx, by) = cv.centre(j, x1[0], x1[1], x1[2]);
            for (oi, o) in obs.iter().enumerate() {
                let r = o.r + cv.radius + s.margin;
                if !obs_row[(k * cv.n + j) * obs.len() + oi]
                    && chord_dist(ax, ay, bx, by, o).0 - r <= reach
                {
                    return true;
                }
            }
            let b = &s.bounds;
            let rc = cv.radius + s.bound_margin;
            for (side, (sign, lim, c)) in [
                (-1.0, b.x_min + rc, bx),
                (1.0, b.x_max - rc, bx),
                (-1.0, b.y_min + rc, by),
                (1.0, b.y_max - rc, by),
            ]
            .into_iter()
            .enumerate()
            {
                if !bound_row[(k * cv.n + j) * 4 + side] && sign * (lim - c) <= reach {
                    return true;
                }
            }
        }
        let td = t.inputs[k][1].tan() / s.wheelbase;
        let db = t.inputs[k][1];
        let sec2 = 1.0 / (db.cos() * db.cos() * s.wheelbase);
        for (side, vm) in [x0[3], x1[3]].into_iter().enumerate() {
            let (g, gv, gd) = (vm * vm * td, 2.0 * vm * td, vm * vm * sec2);
            if !lat_row[2 * k + side] && lateral_may_bind(g, gv, gd, ratio, s.lateral_max) {
                return true;
            }
        }
    }
    false
}

/// Violation per segment `k`: the largest of obstacle, bound and lateral-acceleration violations.
fn segment_violation(t: &Trajectory, k: usize, obs: &[Circle], s: &OcpSettings) -> f64 {
    let (x0, x1) = (t.nodes[k], t.nodes[k + 1]);
    let cv = &s.cover;
    let mut v: f64 = 0.0;
    for j in 0..cv.n {
        let (ax, ay) = cv.centre(j, x0[0], x0[1], x0[2]);
        let (bx, by) = cv.centre(j, x1[0], x1[1], x1[2]);
        for o in obs {
            let r = o.r + cv.radius + s.margin;
            v = v.max(r - chord_dist(ax, ay, bx, by, o).0);
        }
        let rc = cv.radius + s.bound_margin;
        let b = &s.bounds;
        for (cx, cy) in [(ax, ay), (bx, by)] {
            v = v
                .max(b.x_min + rc - cx)
                .max(cx - (b.x_max - rc))
                .max(b.y_min + rc - cy)
                .max(cy - (b.y_max - rc));
        }
    }
    let td = t.inputs[k][1].tan() / s.wheelbase;
    for vm in [x0[3], x1[3]] {
        v = v.max((vm * vm * td).abs() - s.lateral_max);
    }
    v = v.max(x1[3] - s.v_max).max(s.v_min - x1[3]);
    if k == 0 {
        // In wheel-angle units, like the rate rows.
        v = v.max(s.wheelbase * start_curvature_excess(t, s));
    }
    if k + 1 < t.inputs.len() {
        v = v.max((t.inputs[k + 1][1] - t.inputs[k][1]).abs() - s.delta_rate_max * t.h);
    }
    v.max(0.0)
}

/// Weight of the dynamics defects in the merit, relative to the other violations. The QPs
/// impose the linearised dynamics exactly, so every fixed point of the iteration is defect-free
/// whatever this weight; it only steers step acceptance. The defects' second-order growth under
/// a change of `h` (the `v·h` products of every interval add up) would otherwise reject most
/// useful steps.
const DEFECT_WEIGHT: f64 = 0.1;

fn violation(t: &Trajectory, start: &State, goal: &State, obs: &[Circle], s: &OcpSettings) -> f64 {
    let n = t.inputs.len();
    let mut v = 0.0;
    for k in 0..n {
        let f = interval(&t.nodes[k], &t.inputs[k], t.h, s.wheelbase);
        for i in 0..4 {
            v += DEFECT_WEIGHT * (f[i] - t.nodes[k + 1][i]).abs();
        }
        v += segment_violation(t, k, obs, s);
    }
    for i in 0..4 {
        v += TERM_W[i] * (t.nodes[n][i] - goal[i]).abs() + (t.nodes[0][i] - start[i]).abs();
    }
    v
}

/// ℓ1 merit function `J + μ · violation`.
pub fn merit(t: &Trajectory, start: &State, goal: &State, obs: &[Circle], s: &OcpSettings) -> f64 {
    objective(t, s) + s.penalty * violation(t, start, goal, obs, s)
}

#[derive(Default)]
struct Rows {
    ri: Vec<usize>,
    ci: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
}

impl Rows {
    /// Appends a row. Zero coefficients are kept: the sparsity pattern must not depend on the
    /// values, so that consecutive subproblems can update one Clarabel solver in place.
    fn row(&mut self, e: &[(usize, f64)], rhs: f64) -> usize {
        let r = self.b.len();
        for &(c, val) in e {
            self.ri.push(r);
            self.ci.push(c);
            self.v.push(val);
        }
        self.b.push(rhs);
        r
    }
}

/// Structurally non-zero entries of `∂F/∂x` (row: X, Y, ψ, v): X does not depend on Y, Y not on
/// X, ψ on neither, v only on v.
const A_PATTERN: [[bool; 4]; 4] = [
    [true, false, true, true],
    [false, true, true, true],
    [false, false, true, true],
    [false, false, false, true],
];
/// Structurally non-zero entries of `∂F/∂u` (columns a, δ): v does not depend on δ.
const B_PATTERN: [[bool; 2]; 4] = [[true, true], [true, true], [true, true], [true, false]];

/// A sparse matrix's pattern as built from triplets (row, column), with where each triplet
/// lands among the matrix's non-zeros, so that a subproblem with the same triplet pattern hands
/// Clarabel its values directly in CSC order (no sort, no matrix built; duplicates summed in
/// triplet order, as [`CscMatrix::new_from_triplets`] sums them, so the values are the same
/// to the bit).
struct Pattern {
    rows: Vec<usize>,
    cols: Vec<usize>,
    /// Non-zero index of each triplet.
    slot: Vec<usize>,
    nnz: usize,
}

impl Pattern {
    /// The matrix of the triplets, and their pattern.
    fn build(
        m: usize,
        n: usize,
        rows: &[usize],
        cols: &[usize],
        v: &[f64],
    ) -> (CscMatrix<f64>, Self) {
        let mat = CscMatrix::new_from_triplets(m, n, rows.to_vec(), cols.to_vec(), v.to_vec());
        let slot = rows
            .iter()
            .zip(cols)
            .map(|(&r, &c)| {
                let (a, b) = (mat.colptr[c], mat.colptr[c + 1]);
                a + mat.rowval[a..b].partition_point(|&x| x < r)
            })
            .collect();
        let pat = Self {
            rows: rows.to_vec(),
            cols: cols.to_vec(),
            slot,
            nnz: mat.nzval.len(),
        };
        (mat, pat)
    }

    /// The triplets have this pattern.
    fn matches(&self, rows: &[usize], cols: &[usize]) -> bool {
        self.rows == rows && self.cols == cols
    }

    /// The non-zero values (CSC order) of the triplet values `v`, into `out`.
    fn values(&self, v: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.nnz, 0.0);
        for (&k, &x) in self.slot.iter().zip(v) {
            out[k] += x;
        }
    }
}

/// Runs SCP from `warm` toward `goal` (`goal[2]` already unwrapped near the warm end heading).
/// `feasible` is called with each accepted iterate re-simulated from `start` and returns its
/// objective when the caller accepts it as a safe path.
pub fn solve(
    start: &State,
    goal: &State,
    obs: &[Circle],
    warm: &Trajectory,
    s: &OcpSettings,
    deadline: Instant,
    feasible: &mut dyn FnMut(&Trajectory) -> Option<f64>,
) -> ScpOutcome {
    let n = warm.inputs.len();
    let l = s.wheelbase;
    // Multiple shooting from the warm start's own nodes: its defects are small and its
    // geometry is the search's collision-free one (re-simulating it would drift).
    let mut cur = warm.clone();
    cur.nodes[0] = *start;
    let mut phi = merit(&cur, start, goal, obs, s);
    let mut ratio = 0.5f64;
    let mut settled = false;
    let mut out = ScpOutcome {
        last: cur.clone(),
        best: None,
        best_iteration: 0,
        iterations: 0,
        step_norm: f64::INFINITY,
        kkt_residual: f64::INFINITY,
        violation: violation(&cur, start, goal, obs, s),
        converged: false,
        objective_settled: false,
        out_of_time: false,
        qp_time: std::time::Duration::ZERO,
        build_time: std::time::Duration::ZERO,
        qp_iterations: 0,
    };
    let sim = resimulate(start, &cur, l);
    if let Some(j) = feasible(&sim) {
        out.best = Some((sim, j));
    }
    // Variable layout.
    let ix = |k: usize, i: usize| 4 * k + i;
    let nu0 = 4 * (n + 1);
    let iu = |k: usize, j: usize| nu0 + 2 * k + j;
    let ih = nu0 + 2 * n;
    let inu = |k: usize| ih + 1 + k;
    let isg = |k: usize| ih + 2 + n + k;
    let ie = |i: usize| ih + 2 + 2 * n + i;
    let nvar = ie(8);
    let h_min = 0.02;
    let h_max = 5.0;

    // One Clarabel solver for every subproblem whose sparsity pattern equals the previous one
    // (updated in place: no new allocation, equilibration, ordering or symbolic factorisation;
    // the ordering alone cost as much as five numeric factorisations). The rows that depend on
    // the iterate (obstacle, bound and lateral rows near the path, |v| epigraphs near stops)
    // are sticky: once a row is in, it stays in for the rest of the solve, so the pattern
    // settles after a few iterations. A sticky row is a valid linearisation wherever the
    // iterate moved; far from its obstacle it is inactive. When the solver is built, rows enter
    // for twice the trust region ([`ENTER_WIDENING`]); between builds only a row that the current
    // trust region can reach forces a new pattern (measured: rebuilds per plan on the six
    // scenarios 1/2/3/1/2/2 -> 1/2/2/1/2/1, rows +0-6 %).
    let mut qp: Option<QpSolver> = None;
    // The triplet patterns of the solver's A and P, and the value buffers of an update.
    let mut patterns: Option<(Pattern, Pattern)> = None;
    let (mut a_values, mut p_values) = (Vec::new(), Vec::new());
    let cvn = s.cover.n;
    let mut obs_row = vec![false; n * cvn * obs.len()];
    let mut bound_row = vec![false; n * cvn * 4];
    let mut lat_row = vec![false; 2 * n];
    let mut epigraph = vec![false; n + 1];
    let mut settings = DefaultSettings::<f64> {
        verbose: false,
        max_iter: 60,
        // The QP is a local model inside a trust region: its solution is needed to a few
        // digits only (measured: 10 % fewer interior-point iterations than 1e-5 / 1e-6, the
        // same converged objectives to 1e-4 relative).
        tol_gap_abs: 1e-4,
        tol_gap_rel: 1e-4,
        tol_feas: 1e-5,
        // Small, well-scaled QPs on a loaded machine: one thread, no iterative refinement
        // (measured: the same iterates and objectives, ~30 % less time per QP).
        max_threads: 1,
        presolve_enable: false,
        iterative_refinement_enable: false,
        ..DefaultSettings::default()
    };

    while out.iterations < s.max_iterations {
        let now = Instant::now();
        // Stop when the next subproblem would likely end past the deadline.
        let avg = if out.iterations > 0 {
            (out.qp_time + out.build_time) / out.iterations as u32
        } else {
            std::time::Duration::ZERO
        };
        if now + avg >= deadline {
            out.out_of_time = true;
            break;
        }
        settings.time_limit = (deadline - now).as_secs_f64();
        out.iterations += 1;
        let t_build = Instant::now();
        let hb = cur.h;
        let rp = ratio * s.trust_m;
        // Rows enter for a wider trust region whenever the solver is (re)built anyway, so that
        // the next iterations (whose trust region may double) rarely need a new pattern; a new
        // row that the current trust region can reach forces a rebuild.
        let rebuild = qp.is_none()
            || new_rows_needed(
                &cur, obs, s, ratio, &obs_row, &bound_row, &lat_row, &epigraph,
            );
        let enter = if rebuild {
            (ENTER_WIDENING * ratio).clamp(ratio, 4.0)
        } else {
            ratio
        };
        // ---- objective ----
        let mut q = vec![0.0; nvar];
        let mut pt: Vec<(usize, usize, f64)> = Vec::with_capacity(8 * n);
        q[ih] += s.w_time * n as f64;
        // |v| is linear inside the trust region where the speed cannot change sign; an epigraph
        // variable ν ≥ |v| is used only near stops and changes of direction.
        for k in 0..=n {
            epigraph[k] |= near_stop(cur.nodes[k][3], enter);
        }
        let lin_abs: Vec<bool> = epigraph.iter().map(|&e| !e).collect();
        for k in 0..=n {
            let c = if k == 0 || k == n { 0.5 } else { 1.0 };
            if lin_abs[k] {
                q[ix(k, 3)] += s.w_distance * c * hb * cur.nodes[k][3].signum();
                pt.push((inu(k), inu(k), 1.0)); // ν unused: pinned to 0 by its own cost
            } else {
                q[inu(k)] += s.w_distance * c * hb;
            }
            q[ih] += s.w_distance * c * cur.nodes[k][3].abs();
        }
        let mut phh = 0.0;
        for k in 0..n {
            let u = cur.inputs[k];
            pt.push((iu(k, 1), iu(k, 1), 2.0 * s.w_steering * hb));
            pt.push((iu(k, 0), iu(k, 0), 2.0 * s.w_accel * hb));
            q[ih] += s.w_steering * u[1] * u[1] + s.w_accel * u[0] * u[0];
            if k + 1 < n {
                let v = cur.inputs[k + 1];
                for (j, w) in [(1usize, s.w_steer_rate), (0usize, s.w_jerk)] {
                    let c = w / hb;
                    pt.push((iu(k, j), iu(k, j), 2.0 * c));
                    pt.push((iu(k + 1, j), iu(k + 1, j), 2.0 * c));
                    pt.push((iu(k, j), iu(k + 1, j), -2.0 * c));
                    let d2 = (v[j] - u[j]).powi(2);
                    q[ih] -= w * d2 / (hb * hb);
                    phh += 2.0 * w * d2 / (hb * hb * hb);
                }
            }
        }
        pt.push((ih, ih, phh));
        q[ih] -= phh * hb;
        for k in 0..n {
            q[isg(k)] += s.penalty;
        }
        for i in 0..4 {
            q[ie(i)] += s.penalty * TERM_W[i];
            q[ie(4 + i)] += s.penalty * TERM_W[i];
        }
        // ---- equality rows ----
        let mut eq = Rows::default();
        for i in 0..4 {
            eq.row(&[(ix(0, i), 1.0)], start[i]);
        }
        for k in 0..n {
            let (xb, ub) = (cur.nodes[k], cur.inputs[k]);
            let f = interval(&xb, &ub, hb, l);
            let (a, b, c) = interval_jacobians(&xb, &ub, hb, l);
            for i in 0..4 {
                let mut e: [(usize, f64); 8] = [(0, 0.0); 8];
                e[0] = (ix(k + 1, i), 1.0);
                let mut rhs = f[i] - c[i] * hb;
                let mut ne = 1;
                for j in 0..4 {
                    if A_PATTERN[i][j] {
                        e[ne] = (ix(k, j), -a[i][j]);
                        ne += 1;
                    }
                    rhs -= a[i][j] * xb[j];
                }
                for j in 0..2 {
                    if B_PATTERN[i][j] {
                        e[ne] = (iu(k, j), -b[i][j]);
                        ne += 1;
                    }
                    rhs -= b[i][j] * ub[j];
                }
                e[ne] = (ih, -c[i]);
                eq.row(&e[..=ne], rhs);
            }
        }
        for i in 0..4 {
            eq.row(&[(ix(n, i), 1.0), (ie(i), -1.0), (ie(4 + i), 1.0)], goal[i]);
        }
        // ---- inequality rows (A z ≤ b) ----
        let mut le = Rows::default();
        for k in 1..=n {
            le.row(&[(ix(k, 3), 1.0), (isg(k - 1), -1.0)], s.v_max);
            le.row(&[(ix(k, 3), -1.0), (isg(k - 1), -1.0)], -s.v_min);
        }
        for k in 0..n {
            if k + 1 < n {
                le.row(
                    &[
                        (iu(k + 1, 1), 1.0),
                        (iu(k, 1), -1.0),
                        (ih, -s.delta_rate_max),
                        (isg(k), -1.0),
                    ],
                    0.0,
                );
                le.row(
                    &[
                        (iu(k + 1, 1), -1.0),
                        (iu(k, 1), 1.0),
                        (ih, -s.delta_rate_max),
                        (isg(k), -1.0),
                    ],
                    0.0,
                );
            }
        }
        // The first wheel angle against the truck's steering (module documentation), in
        // wheel-angle units: l (tan δ̄ / l + sec²δ̄ / l (δ₀ − δ̄) − κ₀) within ±l κ̇ t_r, elastic
        // on the first interval's slack.
        if let Some(k0) = s.start_kappa {
            let db = cur.inputs[0][1];
            let sec2 = 1.0 / (db.cos() * db.cos());
            let reach = l * s.kappa_rate * START_REACTION_S;
            let c = l * k0 - db.tan() + sec2 * db;
            le.row(&[(iu(0, 1), sec2), (isg(0), -1.0)], c + reach);
            le.row(&[(iu(0, 1), -sec2), (isg(0), -1.0)], reach - c);
        }
        le.row(&[(ih, 1.0)], h_max);
        le.row(&[(ih, -1.0)], -h_min);
        for k in (0..=n).filter(|&k| !lin_abs[k]) {
            le.row(&[(ix(k, 3), 1.0), (inu(k), -1.0)], 0.0);
            le.row(&[(ix(k, 3), -1.0), (inu(k), -1.0)], 0.0);
        }
        for k in 0..n {
            le.row(&[(isg(k), -1.0)], 0.0);
        }
        for i in 0..8 {
            le.row(&[(ie(i), -1.0)], 0.0);
        }
        // Trust region (rows marked for the stationarity residual).
        let tr_first = le.b.len();
        for k in 1..=n {
            let x = cur.nodes[k];
            for (i, r) in [(0, rp), (1, rp), (2, ratio * TR_PSI), (3, ratio * TR_V)] {
                le.row(&[(ix(k, i), 1.0)], x[i] + r);
                le.row(&[(ix(k, i), -1.0)], -x[i] + r);
            }
        }
        for k in 0..n {
            let u = cur.inputs[k];
            // Trust region intersected with the input limits (4.5).
            let (lo, hi) = ([s.a_min, -s.delta_max], [s.a_max, s.delta_max]);
            for (j, r) in [(0, ratio * TR_A), (1, ratio * TR_DELTA)] {
                le.row(&[(iu(k, j), 1.0)], (u[j] + r).min(hi[j]).max(lo[j]));
                le.row(&[(iu(k, j), -1.0)], -(u[j] - r).max(lo[j]).min(hi[j]));
            }
        }
        le.row(&[(ih, 1.0)], hb * (1.0 + ratio * TR_H));
        le.row(&[(ih, -1.0)], -hb * (1.0 - (ratio * TR_H).min(0.9)));
        let tr_last = le.b.len();
        // Obstacles: half-plane of the chord of each interval, on both of its nodes.
        let cv = &s.cover;
        let reach = obstacle_reach(enter, s.trust_m);
        for k in 0..n {
            let (x0, x1) = (cur.nodes[k], cur.nodes[k + 1]);
            for j in 0..cv.n {
                let d = cv.offsets[j];
                let (ax, ay) = cv.centre(j, x0[0], x0[1], x0[2]);
                let (bx, by) = cv.centre(j, x1[0], x1[1], x1[2]);
                for (oi, o) in obs.iter().enumerate() {
                    let r = o.r + cv.radius + s.margin;
                    let (dist, nx, ny) = chord_dist(ax, ay, bx, by, o);
                    let sticky = &mut obs_row[(k * cvn + j) * obs.len() + oi];
                    if !*sticky && dist - r > reach {
                        continue;
                    }
                    *sticky = true;
                    for (m, xm) in [(k, x0), (k + 1, x1)] {
                        let (sp, cp) = xm[2].sin_cos();
                        let cx = xm[0] + d * cp;
                        let cy = xm[1] + d * sp;
                        let g = nx * (cx - o.x) + ny * (cy - o.y);
                        let gpsi = d * (-nx * sp + ny * cp);
                        // g + G (z − z̄) ≥ r − σ  ⇔  −G z − σ ≤ g − G z̄ − r
                        let gz = nx * xm[0] + ny * xm[1] + gpsi * xm[2];
                        le.row(
                            &[
                                (ix(m, 0), -nx),
                                (ix(m, 1), -ny),
                                (ix(m, 2), -gpsi),
                                (isg(k), -1.0),
                            ],
                            g - gz - r,
                        );
                    }
                }
                // Map bounds on the interval's end node.
                let b = &s.bounds;
                let rc = cv.radius + s.bound_margin;
                let xm = x1;
                let (sp, cp) = xm[2].sin_cos();
                let cx = xm[0] + d * cp;
                let cy = xm[1] + d * sp;
                // (axis, sign, limit): sign·c ≤ sign·limit'
                for (side, (axis, sign, lim)) in [
                    (0usize, -1.0, b.x_min + rc),
                    (0, 1.0, b.x_max - rc),
                    (1, -1.0, b.y_min + rc),
                    (1, 1.0, b.y_max - rc),
                ]
                .into_iter()
                .enumerate()
                {
                    let c = if axis == 0 { cx } else { cy };
                    let sticky = &mut bound_row[(k * cvn + j) * 4 + side];
                    if !*sticky && sign * (lim - c) > reach {
                        continue;
                    }
                    *sticky = true;
                    let gpsi = if axis == 0 { -d * sp } else { d * cp };
                    // sign·(c̄ + ∂c (z − z̄)) ≤ sign·lim + σ
                    let cz = xm[axis] + gpsi * xm[2];
                    le.row(
                        &[
                            (ix(k + 1, axis), sign),
                            (ix(k + 1, 2), sign * gpsi),
                            (isg(k), -1.0),
                        ],
                        sign * (lim - c + cz),
                    );
                }
            }
            // Lateral acceleration |v² tan δ / l| ≤ a_lat at both nodes of the interval.
            let db = cur.inputs[k][1];
            let td = db.tan() / l;
            let sec2 = 1.0 / (db.cos() * db.cos() * l);
            for (side, (m, vm)) in [(k, x0[3]), (k + 1, x1[3])].into_iter().enumerate() {
                let g = vm * vm * td;
                let gv = 2.0 * vm * td;
                let gd = vm * vm * sec2;
                let sticky = &mut lat_row[2 * k + side];
                if !*sticky && !lateral_may_bind(g, gv, gd, enter, s.lateral_max) {
                    continue;
                }
                *sticky = true;
                let gz = gv * vm + gd * db;
                for sign in [1.0, -1.0] {
                    le.row(
                        &[(ix(m, 3), sign * gv), (iu(k, 1), sign * gd), (isg(k), -1.0)],
                        s.lateral_max - sign * (g - gz),
                    );
                }
            }
        }
        // ---- assemble ----
        let neq = eq.b.len();
        let m = neq + le.b.len();
        let mut ri = eq.ri;
        let mut ci = eq.ci;
        let mut vv = eq.v;
        ri.extend(le.ri.iter().map(|r| r + neq));
        ci.extend_from_slice(&le.ci);
        vv.extend_from_slice(&le.v);
        let mut bvec = eq.b;
        bvec.extend_from_slice(&le.b);
        let (pi, pj, pv): (Vec<usize>, Vec<usize>, Vec<f64>) = {
            let mut a = (Vec::new(), Vec::new(), Vec::new());
            for &(i, j, v) in &pt {
                let (i, j) = if i <= j { (i, j) } else { (j, i) };
                a.0.push(i);
                a.1.push(j);
                a.2.push(v);
            }
            a
        };
        out.build_time += t_build.elapsed();
        let t_qp = Instant::now();
        // Same pattern as the previous subproblem: update in place, the values handed over in
        // the CSC order of the solver's matrices; else a new solver.
        let reused = match (qp.as_mut(), patterns.as_ref()) {
            (Some(sv), Some((pa, pp))) if pa.matches(&ri, &ci) && pp.matches(&pi, &pj) => {
                pa.values(&vv, &mut a_values);
                pp.values(&pv, &mut p_values);
                sv.update(&settings, &p_values, &q, &a_values, &bvec)
            }
            _ => false,
        };
        if !reused {
            let (amat, pa) = Pattern::build(m, nvar, &ri, &ci, &vv);
            let (pmat, pp) = Pattern::build(nvar, nvar, &pi, &pj, &pv);
            qp = QpSolver::new(s.qp_backend, &pmat, &q, &amat, &bvec, neq, &settings);
            patterns = Some((pa, pp));
        }
        let Some(solver) = qp.as_mut() else {
            ratio *= 0.3;
            continue;
        };
        solver.solve();
        out.qp_time += t_qp.elapsed();
        out.qp_iterations += solver.iterations() as usize;

        let st = solver.status();
        if !matches!(st, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            if matches!(st, SolverStatus::MaxTime) {
                out.out_of_time = true;
                break;
            }
            // Accumulated defects can make a tiny trust region infeasible: restart from the
            // re-simulated (defect-free) iterate.
            cur = resimulate(start, &cur, l);
            phi = merit(&cur, start, goal, obs, s);
            ratio *= 0.5;
            if ratio < 1e-3 {
                break;
            }
            continue;
        }
        let z = solver.x();
        let y = solver.z();
        // Stationarity at the linearisation point z̄ with the QP's multipliers (trust region left out).
        {
            let mut zb = vec![0.0; nvar];
            for k in 0..=n {
                for i in 0..4 {
                    zb[ix(k, i)] = cur.nodes[k][i];
                }
                zb[inu(k)] = if lin_abs[k] {
                    0.0
                } else {
                    cur.nodes[k][3].abs()
                };
            }
            for k in 0..n {
                zb[iu(k, 0)] = cur.inputs[k][0];
                zb[iu(k, 1)] = cur.inputs[k][1];
                zb[isg(k)] = segment_violation(&cur, k, obs, s);
            }
            zb[ih] = hb;
            for i in 0..4 {
                let e = cur.nodes[n][i] - goal[i];
                zb[ie(i)] = e.max(0.0);
                zb[ie(4 + i)] = (-e).max(0.0);
            }
            let mut g = q.clone();
            for t in 0..pi.len() {
                let (i, j, v) = (pi[t], pj[t], pv[t]);
                g[i] += v * zb[j];
                if i != j {
                    g[j] += v * zb[i];
                }
            }
            for t in 0..ri.len() {
                let r = ri[t];
                if r >= neq + tr_first && r < neq + tr_last {
                    continue;
                }
                g[ci[t]] += vv[t] * y[r];
            }
            // Scale to the objective's size.
            out.kkt_residual =
                g.iter().fold(0.0f64, |a, v| a.max(v.abs())) / (1.0 + objective(&cur, s).abs());
        }
        let mut cand = cur.clone();
        let mut step: f64 = 0.0;
        for k in 0..=n {
            for i in 0..4 {
                let sc = [s.trust_m, s.trust_m, TR_PSI, TR_V][i];
                step = step.max((z[ix(k, i)] - cur.nodes[k][i]).abs() / sc);
                cand.nodes[k][i] = z[ix(k, i)];
            }
        }
        for k in 0..n {
            for j in 0..2 {
                let sc = [TR_A, TR_DELTA][j];
                step = step.max((z[iu(k, j)] - cur.inputs[k][j]).abs() / sc);
                cand.inputs[k][j] = z[iu(k, j)];
            }
        }
        cand.nodes[0] = *start;
        cand.h = z[ih].max(h_min);
        step = step.max((cand.h - hb).abs() / (TR_H * hb));
        out.step_norm = step;
        let model = solver.obj_val() + {
            // Constant of the model: J(z̄) − m_lin(z̄) with σ = e = 0 parts dropped.
            let mut c = objective(&cur, s);
            let mut zb = vec![0.0; nvar];
            for k in 0..=n {
                for i in 0..4 {
                    zb[ix(k, i)] = cur.nodes[k][i];
                }
                zb[inu(k)] = if lin_abs[k] {
                    0.0
                } else {
                    cur.nodes[k][3].abs()
                };
            }
            for k in 0..n {
                zb[iu(k, 0)] = cur.inputs[k][0];
                zb[iu(k, 1)] = cur.inputs[k][1];
            }
            zb[ih] = hb;
            for (i, v) in zb.iter().enumerate() {
                c -= q[i] * v;
            }
            for t in 0..pi.len() {
                let (i, j, v) = (pi[t], pj[t], pv[t]);
                c -= if i == j {
                    0.5 * v * zb[i] * zb[i]
                } else {
                    v * zb[i] * zb[j]
                };
            }
            c
        };
        let phi_new = merit(&cand, start, goal, obs, s);
        let predicted = phi - model;
        let actual = phi - phi_new;
        let small = 1e-7 * (1.0 + phi.abs());
        let rho = if predicted > small {
            actual / predicted
        } else if actual >= -small {
            1.0
        } else {
            -1.0
        };
        if rho > 0.1 {
            cur = cand;
            phi = phi_new;
            out.last = cur.clone();
            out.violation = violation(&cur, start, goal, obs, s);
            // Candidates for output are re-simulated: the published path is exactly what the
            // planned inputs produce.
            let sim = resimulate(start, &cur, l);
            if let Some(j) = feasible(&sim) {
                // This iterate and the previous one that passed the checks have (almost) the
                // same objective: the published path has settled.
                settled = out.best_iteration > 0
                    && out.best.as_ref().is_some_and(|(_, jp)| {
                        (jp - j).abs() <= OBJECTIVE_TOLERANCE * (1.0 + j.abs())
                    });
                // Accepted steps lower the merit monotonically: the latest safe iterate is the
                // best one (an earlier one may have a lower J only by using the tolerances).
                out.best = Some((sim, j));
                out.best_iteration = out.iterations;
            }
            if rho > 0.75 && step > 0.8 * ratio {
                ratio = (ratio * 2.0).min(4.0);
            } else if rho < 0.25 {
                ratio *= 0.5;
            }
        } else {
            ratio *= REJECT_SHRINK;
        }
        // Converged: the step is below tolerance, or the convex model predicts (almost) no
        // further decrease of the merit, with the constraints satisfied; or the published
        // (re-simulated, checked) path's objective has settled.
        let flat = predicted.abs() <= 1e-5 * (1.0 + phi.abs())
            || (rho > 0.1 && actual.abs() <= 1e-4 * (1.0 + phi.abs()));
        let by_step = (step < s.step_tolerance || flat) && out.violation < 1e-3;
        if by_step || settled {
            out.converged = true;
            out.objective_settled = !by_step;
            break;
        }
        if ratio < 1e-4 {
            break;
        }
    }
    out
}

/// The nodes obtained by applying the inputs of `t` from `start` with the exact interval map.
pub fn resimulate(start: &State, t: &Trajectory, l: f64) -> Trajectory {
    let mut nodes = Vec::with_capacity(t.nodes.len());
    let mut x = *start;
    nodes.push(x);
    for u in &t.inputs {
        x = interval(&x, u, t.h, l);
        nodes.push(x);
    }
    Trajectory {
        nodes,
        inputs: t.inputs.clone(),
        h: t.h,
    }
}

/// Dense samples `(t, state, input)` of a trajectory: `sub` Runge–Kutta points per interval,
/// integrated from each node with the interval's input.
pub fn dense(t: &Trajectory, l: f64, sub: usize) -> Vec<(f64, State, Input)> {
    let mut out = Vec::with_capacity(t.inputs.len() * sub + 1);
    let dt = t.h / sub as f64;
    for (k, u) in t.inputs.iter().enumerate() {
        let mut x = t.nodes[k];
        for i in 0..sub {
            out.push(((k * sub + i) as f64 * dt, x, *u));
            x = super::model::rk4(&x, u, dt, l);
        }
    }
    let last_u = t.inputs.last().copied().unwrap_or([0.0, 0.0]);
    out.push((t.duration(), *t.nodes.last().unwrap_or(&[0.0; 4]), last_u));
    out
}

#[cfg(test)]
mod tests;
