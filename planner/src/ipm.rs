//! A primal-dual interior-point QP solver (Mehrotra predictor-corrector) that factors the
//! reduced KKT system: the inequality rows are eliminated into the Hessian.
//!
//! Problem, in Clarabel's input form: `minimise ½ xᵀ P x + qᵀ x` subject to `A x + s = b`, the
//! first `neq` rows of `A` equalities (`s = 0`, Clarabel's `ZeroConeT(neq)`) and the remaining
//! `mi = m − neq` rows inequalities (`s ≥ 0`, `NonnegativeConeT(mi)`). `P` is upper triangular.
//! The duals follow Clarabel's sign convention: `P x + q + Aᵀ z = 0` at the solution, `z ≥ 0`
//! on the inequality rows.
//!
//! Each Newton step eliminates `s` and the inequality duals `z_I`:
//! `[P + A_Iᵀ W A_I + δ I, A_Eᵀ; A_E, −δ I] [dx; dy] = rhs`, `W = diag(z_I / s)`, a
//! quasi-definite matrix of dimension `n + neq` factored with Clarabel's QDLDL. Its sparsity
//! pattern (and the AMD ordering and symbolic factorisation) is built once per data pattern;
//! every iteration rewrites the values only, through a precomputed list of where each
//! inequality row's products `W_r a_ri a_rj` land.
//!
//! Stopping as Clarabel's (`res_primal`, `res_dual` relative to the norms of `b`/`q` and of the
//! iterate, gap `|pobj − dobj|` absolute or relative). No equilibration, no infeasibility
//! certificate: an infeasible problem ends with `MaxIterations` or `NumericalError`.
//!
//! Measured on the planner's subproblems (`planner/tests/qp_backend.rs`, `qp_backend_timing`,
//! medians of 30 plans per scenario of the six scenarios): QP time per interior-point iteration
//! 21–45 µs against Clarabel's 43–97 µs, with 4–27 % more iterations (291 against 247 in all);
//! QP time per plan 0.52–0.67 of Clarabel's (two runs).
// Index loops mirror the equations' subscripts.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};
use clarabel::solver::SolverStatus;
use std::time::Instant;

/// Settings (the subset of Clarabel's the planner uses).
#[derive(Debug, Clone, Copy)]
pub struct IpmSettings {
    /// Absolute duality gap tolerance.
    pub tol_gap_abs: f64,
    /// Relative duality gap tolerance.
    pub tol_gap_rel: f64,
    /// Relative primal and dual residual tolerance.
    pub tol_feas: f64,
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Wall-time limit [s] of one solve.
    pub time_limit: f64,
    /// Static regularisation δ of both blocks of the reduced KKT matrix.
    pub static_reg: f64,
    /// Iterative refinement steps (at most) of each Newton solve against the unregularised
    /// system.
    pub refine_steps: u32,
}

impl Default for IpmSettings {
    fn default() -> Self {
        Self {
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            max_iter: 200,
            time_limit: f64::INFINITY,
            static_reg: 1e-8,
            refine_steps: 0,
        }
    }
}

/// The result of a solve (the fields the planner reads from Clarabel's).
#[derive(Debug, Clone, Default)]
pub struct IpmSolution {
    /// Primal solution.
    pub x: Vec<f64>,
    /// Duals of all rows (equalities first), Clarabel's sign convention.
    pub z: Vec<f64>,
    /// Slacks of all rows (0 on the equalities).
    pub s: Vec<f64>,
    /// Outcome.
    pub status: SolverStatus,
    /// Interior-point iterations (Newton steps taken).
    pub iterations: u32,
    /// Primal objective `½ xᵀ P x + qᵀ x`.
    pub obj_val: f64,
}

/// Why the solver cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpmError {
    /// Dimensions of the data do not agree.
    Dimension,
    /// The factorisation's set-up failed.
    Factorisation,
}

