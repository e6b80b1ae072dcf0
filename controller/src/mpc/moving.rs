//! Moving obstacles of section 4.3.3 and the re-planning logic of 4.3.6: the track slots,
//! their predictions and conflicts, the engage / release of a method, P1 of Methods 1 and 3,
//! the method selection (one candidate QP per tick) with Method 3's time-gap test, and the
//! choice of the tracks that get planes in the QP (the nearest [`MAX_QP_MOVING`]). The planes
//! themselves are built with the QP ([`super::build`]).

use super::obstacles::predict;
use super::qp::QpStatus;
use super::{
    finite, insert_nearest, HVec, LowLevelMpc, Method, MpcInput, MpcOutput, MAX_QP_MOVING,
    METHOD_SLACK_TOL, STANDING_SPEED_MPS,
};
use crate::mpc::model::{ix, State};
use config::controller::MovingObstacleMethod;
use config::mpc::MAX_MPC_HORIZON;
use ipc_types::{PathMsg, Track, MAX_TRACKS};

/// A track's slot: its prediction, conflict state and method.
#[derive(Debug, Clone, Copy)]
pub(super) struct TrackSlot {
    /// The slot holds a track.
    pub(super) used: bool,
    /// The track was in this tick's list (a slot not seen is freed).
    pub(super) seen: bool,
    pub(super) id: u32,
    pub(super) track: Track,
    /// Engaged method (`None`: no constraint).
    pub(super) method: Option<Method>,
    /// A method is to be selected ([`LowLevelMpc::select_method`]).
    pub(super) pending: bool,
    /// Candidates of the selection in progress (`n_cands` valid, none in progress at 0), the
    /// next one to evaluate and the scores of those evaluated. Arrays with a count, not a
    /// `heapless::Vec`: the slot stays `Copy` (the QP build copies it out of `slots`).
    pub(super) cands: [Method; 4],
    pub(super) n_cands: usize,
    pub(super) eval_idx: usize,
    pub(super) scores: [f64; 4],
    pub(super) conflict: bool,
    pub(super) last_conflict_s: f64,
    pub(super) reselect_after_s: f64,
    /// Method 2's side: the truck's side of the obstacle's motion (+1 left, −1 right).
    pub(super) side: f64,
    /// Methods 1 / 3: plane start points (conflict-zone entry / exit on the path).
    pub(super) p1_behind: (f64, f64),
    pub(super) p1_ahead: (f64, f64),
    /// Forbidden radius: obstacle, covering circle, margin and buffer [m].
    pub(super) radius: f64,
    /// Predicted `(x, y, heading)` at every step.
    pub(super) pred: [(f64, f64, f64); MAX_MPC_HORIZON + 1],
    /// Distance of the nearest predicted approach (for ordering).
    pub(super) closeness: f64,
}

impl Default for TrackSlot {
    fn default() -> Self {
        Self {
            used: false,
            seen: false,
            id: 0,
            track: Track::default(),
            method: None,
            pending: false,
            cands: [Method::TimeVarying; 4],
            n_cands: 0,
            eval_idx: 0,
            scores: [f64::INFINITY; 4],
            conflict: false,
            last_conflict_s: f64::NEG_INFINITY,
            reselect_after_s: f64::NEG_INFINITY,
            side: 1.0,
            p1_behind: (0.0, 0.0),
            p1_ahead: (0.0, 0.0),
            radius: 0.0,
            pred: [(0.0, 0.0, 0.0); MAX_MPC_HORIZON + 1],
            closeness: f64::INFINITY,
        }
    }
}

