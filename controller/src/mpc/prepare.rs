//! The tick's preparation before the QP: the direction segment to follow (reverse and cusps),
//! the reference (4.3.5), the linearisation (3.14) about the shifted previous plan and the
//! selection of the static obstacles ((4.9)–(4.14), the nearest `max_static_obstacles` within
//! `obstacle_range_m`, and of those the ones near the plan that get rows in the QP).

use super::model::{iu, ix, EulerFactors, Input, MatA, MatB, State};
use super::reference::Segment;
use super::{
    finite, insert_nearest, HVec, LowLevelMpc, CUSP_OVERSHOOT_M, CUSP_STOPPED_MPS, MAX_CIRCLES,
    MAX_QP_STATIC, STANDING_SPEED_MPS,
};
use ipc_types::geometry::wrap_angle;
use ipc_types::{EgoEstimate, MapSnapshot, PathMsg};

impl LowLevelMpc {
    /// The direction segment to follow: the first one of a new path; the next one once the
    /// truck stands within `cusp_tolerance_m` of the cusp that ends the current one.
    pub(super) fn follow_segment(&mut self, path: &PathMsg, changed: bool, e: &EgoEstimate) {
        if changed {
            self.seg_index = 0;
        }
        self.seg = self.path.segment(self.seg_index);
        let end = |seg: Segment| {
            let c = &path.points()[seg.hi];
            (c.x, c.y)
        };
        self.cusp = end(self.seg);
        if !self.seg.last
            && e.pose.speed.abs() < CUSP_STOPPED_MPS
            && self.cusp_reached(path, e.pose.x, e.pose.y)
        {
            self.seg_index += 1;
            self.seg = self.path.segment(self.seg_index);
            self.cusp = end(self.seg);
            // The previous plan drove the other way: linearise about the new reference.
            self.prev_valid = false;
        }
        // The last vRef on the segment's side of zero (a take-over seeded with a speed
        // estimate's noise, or a cusp just passed).
        self.u_last[iu::VREF] = self.along_segment(self.u_last[iu::VREF]);
    }

