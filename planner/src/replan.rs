//! Algorithm 3 of the reference on the planner side: the `mapHasChanged` test of the path being
//! followed ([`HighLevelPlanner::replan_reason`]) and the answer to one plan request
//! ([`HighLevelPlanner::handle_request`]: keep the current path or plan anew), with the
//! livelock breaker for repeated `Stuck` / `OffPath` requests from the same place. Its items
//! are re-exported from the crate root.

use crate::collision::{self, Bounds};
use crate::{circles, HighLevelPlanner, PlanReport, STANDING_SPEED_MPS};
use ipc_types::geometry::wrap_angle;
use ipc_types::msg::{MapSnapshot, PathMsg, PathStatus, Pose, ReplanReason};

/// Requests from within this distance [m] of the place of an earlier `Stuck` / `OffPath`
/// re-plan count as the truck not having moved (the livelock breaker of
/// [`HighLevelPlanner::handle_request`]).
pub const REPEAT_RADIUS_M: f64 = 0.5;

/// The livelock breaker's memory.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct RepeatGuard {
    /// Where the current run of re-plans without motion started.
    anchor: Option<(f64, f64)>,
    /// `Stuck` / `OffPath` requests from the anchor after the first one.
    repeats: u32,
    /// Direction of the first motion of the last new path (+1, −1; 0: none yet).
    last_dir: f64,
}

/// Direction of the first motion along `path` (+1 forward, −1 reverse, 0 none).
pub fn first_direction(path: &PathMsg) -> f64 {
    path.points()
        .iter()
        .find(|p| p.speed.abs() > 1e-6)
        .map_or(0.0, |p| p.speed.signum())
}