impl LowLevelMpc {
    /// Slots, predictions, conflicts and the engage / release logic of 4.3.6.
    pub(super) fn update_tracks(&mut self, input: &MpcInput<'_>, x0: &State) {
        for s in self.slots.iter_mut() {
            s.seen = false;
        }
        for t in input.tracks.tracks() {
            let ok = finite(t.x)
                && finite(t.y)
                && finite(t.heading)
                && finite(t.speed)
                && finite(t.radius)
                && t.radius >= 0.0;
            if !ok {
                continue;
            }
            let mut idx = self.slots.iter().position(|s| s.used && s.id == t.id);
            if idx.is_none() {
                idx = self.slots.iter().position(|s| !s.used);
                if let Some(i) = idx {
                    self.slots[i] = TrackSlot {
                        used: true,
                        id: t.id,
                        ..TrackSlot::default()
                    };
                }
            }
            if let Some(i) = idx {
                self.slots[i].seen = true;
                self.slots[i].track = *t;
            }
        }
        let now = input.time_s;
        let n = self.n;
        let buffer = self.p.conflict_buffer_m;
        for si in 0..MAX_TRACKS {
            if !self.slots[si].used {
                continue;
            }
            if !self.slots[si].seen {
                self.slots[si] = TrackSlot::default();
                continue;
            }
            let t = self.slots[si].track;
            let r = t.radius + self.circle_r + self.p.moving_margin_m + self.p.moving_buffer_m;
            let mut conflict = false;
            let mut closeness = f64::INFINITY;
            for k in 0..=n {
                let po = predict(&t, k as f64 * self.h);
                self.slots[si].pred[k] = po;
                let mut d2 = f64::INFINITY;
                for c in 0..self.circle_off.len() {
                    let pr = self.circle_at_ref(k, c);
                    let pp = self.circle_at_lin(k, c);
                    d2 = d2
                        .min((po.0 - pr.0).powi(2) + (po.1 - pr.1).powi(2))
                        .min((po.0 - pp.0).powi(2) + (po.1 - pp.1).powi(2));
                }
                let d = d2.sqrt() - r;
                closeness = closeness.min(d);
                if d < buffer {
                    conflict = true;
                }
            }
            let slot = &mut self.slots[si];
            slot.radius = r;
            slot.conflict = conflict;
            slot.closeness = closeness;
            if conflict {
                slot.last_conflict_s = now;
            }
            if slot.method.is_some() && now - slot.last_conflict_s > self.p.release_hold_s {
                slot.method = None;
                slot.pending = false;
                slot.n_cands = 0;
                slot.eval_idx = 0;
            }
            if slot.method.is_none() && conflict {
                slot.pending = true;
                // Method 2's side: where the truck is relative to the obstacle's motion.
                let (s, c) = t.heading.sin_cos();
                let cross = c * (x0[ix::Y] - t.y) - s * (x0[ix::X] - t.x);
                slot.side = if cross > 0.0 {
                    1.0
                } else if cross < 0.0 {
                    -1.0
                } else {
                    // Head-on: keep to the right of the truck, i.e. left of the oncoming motion.
                    1.0
                };
            }
            if slot.method.is_some() || slot.pending {
                self.compute_p1(si, x0, input.path);
            }
        }
    }

