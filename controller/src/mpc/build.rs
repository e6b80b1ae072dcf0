//! The QP of one tick (4.3.4, 4.8, 4.3.3), built step by step into the
//! [`DenseQp`](super::qp::DenseQp): the condensed prediction, the objective, then the rows in
//! the order of [`RowKind`] (slack bounds, input ranges and rates, soft state limits, static
//! obstacle planes, moving obstacle planes), which the keys of the warm-start hint follow.
//!
//! Variables `z = [s_0, s_obstacles…, U_M]`: the state-limit slack, one slack per obstacle with
//! rows (static first, then moving), then three inputs per block.

use super::model::{iu, ix, State, NX};
use super::obstacles::{self, static_hyperplane, tangent_plane, without_push_along, yield_plane};
use super::{
    row_key, LowLevelMpc, Method, RowKind, LANES, MAX_QP_STATIC, MAX_SLACKS, STANDING_SPEED_MPS,
};

/// The weights of the objective that loosen (`avoid_*`) while the plan avoids an obstacle.
#[derive(Clone, Copy)]
pub(super) struct TrackingWeights {
    pub(super) lateral: f64,
    pub(super) heading: f64,
    curvature: f64,
    dcurvature: f64,
}

impl LowLevelMpc {
    /// Builds this tick's QP about the linearisation: selects the obstacles with rows, then
    /// the condensed prediction, the objective (tracking, input effort and rate, slacks) and
    /// the constraints (slack bounds, input ranges and rates, soft state limits, static and
    /// moving obstacle planes), in that order.
    pub(super) fn build_qp(&mut self, x0: &State) {
        self.select_moving();
        self.select_qp_static();
        let nz = self.ns() + 3 * self.nb;
        self.qp.reset(nz);
        self.row_overflow = 0;
        self.slack_used = [false; MAX_SLACKS];

        self.build_dynamics(x0);
        let w = self.tracking_weights();
        self.build_tracking_cost(&w);
        self.build_input_cost(&w);
        self.build_slack_cost();
        self.build_slack_bounds();
        self.build_input_bounds();
        self.build_state_limits();
        self.build_static_planes();
        self.build_moving_planes(x0);
        self.release_unused_slacks();
    }

    /// Condensing: `x_k = G_k z + c_k` (`gmat`, `cvec`) from `x0` and the linearised dynamics.
    ///
    /// `G_{k+1} = M_k⁻¹ (G_k + h ∂f/∂u E_k)` with the step's elimination
    /// ([`super::model::EulerFactors::solve_rows_from`], about sixteen operations per column,
    /// row by row over the columns in use, read from `G_k` and written to `G_{k+1}` in one
    /// pass) instead of the dense `A_k G_k + B_k E_k` (27 non-zeros of `A_k` per column);
    /// `E_k` puts the inputs on the columns of step k's block. The columns of the slacks and of
    /// the blocks after step k's stay zero.
    pub(super) fn build_dynamics(&mut self, x0: &State) {
        let n = self.n;
        let ns = self.ns();
        let nz = ns + 3 * self.nb;
        // The zero columns are written only when the widths change (nothing else writes `gmat`).
        let zero = self.gmat_layout != (nz, ns);
        self.gmat_layout = (nz, ns);
        if zero {
            self.gmat[..NX * nz].fill(0.0);
        }
        self.cvec[0] = *x0;
        for k in 0..n {
            let ef = self.euler[k];
            let base = ns + 3 * self.block_of[k];
            let hi = base + 3;
            let (cur, next) = self.gmat.split_at_mut((k + 1) * NX * nz);
            let cur = &cur[k * NX * nz..];
            let mut it = next.chunks_exact_mut(nz);
            let mut rows: [&mut [f64]; NX] =
                core::array::from_fn(|_| it.next().expect("gmat holds N + 1 steps"));
            if zero {
                for row in rows.iter_mut() {
                    row[..ns].fill(0.0);
                    row[hi..nz].fill(0.0);
                }
            }
            // The columns before step k's input block: G_k's, solved straight into G_{k+1}'s
            // rows; then the block's three, copied, given h ∂f/∂u, and solved (per column the
            // same operations as copying all, adding the inputs and solving).
            let mut plain: [&mut [f64]; NX] = Default::default();
            let mut inputs: [&mut [f64]; NX] = Default::default();
            for (i, row) in rows.into_iter().enumerate() {
                (plain[i], inputs[i]) = row[ns..hi].split_at_mut(base - ns);
            }
            let src: [&[f64]; NX] = core::array::from_fn(|i| &cur[i * nz + ns..i * nz + base]);
            ef.solve_rows_from(src, plain);
            for (i, r) in inputs.iter_mut().enumerate() {
                let c = &cur[i * nz + base..i * nz + hi];
                (r[0], r[1], r[2]) = (c[0], c[1], c[2]);
            }
            for j in 0..3 {
                ef.add_input_rows(&mut inputs, j, j);
            }
            ef.solve_rows(inputs);
            self.cvec[k + 1] = self.a_mats[k] * self.cvec[k] + self.d_vecs[k];
        }
    }

