//! Dense, allocation-free convex QP solver for the condensed low-level MPC problem (3.4, 3.6).
//!
//! # Problem
//! `minimize ½ zᵀ H z + gᵀ z  subject to  A z ≤ b`, with `H` symmetric positive definite (the MPC
//! keeps it so: every input and every slack carries a strictly positive quadratic weight).
//!
//! # Why a dual active-set method (Goldfarb–Idnani) of our own
//! clarabel 0.11 allocates on every solve (its internal timers) and cannot be warm started, so it
//! cannot run inside the allocation-free control tick. The condensed MPC QP is small and dense
//! (8 blocks × 3 inputs + ≤ 15 slacks ≈ 40 variables) but has many inequality rows (input, rate and
//! state limits and one obstacle half-plane per obstacle and step: several hundred), of which only
//! a handful are active at the optimum. That is the case a dual active-set method handles best:
//! - it starts from the unconstrained minimum `-H⁻¹g` and adds only violated constraints, so the
//!   cost is one Cholesky factorisation (n³/3) plus, per active-set change, one pass over the rows
//!   (m·n) and O(n²) Givens updates; an interior-point method would instead factor
//!   `H + Aᵀ D A` (m·n² + n³/3) at each of its 10–30 iterations, touching every inactive row;
//! - it needs no feasible starting point (the MPC's slacks make the problem always feasible, and a
//!   genuinely infeasible problem is detected as "no step possible");
//! - the iterate is exact up to round-off at termination (no barrier parameter), which is what
//!   the 1e-6 agreement with clarabel in the tests needs;
//! - the iteration count is bounded by `max_iterations` (each iteration is one add or drop of a
//!   constraint), and a warm start is a hint: the previous tick's active rows are tried first.
//!
//! The implementation follows Goldfarb & Idnani (1983), "A numerically stable dual method for
//! solving strictly convex quadratic programs", in the `J = L⁻ᵀ`, `R` upper-triangular form of
//! their paper (and of `quadprog` / `eiquadprog`), with Givens rotations for adding and dropping
//! constraints. Every row carries a column span `[lo, hi)` of its non-zeros, so bound and rate rows
//! cost O(1) instead of O(n), and rows are screened: a row whose last slack exceeds
//! `‖aᵢ‖ · (distance the iterate travelled since)` cannot be violated and is not re-evaluated.
//! A full scan over the rows also keeps the next [`MAX_CANDIDATES`] most violated rows as
//! candidates: the following steps evaluate only these and take the most violated of them, and
//! scan all rows again when none is violated any more or the best of them is less violated
//! than the most violated row left out of the list was. On the hardest problems of the shipped
//! scenarios (60-110 active-set changes over 370-450 rows, many of which stay within reach of
//! the iterate, so the screening keeps few out) this evaluates 2-3x fewer rows for 0-10 % more
//! steps: busy_road tick 846 20 367 → 6 978 evaluations, 104 → 110 steps; method1 tick 716
//! 10 845 → 4 681, 67 → 73 (session 16, `benches/examples/qp_trace.rs`).
//! At the end the optimum of the final active set is recomputed in closed form (a polish step
//! that removes round-off accumulated over many steps; kept only when feasible and not worse).
//!
//! # Memory allocation
//! [`DenseQp::new`] and [`ActiveSetSolver::new`] allocate every buffer for the capacities they are
//! given; [`ActiveSetSolver::solve`] allocates nothing.

// Index loops mirror the matrix notation; NaN-rejecting negated comparisons are intended.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

/// Status of one QP solve (a solver limit is a status, not an error).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Optimal to working precision.
    Optimal,
    /// Stopped at the iteration bound; the iterate is not optimal (and may be infeasible).
    MaxIterations,
    /// The constraints admit no point.
    Infeasible,
    /// `H` is not positive definite (Cholesky failed).
    NotConvex,
    /// A NaN or infinity in the data or the result.
    NonFinite,
}

/// A dense QP `min ½ zᵀHz + gᵀz s.t. Az ≤ b` in pre-allocated row-major buffers.
#[derive(Debug, Clone)]
pub struct DenseQp {
    cap_n: usize,
    cap_m: usize,
    /// Variables in use.
    pub n: usize,
    /// Constraint rows in use.
    pub m: usize,
    /// Hessian, row `i` at `h[i * n ..]` (full symmetric storage; the stride is the problem's
    /// own width, not the capacity, so a problem occupies a compact block whatever the
    /// capacity: fewer cache lines per row and per matrix).
    pub h: Vec<f64>,
    /// Linear term.
    pub g: Vec<f64>,
    /// Constraint rows, row `i` at `a[i * n ..]`.
    pub a: Vec<f64>,
    /// Right-hand sides.
    pub b: Vec<f64>,
    /// First column that may be non-zero in each row.
    pub lo: Vec<usize>,
    /// One past the last column that may be non-zero in each row.
    pub hi: Vec<usize>,
    /// Identity of each row across successive problems (the warm-start hint is kept as keys,
    /// so a row that moved to another index is still found). Defaults to the row index; a
    /// caller that sets keys keeps them strictly increasing in row order.
    pub key: Vec<u32>,
}