    /// Methods 1 and 3: P1 at the entry / exit of the conflict zone along the path (the path
    /// points of the current direction segment that the obstacle's predicted positions come
    /// within its forbidden radius of); never closer than `p1_ahead_m` ahead of the leading
    /// bumper (the front one, the rear one in reverse).
    fn compute_p1(&mut self, si: usize, x0: &State, path: &PathMsg) {
        let (s, c) = x0[ix::PSI].sin_cos();
        let ahead = if self.seg.dir < 0 {
            -(self.rear_m + self.p.p1_ahead_m)
        } else {
            self.front_m + self.p.p1_ahead_m
        };
        let near = (x0[ix::X] + ahead * c, x0[ix::Y] + ahead * s);
        let slot = &self.slots[si];
        let r = slot.radius + self.p.conflict_buffer_m;
        let reach = self.near_s + 2.0 * self.p.obstacle_range_m;
        let pts = path.points();
        let count = self.path.count().min(pts.len()).min(self.seg.hi + 1);
        // Bounding box of the predicted positions, inflated: path points outside cannot be in
        // the conflict zone.
        let (mut bx0, mut bx1, mut by0, mut by1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for k in 0..=self.n {
            let po = slot.pred[k];
            bx0 = bx0.min(po.0 - r);
            bx1 = bx1.max(po.0 + r);
            by0 = by0.min(po.1 - r);
            by1 = by1.max(po.1 + r);
        }
        let r2 = r * r;
        let mut before: Option<(f64, f64, f64)> = None;
        let mut entry: Option<(f64, f64, f64)> = None;
        let mut exit: Option<(f64, f64)> = None;
        for (i, pt) in pts.iter().enumerate().take(count) {
            let s_i = self.path.s_at(i);
            if s_i < self.near_s {
                continue;
            }
            if s_i > reach {
                break;
            }
            let mut inside = false;
            if pt.x >= bx0 && pt.x <= bx1 && pt.y >= by0 && pt.y <= by1 {
                for k in 0..=self.n {
                    let po = slot.pred[k];
                    if (po.0 - pt.x).powi(2) + (po.1 - pt.y).powi(2) < r2 {
                        inside = true;
                        break;
                    }
                }
            }
            match (inside, entry.is_some()) {
                (false, false) => before = Some((pt.x, pt.y, s_i)),
                (true, false) => entry = Some((pt.x, pt.y, s_i)),
                (false, true) => {
                    exit = Some((pt.x, pt.y));
                    break;
                }
                (true, true) => {}
            }
        }
        // P1 must not lie inside the zone: a plane through a point the truck has to pass
        // through cannot be kept. When the truck is already at the zone, the planes that then
        // cut the truck fall back to (4.9)–(4.14) step by step (see `build_qp`).
        let behind = match (entry, before) {
            (Some(_), Some((x, y, _))) => (x, y),
            (Some((x, y, _)), None) => (x, y),
            _ => near,
        };
        let ahead_p = match exit {
            Some(p) if entry.is_some() => p,
            _ => near,
        };
        let slot = &mut self.slots[si];
        slot.p1_behind = behind;
        slot.p1_ahead = ahead_p;
    }

    /// The re-planning logic's method choice (4.3.6). A fixed method is applied at once. With
    /// `auto` (or Method 3 when its time gap fails) the candidates are evaluated one per tick
    /// (one extra QP per tick bounds the tick's worst case); meanwhile the track is handled by
    /// Method 4, which needs no choice. The feasible candidate with the lowest objective wins.
    pub(super) fn select_method(&mut self, si: usize, x0: &State, out: &mut MpcOutput) {
        if self.slots[si].n_cands == 0 {
            let t = self.slots[si].track;
            let standing = t.speed.abs() < STANDING_SPEED_MPS;
            let ahead_ok = !standing && self.pass_ahead_ok(si);
            let mut cands = [None; 4];
            match (self.method_cfg, standing) {
                (_, true) => cands[0] = Some(Method::TimeVarying),
                (MovingObstacleMethod::PassBehind, _) => cands[0] = Some(Method::PassBehind),
                (MovingObstacleMethod::Yield, _) => cands[0] = Some(Method::Yield),
                (MovingObstacleMethod::TimeVarying, _) => cands[0] = Some(Method::TimeVarying),
                (MovingObstacleMethod::PassAhead, _) => {
                    if ahead_ok {
                        cands[0] = Some(Method::PassAhead);
                    } else {
                        cands[0] = Some(Method::PassBehind);
                        cands[1] = Some(Method::Yield);
                    }
                }
                (MovingObstacleMethod::Auto, _) => {
                    cands[0] = Some(Method::PassBehind);
                    cands[1] = Some(Method::Yield);
                    cands[2] = Some(Method::TimeVarying);
                    if ahead_ok {
                        cands[3] = Some(Method::PassAhead);
                    }
                }
            }
            let count = cands.iter().filter(|c| c.is_some()).count();
            let slot = &mut self.slots[si];
            if count <= 1 {
                slot.method = cands[0];
                slot.pending = false;
                return;
            }
            let mut n = 0;
            for c in cands.iter().flatten() {
                slot.cands[n] = *c;
                n += 1;
            }
            slot.n_cands = n;
            slot.eval_idx = 0;
            if slot.method.is_none() {
                slot.method = Some(Method::TimeVarying);
            }
        }
        // Evaluate one candidate this tick.
        let idx = self.slots[si].eval_idx;
        let cand = self.slots[si].cands[idx];
        let keep = self.slots[si].method;
        self.slots[si].method = Some(cand);
        // At most half the tick's iteration budget (the final solve keeps the rest); warm
        // started from the last tick's active set, which the final solve gets back afterwards.
        let cap = (self.p.max_iterations as u32 / 2).max(1);
        self.solver.save_hint();
        self.build_qp(x0);
        let res = self.solver.solve(&self.qp, cap, true);
        self.solver.restore_hint();
        out.iterations += res.iterations;
        out.solves += 1;
        let mut score = if res.status == QpStatus::Optimal {
            res.objective
        } else {
            f64::INFINITY
        };
        if res.status == QpStatus::Optimal {
            let ns = self.ns();
            let x = self.solver.solution();
            let worst = (1..ns).map(|i| x[i]).fold(0.0, f64::max);
            if worst > METHOD_SLACK_TOL {
                score = 1e12 + worst;
            }
        }
        let slot = &mut self.slots[si];
        slot.method = keep;
        slot.scores[idx] = score;
        slot.eval_idx += 1;
        if slot.eval_idx >= slot.n_cands {
            let mut best = 0;
            for i in 1..slot.n_cands {
                if slot.scores[i] < slot.scores[best] {
                    best = i;
                }
            }
            slot.method = Some(slot.cands[best]);
            slot.pending = false;
            slot.n_cands = 0;
            slot.eval_idx = 0;
        }
    }

    /// Method 3's time-gap test: wherever the obstacle's predicted positions (extrapolated to
    /// twice the horizon) overlap the reference of the horizon, the truck must have been there
    /// `pass_ahead_gap_s` earlier. No overlap at all: unknown, not allowed.
    fn pass_ahead_ok(&self, si: usize) -> bool {
        let slot = &self.slots[si];
        let gap = self.p.pass_ahead_gap_s;
        let r2 = slot.radius * slot.radius;
        let mut any = false;
        for k in 0..=2 * self.n {
            let po = predict(&slot.track, k as f64 * self.h);
            for j in 0..=self.n {
                for c in 0..self.circle_off.len() {
                    let pr = self.circle_at_ref(j, c);
                    if (po.0 - pr.0).powi(2) + (po.1 - pr.1).powi(2) < r2 {
                        any = true;
                        if j as f64 * self.h + gap > k as f64 * self.h {
                            return false;
                        }
                    }
                }
            }
        }
        any
    }

    /// After a solve: a track whose plane needed more than [`METHOD_SLACK_TOL`] of slack (the
    /// plane cannot be kept) gets its method selected again, at most every 0.5 s (4.3.6).
    pub(super) fn flag_reselection(&mut self, time_s: f64) {
        for j in 0..self.moving_sel.len() {
            let si = self.moving_sel[j];
            let s = self.sol[1 + self.qp_static.len() + j];
            let slot = &mut self.slots[si];
            if s > METHOD_SLACK_TOL && time_s >= slot.reselect_after_s {
                slot.pending = true;
                slot.reselect_after_s = time_s + 0.5;
            }
        }
    }

    /// The tracks with an engaged method that get planes in the QP: the [`MAX_QP_MOVING`]
    /// nearest (by their closest predicted approach).
    pub(super) fn select_moving(&mut self) {
        self.moving_sel.clear();
        let mut close = HVec::new();
        for si in 0..MAX_TRACKS {
            let s = &self.slots[si];
            if !s.used || s.method.is_none() {
                continue;
            }
            let d = s.closeness;
            insert_nearest(&mut self.moving_sel, &mut close, MAX_QP_MOVING, d, si);
        }
    }
}