    /// The weights of the objective (4.3.4): looser while a moving obstacle is in the QP or the
    /// reference itself passes close to a static one.
    pub(super) fn tracking_weights(&self) -> TrackingWeights {
        let avoiding = !self.moving_sel.is_empty() || self.reference_near_static();
        if avoiding {
            TrackingWeights {
                lateral: self.p.avoid_w_lateral,
                heading: self.p.avoid_w_heading,
                curvature: self.p.avoid_w_curvature,
                dcurvature: self.p.avoid_w_dcurvature,
            }
        } else {
            TrackingWeights {
                lateral: self.p.w_lateral,
                heading: self.p.w_heading,
                curvature: self.p.w_curvature,
                dcurvature: self.p.w_dcurvature,
            }
        }
    }

    /// Tracking per step (4.3.4): lateral and longitudinal position, heading and speed error to
    /// the reference, heavier at the last step.
    ///
    /// Each term adds `2w qqᵀ` (upper triangle) and `2w e₀ q` with `q` the term's row of the
    /// condensed prediction. First the four rows of every step go into `qterms` (zero outside
    /// the columns in use, so that the sums below can run over whole lanes); then each element
    /// of `H`'s upper triangle is summed over the steps in a register, eight columns and up to
    /// eight rows at a time, receiving each step's four terms in the order lateral,
    /// longitudinal, heading, speed, the steps in order: the same operations in the same order
    /// as adding each step's rank-four update to `H` in memory (what this did before), so the
    /// sums are bit-identical, without loading and storing `H` once per step. A term that is
    /// off (weight ≤ 0) multiplies a zero row; a step adds `+0` to the columns it does not
    /// reach, which leaves a sum's bits as they are (a sum that started at `+0` is never `-0`).
    pub(super) fn build_tracking_cost(&mut self, w: &TrackingWeights) {
        let n = self.n;
        let ns = self.ns();
        let nz = ns + 3 * self.nb;
        let nu = nz - ns;
        let qs = qterm_stride(self.nb);
        let (w_lat, w_psi) = (w.lateral, w.heading);
        for k in 1..=n {
            let wf = if k == n { self.p.terminal_factor } else { 1.0 };
            let r = self.refs[k];
            let hi = ns + 3 * (self.block_of[k - 1] + 1);
            let (sr, cr) = self.refs_sc[k];
            let terms: [([f64; 4], f64, f64); 4] = [
                // ([aX, aY, aV, aPSI], target, weight)
                ([-sr, cr, 0.0, 0.0], -sr * r.x + cr * r.y, w_lat),
                (
                    [cr, sr, 0.0, 0.0],
                    cr * r.x + sr * r.y,
                    self.p.w_longitudinal,
                ),
                ([0.0, 0.0, 0.0, 1.0], r.heading, w_psi),
                ([0.0, 0.0, 1.0, 0.0], r.speed, self.p.w_speed),
            ];
            let mut wt = [0.0f64; 4];
            let mut e0 = [0.0f64; 4];
            for (t, (a, target, w)) in terms.iter().enumerate() {
                let w = w * wf;
                let row = &mut self.qterms[(4 * k + t) * qs..(4 * k + t + 1) * qs];
                row.fill(0.0);
                if w <= 0.0 {
                    continue;
                }
                wt[t] = w;
                e0[t] = a[0] * self.cvec[k][ix::X]
                    + a[1] * self.cvec[k][ix::Y]
                    + a[2] * self.cvec[k][ix::V]
                    + a[3] * self.cvec[k][ix::PSI]
                    - target;
                let dst = &mut row[..hi - ns];
                match t {
                    // The lateral and longitudinal rows: Σ coef · G_k[state].
                    0 | 1 => {
                        let coefs = [(ix::X, a[0]), (ix::Y, a[1])];
                        add_state_rows(dst, &self.gmat, k, nz, &coefs, ns);
                    }
                    _ => {
                        let st = if t == 2 { ix::PSI } else { ix::V };
                        let off = (k * NX + st) * nz;
                        dst.copy_from_slice(&self.gmat[off + ns..off + hi]);
                    }
                }
            }
            self.track_w[k] = wt;
            self.track_e0[k] = e0;
        }
        // The first step whose rows reach column c (offset from ns): the steps' reach never
        // shrinks, and a step that does not reach a column adds +0 to it.
        let first_step = |c: usize| -> usize {
            let b = c / 3;
            1 + self.block_start[b]
        };
        // H's upper triangle, LANES columns by LANES rows: a block of LANES × LANES sums held in
        // registers over the steps. A block's rows past the last one in use are summed too
        // (their `qterms` entries exist, padded) and not stored.
        for c0 in (0..nu).step_by(LANES) {
            let k0 = first_step(c0);
            let rows_end = (c0 + LANES).min(nu);
            // The gradient of these columns: g[i] += Σ_t 2 w_t q_t[i] e₀_t, step by step, the
            // columns side by side (one column's sum alone waits on each addition).
            let mut gacc = [0.0f64; LANES];
            for (l, v) in gacc.iter_mut().enumerate() {
                if c0 + l < nu {
                    *v = self.qp.g[ns + c0 + l];
                }
            }
            for k in k0..=n {
                let (wt, e0) = (self.track_w[k], self.track_e0[k]);
                let base = 4 * k * qs + c0;
                for (l, v) in gacc.iter_mut().enumerate() {
                    let q: [f64; 4] = core::array::from_fn(|t| self.qterms[base + t * qs + l]);
                    let w2: [f64; 4] = core::array::from_fn(|t| 2.0 * wt[t] * q[t]);
                    *v = *v + w2[0] * e0[0] + w2[1] * e0[1] + w2[2] * e0[2] + w2[3] * e0[3];
                }
            }
            for (l, v) in gacc.iter().enumerate() {
                if c0 + l < nu {
                    self.qp.g[ns + c0 + l] = *v;
                }
            }
            for r0 in (0..rows_end).step_by(LANES) {
                let load = |ri: usize| -> [f64; LANES] {
                    let mut a = [0.0f64; LANES];
                    if r0 + ri < rows_end {
                        let hrow = (ns + r0 + ri) * nz + ns;
                        for (l, v) in a.iter_mut().enumerate() {
                            if c0 + l < nu {
                                *v = self.qp.h[hrow + c0 + l];
                            }
                        }
                    }
                    a
                };
                // Eight named sums (constant indices only), so that they stay in registers and
                // vectorise along the columns.
                let (mut a0, mut a1, mut a2, mut a3) = (load(0), load(1), load(2), load(3));
                let (mut a4, mut a5, mut a6, mut a7) = (load(4), load(5), load(6), load(7));
                for k in k0..=n {
                    let wt = self.track_w[k];
                    let wt2 = [2.0 * wt[0], 2.0 * wt[1], 2.0 * wt[2], 2.0 * wt[3]];
                    let base = 4 * k * qs;
                    let rows: [&[f64; LANES]; 4] = core::array::from_fn(|t| {
                        let o = base + t * qs;
                        (&self.qterms[o + c0..o + c0 + LANES])
                            .try_into()
                            .expect("qterms rows are padded to whole lanes")
                    });
                    let own: [&[f64; LANES]; 4] = core::array::from_fn(|t| {
                        let o = base + t * qs;
                        (&self.qterms[o + r0..o + r0 + LANES])
                            .try_into()
                            .expect("qterms rows are padded to whole lanes")
                    });
                    // 2 w_t q_t[i], as `2.0 * w * q` evaluates.
                    let w2 = |ri: usize| -> [f64; 4] {
                        [
                            wt2[0] * own[0][ri],
                            wt2[1] * own[1][ri],
                            wt2[2] * own[2][ri],
                            wt2[3] * own[3][ri],
                        ]
                    };
                    tracking_lanes(&mut a0, &w2(0), &rows);
                    tracking_lanes(&mut a1, &w2(1), &rows);
                    tracking_lanes(&mut a2, &w2(2), &rows);
                    tracking_lanes(&mut a3, &w2(3), &rows);
                    tracking_lanes(&mut a4, &w2(4), &rows);
                    tracking_lanes(&mut a5, &w2(5), &rows);
                    tracking_lanes(&mut a6, &w2(6), &rows);
                    tracking_lanes(&mut a7, &w2(7), &rows);
                }
                for (ri, a) in [a0, a1, a2, a3, a4, a5, a6, a7].iter().enumerate() {
                    let r = r0 + ri;
                    if r >= rows_end {
                        break;
                    }
                    let hrow = (ns + r) * nz + ns;
                    for (l, v) in a.iter().enumerate() {
                        let c = c0 + l;
                        if c >= r && c < nu {
                            self.qp.h[hrow + c] = *v;
                        }
                    }
                }
            }
        }
        // Mirror the upper triangle of the tracking part.
        for i in ns..nz {
            for j in ns..i {
                self.qp.h[i * nz + j] = self.qp.h[j * nz + i];
            }
        }
    }

