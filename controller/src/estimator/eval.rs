//! Evaluation of the estimator against truth, for the `estimator.*` fields of `report.json`
//! (`INTERFACES.md`) plus tracking errors. Runs on the evaluation side after (or beside) a run;
//! its results are never fed back to the controller. Not the hot path: it may allocate.

use super::tracker::predict_track;
use ipc_types::geometry::{wrap_angle, RadarMount};
use ipc_types::{ControllerState, MapSnapshot, MotionModel, Truth};

/// What the evaluation needs.
#[derive(Debug, Clone, Copy)]
pub struct EvalInput<'a> {
    /// The controller's per-tick state (estimate and tracks), in tick order.
    pub states: &'a [ControllerState],
    /// The plant's per-tick truth, in tick order (matched to `states` by `tick`).
    pub truths: &'a [Truth],
    /// The controller's final map.
    pub final_map: &'a MapSnapshot,
    /// The enabled radars' geometry (front, rear, left, right).
    pub radars: [Option<RadarMount>; ipc_types::NUM_RADARS],
}

impl<'a> EvalInput<'a> {
    /// Input with the default matching constants.
    pub fn new(
        states: &'a [ControllerState],
        truths: &'a [Truth],
        final_map: &'a MapSnapshot,
        sensors: &config::SensorParams,
    ) -> Self {
        let mount = |r: &config::sensors::RadarParams| {
            r.enabled.then_some(RadarMount {
                mount_x_m: r.mount_x_m,
                mount_yaw_rad: r.mount_yaw_rad,
                range_m: r.range_m,
                half_fov_rad: 0.5 * r.fov_rad,
            })
        };
        Self {
            states,
            truths,
            final_map,
            radars: sensors.radars().map(mount),
        }
    }
}

/// A mapped obstacle matches a true one when its centre is this close [m].
pub const MAP_MATCH_M: f64 = 0.5;
/// A track is scored once it is this old [s].
pub const TRACK_MIN_AGE_S: f64 = 2.0;
/// Prediction horizon of the prediction error [s].
pub const PREDICTION_HORIZON_S: f64 = 4.0;
/// A moving-list obstacle whose speed never exceeds this is static for the scoring [m/s].
pub const STILL_SPEED_MPS: f64 = 0.05;
/// A track belongs to the nearest moving truth within this distance [m].
pub const TRACK_MATCH_M: f64 = 3.0;
/// A moving truth obstacle whose heading never changes by more than this over the run moves
/// with constant speed (3.12); otherwise it turns (3.13) [rad].
pub const STRAIGHT_HEADING_CHANGE_RAD: f64 = 1e-3;

/// Largest errors of the scored (track, tick) pairs of one motion model of the true obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelErrors {
    /// Scored samples (track age at least [`TRACK_MIN_AGE_S`]).
    pub samples: u32,
    /// Of those, samples whose track reported [`MotionModel::CoordinatedTurn`].
    pub turning_samples: u32,
    /// Largest speed error [m/s].
    pub speed_error_max_mps: f64,
    /// Largest heading error [rad].
    pub heading_error_max_rad: f64,
    /// Samples with a prediction error.
    pub prediction_samples: u32,
    /// Largest [`PREDICTION_HORIZON_S`] prediction error [m].
    pub prediction_error_max_m: f64,
}

/// Tracking errors over all scored (track, tick) pairs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingEval {
    /// Moving truth obstacles that were ever matched by a confirmed track.
    pub moving_obstacles_tracked: u32,
    /// Moving truth obstacles that were ever inside the radar's view.
    pub moving_obstacles_seen: u32,
    /// Scored samples.
    pub samples: u32,
    /// RMS speed error [m/s].
    pub speed_rmse_mps: f64,
    /// Largest speed error [m/s].
    pub speed_error_max_mps: f64,
    /// RMS heading error [rad].
    pub heading_rmse_rad: f64,
    /// Largest heading error [rad].
    pub heading_error_max_rad: f64,
    /// Samples with a prediction error (truth known [`PREDICTION_HORIZON_S`] later).
    pub prediction_samples: u32,
    /// RMS error of the [`PREDICTION_HORIZON_S`] position prediction [m].
    pub prediction_rmse_m: f64,
    /// Largest prediction error [m].
    pub prediction_error_max_m: f64,
    /// The same errors, over the constant-speed true obstacles only (heading constant, see
    /// [`STRAIGHT_HEADING_CHANGE_RAD`]).
    pub cv: ModelErrors,
    /// The same errors, over the turning true obstacles only.
    pub ct: ModelErrors,
}