impl DenseQp {
    /// Buffers for at most `cap_n` variables and `cap_m` rows.
    ///
    /// # Memory allocation
    /// `cap_n² + cap_m·cap_n + 2 cap_n + 4 cap_m` words.
    pub fn new(cap_n: usize, cap_m: usize) -> Self {
        Self {
            cap_n,
            cap_m,
            n: 0,
            m: 0,
            h: vec![0.0; cap_n * cap_n],
            g: vec![0.0; cap_n],
            a: vec![0.0; cap_m * cap_n],
            b: vec![0.0; cap_m],
            lo: vec![0; cap_m],
            hi: vec![0; cap_m],
            key: vec![0; cap_m],
        }
    }

    /// Variable capacity (`h` and `a` have room for rows of this width; their stride is `n`).
    pub fn cap_n(&self) -> usize {
        self.cap_n
    }

    /// Row capacity.
    pub fn cap_m(&self) -> usize {
        self.cap_m
    }

    /// Starts a new problem with `n` variables: zero `H`, `g` and no rows. Returns false when
    /// `n` exceeds the capacity.
    pub fn reset(&mut self, n: usize) -> bool {
        if n > self.cap_n {
            return false;
        }
        self.n = n;
        self.m = 0;
        self.h[..n * n].fill(0.0);
        self.g[..n].fill(0.0);
        true
    }

    /// `H[i][j]`.
    #[inline]
    pub fn h_at(&self, i: usize, j: usize) -> f64 {
        self.h[i * self.n + j]
    }

    /// Adds `v` to `H[i][j]` (caller keeps symmetry).
    #[inline]
    pub fn h_add(&mut self, i: usize, j: usize, v: f64) {
        self.h[i * self.n + j] += v;
    }

    /// Opens a new zero row covering columns `[lo, hi)`; returns its index, or `None` when the
    /// row capacity is exhausted (the caller counts that as an overflow).
    pub fn push_row(&mut self, lo: usize, hi: usize, b: f64) -> Option<usize> {
        if self.m >= self.cap_m || lo > hi || hi > self.n {
            return None;
        }
        let i = self.m;
        self.m += 1;
        self.a[i * self.n..(i + 1) * self.n].fill(0.0);
        self.lo[i] = lo;
        self.hi[i] = hi;
        self.b[i] = b;
        self.key[i] = i as u32;
        Some(i)
    }

    /// Sets the key of row `i` (see [`Self::key`]).
    #[inline]
    pub fn set_key(&mut self, i: usize, key: u32) {
        debug_assert!(i == 0 || self.key[i - 1] < key, "row keys must increase");
        self.key[i] = key;
    }

    /// The row with key `key`, if any (keys increasing in row order).
    #[inline]
    pub fn row_of_key(&self, key: u32) -> Option<usize> {
        self.key[..self.m].binary_search(&key).ok()
    }

    /// Row `i` of `A` (full width `n`).
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.a[i * self.n..(i + 1) * self.n]
    }

    /// Mutable row `i` of `A`; entries outside `[lo, hi)` must stay zero.
    #[inline]
    pub fn row_mut(&mut self, i: usize) -> &mut [f64] {
        let n = self.n;
        &mut self.a[i * n..(i + 1) * n]
    }

    /// `aᵢ · z` over the row's span.
    #[inline]
    pub fn row_dot(&self, i: usize, z: &[f64]) -> f64 {
        let (lo, hi) = (self.lo[i], self.hi[i]);
        dot(&self.a[i * self.n + lo..i * self.n + hi], &z[lo..hi])
    }

    /// `½ zᵀ H z + gᵀ z`.
    pub fn objective(&self, z: &[f64]) -> f64 {
        let n = self.n;
        let mut f = 0.0;
        for i in 0..n {
            let hz = dot(&self.h[i * n..(i + 1) * n], &z[..n]);
            f += z[i] * (0.5 * hz + self.g[i]);
        }
        f
    }

    /// Largest violation `max(aᵢ·z − bᵢ, 0)` over the rows.
    pub fn max_violation(&self, z: &[f64]) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.m {
            v = v.max(self.row_dot(i, z) - self.b[i]);
        }
        v
    }
}

/// Result of [`ActiveSetSolver::solve`]; the solution is [`ActiveSetSolver::solution`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpResult {
    /// Outcome.
    pub status: QpStatus,
    /// Active-set changes (adds and drops) used.
    pub iterations: u32,
    /// Objective at the returned point.
    pub objective: f64,
    /// Active constraints at the returned point.
    pub active: u32,
}