    /// Input effort (vRef about the path's speed, curvature demand about its curvature, brake
    /// demand) and input rate (to the previous block, the first block to the last command) per
    /// block (4.3.4).
    fn build_input_cost(&mut self, w: &TrackingWeights) {
        let n = self.n;
        let nb = self.nb;
        let ns = self.ns();
        let (w_cd, w_dcd) = (w.curvature, w.dcurvature);
        let u_last = self.u_last;
        for j in 0..nb {
            let len = self.block_len[j] as f64;
            let mid = (self.block_start[j] + self.block_len[j] / 2 + 1).min(n);
            let r = self.refs[mid];
            let base = ns + 3 * j;
            let efforts = [
                (
                    iu::VREF,
                    self.p.w_vref,
                    self.along_segment(r.speed),
                    self.p.w_dvref,
                ),
                (iu::CD, w_cd, r.curvature, w_dcd),
                (iu::BD, self.p.w_brake, 0.0, self.p.w_dbrake),
            ];
            for (iu_, w, target, wd) in efforts {
                let c = base + iu_;
                self.qp.h_add(c, c, 2.0 * w * len);
                self.qp.g[c] -= 2.0 * w * len * target;
                if j == 0 {
                    self.qp.h_add(c, c, 2.0 * wd);
                    self.qp.g[c] -= 2.0 * wd * u_last[iu_];
                } else {
                    let cp = c - 3;
                    self.qp.h_add(c, c, 2.0 * wd);
                    self.qp.h_add(cp, cp, 2.0 * wd);
                    self.qp.h_add(c, cp, -2.0 * wd);
                    self.qp.h_add(cp, c, -2.0 * wd);
                }
            }
        }
    }