/// The estimator's part of `report.json`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorEval {
    /// Ticks scored.
    pub ticks: u32,
    /// RMS position error [m].
    pub position_rmse_m: f64,
    /// Largest position error [m].
    pub position_error_max_m: f64,
    /// RMS heading error [rad].
    pub heading_rmse_rad: f64,
    /// RMS speed error [m/s].
    pub speed_rmse_mps: f64,
    /// Static obstacles that came within radar range and field of view.
    pub map_obstacles_true: u32,
    /// Of those, the ones with a mapped obstacle within [`MAP_MATCH_M`] (nearest).
    pub map_obstacles_found: u32,
    /// Extra mapped obstacles on an already matched true obstacle (inside its circle).
    pub map_duplicates: u32,
    /// Mapped obstacles inside no true static obstacle's circle (clutter, moving objects).
    pub map_false: u32,
    /// Mean centre error of the found obstacles [m].
    pub centre_error_mean_m: f64,
    /// Largest centre error of the found obstacles [m].
    pub centre_error_max_m: f64,
    /// Tracking errors.
    pub tracking: TrackingEval,
}

fn seen(t: &Truth, inp: &EvalInput, ox: f64, oy: f64, r: f64) -> bool {
    let tr = &t.truck;
    // The plant's own visibility rule (any part of the circle in the beam); the radar does not
    // report an obstacle it is inside.
    inp.radars.iter().flatten().any(|m| {
        let (rx, ry) = m.position(tr.x, tr.y, tr.psi);
        (ox - rx).hypot(oy - ry) > r && m.sees(tr.x, tr.y, tr.psi, ox, oy, r)
    })
}