/// Goldfarb–Idnani dual active-set solver with pre-allocated work space.
#[derive(Debug, Clone)]
pub struct ActiveSetSolver {
    cap_n: usize,
    cap_m: usize,
    /// `Jᵀ` with `J = L⁻ᵀ` then rotated; `n × n`, stride `n` (the problem's width). Stored transposed so that
    /// the columns of `J` the Givens rotations and `Jᵀn⁺` work on are contiguous rows.
    jt: Vec<f64>,
    /// Upper-triangular `R`, stride `n`.
    r: Vec<f64>,
    /// Cholesky factor work space.
    l: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    rr: Vec<f64>,
    np: Vec<f64>,
    u: Vec<f64>,
    active: Vec<usize>,
    x: Vec<f64>,
    s: Vec<f64>,
    /// `1/‖aᵢ‖` of every row evaluated in this solve, for the screening bound.
    inv_norm: Vec<f64>,
    /// Screening: row i cannot be violated while the path length `Σ t‖z‖` of the iterate is
    /// below `reach[i]` (`+∞` for active and excluded rows, `-∞` for rows to evaluate).
    reach: Vec<f64>,
    is_active: Vec<bool>,
    excluded: Vec<bool>,
    /// Keys ([`DenseQp::key`]) of the rows active at the last solve.
    hint: Vec<u32>,
    hint_len: usize,
    /// A copy of the hint ([`Self::save_hint`]).
    saved_hint: Vec<u32>,
    saved_hint_len: usize,
    q: usize,
    r_norm: f64,
    /// Objective at `x` when [`Self::polish`] computed it (saves [`Self::finish`] an `n²` pass).
    objective_at_x: Option<f64>,
    /// Feasibility tolerance on `aᵢ·z − bᵢ`, relative to `1 + |bᵢ|`.
    pub feas_tol: f64,
    /// Violated rows a full scan keeps besides the most violated one (at most
    /// [`MAX_CANDIDATES`]; 0: every step scans all rows). The next steps take the most violated
    /// of these, evaluated again, and scan all rows only when none of them is violated any
    /// more or the most violated of them is less violated than the most violated row left out
    /// of the list was at the scan (the optimum is the same; only the order in which rows are
    /// added changes).
    pub candidates: usize,
    /// The most violated scaled slack at the last full scan among the rows not kept: a
    /// candidate now less violated than that is not taken (a row outside the list may be worse).
    cand_out: f64,
    /// The candidate list, most violated first at the scan (`cand_v`: scaled slack).
    cand: [usize; MAX_CANDIDATES + 1],
    cand_v: [f64; MAX_CANDIDATES + 1],
    n_cand: usize,
    stats: SolveStats,
}

/// Capacity of [`ActiveSetSolver::candidates`].
pub const MAX_CANDIDATES: usize = 15;

/// Where the last solve's work went ([`ActiveSetSolver::stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolveStats {
    /// Candidate rows taken from the warm-start hint (each is then added, or found linearly
    /// dependent and excluded).
    pub hinted_adds: u32,
    /// Candidate rows found by a scan over all rows or taken from its candidate list.
    pub scanned_adds: u32,
    /// Active rows dropped (a partial or a dual-only step, or a dependent row undone).
    pub drops: u32,
    /// Scans over all rows.
    pub scans: u32,
    /// Row evaluations `aᵢ·x` (the screening skips the others).
    pub row_evals: u32,
}

impl ActiveSetSolver {
    /// Work space for at most `cap_n` variables and `cap_m` rows.
    ///
    /// # Memory allocation
    /// About `3 cap_n² + 9 cap_n + 4 cap_m` words.
    pub fn new(cap_n: usize, cap_m: usize) -> Self {
        Self {
            cap_n,
            cap_m,
            jt: vec![0.0; cap_n * cap_n],
            r: vec![0.0; cap_n * cap_n],
            l: vec![0.0; cap_n * cap_n],
            d: vec![0.0; cap_n],
            z: vec![0.0; cap_n],
            rr: vec![0.0; cap_n + 1],
            np: vec![0.0; cap_n],
            u: vec![0.0; cap_n + 1],
            active: vec![0; cap_n + 1],
            x: vec![0.0; cap_n],
            s: vec![0.0; cap_m],
            inv_norm: vec![0.0; cap_m],
            reach: vec![0.0; cap_m],
            is_active: vec![false; cap_m],
            excluded: vec![false; cap_m],
            hint: vec![0; cap_n],
            hint_len: 0,
            saved_hint: vec![0; cap_n],
            saved_hint_len: 0,
            q: 0,
            r_norm: 1.0,
            objective_at_x: None,
            feas_tol: 1e-9,
            candidates: MAX_CANDIDATES,
            cand_out: 0.0,
            cand: [0; MAX_CANDIDATES + 1],
            cand_v: [0.0; MAX_CANDIDATES + 1],
            n_cand: 0,
            stats: SolveStats::default(),
        }
    }

    /// Where the last solve's work went.
    pub fn stats(&self) -> SolveStats {
        self.stats
    }

    /// The last solution (`n` entries of the last solved problem).
    pub fn solution(&self) -> &[f64] {
        &self.x
    }

    /// Indices of the active rows at the last solution.
    pub fn active_rows(&self) -> &[usize] {
        &self.active[..self.q]
    }

    /// Lagrange multipliers of [`Self::active_rows`] (all ≥ 0 at an optimum).
    pub fn active_duals(&self) -> &[f64] {
        &self.u[..self.q]
    }

    /// Forgets the warm-start hint.
    pub fn clear_hint(&mut self) {
        self.hint_len = 0;
    }

    /// Keeps a copy of the warm-start hint, e.g. before solving a variant of the problem whose
    /// active set should not become the hint of the next solve ([`Self::restore_hint`]).
    pub fn save_hint(&mut self) {
        let n = self.hint_len.min(self.hint.len());
        self.saved_hint[..n].copy_from_slice(&self.hint[..n]);
        self.saved_hint_len = n;
    }

    /// Makes the copy of [`Self::save_hint`] the warm-start hint again.
    pub fn restore_hint(&mut self) {
        let n = self.saved_hint_len;
        self.hint[..n].copy_from_slice(&self.saved_hint[..n]);
        self.hint_len = n;
    }