impl HighLevelPlanner {
    /// The `mapHasChanged` test of Algorithm 3 for the path being followed: `Some(reason)` when
    /// the plan must be re-solved — no current path, the truck far off it (position or heading),
    /// or an obstacle of `map` on or near its remaining part (dense footprint check from the ego
    /// pose along the rest of the path, against `replan_clearance_m`, or against the path's own
    /// `min_clearance_m − 0.2 m` when that is smaller) — otherwise `None` (keep the current path).
    pub fn replan_reason(
        &self,
        current: &PathMsg,
        ego: &Pose,
        map: &MapSnapshot,
    ) -> Option<ReplanReason> {
        let pts = current.points();
        if current.status != PathStatus::NewPath || pts.is_empty() {
            return Some(ReplanReason::Initial);
        }
        // Closest point of the path polyline to the ego position.
        let mut best = (f64::INFINITY, 0usize, 0.0f64);
        for i in 0..pts.len() {
            let a = &pts[i];
            let (px, py, f) = if i + 1 < pts.len() {
                let b = &pts[i + 1];
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l2 = dx * dx + dy * dy;
                let f = if l2 > 1e-12 {
                    (((ego.x - a.x) * dx + (ego.y - a.y) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (a.x + f * dx, a.y + f * dy, f)
            } else {
                (a.x, a.y, 0.0)
            };
            let d = (ego.x - px).hypot(ego.y - py);
            if d < best.0 {
                best = (d, i, f);
            }
        }
        let (d, i, f) = best;
        if d > self.p.replan_off_path_m {
            return Some(ReplanReason::OffPath);
        }
        let a = &pts[i];
        let path_heading = if i + 1 < pts.len() {
            a.heading + f * wrap_angle(pts[i + 1].heading - a.heading)
        } else {
            a.heading
        };
        if wrap_angle(ego.heading - path_heading).abs() > self.p.replan_heading_rad {
            return Some(ReplanReason::OffPath);
        }
        let circ = circles(map.obstacles());
        if circ.is_empty() {
            return None;
        }
        // Only the map's content changes: the bounds are left out (a path accepted near them
        // must not trigger a re-plan at every request).
        let unbounded = Bounds {
            x_min: f64::NEG_INFINITY,
            x_max: f64::INFINITY,
            y_min: f64::NEG_INFINITY,
            y_max: f64::INFINITY,
        };
        let c = collision::dense_clearance(
            &self.fp,
            std::iter::once((ego.x, ego.y, ego.heading))
                .chain(pts[i + 1..].iter().map(|p| (p.x, p.y, p.heading))),
            &circ,
            &unbounded,
            self.p.dense_check_step_m.max(0.25),
        );
        // A path that was accepted closer than the re-plan clearance (a start near an obstacle
        // found late) re-plans only when an obstacle comes closer than it did at planning time.
        let threshold = self
            .p
            .replan_clearance_m
            .min((current.min_clearance_m - 0.2).max(0.1));
        (c < threshold).then_some(ReplanReason::MapChanged)
    }

    /// `true` when [`Self::replan_reason`] finds a reason to re-plan.
    pub fn needs_replan(&self, current: &PathMsg, ego: &Pose, map: &MapSnapshot) -> bool {
        self.replan_reason(current, ego, map).is_some()
    }

    /// Algorithm 3 for one request: keep `current` when it is still good (`KeepCurrent`, no
    /// points), otherwise plan from the request's ego estimate (pose, speed and curvature) over
    /// its map.
    ///
    /// Livelock breaker (when switched on, [`Self::set_break_repeats`]): a `Stuck` or `OffPath` request from within [`REPEAT_RADIUS_M`] of the
    /// place of the previous one (the truck has not moved since, whatever other requests came
    /// in between) means the truck did not follow the last new path. A standing truck then gets
    /// a path whose first motion is in the other direction than that path's (reverse after
    /// forward, and back again at the next repeat), when one exists; otherwise the usual plan.
    /// The decision depends only on the requests, so lockstep runs stay deterministic.
    pub fn handle_request(
        &mut self,
        req: &ipc_types::msg::PlanRequest,
        current: Option<&PathMsg>,
        out: &mut PathMsg,
    ) -> PlanReport {
        out.request_id = req.request_id;
        out.effective_tick = req.effective_tick;
        out.map_version = req.map.version;
        let pose = req.ego.pose;
        let repeated_reason = matches!(req.reason, ReplanReason::Stuck | ReplanReason::OffPath);
        let here = self
            .repeat
            .anchor
            .is_some_and(|(x, y)| (pose.x - x).hypot(pose.y - y) < REPEAT_RADIUS_M);
        if req.reason == ReplanReason::Initial {
            self.repeat = RepeatGuard::default();
        }
        if !here {
            self.repeat.anchor = repeated_reason.then_some((pose.x, pose.y));
            self.repeat.repeats = 0;
        } else if repeated_reason {
            self.repeat.repeats += 1;
        }
        if let Some(cur) = current {
            if !matches!(req.reason, ReplanReason::Initial | ReplanReason::Stuck)
                && self.replan_reason(cur, &pose, &req.map).is_none()
            {
                out.count = 0;
                out.status = PathStatus::KeepCurrent;
                out.objective = cur.objective;
                out.min_clearance_m = cur.min_clearance_m;
                return PlanReport {
                    status: PathStatus::KeepCurrent,
                    ..Default::default()
                };
            }
        }
        let circ = circles(req.map.obstacles());
        let kappa = req.ego.curvature;
        let forced = if self.break_repeats
            && repeated_reason
            && here
            && self.repeat.repeats >= 1
            && pose.speed.abs() <= STANDING_SPEED_MPS
        {
            -self.repeat.last_dir
        } else {
            0.0
        };
        let forced_plan = (forced != 0.0)
            .then(|| {
                let mut r = self.plan_inner(&pose, kappa, forced, &req.goal, &circ, None, out);
                r.forced_dir = forced;
                r
            })
            .filter(|r| r.status == PathStatus::NewPath);
        let mut rep = match forced_plan {
            Some(r) => r,
            None => self.plan_inner(&pose, kappa, 0.0, &req.goal, &circ, None, out),
        };
        rep.repeats = if here && repeated_reason {
            self.repeat.repeats
        } else {
            0
        };
        if rep.status == PathStatus::NewPath {
            self.repeat.last_dir = first_direction(out);
        }
        rep
    }
}