    /// Slack costs: the state-limit slack and one per obstacle, linear + quadratic.
    fn build_slack_cost(&mut self) {
        let ns = self.ns();
        self.qp.h_add(0, 0, 2.0 * self.p.state_slack_quadratic);
        self.qp.g[0] += self.p.state_slack_linear;
        for i in 1..ns {
            self.qp.h_add(i, i, 2.0 * self.p.slack_quadratic);
            self.qp.g[i] += self.p.slack_linear;
        }
    }

    /// Slacks ≥ 0.
    fn build_slack_bounds(&mut self) {
        let ns = self.ns();
        for i in 0..ns {
            if let Some(r) = self.qp.push_row(i, i + 1, 0.0) {
                self.qp.row_mut(r)[i] = -1.0;
                self.qp.set_key(r, row_key(RowKind::Slack, 0, i));
            }
        }
    }

    /// Input ranges (4.8) as hard bounds, and command rates: the first block against the last
    /// command (one control period), later blocks against the block before (mean block
    /// duration).
    fn build_input_bounds(&mut self) {
        let nb = self.nb;
        let ns = self.ns();
        let u_last = self.u_last;
        let m = self.model;
        let (vref_lo, vref_hi) = self.vref_range();
        let lims = [
            (iu::VREF, vref_lo, vref_hi, self.p.vref_rate_mps2),
            (
                iu::CD,
                -m.max_curvature,
                m.max_curvature,
                m.max_curvature_rate,
            ),
            (iu::BD, 0.0, m.max_brake, self.p.brake_rate_mps3),
        ];
        for j in 0..nb {
            let base = ns + 3 * j;
            for (iu_, lo, hi, rate) in lims {
                let c = base + iu_;
                let key = |t| row_key(RowKind::Input, c - ns, t);
                self.push_bound(c, 1.0, hi, key(0));
                self.push_bound(c, -1.0, -lo, key(1));
                if j == 0 {
                    // Against the last command, one control period.
                    let last = u_last[iu_].clamp(lo, hi);
                    let d = rate * self.dt;
                    self.push_bound(c, 1.0, last + d, key(2));
                    self.push_bound(c, -1.0, -(last - d), key(3));
                } else {
                    let d =
                        rate * self.h * 0.5 * (self.block_len[j - 1] + self.block_len[j]) as f64;
                    for (t, sgn) in [(2, 1.0), (3, -1.0)] {
                        if let Some(r) = self.qp.push_row(c - 3, c + 1, d) {
                            let row = self.qp.row_mut(r);
                            row[c] = sgn;
                            row[c - 3] = -sgn;
                            self.qp.set_key(r, key(t));
                        }
                    }
                }
            }
        }
    }

