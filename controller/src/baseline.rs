//! The baseline path follower (`[controller] kind = "pure_pursuit"`): pure-pursuit steering on
//! the rear axle and a speed profile that respects the path's speed, stops at cusps and at the
//! goal, with a PI correction on top of the truck's own cruise controller. It is the MPC's
//! comparison row and the controller of the closed loop before the MPC existed.
//!
//! Reversing: moving backwards the geometry is mirrored (the look-ahead point is taken relative
//! to ψ + π) and the curvature command changes sign, because ψ̇ = v c with v < 0 (2.6).

use crate::path::TrackedPath;
use config::controller::PurePursuitParams;
use config::{Params, VehicleParams};
use ipc_types::geometry::wrap_angle;
use ipc_types::{ActuationMode, EgoEstimate};

/// Commands of one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FollowCommand {
    /// vRef [m/s].
    pub vref_mps: f64,
    /// Brake demand [m/s²].
    pub brake_demand_mps2: f64,
    /// Curvature demand [1/m].
    pub curvature_demand_1pm: f64,
    /// Normal, or Holding at the end of the path.
    pub mode: ActuationMode,
}

/// Pure pursuit with a stopping speed profile.
#[derive(Debug, Clone)]
pub struct PurePursuit {
    p: PurePursuitParams,
    v: VehicleParams,
    dt: f64,
    goal_tolerance_m: f64,
    speed_integral: f64,
}

impl PurePursuit {
    /// Set-up from the run's parameters.
    pub fn new(params: &Params) -> Self {
        Self {
            p: params.controller.pure_pursuit.clone(),
            v: params.vehicle.clone(),
            dt: 1.0 / params.controller.rate_hz,
            goal_tolerance_m: params.controller.goal.position_m,
            speed_integral: 0.0,
        }
    }

    /// One tick: follows `path` from `est`.
    pub fn step(&mut self, est: &EgoEstimate, path: &mut TrackedPath) -> FollowCommand {
        let x = est.pose.x;
        let y = est.pose.y;
        let v = est.pose.speed;
        if !path.valid {
            return self.hold();
        }
        let i = path.update_nearest(x, y);
        let seg_end = path.segment_end(i);
        let dir = path.direction(i);
        let remaining = path.remaining_in_segment(x, y);
        let is_last_segment = seg_end + 1 >= path.len();

        // Switch to the next segment at a cusp once stopped there.
        if !is_last_segment && remaining < 0.5 * self.goal_tolerance_m.max(0.5) && v.abs() < 0.3 {
            path.nearest = seg_end + 1;
            self.speed_integral = 0.0;
            return self.step(est, path);
        }
        if is_last_segment && remaining < 0.3 && v.abs() < 0.3 {
            return self.hold();
        }

        // Look-ahead point inside the segment.
        let ld = (self.p.lookahead_min_m + self.p.lookahead_gain_s * v.abs()).max(0.5);
        let mut j = i;
        while j < seg_end {
            let q = path.point(j);
            if (q.x - x).hypot(q.y - y) >= ld {
                break;
            }
            j += 1;
        }
        let q = *path.point(j);
        let (tx, ty) = if (q.x - x).hypot(q.y - y) < ld {
            // Past the last point of the segment: extend it along its heading.
            let (s, c) = q.heading.sin_cos();
            let ext = ld - (q.x - x).hypot(q.y - y);
            (q.x + dir * c * ext, q.y + dir * s * ext)
        } else {
            (q.x, q.y)
        };
        let travel_heading = if dir > 0.0 {
            est.pose.heading
        } else {
            est.pose.heading + core::f64::consts::PI
        };
        let dist = (tx - x).hypot(ty - y).max(1e-3);
        let alpha = wrap_angle((ty - y).atan2(tx - x) - travel_heading);
        let mut curvature = 2.0 * alpha.sin() / dist;
        if dir < 0.0 {
            curvature = -curvature;
        }
        let cmax = self.v.max_curvature_1pm;
        curvature = curvature.clamp(-cmax, cmax);

        // Speed: the path's speed, capped by a stop at the segment end and by curvature.
        let path_speed = path.point(i).speed.abs();
        let cruise = if path_speed > 0.05 {
            path_speed
        } else {
            self.p.cruise_speed_mps
        };
        let stop_cap = (2.0 * self.p.stop_decel_mps2 * remaining).sqrt();
        let max_speed = if dir > 0.0 {
            self.v.max_speed_mps
        } else {
            -self.v.min_speed_mps
        };
        let target = cruise.min(stop_cap).min(max_speed).max(0.0);
        let speed = v * dir;
        let err = target - speed;
        self.speed_integral = (self.speed_integral + err * self.dt).clamp(-2.0, 2.0);
        let vref_mag = (target + self.p.speed_kp * err + self.p.speed_ki * self.speed_integral)
            .clamp(0.0, max_speed);
        let brake = if speed > target + 0.3 {
            (1.5 * (speed - target)).min(self.v.max_brake_demand_mps2)
        } else {
            0.0
        };
        FollowCommand {
            vref_mps: dir * vref_mag,
            brake_demand_mps2: brake,
            curvature_demand_1pm: curvature,
            mode: ActuationMode::Normal,
        }
    }

    fn hold(&mut self) -> FollowCommand {
        self.speed_integral = 0.0;
        FollowCommand {
            vref_mps: 0.0,
            brake_demand_mps2: 1.0_f64.min(self.v.max_brake_demand_mps2),
            curvature_demand_1pm: 0.0,
            mode: ActuationMode::Holding,
        }
    }
}

/// The baseline plan: the straight segment from `start` to `goal` at `cruise_mps`, ending at
/// the goal's speed, with points every `spacing_m` (wider when the capacity would overflow).
/// It ignores obstacles: it is what closed the loop before the high-level planner existed.
pub fn straight_path(
    start: &ipc_types::Pose,
    goal: &ipc_types::Pose,
    cruise_mps: f64,
    spacing_m: f64,
    out: &mut ipc_types::PathMsg,
) {
    use ipc_types::{PathPoint, PathStatus, MAX_PATH_POINTS};
    let dx = goal.x - start.x;
    let dy = goal.y - start.y;
    let len = dx.hypot(dy);
    let heading = if len > 1e-6 {
        dy.atan2(dx)
    } else {
        goal.heading
    };
    let n = ((len / spacing_m).ceil() as usize + 1).clamp(2, MAX_PATH_POINTS);
    let mut t = 0.0;
    for i in 0..n {
        let f = i as f64 / (n - 1) as f64;
        let speed = if i + 1 == n { goal.speed } else { cruise_mps };
        if i > 0 {
            t += len / (n - 1) as f64 / cruise_mps;
        }
        out.points[i] = PathPoint {
            t,
            x: start.x + f * dx,
            y: start.y + f * dy,
            heading,
            speed,
            curvature: 0.0,
        };
    }
    out.count = n as u32;
    out.status = PathStatus::NewPath;
    out.objective = len;
    out.min_clearance_m = f64::INFINITY;
}