    /// Solves `qp`. When `warm` is set, the rows active at the previous solve are tried first
    /// (a hint only: the answer is the same, the path to it is usually shorter).
    pub fn solve(&mut self, qp: &DenseQp, max_iterations: u32, warm: bool) -> QpResult {
        let n = qp.n;
        let m = qp.m;
        let cn = n;
        let fail = |status| QpResult {
            status,
            iterations: 0,
            objective: f64::NAN,
            active: 0,
        };
        if n > self.cap_n || m > self.cap_m {
            return fail(QpStatus::NonFinite);
        }
        if !warm {
            self.hint_len = 0;
        }
        // The hint (keys of the previous active rows) is mapped to rows of this problem.
        let hint_len = self.hint_len.min(self.hint.len());
        self.hint_len = 0;
        self.q = 0;
        self.r_norm = 1.0;
        self.objective_at_x = None;
        self.stats = SolveStats::default();
        self.n_cand = 0;
        let kc = self.candidates.min(MAX_CANDIDATES);

        // Cholesky H = L Lᵀ (lower, row-major: every inner product runs along two rows).
        for i in 0..n {
            let (done, cur) = self.l.split_at_mut(i * cn);
            let li = &mut cur[..n];
            for k in 0..=i {
                let s = if k < i {
                    qp.h_at(i, k) - dot(&li[..k], &done[k * cn..k * cn + k])
                } else {
                    qp.h_at(i, i) - dot(&li[..i], &li[..i])
                };
                if k == i {
                    if s.is_nan() || s <= 1e-14 * qp.h_at(i, i).abs().max(1e-300) {
                        return fail(if s.is_finite() {
                            QpStatus::NotConvex
                        } else {
                            QpStatus::NonFinite
                        });
                    }
                    li[i] = s.sqrt();
                } else {
                    li[k] = s / done[k * cn + k];
                }
            }
        }
        // Jᵀ = L⁻¹ (lower triangular), row by row: row i = (eᵢ − Σ_{p<i} L[i][p] row p) / L[i][i].
        for i in 0..n {
            let (done, cur) = self.jt.split_at_mut(i * cn);
            let row = &mut cur[..n];
            row.fill(0.0);
            let lii = self.l[i * cn + i];
            for p in 0..i {
                let f = -self.l[i * cn + p] / lii;
                if f != 0.0 {
                    axpy(&mut row[..=p], f, &done[p * cn..p * cn + p + 1]);
                }
            }
            row[i] = 1.0 / lii;
        }
        // Unconstrained minimum x = -J Jᵀ g.
        for k in 0..n {
            self.d[k] = dot(&self.jt[k * cn..k * cn + k + 1], &qp.g[..k + 1]);
        }
        self.x[..n].fill(0.0);
        for k in 0..n {
            let f = -self.d[k];
            axpy(&mut self.x[..k + 1], f, &self.jt[k * cn..k * cn + k + 1]);
        }
        // Rows: the slack of a row and its norm (for the screening bound) are computed at its
        // first evaluation (`s = -∞` marks a row not evaluated yet).
        self.is_active[..m].fill(false);
        self.excluded[..m].fill(false);
        self.s[..m].fill(f64::NEG_INFINITY);
        self.reach[..m].fill(f64::NEG_INFINITY);
        // Screening: |Δsᵢ| ≤ ‖aᵢ‖ ‖Δx‖ ≤ ‖aᵢ‖ (travel − travel at the evaluation), so a row
        // whose last slack sᵢ > 0 stays feasible until travel reaches that point + sᵢ/‖aᵢ‖.
        let mut travel = 0.0f64;
        for v in self.u[..=n].iter_mut() {
            *v = 0.0;
        }

        let mut iterations: u32 = 0;
        let mut hint_pos = 0usize;
        'outer: loop {
            // Step 1: the most violated row (hinted rows first).
            let mut ip = usize::MAX;
            let mut worst = 0.0;
            let mut hinted = false;
            while hint_pos < hint_len {
                let key = self.hint[hint_pos];
                hint_pos += 1;
                let Some(i) = qp.row_of_key(key) else {
                    continue;
                };
                if !self.is_active[i] && !self.excluded[i] {
                    let si = self.eval_row(qp, i, travel);
                    if si < -self.feas_tol * (1.0 + qp.b[i].abs()) {
                        ip = i;
                        hinted = true;
                        break;
                    }
                }
            }
            // Then the most violated candidate of the last full scan (the others stay listed
            // while violated).
            if ip == usize::MAX && self.n_cand > 0 {
                let nc = self.n_cand;
                self.n_cand = 0;
                for c in 0..nc {
                    let i = self.cand[c];
                    if self.is_active[i] || self.excluded[i] {
                        continue;
                    }
                    let si = self.eval_row(qp, i, travel);
                    let scale = 1.0 + qp.b[i].abs();
                    if si < -self.feas_tol * scale {
                        let scaled = si / scale;
                        if scaled < worst {
                            if ip != usize::MAX {
                                self.cand[self.n_cand] = ip;
                                self.n_cand += 1;
                            }
                            worst = scaled;
                            ip = i;
                        } else {
                            self.cand[self.n_cand] = i;
                            self.n_cand += 1;
                        }
                    }
                }
                if ip != usize::MAX && worst > self.cand_out {
                    // Less violated than a row left out of the list was: scan all rows.
                    ip = usize::MAX;
                }
            }
            if ip == usize::MAX {
                self.stats.scans += 1;
                self.n_cand = 0;
                self.cand_out = 0.0;
                for i in 0..m {
                    if travel < self.reach[i] {
                        continue;
                    }
                    let si = self.eval_row(qp, i, travel);
                    let scale = 1.0 + qp.b[i].abs();
                    if si < -self.feas_tol * scale {
                        self.offer_candidate(i, si / scale, kc + 1);
                    }
                }
                if self.n_cand > 0 {
                    ip = self.cand[0];
                    self.n_cand -= 1;
                    for c in 0..self.n_cand {
                        self.cand[c] = self.cand[c + 1];
                        self.cand_v[c] = self.cand_v[c + 1];
                    }
                }
            }
            if ip == usize::MAX {
                break 'outer;
            }
            if hinted {
                self.stats.hinted_adds += 1;
            } else {
                self.stats.scanned_adds += 1;
            }
            if !self.s[ip].is_finite() {
                return self.finish(qp, QpStatus::NonFinite, iterations);
            }
            // n⁺ = -a_ip (the GI form is n·x ≥ b'), zero outside the row's span.
            let (lo, hi) = (qp.lo[ip], qp.hi[ip]);
            self.np[..n].fill(0.0);
            {
                let row = qp.row(ip);
                for k in lo..hi {
                    self.np[k] = -row[k];
                }
            }
            self.u[self.q] = 0.0;
            loop {
                iterations += 1;
                if iterations > max_iterations {
                    return self.finish(qp, QpStatus::MaxIterations, iterations - 1);
                }
                let q = self.q;
                // d = Jᵀ n⁺ over the row's span.
                for k in 0..n {
                    self.d[k] = dot(&self.jt[k * cn + lo..k * cn + hi], &self.np[lo..hi]);
                }
                // z = J₂ d₂ (primal step direction).
                self.z[..n].fill(0.0);
                for k in q..n {
                    let f = self.d[k];
                    if f != 0.0 {
                        axpy(&mut self.z[..n], f, &self.jt[k * cn..k * cn + n]);
                    }
                }
                let zz = dot(&self.z[..n], &self.z[..n]);
                // r = R⁻¹ d₁ (dual step direction).
                for i in (0..q).rev() {
                    let mut s = self.d[i];
                    for k in i + 1..q {
                        s -= self.r[i * cn + k] * self.rr[k];
                    }
                    self.rr[i] = s / self.r[i * cn + i];
                }
                // Partial step: largest dual step keeping the multipliers ≥ 0.
                let mut t1 = f64::INFINITY;
                let mut l = usize::MAX;
                for k in 0..q {
                    if self.rr[k] > 0.0 {
                        let t = self.u[k] / self.rr[k];
                        if t < t1 {
                            t1 = t;
                            l = k;
                        }
                    }
                }
                // Full step: makes row ip active.
                let t2 = if zz > f64::EPSILON {
                    let znp = dot(&self.z[lo..hi], &self.np[lo..hi]);
                    if znp > 0.0 {
                        -self.s[ip] / znp
                    } else {
                        f64::INFINITY
                    }
                } else {
                    f64::INFINITY
                };
                let t = t1.min(t2);
                if !t.is_finite() {
                    if t.is_nan() {
                        return self.finish(qp, QpStatus::NonFinite, iterations);
                    }
                    return self.finish(qp, QpStatus::Infeasible, iterations);
                }
                if t2 == f64::INFINITY {
                    // Dual step only, then drop the blocking constraint.
                    for k in 0..q {
                        self.u[k] -= t * self.rr[k];
                    }
                    self.u[q] += t;
                    self.drop_constraint(l, n);
                    continue;
                }
                for k in 0..n {
                    self.x[k] += t * self.z[k];
                }
                travel += t * zz.sqrt();
                for k in 0..q {
                    self.u[k] -= t * self.rr[k];
                }
                self.u[q] += t;
                if t2 <= t1 {
                    // Full step: add ip.
                    self.active[q] = ip;
                    if self.add_constraint(n) {
                        self.is_active[ip] = true;
                    } else {
                        // Linearly dependent within round-off: undo and never try it again.
                        self.drop_constraint(self.q - 1, n);
                        self.excluded[ip] = true;
                    }
                    self.reach[ip] = f64::INFINITY;
                    continue 'outer;
                }
                // Partial step: drop l, ip stays the candidate.
                self.drop_constraint(l, n);
                self.eval_row(qp, ip, travel);
            }
        }
        self.polish(qp, travel);
        self.finish(qp, QpStatus::Optimal, iterations)
    }

    /// Offers violated row `i` (scaled slack `scaled`) to the candidate list of a full scan,
    /// which keeps the `cap` most violated, most violated first (on a tie the earlier row);
    /// the most violated row left out goes to `cand_out`.
    #[inline]
    fn offer_candidate(&mut self, i: usize, scaled: f64, cap: usize) {
        let mut p = self.n_cand;
        if p == cap && !(scaled < self.cand_v[p - 1]) {
            self.cand_out = self.cand_out.min(scaled);
            return;
        }
        if p == cap {
            p -= 1;
            self.cand_out = self.cand_out.min(self.cand_v[p]);
        } else {
            self.n_cand += 1;
        }
        while p > 0 && scaled < self.cand_v[p - 1] {
            self.cand[p] = self.cand[p - 1];
            self.cand_v[p] = self.cand_v[p - 1];
            p -= 1;
        }
        self.cand[p] = i;
        self.cand_v[p] = scaled;
    }

    /// Evaluates the slack `bᵢ − aᵢ·x` of row `i` at path length `travel` (and its norm at the
    /// row's first evaluation of this solve).
    #[inline]
    fn eval_row(&mut self, qp: &DenseQp, i: usize, travel: f64) -> f64 {
        self.stats.row_evals += 1;
        let (lo, hi) = (qp.lo[i], qp.hi[i]);
        let r = &qp.a[i * qp.n + lo..i * qp.n + hi];
        let x = &self.x[lo..hi];
        let ax = if self.s[i] == f64::NEG_INFINITY {
            let (ax, nn) = dot_and_norm2(r, x);
            self.inv_norm[i] = 1.0 / nn.sqrt();
            ax
        } else {
            dot(r, x)
        };
        let si = qp.b[i] - ax;
        self.s[i] = si;
        // NaN and non-positive slacks are evaluated again at every scan.
        self.reach[i] = if si > 0.0 {
            travel + si * self.inv_norm[i]
        } else {
            f64::NEG_INFINITY
        };
        si
    }

    /// Recomputes the optimum of the final active set in one shot, `x = J₁R⁻ᵀb'_A − J₂J₂ᵀg`
    /// (the closed form behind the GI steps), which removes the round-off accumulated over many
    /// steps. Kept only when it is feasible and not worse. The feasibility check uses the
    /// screening bound of the solve: a row whose last slack exceeds
    /// `‖aᵢ‖ (travel since its evaluation + ‖x_polished − x‖)` is feasible at the polished point.
    fn polish(&mut self, qp: &DenseQp, travel: f64) {
        let n = qp.n;
        let q = self.q;
        let cn = n;
        // w = R⁻ᵀ b'_A (forward substitution), b' = -b for the rows n = -a.
        for i in 0..q {
            let mut s = -qp.b[self.active[i]];
            for k in 0..i {
                s -= self.r[k * cn + i] * self.rr[k];
            }
            self.rr[i] = s / self.r[i * cn + i];
        }
        // d₂ = J₂ᵀ g
        for k in q..n {
            self.d[k] = dot(&self.jt[k * cn..k * cn + n], &qp.g[..n]);
        }
        self.z[..n].fill(0.0);
        for k in 0..n {
            let f = if k < q { self.rr[k] } else { -self.d[k] };
            axpy(&mut self.z[..n], f, &self.jt[k * cn..k * cn + n]);
        }
        if self.z[..n].iter().any(|v| !v.is_finite()) {
            return;
        }
        let mut dz2 = 0.0;
        for k in 0..n {
            dz2 += (self.z[k] - self.x[k]) * (self.z[k] - self.x[k]);
        }
        let dz = dz2.sqrt();
        for i in 0..qp.m {
            let tol = self.feas_tol * (1.0 + qp.b[i].abs());
            if !self.is_active[i] && !self.excluded[i] && travel + dz < self.reach[i] {
                continue;
            }
            if qp.row_dot(i, &self.z) - qp.b[i] > tol {
                return;
            }
        }
        let (fz, fx) = (qp.objective(&self.z), qp.objective(&self.x));
        if fz <= fx + 1e-12 * fx.abs() {
            self.x[..n].copy_from_slice(&self.z[..n]);
            self.objective_at_x = Some(fz);
        } else {
            self.objective_at_x = Some(fx);
        }
    }

    fn finish(&mut self, qp: &DenseQp, status: QpStatus, iterations: u32) -> QpResult {
        self.hint_len = self.q.min(self.hint.len());
        for k in 0..self.hint_len {
            self.hint[k] = qp.key[self.active[k]];
        }
        let objective = self
            .objective_at_x
            .take()
            .unwrap_or_else(|| qp.objective(&self.x));
        let status = if status == QpStatus::Optimal
            && (!objective.is_finite() || self.x[..qp.n].iter().any(|v| !v.is_finite()))
        {
            QpStatus::NonFinite
        } else {
            status
        };
        QpResult {
            status,
            iterations,
            objective,
            active: self.q as u32,
        }
    }

    /// Adds the constraint whose `d = Jᵀn⁺` is in `self.d` at position `q`: rotates `d[q+1..]`
    /// into `d[q]` (updating `J`) and appends `d[..=q]` as the new column of `R`.
    fn add_constraint(&mut self, n: usize) -> bool {
        let cn = n;
        let q = self.q;
        for jj in (q + 1..n).rev() {
            let mut cc = self.d[jj - 1];
            let mut ss = self.d[jj];
            let h = (cc * cc + ss * ss).sqrt();
            if h == 0.0 {
                continue;
            }
            self.d[jj] = 0.0;
            cc /= h;
            ss /= h;
            if cc < 0.0 {
                cc = -cc;
                ss = -ss;
                self.d[jj - 1] = -h;
            } else {
                self.d[jj - 1] = h;
            }
            // Columns jj-1 and jj of J are rows of Jᵀ.
            let (a, b) = self.jt.split_at_mut(jj * cn);
            rotate(
                &mut a[(jj - 1) * cn..(jj - 1) * cn + n],
                &mut b[..n],
                cc,
                ss,
            );
        }
        self.q = q + 1;
        for i in 0..=q {
            self.r[i * cn + q] = self.d[i];
        }
        for i in q + 1..n {
            self.r[i * cn + q] = 0.0;
        }
        let dq = self.d[q].abs();
        if dq <= f64::EPSILON * self.r_norm {
            return false;
        }
        self.r_norm = self.r_norm.max(dq);
        true
    }

    /// Removes the active constraint at position `k` (and shifts the candidate at `q` down).
    fn drop_constraint(&mut self, k: usize, n: usize) {
        let cn = n;
        let q = self.q;
        if k >= q {
            return;
        }
        self.stats.drops += 1;
        let removed = self.active[k];
        if removed < self.is_active.len() {
            self.is_active[removed] = false;
            self.reach[removed] = f64::NEG_INFINITY;
        }
        for i in k..q - 1 {
            self.active[i] = self.active[i + 1];
            self.u[i] = self.u[i + 1];
        }
        self.active[q - 1] = self.active[q];
        self.u[q - 1] = self.u[q];
        self.u[q] = 0.0;
        // Columns k+1..q of R move one to the left, row by row (contiguous).
        for row in 0..q {
            let base = row * cn;
            self.r.copy_within(base + k + 1..base + q, base + k);
            self.r[base + q - 1] = 0.0;
        }
        let q = q - 1;
        self.q = q;
        for jj in k..q {
            let mut cc = self.r[jj * cn + jj];
            let mut ss = self.r[(jj + 1) * cn + jj];
            let h = (cc * cc + ss * ss).sqrt();
            if h == 0.0 {
                continue;
            }
            cc /= h;
            ss /= h;
            self.r[(jj + 1) * cn + jj] = 0.0;
            if cc < 0.0 {
                self.r[jj * cn + jj] = -h;
                cc = -cc;
                ss = -ss;
            } else {
                self.r[jj * cn + jj] = h;
            }
            for col in jj + 1..q {
                let t1 = self.r[jj * cn + col];
                let t2 = self.r[(jj + 1) * cn + col];
                self.r[jj * cn + col] = cc * t1 + ss * t2;
                self.r[(jj + 1) * cn + col] = ss * t1 - cc * t2;
            }
            let (a, b) = self.jt.split_at_mut((jj + 1) * cn);
            rotate(&mut a[jj * cn..jj * cn + n], &mut b[..n], cc, ss);
        }
    }
}