    /// Soft state limits per step (speed, powertrain saturation, steering rate, lateral
    /// acceleration), all on the state-limit slack `s_0`.
    fn build_state_limits(&mut self) {
        let n = self.n;
        let ns = self.ns();
        let m = self.model;
        // Soft state limits per step. The speed stays on the segment's side of zero, and the
        // powertrain's range is mirrored in reverse gear (2.8 with vRef < 0).
        let kappa = 1.0 / (m.t_steer * m.max_curvature_rate);
        let reverse = self.seg.dir < 0;
        let (v_lo, v_hi) = if reverse {
            (m.v_min.min(0.0), 0.0)
        } else {
            (0.0, m.v_max)
        };
        let (pt_hi, pt_lo) = if reverse {
            (m.max_engine_brake, m.max_drive)
        } else {
            (m.max_drive, m.max_engine_brake)
        };
        for k in 1..=n {
            let hi = ns + 3 * (self.block_of[k - 1] + 1);
            let cu = ns + 3 * self.block_of[k - 1];
            let ck = self.cvec[k];
            // v ≤ v_hi, −v ≤ −v_lo
            self.push_state_row_pair(
                k,
                0,
                hi,
                &[(ix::V, 1.0)],
                &[],
                v_hi - ck[ix::V],
                ck[ix::V] - v_lo,
            );
            // Powertrain (2.8) inside its saturation.
            let pt0 = -m.k_p * ck[ix::V] + m.k_i * ck[ix::EI];
            self.push_state_row_pair(
                k,
                2,
                hi,
                &[(ix::V, -m.k_p), (ix::EI, m.k_i)],
                &[(cu + iu::VREF, m.k_p)],
                pt_hi - pt0,
                pt_lo + pt0,
            );
            // Steering rate (2.10): |c_d − c| ≤ T_steer ċ_max. Only at the first step of each
            // block: c_d is constant over the block and the model's steering is linear,
            // `c_{k+1} − c_d = (c_k − c_d) / (1 + h / T_steer)` (backward Euler, exact in the
            // condensed QP), so |c_d − c| shrinks step by step and the later rows of a block are
            // implied by its first (64 of the 80 rows with 8 blocks over 40 steps).
            if k - 1 == self.block_start[self.block_of[k - 1]] {
                self.push_state_row_pair(
                    k,
                    4,
                    hi,
                    &[(ix::C, -kappa)],
                    &[(cu + iu::CD, kappa)],
                    1.0 + kappa * ck[ix::C],
                    1.0 - kappa * ck[ix::C],
                );
            }
            // Lateral acceleration v² c ≤ a_lat, with v at the linearisation point: |c| ≤ a / v̄²,
            // only where that is tighter than the curvature limit.
            let vb = self.xbar[k][ix::V].abs();
            let alat = self.p.max_lateral_accel_mps2;
            if vb * vb * m.max_curvature > alat {
                let cmax = alat / (vb * vb);
                self.push_state_row_pair(
                    k,
                    6,
                    hi,
                    &[(ix::C, 1.0 / cmax)],
                    &[],
                    1.0 - ck[ix::C] / cmax,
                    1.0 + ck[ix::C] / cmax,
                );
            }
        }
    }