    /// True when (x, y) is within `cusp_tolerance_m` of the current segment's cusp, or past it
    /// in the segment's direction of travel by at most [`CUSP_OVERSHOOT_M`].
    fn cusp_reached(&self, path: &PathMsg, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.cusp.0, y - self.cusp.1);
        let d = dx.hypot(dy);
        if d <= self.p.cusp_tolerance_m {
            return true;
        }
        let c = &path.points()[self.seg.hi];
        let (sn, cs) = c.heading.sin_cos();
        let along = f64::from(self.seg.dir) * (dx * cs + dy * sn);
        d <= CUSP_OVERSHOOT_M && along > 0.0
    }

    /// Fills `refs[0..=N]` (4.3.5); returns the signed lateral error.
    /// Only the current direction segment is used: the reference ends at its cusp, standing.
    pub(super) fn build_reference(&mut self, path: &PathMsg, x0: &State) -> f64 {
        let seg = self.seg;
        let near = self.path.nearest(path, seg, x0[ix::X], x0[ix::Y]);
        self.near_s = near.s;
        let la = self.p.lookahead_min_m + self.p.lookahead_gain_s * x0[ix::V].abs();
        let t0 = self.path.time_at_s(path, seg, near.s + la);
        let mut prev_psi = x0[ix::PSI];
        for k in 0..=self.n {
            let mut r = self.path.sample_at_time(path, seg, t0 + k as f64 * self.h);
            r.heading = prev_psi + wrap_angle(r.heading - prev_psi);
            prev_psi = r.heading;
            self.refs[k] = r;
            self.refs_sc[k] = r.heading.sin_cos();
        }
        near.lateral
    }

    /// Input guess (shifted previous solution or the reference), roll-out and (A, B, d) per step.
    pub(super) fn linearise(&mut self, x0: &State, time_s: f64) {
        // Standing while the path wants motion: linearising about the previous (standing) plan
        // keeps the model at the standstill kink of the resistances (4.7), where it predicts
        // that only a large vRef moves the truck, and the plan stays standing tick after tick.
        // The reference inputs are the guess then.
        // Short of a cusp by more than its tolerance the path wants motion too, however slow
        // its profile is there (else the truck could wait just before the cusp).
        let short_of_cusp = !self.seg.last
            && (self.cusp.0 - x0[ix::X]).hypot(self.cusp.1 - x0[ix::Y]) > self.p.cusp_tolerance_m;
        let want_motion = short_of_cusp
            || (1..=self.n).any(|k| self.refs[k].speed.abs() > 2.0 * STANDING_SPEED_MPS);
        let standing = x0[ix::V].abs() < STANDING_SPEED_MPS;
        let shift = if self.prev_valid && !(standing && want_motion) {
            (time_s - self.prev_time) / self.h
        } else {
            f64::INFINITY
        };
        for k in 0..self.n {
            let idx = (shift + k as f64 + 1e-9).floor();
            self.ubar[k] = if idx.is_finite() && idx >= 0.0 && (idx as usize) < self.n {
                self.prev_u[idx as usize]
            } else if self.prev_valid && shift.is_finite() && shift >= 0.0 {
                self.prev_u[self.n - 1]
            } else {
                let r = &self.refs[k + 1];
                Input::from([self.along_segment(r.speed), r.curvature, 0.0])
            };
        }
        self.xbar[0] = *x0;
        for k in 0..self.n {
            let xk = self.xbar[k];
            let u = self.ubar[k];
            let sc = xk[ix::PSI].sin_cos();
            self.xbar_sc[k] = sc;
            let mut guess = xk + self.model.f_sc(&xk, &u, sc) * self.h;
            if !guess.iter().all(|v| v.is_finite()) {
                guess = xk;
            }
            let (ef, a, b, d) = match self.model.backward_euler_factored(&guess, &u, self.h) {
                Some(t) => t,
                None => (
                    EulerFactors::identity(),
                    MatA::identity(),
                    MatB::zeros(),
                    State::zeros(),
                ),
            };
            self.euler[k] = ef;
            self.a_mats[k] = a;
            self.d_vecs[k] = d;
            self.xbar[k + 1] = a * xk + b * u + d;
        }
        self.xbar_sc[self.n] = self.xbar[self.n][ix::PSI].sin_cos();
    }

    /// The nearest static obstacles within `obstacle_range_m`.
    pub(super) fn select_static(&mut self, map: &MapSnapshot, x0: &State) {
        self.static_sel.clear();
        let cap = self.p.max_static_obstacles.min(MAX_QP_STATIC);
        let mut dist = HVec::new();
        let inflate = self.circle_r + self.p.static_margin_m;
        for o in map.obstacles().iter() {
            if !(finite(o.x) && finite(o.y) && finite(o.radius)) || o.radius < 0.0 {
                continue;
            }
            let d = (o.x - x0[ix::X]).hypot(o.y - x0[ix::Y]) - o.radius;
            if d > self.p.obstacle_range_m || cap == 0 {
                continue;
            }
            let item = (o.x, o.y, o.radius + inflate);
            insert_nearest(&mut self.static_sel, &mut dist, cap, d, item);
        }
    }

    /// The selected static obstacles that [`Self::push_obstacle_hyperplane`] gives a row at
    /// some step (a covering circle at the linearisation point within `activation_m` of the
    /// obstacle's inflated circle). The others get neither rows nor a slack variable: on
    /// busy_road 10 obstacles are selected and 1–3 are near the plan, and each unused slack cost
    /// a variable in every factorisation and one active-set change (its bound `s ≥ 0`) in every
    /// solve. The QP's optimum is the same (such a slack is 0 at the optimum).
    pub(super) fn select_qp_static(&mut self) {
        self.qp_static.clear();
        for o in 0..self.static_sel.len() {
            let (ox, oy, r) = self.static_sel[o];
            let reach = r + self.p.activation_m;
            let reach2 = reach * reach;
            let near = (1..=self.n).any(|k| self.nearest_circle_at_lin(k, ox, oy).1 <= reach2);
            if near {
                // A subset of `static_sel`, so it fits.
                let _ = self.qp_static.push(self.static_sel[o]);
            }
        }
    }

    /// True when the reference itself comes within `avoid_buffer_m` of a selected static
    /// obstacle's inflated circle: the path does not leave the MPC room, so it tracks loosely.
    pub(super) fn reference_near_static(&self) -> bool {
        let nc = self.p.footprint_circles.min(MAX_CIRCLES);
        for &(ox, oy, r) in &self.static_sel {
            let reach2 = (r + self.p.avoid_buffer_m).powi(2);
            for k in 0..=self.n {
                for i in 0..nc {
                    let (cx, cy) = self.circle_at_ref(k, i);
                    if (cx - ox).powi(2) + (cy - oy).powi(2) < reach2 {
                        return true;
                    }
                }
            }
        }
        false
    }
}