/// `a · b` (equal lengths) with four partial sums, so the loop pipelines and vectorises.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// `(a · b, a · a)` in one pass.
#[inline]
fn dot_and_norm2(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut acc = [0.0f64; 4];
    let mut nrm = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
            nrm[l] += x[l] * x[l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    let mut nn = (nrm[0] + nrm[1]) + (nrm[2] + nrm[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
        nn += x * x;
    }
    (s, nn)
}

/// `y += f x` (equal lengths).
#[inline]
fn axpy(y: &mut [f64], f: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += f * xi;
    }
}

/// Givens rotation of two vectors: `(a, b) ← (c a + s b, s a − c b)`.
#[inline]
fn rotate(a: &mut [f64], b: &mut [f64], c: f64, s: f64) {
    for (ai, bi) in a.iter_mut().zip(b.iter_mut()) {
        let (t1, t2) = (*ai, *bi);
        *ai = c * t1 + s * t2;
        *bi = s * t1 - c * t2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn qp2() -> DenseQp {
        // min (z0-1)² + (z1-2)²  s.t. z0 + z1 ≤ 1, -z0 ≤ 0
        let mut qp = DenseQp::new(2, 4);
        qp.reset(2);
        qp.h_add(0, 0, 2.0);
        qp.h_add(1, 1, 2.0);
        qp.g[0] = -2.0;
        qp.g[1] = -4.0;
        let r = qp.push_row(0, 2, 1.0).unwrap();
        qp.row_mut(r)[0] = 1.0;
        qp.row_mut(r)[1] = 1.0;
        let r = qp.push_row(0, 1, 0.0).unwrap();
        qp.row_mut(r)[0] = -1.0;
        qp
    }

    #[test]
    fn closed_form_projection() {
        // Projection of (1,2) onto z0+z1 ≤ 1: (0,1); then z0 ≥ 0 is active too (weakly).
        let qp = qp2();
        let mut s = ActiveSetSolver::new(2, 4);
        let r = s.solve(&qp, 50, false);
        assert_eq!(r.status, QpStatus::Optimal);
        let x = s.solution();
        assert!(
            (x[0] - 0.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12,
            "{x:?}"
        );
        assert!(s.active_duals().iter().all(|&u| u >= -1e-12));
    }

    #[test]
    fn hint_follows_keys_when_rows_move() {
        // min ‖z − (2, 2, 2)‖² s.t. z0 ≤ 1, z1 ≤ 1 (both active), then the same problem with
        // an inactive row z2 ≤ 10 pushed first: the hint (keys 10 and 11) still names the
        // two active rows although their indices moved, so the warm solve adds exactly them.
        let build = |extra: bool| {
            let mut qp = DenseQp::new(3, 4);
            qp.reset(3);
            for i in 0..3 {
                qp.h_add(i, i, 2.0);
                qp.g[i] = -4.0;
            }
            if extra {
                let r = qp.push_row(2, 3, 10.0).unwrap();
                qp.row_mut(r)[2] = 1.0;
                qp.set_key(r, 5);
            }
            for (c, key) in [(0, 10), (1, 11)] {
                let r = qp.push_row(c, c + 1, 1.0).unwrap();
                qp.row_mut(r)[c] = 1.0;
                qp.set_key(r, key);
            }
            qp
        };
        let mut s = ActiveSetSolver::new(3, 4);
        let cold = s.solve(&build(false), 50, false);
        assert_eq!((cold.status, cold.active), (QpStatus::Optimal, 2));
        let moved = build(true);
        assert_eq!(moved.row_of_key(10), Some(1));
        let warm = s.solve(&moved, 50, true);
        assert_eq!(
            (warm.status, warm.active, warm.iterations),
            (QpStatus::Optimal, 2, 2)
        );
        let x = s.solution();
        assert!(
            (x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12 && (x[2] - 2.0).abs() < 1e-12
        );
        let mut rows = s.active_rows().to_vec();
        rows.sort_unstable();
        assert_eq!(rows, [1, 2]);
    }

    #[test]
    fn saved_hint_survives_a_solve_of_another_problem() {
        // Problem A: min ‖z − (2, 2)‖² s.t. z0 ≤ 1, z1 ≤ 1 (both active). Problem B: the same
        // with the bounds at 10 (none active). Solve A, save, solve B (its empty active set
        // becomes the hint), restore: the hint names A's two rows again, and the warm solve of
        // A agrees with a cold one.
        let build = |bound: f64| {
            let mut qp = DenseQp::new(2, 2);
            qp.reset(2);
            for i in 0..2 {
                qp.h_add(i, i, 2.0);
                qp.g[i] = -4.0;
                let r = qp.push_row(i, i + 1, bound).unwrap();
                qp.row_mut(r)[i] = 1.0;
            }
            qp
        };
        let (a, b) = (build(1.0), build(10.0));
        let mut s = ActiveSetSolver::new(2, 2);
        assert_eq!(s.solve(&a, 50, false).active, 2);
        s.save_hint();
        assert_eq!(s.solve(&b, 50, true).active, 0);
        assert_eq!(s.hint_len, 0);
        s.restore_hint();
        assert_eq!(s.hint_len, 2);
        let warm = s.solve(&a, 50, true);
        assert_eq!((warm.status, warm.active), (QpStatus::Optimal, 2));
        let x = s.solution();
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12);
        let cold = ActiveSetSolver::new(2, 2).solve(&a, 50, false);
        assert!((warm.objective - cold.objective).abs() < 1e-12);
    }

    /// A projection onto a polytope of many half-spaces cutting near the unconstrained
    /// minimum: `min ½‖z − c‖²` with `n` variables and `m` rows `aᵢ·z ≤ 1` (random unit
    /// `aᵢ`), `c` far outside, so many rows are violated at the start.
    fn polytope(seed: u64, n: usize, m: usize) -> DenseQp {
        let mut st = seed;
        let mut next = move || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (st >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut qp = DenseQp::new(n, m);
        qp.reset(n);
        for i in 0..n {
            qp.h_add(i, i, 1.0);
            qp.g[i] = -3.0 * next();
        }
        for _ in 0..m {
            let r = qp.push_row(0, n, 1.0).unwrap();
            let row = qp.row_mut(r);
            for v in row.iter_mut() {
                *v = next();
            }
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            row.iter_mut().for_each(|v| *v /= norm);
        }
        qp
    }

    #[test]
    fn candidate_list_reaches_the_same_optimum_with_fewer_scans() {
        // The candidate list changes only the order in which rows are added: the optimum (unique,
        // H positive definite) agrees with the plain most-violated rule, KKT holds, and the
        // full scans are fewer than the rows taken.
        let (n, m) = (12, 300);
        let mut fewer = 0;
        for seed in 1..=20 {
            let qp = polytope(seed, n, m);
            let mut plain = ActiveSetSolver::new(n, m);
            plain.candidates = 0;
            let rp = plain.solve(&qp, 10_000, false);
            let mut listed = ActiveSetSolver::new(n, m);
            let rl = listed.solve(&qp, 10_000, false);
            assert_eq!(
                (rp.status, rl.status),
                (QpStatus::Optimal, QpStatus::Optimal)
            );
            let (sp, sl) = (plain.stats(), listed.stats());
            assert_eq!(
                sp.scans,
                sp.scanned_adds + 1,
                "seed {seed}: one scan per row taken"
            );
            let dx = plain.solution()[..n]
                .iter()
                .zip(&listed.solution()[..n])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(dx < 1e-9, "seed {seed}: solutions differ by {dx:e}");
            assert!(qp.max_violation(listed.solution()) < 1e-9, "seed {seed}");
            assert!(listed.active_duals().iter().all(|&u| u >= -1e-12));
            // Stationarity: H z + g + Σ uᵢ aᵢ = 0 over the active rows.
            let z = listed.solution();
            let mut grad: Vec<f64> = (0..n).map(|i| z[i] + qp.g[i]).collect();
            for (&i, &u) in listed.active_rows().iter().zip(listed.active_duals()) {
                for (gk, ak) in grad.iter_mut().zip(qp.row(i)) {
                    *gk += u * ak;
                }
            }
            assert!(grad.iter().all(|v| v.abs() < 1e-9), "seed {seed}: {grad:?}");
            if sl.scans < sl.scanned_adds {
                fewer += 1;
            }
        }
        assert!(
            fewer >= 10,
            "the candidate list saved scans on {fewer} of 20 problems"
        );
    }

    #[test]
    fn infeasible_detected() {
        let mut qp = qp2();
        // z0 ≥ 2 together with z0 + z1 ≤ 1 and ... add z1 ≥ 0: infeasible.
        let r = qp.push_row(0, 1, -2.0).unwrap();
        qp.row_mut(r)[0] = -1.0;
        let r = qp.push_row(1, 2, 0.0).unwrap();
        qp.row_mut(r)[1] = -1.0;
        let mut s = ActiveSetSolver::new(2, 4);
        assert_eq!(s.solve(&qp, 50, false).status, QpStatus::Infeasible);
    }

    #[test]
    fn not_convex_detected() {
        let mut qp = qp2();
        qp.h_add(1, 1, -4.0);
        let mut s = ActiveSetSolver::new(2, 4);
        assert_eq!(s.solve(&qp, 50, false).status, QpStatus::NotConvex);
    }
}