    /// Static obstacles: (4.9)–(4.14) at every step from the linearisation point.
    fn build_static_planes(&mut self) {
        let n = self.n;
        for o in 0..self.qp_static.len() {
            let (ox, oy, r) = self.qp_static[o];
            for k in 1..=n {
                self.push_obstacle_hyperplane(k, 1 + o, ox, oy, r, None);
            }
        }
    }

    /// Moving obstacles by their methods (4.3.3): the planes of Methods 1–3 where they apply,
    /// (4.9)–(4.14) at the other steps and for Method 4.
    fn build_moving_planes(&mut self, x0: &State) {
        let n = self.n;
        let n_static = self.qp_static.len();
        for j in 0..self.moving_sel.len() {
            let si = self.moving_sel[j];
            let slack = 1 + n_static + j;
            let slot = self.slots[si];
            // Methods 1 and 3 guide the truck up to P1; once the leading circle (the front one,
            // the rear one in reverse) has passed P1 the plane has done its work and the steps
            // fall back to (4.9)–(4.14).
            let (sn, cs) = self.xbar_sc[0];
            let (dir, lead) = if self.seg.dir < 0 {
                (-1.0, -self.circle_off[0])
            } else {
                (1.0, self.circle_off[self.circle_off.len() - 1])
            };
            let passed =
                |p1: (f64, f64)| dir * ((p1.0 - x0[ix::X]) * cs + (p1.1 - x0[ix::Y]) * sn) <= lead;
            let behind_passed = passed(slot.p1_behind);
            let ahead_passed = passed(slot.p1_ahead);
            for k in 1..=n {
                let (ox, oy, oh) = slot.pred[k];
                let plane = match slot.method {
                    Some(Method::TimeVarying) | None => None,
                    Some(Method::PassBehind) if !behind_passed => {
                        tangent_plane(slot.p1_behind, (ox, oy), slot.radius, oh, false)
                    }
                    Some(Method::PassAhead) if !ahead_passed => {
                        tangent_plane(slot.p1_ahead, (ox, oy), slot.radius, oh, true)
                    }
                    Some(Method::PassBehind) | Some(Method::PassAhead) => None,
                    Some(Method::Yield) => yield_plane((ox, oy), slot.radius, oh, slot.side),
                };
                // A plane that already cuts the truck where it stands now (the obstacle has
                // passed, or P1 sits at its edge) says nothing useful about the avoidance: this
                // step falls back to the single hyperplane of (4.9)–(4.14).
                let plane = plane.filter(|pl| {
                    (0..self.circle_off.len()).all(|c| {
                        let p = self.circle_at_lin(0, c);
                        pl.violation(p.0, p.1) <= 0.0
                    })
                });
                match plane {
                    Some(pl) => self.push_plane_row(k, slack, pl.nx, pl.ny, pl.c, None),
                    None => {
                        // Method 4 proper only: the fall-back steps of Methods 1–3 keep the
                        // plain (4.9)–(4.14) plane.
                        let moving = slot.track.speed.abs() >= STANDING_SPEED_MPS
                            && slot.method == Some(Method::TimeVarying);
                        let oh = moving.then_some(oh);
                        self.push_obstacle_hyperplane(k, slack, ox, oy, slot.radius, oh)
                    }
                }
            }
        }
    }