/// The solver for one data pattern; [`IpmSolver::update_data`] replaces the values.
pub struct IpmSolver {
    n: usize,
    neq: usize,
    mi: usize,
    p: CscMatrix<f64>,
    q: Vec<f64>,
    /// The equality rows `A_E` (`neq × n`) and the inequality rows `A_I` (`mi × n`).
    ae: CscMatrix<f64>,
    ai: CscMatrix<f64>,
    /// Where each non-zero of the caller's `A` (CSC order) went: `k < nnz(A_E)`: `ae.nzval[k]`,
    /// else `ai.nzval[k − nnz(A_E)]`.
    a_dest: Vec<usize>,
    b: Vec<f64>,
    /// `‖b‖∞`, `‖q‖∞` (set at the start of each solve).
    norm_bq: (f64, f64),
    /// Settings of the next solve.
    pub settings: IpmSettings,
    /// Result of the last solve.
    pub solution: IpmSolution,
    // Reduced KKT matrix: values in the CSC order of its upper triangle.
    kkt_vals: Vec<f64>,
    /// Its values without the `A_Iᵀ W A_I` term (set at the start of each solve).
    kkt_base: Vec<f64>,
    kkt_idx: Vec<usize>,
    p_slot: Vec<usize>,
    /// KKT slot of each non-zero of `A_E`.
    ae_slot: Vec<usize>,
    x_diag: Vec<usize>,
    y_diag: Vec<usize>,
    // Contributions `W_r a_ri a_rj` of the pairs of inequality row r's non-zeros: pairs
    // `w_rowptr[r]..w_rowptr[r + 1]`, each with its KKT slot, its two non-zeros of `A_I` and
    // their product (set at the start of each solve).
    w_rowptr: Vec<usize>,
    w_slot: Vec<usize>,
    w_ka: Vec<usize>,
    w_kb: Vec<usize>,
    w_prod: Vec<f64>,
    ldl: QDLDLFactorisation<f64>,
    // Workspace.
    w: Vec<f64>,
    inv_s: Vec<f64>,
    inv_z: Vec<f64>,
    y: Vec<f64>,
    zi: Vec<f64>,
    si: Vec<f64>,
    rd: Vec<f64>,
    re: Vec<f64>,
    ri: Vec<f64>,
    rc: Vec<f64>,
    dx: Vec<f64>,
    dz: Vec<f64>,
    ds: Vec<f64>,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    res: Vec<f64>,
    tmp_n: Vec<f64>,
    tmp_e: Vec<f64>,
    tmp_i: Vec<f64>,
}

/// `out = P x` for the upper triangle `P` (symmetric product).
fn sym_mul(p: &CscMatrix<f64>, x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for j in 0..p.n {
        let xj = x[j];
        let mut acc = 0.0;
        for k in p.colptr[j]..p.colptr[j + 1] {
            let (i, v) = (p.rowval[k], p.nzval[k]);
            if i != j {
                out[i] += v * xj;
                acc += v * x[i];
            } else {
                acc += v * xj;
            }
        }
        out[j] += acc;
    }
}

/// `out = A x`.
fn mul(a: &CscMatrix<f64>, x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for (w, &xj) in a.colptr.windows(2).zip(x) {
        for (&r, &v) in a.rowval[w[0]..w[1]].iter().zip(&a.nzval[w[0]..w[1]]) {
            out[r] += v * xj;
        }
    }
}