/// Scores a run.
pub fn evaluate(inp: &EvalInput) -> EstimatorEval {
    let mut out = EstimatorEval::default();
    let truth_at = |tick: u64| -> Option<&Truth> {
        inp.truths
            .binary_search_by_key(&tick, |t| t.tick)
            .ok()
            .map(|i| &inp.truths[i])
    };
    // Ego errors.
    let (mut se_p, mut se_h, mut se_v) = (0.0, 0.0, 0.0);
    for s in inp.states {
        let Some(t) = truth_at(s.tick) else { continue };
        let e = &s.estimate.pose;
        let dp = (e.x - t.truck.x).hypot(e.y - t.truck.y);
        let dh = wrap_angle(e.heading - t.truck.psi);
        let dv = e.speed - t.truck.v;
        se_p += dp * dp;
        se_h += dh * dh;
        se_v += dv * dv;
        out.position_error_max_m = out.position_error_max_m.max(dp);
        out.ticks += 1;
    }
    if out.ticks > 0 {
        let n = out.ticks as f64;
        out.position_rmse_m = (se_p / n).sqrt();
        out.heading_rmse_rad = (se_h / n).sqrt();
        out.speed_rmse_mps = (se_v / n).sqrt();
    }

    // Map: which static obstacles were seen. An obstacle of the moving list that never moves
    // (model "constant_position", speed 0) is static for the map: the estimator cannot and
    // should not tell it apart.
    if inp.truths.is_empty() {
        return out;
    }
    let mut max_speed: Vec<(u32, f64)> = Vec::new();
    for t in inp.truths {
        for o in t.obstacles().iter().filter(|o| o.active) {
            match max_speed.iter_mut().find(|(id, _)| *id == o.id) {
                Some(e) => e.1 = e.1.max(o.speed.abs()),
                None => max_speed.push((o.id, o.speed.abs())),
            }
        }
    }
    let never_moves = |id: u32| {
        max_speed
            .iter()
            .find(|(i, _)| *i == id)
            .is_none_or(|(_, v)| *v < STILL_SPEED_MPS)
    };
    let mut statics: Vec<(u32, f64, f64, f64)> = Vec::new();
    for t in inp.truths {
        for o in t.obstacles().iter().filter(|o| o.active) {
            if (!o.moving || never_moves(o.id)) && !statics.iter().any(|s| s.0 == o.id) {
                statics.push((o.id, o.x, o.y, o.radius));
            }
        }
    }
    let mut was_seen = vec![false; statics.len()];
    for t in inp.truths {
        for (k, &(_, x, y, r)) in statics.iter().enumerate() {
            if !was_seen[k] && seen(t, inp, x, y, r) {
                was_seen[k] = true;
            }
        }
    }
    out.map_obstacles_true = was_seen.iter().filter(|&&s| s).count() as u32;
    let mapped = inp.final_map.obstacles();
    let mut claimed = vec![0u32; statics.len()];
    for m in mapped {
        let nearest = statics
            .iter()
            .enumerate()
            .map(|(k, &(_, x, y, r))| (k, (m.x - x).hypot(m.y - y), r))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((k, d, r)) if d <= r.max(MAP_MATCH_M) => claimed[k] += 1,
            _ => out.map_false += 1,
        }
    }
    out.map_duplicates = claimed.iter().map(|&c| c.saturating_sub(1)).sum();
    let mut err_sum = 0.0;
    for (k, &(_, x, y, _)) in statics.iter().enumerate() {
        if !was_seen[k] {
            continue;
        }
        let best = mapped
            .iter()
            .map(|m| (m.x - x).hypot(m.y - y))
            .fold(f64::INFINITY, f64::min);
        if best <= MAP_MATCH_M {
            out.map_obstacles_found += 1;
            err_sum += best;
            out.centre_error_max_m = out.centre_error_max_m.max(best);
        }
    }
    if out.map_obstacles_found > 0 {
        out.centre_error_mean_m = err_sum / out.map_obstacles_found as f64;
    }

    // Tracking. Motion model of each true moving obstacle: straight when its heading never
    // changes.
    let mut heading_span: Vec<(u32, f64, f64)> = Vec::new();
    for t in inp.truths {
        for o in t.obstacles().iter().filter(|o| o.moving && o.active) {
            match heading_span.iter_mut().find(|(id, _, _)| *id == o.id) {
                Some(e) => e.2 = e.2.max(wrap_angle(o.heading - e.1).abs()),
                None => heading_span.push((o.id, o.heading, 0.0)),
            }
        }
    }
    let turns = |id: u32| {
        heading_span
            .iter()
            .find(|(i, _, _)| *i == id)
            .is_some_and(|(_, _, d)| *d > STRAIGHT_HEADING_CHANGE_RAD)
    };
    let mut tracked_ids: Vec<u32> = Vec::new();
    let mut seen_ids: Vec<u32> = Vec::new();
    let tk = &mut out.tracking;
    let (mut se_s, mut se_hd, mut se_pr) = (0.0, 0.0, 0.0);
    for s in inp.states {
        let Some(t) = truth_at(s.tick) else { continue };
        for o in t
            .obstacles()
            .iter()
            .filter(|o| o.moving && o.active && !never_moves(o.id))
        {
            if seen(t, inp, o.x, o.y, o.radius) && !seen_ids.contains(&o.id) {
                seen_ids.push(o.id);
            }
        }
        for tr in s.tracks.tracks() {
            let nearest = t
                .obstacles()
                .iter()
                .filter(|o| o.moving && o.active && !never_moves(o.id))
                .map(|o| (o, (o.x - tr.x).hypot(o.y - tr.y)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((o, d)) = nearest else { continue };
            if d > TRACK_MATCH_M {
                continue;
            }
            if !tracked_ids.contains(&o.id) {
                tracked_ids.push(o.id);
            }
            if tr.age_s < TRACK_MIN_AGE_S {
                continue;
            }
            let ds = (tr.speed - o.speed).abs();
            let dh = wrap_angle(tr.heading - o.heading).abs();
            let by_model = if turns(o.id) { &mut tk.ct } else { &mut tk.cv };
            by_model.samples += 1;
            if tr.model == MotionModel::CoordinatedTurn {
                by_model.turning_samples += 1;
            }
            by_model.speed_error_max_mps = by_model.speed_error_max_mps.max(ds);
            by_model.heading_error_max_rad = by_model.heading_error_max_rad.max(dh);
            tk.samples += 1;
            se_s += ds * ds;
            se_hd += dh * dh;
            tk.speed_error_max_mps = tk.speed_error_max_mps.max(ds);
            tk.heading_error_max_rad = tk.heading_error_max_rad.max(dh);
            let t_future = t.header.sim_time_ns + (PREDICTION_HORIZON_S * 1e9) as u64;
            let fut = inp
                .truths
                .partition_point(|x| x.header.sim_time_ns < t_future);
            if let Some(tf) = inp.truths.get(fut) {
                if let Some(of) = tf.obstacles().iter().find(|x| x.id == o.id && x.active) {
                    let (px, py) = predict_track(tr, PREDICTION_HORIZON_S);
                    let e = (px - of.x).hypot(py - of.y);
                    tk.prediction_samples += 1;
                    se_pr += e * e;
                    tk.prediction_error_max_m = tk.prediction_error_max_m.max(e);
                    let by_model = if turns(o.id) { &mut tk.ct } else { &mut tk.cv };
                    by_model.prediction_samples += 1;
                    by_model.prediction_error_max_m = by_model.prediction_error_max_m.max(e);
                }
            }
        }
    }
    tk.moving_obstacles_tracked = tracked_ids.len() as u32;
    tk.moving_obstacles_seen = seen_ids.len() as u32;
    if tk.samples > 0 {
        tk.speed_rmse_mps = (se_s / tk.samples as f64).sqrt();
        tk.heading_rmse_rad = (se_hd / tk.samples as f64).sqrt();
    }
    if tk.prediction_samples > 0 {
        tk.prediction_rmse_m = (se_pr / tk.prediction_samples as f64).sqrt();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{MapObstacle, ObstacleTruth, TruckState};

    #[test]
    fn counts_found_duplicates_and_false() {
        let mut truth = Truth {
            tick: 1,
            truck: TruckState::default(),
            obstacle_count: 4,
            ..Default::default()
        };
        // From the moving list, but standing still (constant position): static for the map.
        truth.obstacles[3] = ObstacleTruth {
            x: 50.0,
            y: -5.0,
            radius: 1.0,
            id: 3,
            moving: true,
            active: true,
            ..Default::default()
        };
        truth.obstacles[0] = ObstacleTruth {
            x: 30.0,
            y: 0.0,
            radius: 2.0,
            id: 0,
            active: true,
            ..Default::default()
        };
        truth.obstacles[1] = ObstacleTruth {
            x: 40.0,
            y: 10.0,
            radius: 1.0,
            id: 1,
            active: true,
            ..Default::default()
        };
        // Behind the truck: never seen.
        truth.obstacles[2] = ObstacleTruth {
            x: -30.0,
            y: 0.0,
            radius: 1.0,
            id: 2,
            active: true,
            ..Default::default()
        };
        let mut map = MapSnapshot::default();
        let obs = [
            (30.2, 0.1),
            (31.0, 0.0),
            (40.0, 11.5),
            (60.0, -20.0),
            (50.1, -5.0),
        ];
        for (i, &(x, y)) in obs.iter().enumerate() {
            map.obstacles[i] = MapObstacle {
                x,
                y,
                radius: 1.0,
                id: i as u32,
                hits: 1,
            };
        }
        map.count = 5;
        let mut st = ControllerState {
            tick: 1,
            ..Default::default()
        };
        st.estimate.pose.x = 0.3;
        st.estimate.pose.y = 0.4;
        let states = [st];
        let truths = [truth];
        let inp = EvalInput {
            states: &states,
            truths: &truths,
            final_map: &map,
            radars: [
                Some(RadarMount {
                    mount_x_m: 4.6,
                    mount_yaw_rad: 0.0,
                    range_m: 80.0,
                    half_fov_rad: core::f64::consts::FRAC_PI_4,
                }),
                None,
                None,
                None,
            ],
        };
        let e = evaluate(&inp);
        assert!((e.position_rmse_m - 0.5).abs() < 1e-12);
        assert_eq!(e.map_obstacles_true, 3);
        assert_eq!(e.map_obstacles_found, 2); // (40, 11.5) is 1.5 m off
        assert_eq!(e.tracking.moving_obstacles_seen, 0); // the still one is not scored as moving
        assert_eq!(e.map_duplicates, 1); // (31, 0) inside obstacle 0 as well
        assert_eq!(e.map_false, 2); // (40, 11.5) outside r = 1, and (60, -20)
        assert!((e.centre_error_max_m - 0.05f64.sqrt()).abs() < 1e-12);
    }
}