    /// The linear cost off the obstacle slacks that no row refers to.
    fn release_unused_slacks(&mut self) {
        let ns = self.ns();
        // An obstacle slack that no row refers to (a moving obstacle whose every plane lies
        // farther than `activation_m`; a static obstacle without rows has no slack at all, see
        // `select_qp_static`) is 0 at the optimum whatever its cost; without its linear weight
        // the unconstrained minimum is s = 0 instead of −slack_linear / (2 slack_quadratic),
        // and the solver needs no active-set change for its bound `s ≥ 0`. Same optimum.
        for i in 1..ns {
            if !self.slack_used[i] {
                self.qp.g[i] -= self.p.slack_linear;
            }
        }
    }

    fn push_bound(&mut self, col: usize, sign: f64, b: f64, key: u32) {
        if let Some(r) = self.qp.push_row(col, col + 1, b) {
            self.qp.row_mut(r)[col] = sign;
            self.qp.set_key(r, key);
        } else {
            self.row_overflow += 1;
        }
    }

    /// The soft rows `±(Σ coef·x_k[state] + Σ coef·z[col]) − s_0 ≤ b_plus / b_minus` (b already
    /// net of `c_k`), keyed `idx` and `idx + 1`: a limit from above and from below.
    ///
    /// The second row is the first negated instead of summed again with negated coefficients:
    /// rounding is symmetric in sign, so `−(a + b) = (−a) + (−b)` exactly, and `0 − x` keeps a
    /// zero `+0` as the sum from a zeroed row would; the same bits, half the work.
    #[allow(clippy::too_many_arguments)]
    fn push_state_row_pair(
        &mut self,
        k: usize,
        idx: usize,
        hi: usize,
        states: &[(usize, f64)],
        inputs: &[(usize, f64)],
        b_plus: f64,
        b_minus: f64,
    ) {
        let ns = self.ns();
        let Some(r) = self.qp.push_row(0, hi, b_plus) else {
            self.row_overflow += 2;
            return;
        };
        let cn = self.qp.n;
        let row = self.qp.row_mut(r);
        add_state_rows(&mut row[ns..hi], &self.gmat, k, cn, states, ns);
        for &(c, v) in inputs {
            row[c] += v;
        }
        row[0] = -1.0;
        self.qp.set_key(r, row_key(RowKind::State, k, idx));
        let Some(r2) = self.qp.push_row(0, hi, b_minus) else {
            self.row_overflow += 1;
            return;
        };
        let (first, second) = self.qp.a.split_at_mut(r2 * cn);
        let src = &first[r * cn + ns..r * cn + hi];
        for (d, &v) in second[ns..hi].iter_mut().zip(src) {
            *d = 0.0 - v;
        }
        second[0] = -1.0;
        self.qp.set_key(r2, row_key(RowKind::State, k, idx + 1));
    }

    /// (4.9)–(4.14) for the footprint circle nearest the obstacle at the linearisation point.
    /// The single hyperplane (4.9)–(4.14) between the truck at step k and the circle (ox, oy, r).
    /// For a moving obstacle (`heading` given) the plane must not push the truck along the
    /// obstacle's direction of travel, where the obstacle follows it (Method 4 against a
    /// diagonal crosser fled ahead of it and was caught): that component of the normal is
    /// removed, so the plane separates the truck sideways from the obstacle's track.
    fn push_obstacle_hyperplane(
        &mut self,
        k: usize,
        slack: usize,
        ox: f64,
        oy: f64,
        r: f64,
        heading: Option<f64>,
    ) {
        let (best, best_d2) = self.nearest_circle_at_lin(k, ox, oy);
        let reach = r + self.p.activation_m;
        if best_d2 > reach * reach {
            return;
        }
        let xb = self.xbar[k];
        let p = self.circle_at_lin(k, best);
        let plane = match static_hyperplane(p.0, p.1, ox, oy, r) {
            Some(pl) => match heading {
                Some(h) => without_push_along(pl, (ox, oy), r, h),
                None => pl,
            },
            None => {
                // Centre on the obstacle's centre: push straight back along the heading.
                let (s, c) = xb[ix::PSI].sin_cos();
                obstacles::HalfPlane {
                    nx: c,
                    ny: s,
                    c: c * (ox - r * c) + s * (oy - r * s),
                }
            }
        };
        self.push_plane_row(k, slack, plane.nx, plane.ny, plane.c, Some(best));
    }