/// `out += Aᵀ y`.
fn add_tmul(a: &CscMatrix<f64>, y: &[f64], out: &mut [f64]) {
    for (w, o) in a.colptr.windows(2).zip(out.iter_mut()) {
        let mut acc = 0.0;
        for (&r, &v) in a.rowval[w[0]..w[1]].iter().zip(&a.nzval[w[0]..w[1]]) {
            acc += v * y[r];
        }
        *o += acc;
    }
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Largest step `α ≤ 1` with `v + α dv ≥ 0`.
fn max_step(v: &[f64], dv: &[f64]) -> f64 {
    let mut a = 1.0f64;
    for (&x, &d) in v.iter().zip(dv) {
        if d < 0.0 {
            a = a.min(-x / d);
        }
    }
    a
}

/// Clarabel's shift into the interior of the non-negative orthant: to a margin of
/// `max(1, 0.1 Σ v⁺ / len)` when the smallest element is below it.
fn shift_to_interior(v: &mut [f64]) {
    if v.is_empty() {
        return;
    }
    let lo = v.iter().fold(f64::INFINITY, |a, &x| a.min(x));
    let pos: f64 = v.iter().map(|x| x.max(0.0)).sum();
    let target = (0.1 * pos / v.len() as f64).max(1.0);
    if lo < target {
        for x in v.iter_mut() {
            *x += target - lo;
        }
    }
}

/// The rows `rows` of the CSC matrix `a`, renumbered from 0, and for each of `a`'s non-zeros
/// in them its index among the result's.
fn row_block(
    a: &CscMatrix<f64>,
    rows: std::ops::Range<usize>,
) -> (CscMatrix<f64>, Vec<(usize, usize)>) {
    let mut colptr = vec![0usize; a.n + 1];
    let (mut rowval, mut nzval, mut map) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..a.n {
        for k in a.colptr[j]..a.colptr[j + 1] {
            let r = a.rowval[k];
            if rows.contains(&r) {
                map.push((k, rowval.len()));
                rowval.push(r - rows.start);
                nzval.push(a.nzval[k]);
            }
        }
        colptr[j + 1] = rowval.len();
    }
    (CscMatrix::new(rows.len(), a.n, colptr, rowval, nzval), map)
}

impl IpmSolver {
    /// Builds the solver: `P` upper triangular `n × n`, `A` `m × n` with its first `neq` rows
    /// equalities and the others inequalities, `q` of length `n`, `b` of length `m`.
    pub fn new(
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
        neq: usize,
        settings: IpmSettings,
    ) -> Result<Self, IpmError> {
        let n = q.len();
        let m = b.len();
        if p.m != n || p.n != n || a.n != n || a.m != m || neq > m || p.colptr.len() != n + 1 {
            return Err(IpmError::Dimension);
        }
        let mi = m - neq;
        let dim = n + neq;
        let (ae, map_e) = row_block(a, 0..neq);
        let (ai, map_i) = row_block(a, neq..m);
        let mut a_dest = vec![0usize; a.nzval.len()];
        for &(k, d) in &map_e {
            a_dest[k] = d;
        }
        for &(k, d) in &map_i {
            a_dest[k] = ae.nzval.len() + d;
        }
        // Inequality rows as lists of A_I's non-zero indices (with their columns).
        let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); mi];
        for j in 0..n {
            for k in ai.colptr[j]..ai.colptr[j + 1] {
                rows[ai.rowval[k]].push((k, j));
            }
        }
        // Upper-triangle pattern (col, row) of the reduced KKT matrix.
        let mut pat: Vec<(usize, usize)> = Vec::new();
        for j in 0..n {
            for k in p.colptr[j]..p.colptr[j + 1] {
                let i = p.rowval[k];
                pat.push((i.max(j), i.min(j)));
            }
        }
        for i in 0..dim {
            pat.push((i, i));
        }
        for j in 0..n {
            for k in ae.colptr[j]..ae.colptr[j + 1] {
                pat.push((n + ae.rowval[k], j));
            }
        }
        for ks in &rows {
            for (ia, &(_, ca)) in ks.iter().enumerate() {
                for &(_, cb) in &ks[ia..] {
                    pat.push((ca.max(cb), ca.min(cb)));
                }
            }
        }
        pat.sort_unstable();
        pat.dedup();
        let mut colptr = vec![0usize; dim + 1];
        for &(c, _) in &pat {
            colptr[c + 1] += 1;
        }
        for c in 0..dim {
            colptr[c + 1] += colptr[c];
        }
        let rowval: Vec<usize> = pat.iter().map(|&(_, r)| r).collect();
        let nnz = rowval.len();
        let slot = |r: usize, c: usize| {
            let (s, e) = (colptr[c], colptr[c + 1]);
            s + rowval[s..e].partition_point(|&x| x < r)
        };
        let mut p_slot = Vec::with_capacity(p.nzval.len());
        for j in 0..n {
            for k in p.colptr[j]..p.colptr[j + 1] {
                let i = p.rowval[k];
                p_slot.push(slot(i.min(j), i.max(j)));
            }
        }
        let mut ae_slot = Vec::with_capacity(ae.nzval.len());
        for j in 0..n {
            for k in ae.colptr[j]..ae.colptr[j + 1] {
                ae_slot.push(slot(j, n + ae.rowval[k]));
            }
        }
        let x_diag: Vec<usize> = (0..n).map(|i| slot(i, i)).collect();
        let y_diag: Vec<usize> = (n..dim).map(|i| slot(i, i)).collect();
        let (mut w_rowptr, mut w_slot, mut w_ka, mut w_kb) =
            (vec![0usize], Vec::new(), Vec::new(), Vec::new());
        for ks in &rows {
            for (ia, &(ka, ca)) in ks.iter().enumerate() {
                for &(kb, cb) in &ks[ia..] {
                    w_slot.push(slot(ca.min(cb), ca.max(cb)));
                    w_ka.push(ka);
                    w_kb.push(kb);
                }
            }
            w_rowptr.push(w_slot.len());
        }
        // Symbolic factorisation (and AMD ordering) on the pattern with unit values.
        let mut init = vec![0.0; nnz];
        for &k in &x_diag {
            init[k] = 1.0;
        }
        for &k in &y_diag {
            init[k] = -1.0;
        }
        let kkt = CscMatrix::new(dim, dim, colptr, rowval, init);
        let mut dsigns = vec![1i8; dim];
        for d in dsigns.iter_mut().skip(n) {
            *d = -1;
        }
        let ldl = QDLDLFactorisation::new(
            &kkt,
            Some(QDLDLSettings {
                Dsigns: Some(dsigns),
                regularize_enable: true,
                regularize_eps: 1e-13,
                regularize_delta: 2e-7,
                ..QDLDLSettings::default()
            }),
        )
        .map_err(|_| IpmError::Factorisation)?;
        let npairs = w_slot.len();
        Ok(Self {
            n,
            neq,
            mi,
            p: p.clone(),
            q: q.to_vec(),
            ae,
            ai,
            a_dest,
            b: b.to_vec(),
            norm_bq: (0.0, 0.0),
            settings,
            solution: IpmSolution {
                x: vec![0.0; n],
                z: vec![0.0; m],
                s: vec![0.0; m],
                status: SolverStatus::Unsolved,
                iterations: 0,
                obj_val: f64::NAN,
            },
            kkt_vals: vec![0.0; nnz],
            kkt_base: vec![0.0; nnz],
            kkt_idx: (0..nnz).collect(),
            p_slot,
            ae_slot,
            x_diag,
            y_diag,
            w_rowptr,
            w_slot,
            w_ka,
            w_kb,
            w_prod: vec![0.0; npairs],
            ldl,
            w: vec![0.0; mi],
            inv_s: vec![0.0; mi],
            inv_z: vec![0.0; mi],
            y: vec![0.0; neq],
            zi: vec![0.0; mi],
            si: vec![0.0; mi],
            rd: vec![0.0; n],
            re: vec![0.0; neq],
            ri: vec![0.0; mi],
            rc: vec![0.0; mi],
            dx: vec![0.0; n],
            dz: vec![0.0; mi],
            ds: vec![0.0; mi],
            rhs: vec![0.0; dim],
            sol: vec![0.0; dim],
            res: vec![0.0; dim],
            tmp_n: vec![0.0; n],
            tmp_e: vec![0.0; neq],
            tmp_i: vec![0.0; mi],
        })
    }

    /// New values with the same sparsity pattern: `p_values` and `a_values` in the CSC order
    /// of the matrices given to [`Self::new`].
    pub fn update_data(
        &mut self,
        p_values: &[f64],
        q: &[f64],
        a_values: &[f64],
        b: &[f64],
    ) -> Result<(), IpmError> {
        if p_values.len() != self.p.nzval.len()
            || a_values.len() != self.a_dest.len()
            || q.len() != self.q.len()
            || b.len() != self.b.len()
        {
            return Err(IpmError::Dimension);
        }
        self.p.nzval.copy_from_slice(p_values);
        let ne = self.ae.nzval.len();
        for (&d, &v) in self.a_dest.iter().zip(a_values) {
            if d < ne {
                self.ae.nzval[d] = v;
            } else {
                self.ai.nzval[d - ne] = v;
            }
        }
        self.q.copy_from_slice(q);
        self.b.copy_from_slice(b);
        Ok(())
    }

    /// The KKT values that do not depend on the iterate, and the products of the inequality
    /// rows' pairs of coefficients.
    fn prepare(&mut self) {
        let v = &mut self.kkt_base;
        v.fill(0.0);
        let reg = self.settings.static_reg;
        for (k, &sl) in self.p_slot.iter().enumerate() {
            v[sl] += self.p.nzval[k];
        }
        for &sl in &self.x_diag {
            v[sl] += reg;
        }
        for &sl in &self.y_diag {
            v[sl] -= reg;
        }
        for (k, &sl) in self.ae_slot.iter().enumerate() {
            v[sl] += self.ae.nzval[k];
        }
        let an = &self.ai.nzval;
        for t in 0..self.w_prod.len() {
            self.w_prod[t] = an[self.w_ka[t]] * an[self.w_kb[t]];
        }
    }

    /// Writes the reduced KKT matrix's values for the weights `self.w` and refactors.
    fn factor(&mut self) -> bool {
        let v = &mut self.kkt_vals;
        v.copy_from_slice(&self.kkt_base);
        for r in 0..self.mi {
            let wr = self.w[r];
            for t in self.w_rowptr[r]..self.w_rowptr[r + 1] {
                v[self.w_slot[t]] += wr * self.w_prod[t];
            }
        }
        self.ldl.update_values(&self.kkt_idx, &self.kkt_vals);
        self.ldl.refactor().is_ok()
    }

    /// `res = rhs − K sol` for the unregularised reduced matrix
    /// `K = [P + A_Iᵀ W A_I, A_Eᵀ; A_E, 0]`.
    fn kkt_residual(&mut self) {
        let n = self.n;
        let (sx, sy) = self.sol.split_at(n);
        sym_mul(&self.p, sx, &mut self.tmp_n);
        add_tmul(&self.ae, sy, &mut self.tmp_n);
        mul(&self.ai, sx, &mut self.tmp_i);
        for (t, w) in self.tmp_i.iter_mut().zip(&self.w) {
            *t *= w;
        }
        add_tmul(&self.ai, &self.tmp_i, &mut self.tmp_n);
        mul(&self.ae, sx, &mut self.tmp_e);
        for i in 0..n {
            self.res[i] = self.rhs[i] - self.tmp_n[i];
        }
        for e in 0..self.neq {
            self.res[n + e] = self.rhs[n + e] - self.tmp_e[e];
        }
    }

    /// Solves the factored system for `self.rhs` into `self.sol`, with iterative refinement.
    fn kkt_solve(&mut self) {
        self.sol.copy_from_slice(&self.rhs);
        self.ldl.solve(&mut self.sol);
        if self.settings.refine_steps == 0 {
            return;
        }
        let scale = 1.0 + norm_inf(&self.rhs);
        for _ in 0..self.settings.refine_steps {
            self.kkt_residual();
            if norm_inf(&self.res) <= 1e-12 * scale {
                break;
            }
            self.ldl.solve(&mut self.res);
            for (s, r) in self.sol.iter_mut().zip(&self.res) {
                *s += r;
            }
        }
    }

    /// One Newton direction for the residuals `rd`, `re`, `ri` and the complementarity
    /// right-hand side `rc` (into `dx`, `sol[n..]` (dy), `dz`, `ds`).
    fn direction(&mut self) {
        let n = self.n;
        // rhs_x = −rd − A_Iᵀ (z ri − rc) / s ; rhs_y = −re.
        for ((t, &z), ((&r, &c), &is)) in self
            .tmp_i
            .iter_mut()
            .zip(&self.zi)
            .zip(self.ri.iter().zip(&self.rc).zip(&self.inv_s))
        {
            *t = (z * r - c) * is;
        }
        let (rx, ry) = self.rhs.split_at_mut(n);
        let ai = &self.ai;
        for (j, (o, &d)) in rx.iter_mut().zip(&self.rd).enumerate() {
            let (a, b) = (ai.colptr[j], ai.colptr[j + 1]);
            let mut acc = 0.0;
            for (&r, &v) in ai.rowval[a..b].iter().zip(&ai.nzval[a..b]) {
                acc += v * self.tmp_i[r];
            }
            *o = -d - acc;
        }
        for (o, &r) in ry.iter_mut().zip(&self.re) {
            *o = -r;
        }
        self.kkt_solve();
        self.dx.copy_from_slice(&self.sol[..n]);
        // dz = W (A_I dx + ri) − rc / s ; ds = −(rc + s dz) / z.
        mul(&self.ai, &self.dx, &mut self.tmp_i);
        for ((dz, ds), (((&adx, &r), (&c, &w)), ((&is, &iz), &s))) in
            self.dz.iter_mut().zip(self.ds.iter_mut()).zip(
                self.tmp_i
                    .iter()
                    .zip(&self.ri)
                    .zip(self.rc.iter().zip(&self.w))
                    .zip(self.inv_s.iter().zip(&self.inv_z).zip(&self.si)),
            )
        {
            let d = w * (adx + r) - c * is;
            *dz = d;
            *ds = -(c + s * d) * iz;
        }
    }

    /// Residuals at the current iterate; returns (res_primal, res_dual, gap_abs, gap_rel, pobj).
    fn residuals(&mut self) -> (f64, f64, f64, f64, f64) {
        let (n, neq, mi) = (self.n, self.neq, self.mi);
        let x = &self.solution.x;
        // rd = P x + q + A_Eᵀ y + A_Iᵀ z.
        sym_mul(&self.p, x, &mut self.rd);
        let xpx = dot(x, &self.rd);
        let qx = dot(x, &self.q);
        for i in 0..n {
            self.rd[i] += self.q[i];
        }
        add_tmul(&self.ae, &self.y, &mut self.rd);
        add_tmul(&self.ai, &self.zi, &mut self.rd);
        let bz = dot(&self.b[..neq], &self.y) + dot(&self.b[neq..], &self.zi);
        let normz = norm_inf(&self.y).max(norm_inf(&self.zi));
        // re = A_E x − b_E, ri = A_I x + s − b_I.
        mul(&self.ae, x, &mut self.re);
        for e in 0..neq {
            self.re[e] -= self.b[e];
        }
        mul(&self.ai, x, &mut self.ri);
        for i in 0..mi {
            self.ri[i] += self.si[i] - self.b[neq + i];
        }
        let (normx, norms) = (norm_inf(x), norm_inf(&self.si));
        let (normb, normq) = self.norm_bq;
        let res_p = norm_inf(&self.re).max(norm_inf(&self.ri)) / (normb + normx + norms).max(1.0);
        let res_d = norm_inf(&self.rd) / (normq + normx + normz).max(1.0);
        let pobj = 0.5 * xpx + qx;
        let dobj = -0.5 * xpx - bz;
        let gap = (pobj - dobj).abs();
        let gap_rel = gap / pobj.abs().min(dobj.abs()).max(1.0);
        (res_p, res_d, gap, gap_rel, pobj)
    }

    /// Solves the problem; the result is in [`Self::solution`].
    pub fn solve(&mut self) {
        let t0 = Instant::now();
        let (n, neq, mi) = (self.n, self.neq, self.mi);
        let st = self.settings;
        self.solution.iterations = 0;
        self.prepare();
        self.norm_bq = (norm_inf(&self.b), norm_inf(&self.q));
        // Initial point: the regularised equality-constrained least-squares problem with
        // W = I, then s and z shifted into the interior.
        self.w.fill(1.0);
        if !self.factor() {
            self.finish(SolverStatus::NumericalError, f64::NAN);
            return;
        }
        self.tmp_n.fill(0.0);
        add_tmul(&self.ai, &self.b[neq..], &mut self.tmp_n);
        for i in 0..n {
            self.rhs[i] = self.tmp_n[i] - self.q[i];
        }
        self.rhs[n..].copy_from_slice(&self.b[..neq]);
        self.kkt_solve();
        self.solution.x.copy_from_slice(&self.sol[..n]);
        self.y.copy_from_slice(&self.sol[n..]);
        mul(&self.ai, &self.solution.x, &mut self.tmp_i);
        for i in 0..mi {
            self.si[i] = self.b[neq + i] - self.tmp_i[i];
            self.zi[i] = -self.si[i];
        }
        shift_to_interior(&mut self.si);
        shift_to_interior(&mut self.zi);
        let mut status = SolverStatus::MaxIterations;
        let mut pobj;
        loop {
            let (res_p, res_d, gap, gap_rel, po) = self.residuals();
            pobj = po;
            if !(res_p.is_finite() && res_d.is_finite() && gap.is_finite()) {
                status = SolverStatus::NumericalError;
                break;
            }
            if (gap < st.tol_gap_abs || gap_rel < st.tol_gap_rel)
                && res_p < st.tol_feas
                && res_d < st.tol_feas
            {
                status = SolverStatus::Solved;
                break;
            }
            if self.solution.iterations >= st.max_iter {
                break;
            }
            if t0.elapsed().as_secs_f64() > st.time_limit {
                status = SolverStatus::MaxTime;
                break;
            }
            let mu = dot(&self.si, &self.zi) / mi.max(1) as f64;
            for ((is, iz), (w, (&s, &z))) in self
                .inv_s
                .iter_mut()
                .zip(self.inv_z.iter_mut())
                .zip(self.w.iter_mut().zip(self.si.iter().zip(&self.zi)))
            {
                *is = 1.0 / s;
                *iz = 1.0 / z;
                *w = z * *is;
            }
            if !self.factor() {
                status = SolverStatus::NumericalError;
                break;
            }
            // Predictor (affine scaling).
            for (c, (&s, &z)) in self.rc.iter_mut().zip(self.si.iter().zip(&self.zi)) {
                *c = s * z;
            }
            self.direction();
            let alpha_aff = max_step(&self.si, &self.ds).min(max_step(&self.zi, &self.dz));
            let mu_aff = self
                .si
                .iter()
                .zip(&self.ds)
                .zip(self.zi.iter().zip(&self.dz))
                .map(|((&s, &ds), (&z, &dz))| (s + alpha_aff * ds) * (z + alpha_aff * dz))
                .sum::<f64>()
                / mi.max(1) as f64;
            let sigma = if mu > 0.0 {
                (mu_aff / mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // Corrector: centring and the second-order term.
            let sm = sigma * mu;
            for (c, ((&s, &z), (&ds, &dz))) in self.rc.iter_mut().zip(
                self.si
                    .iter()
                    .zip(&self.zi)
                    .zip(self.ds.iter().zip(&self.dz)),
            ) {
                *c = s * z + ds * dz - sm;
            }
            self.direction();
            let alpha =
                (0.99 * max_step(&self.si, &self.ds).min(max_step(&self.zi, &self.dz))).min(1.0);
            if alpha.is_nan() || alpha <= 1e-10 {
                status = SolverStatus::NumericalError;
                break;
            }
            for (x, &d) in self.solution.x.iter_mut().zip(&self.dx) {
                *x += alpha * d;
            }
            for (y, &d) in self.y.iter_mut().zip(&self.sol[n..]) {
                *y += alpha * d;
            }
            for (s, &d) in self.si.iter_mut().zip(&self.ds) {
                *s += alpha * d;
            }
            for (z, &d) in self.zi.iter_mut().zip(&self.dz) {
                *z += alpha * d;
            }
            self.solution.iterations += 1;
        }
        self.finish(status, pobj);
    }

    fn finish(&mut self, status: SolverStatus, pobj: f64) {
        let neq = self.neq;
        self.solution.status = status;
        self.solution.obj_val = pobj;
        self.solution.z[..neq].copy_from_slice(&self.y);
        self.solution.z[neq..].copy_from_slice(&self.zi);
        self.solution.s[..neq].fill(0.0);
        self.solution.s[neq..].copy_from_slice(&self.si);
    }
}

#[cfg(test)]
mod tests;