    /// `n·p_circle(x_k) ≤ c + s`, with the circle position linearised in ψ about `x̄_k`.
    /// `circle = None` picks the circle most on the wrong side at the linearisation point.
    fn push_plane_row(
        &mut self,
        k: usize,
        slack: usize,
        nx: f64,
        ny: f64,
        c: f64,
        circle: Option<usize>,
    ) {
        let xb = self.xbar[k];
        let ci = match circle {
            Some(ci) => ci,
            None => {
                let mut best = 0;
                let mut worst = f64::NEG_INFINITY;
                for i in 0..self.circle_off.len() {
                    let p = self.circle_at_lin(k, i);
                    let v = nx * p.0 + ny * p.1 - c;
                    if v > worst {
                        worst = v;
                        best = i;
                    }
                }
                best
            }
        };
        let pb = self.circle_at_lin(k, ci);
        if nx * pb.0 + ny * pb.1 - c < -self.p.activation_m {
            return;
        }
        let o = self.circle_off[ci];
        let psi = xb[ix::PSI];
        let (s, co) = self.xbar_sc[k];
        let kap = o * (-nx * s + ny * co);
        let cst = o * (nx * co + ny * s) - kap * psi;
        let ck = self.cvec[k];
        let b = c - cst - (nx * ck[ix::X] + ny * ck[ix::Y] + kap * ck[ix::PSI]);
        let ns = self.ns();
        let hi = ns + 3 * (self.block_of[k - 1] + 1);
        let Some(r) = self.qp.push_row(0, hi, b) else {
            self.row_overflow += 1;
            return;
        };
        let cn = self.qp.n;
        let row = self.qp.row_mut(r);
        let states = [(ix::X, nx), (ix::Y, ny), (ix::PSI, kap)];
        add_state_rows(&mut row[ns..hi], &self.gmat, k, cn, &states, ns);
        row[slack] = -1.0;
        self.slack_used[slack] = true;
        // Keyed by obstacle (static position among those with rows, or moving position after
        // all static ones) and step, so the hint follows the obstacle when rows before it change.
        let n_qp_static = self.qp_static.len();
        let obstacle = if slack <= n_qp_static {
            slack - 1
        } else {
            MAX_QP_STATIC + slack - 1 - n_qp_static
        };
        self.qp.set_key(r, row_key(RowKind::Obstacle, obstacle, k));
    }
}

/// Row stride of `LowLevelMpc::qterms` for `nb` input blocks: the input columns rounded up to
/// whole [`LANES`].
pub(super) fn qterm_stride(nb: usize) -> usize {
    (3 * nb).div_ceil(LANES) * LANES
}

/// One row of a block of the tracking Hessian: `a[l] += Σ_t w2[t] q_t[l]`, the four terms in
/// order (see `build_tracking_cost`).
#[inline(always)]
fn tracking_lanes(a: &mut [f64; LANES], w2: &[f64; 4], q: &[&[f64; LANES]; 4]) {
    for l in 0..LANES {
        a[l] = a[l] + w2[0] * q[0][l] + w2[1] * q[1][l] + w2[2] * q[2][l] + w2[3] * q[3][l];
    }
}

/// `dst += Σ coef · G_k[state]` over the columns `ns..ns + dst.len()` (zero coefficients
/// skipped), with `G` stored as `gmat` (row `k·NX + state`, stride `cn`).
fn add_state_rows(
    dst: &mut [f64],
    gmat: &[f64],
    k: usize,
    cn: usize,
    coefs: &[(usize, f64)],
    ns: usize,
) {
    for &(st, c) in coefs {
        if c == 0.0 {
            continue;
        }
        let off = (k * NX + st) * cn + ns;
        let g = &gmat[off..off + dst.len()];
        for (q, &gv) in dst.iter_mut().zip(g) {
            *q += c * gv;
        }
    }
}
