//! Test-only closed loop for the low-level MPC: a small simulation of the 7-state truck model
//! (the saturated model of `mpc::model`, integrated with RK4), perfect state estimates, paths
//! with a trapezoidal speed profile and moving obstacles that follow their motion model exactly.
#![allow(clippy::needless_range_loop)]
#![allow(dead_code)]

use controller::mpc::model::{ix, Input, State, TruckModel};
use controller::mpc::obstacles::predict;
use controller::mpc::{LowLevelMpc, MpcInput, MpcOutput, MpcStatus};
use ipc_types::{
    ActuationMode, EgoEstimate, MapObstacle, MapSnapshot, MotionModel, PathMsg, PathPoint,
    PathStatus, Pose, Track, TrackList, MAX_PATH_POINTS,
};

/// Default parameters with `[controller] kind = "mpc"` and `extra` appended to the scenario.
pub fn params(extra: &str) -> config::Params {
    let text = format!(
        r#"
name = "t"
seed = 1
duration_s = 60.0
[map]
x_min = -50.0
x_max = 250.0
y_min = -100.0
y_max = 100.0
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = 80.0
y = 0.0
heading = 0.0
{extra}
"#
    );
    config::load_scenario_str(&text, "test.toml")
        .unwrap_or_else(|e| panic!("{e}"))
        .params
}

/// A path along `shape(s) -> (x, y, heading, curvature)` of length `len`, cruise `v`, with
/// acceleration / deceleration `acc`, points every 0.5 m, starting at speed `v0`.
pub fn path_from(
    len: f64,
    v: f64,
    acc: f64,
    v0: f64,
    shape: impl Fn(f64) -> (f64, f64, f64, f64),
) -> PathMsg {
    let mut p = PathMsg {
        request_id: 1,
        status: PathStatus::NewPath,
        ..Default::default()
    };
    let ds = 0.5;
    let n = ((len / ds).round() as usize + 1).min(MAX_PATH_POINTS);
    let mut t = 0.0;
    let mut prev_v: f64 = v0;
    for i in 0..n {
        let s = i as f64 * ds;
        let up = (v0 * v0 + 2.0 * acc * s).sqrt();
        let down = (2.0 * acc * (len - s).max(0.0)).sqrt();
        let sp = v.min(up).min(down);
        if i > 0 {
            let vm = 0.5 * (sp + prev_v);
            t += ds / vm.max(0.05);
        }
        prev_v = sp;
        let (x, y, h, c) = shape(s);
        p.points[i] = PathPoint {
            t,
            x,
            y,
            heading: h,
            speed: sp,
            curvature: c,
        };
    }
    p.count = n as u32;
    p
}

/// Straight path along +X.
pub fn straight_path(len: f64, v: f64, v0: f64) -> PathMsg {
    path_from(len, v, 0.6, v0, |s| (s, 0.0, 0.0, 0.0))
}

/// Straight 20 m, then a left arc of radius `r` for `arc_len`, then straight again.
pub fn curved_path(r: f64, arc_len: f64, v: f64) -> PathMsg {
    let l1 = 20.0;
    let total = l1 + arc_len + 30.0;
    path_from(total, v, 0.6, 0.0, move |s| {
        if s <= l1 {
            (s, 0.0, 0.0, 0.0)
        } else if s <= l1 + arc_len {
            let a = (s - l1) / r;
            (l1 + r * a.sin(), r * (1.0 - a.cos()), a, 1.0 / r)
        } else {
            let a = arc_len / r;
            let (x1, y1) = (l1 + r * a.sin(), r * (1.0 - a.cos()));
            let d = s - l1 - arc_len;
            (x1 + d * a.cos(), y1 + d * a.sin(), a, 0.0)
        }
    })
}

/// Lateral distance from `(x, y)` to the polyline of `path`.
pub fn lateral_distance(path: &PathMsg, x: f64, y: f64) -> f64 {
    let pts = path.points();
    let mut best = f64::INFINITY;
    for w in pts.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let l2 = dx * dx + dy * dy;
        let f = if l2 > 0.0 {
            (((x - a.x) * dx + (y - a.y) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        best = best.min((x - a.x - f * dx).hypot(y - a.y - f * dy));
    }
    best
}

/// A moving obstacle of the test world.
#[derive(Clone, Copy, Debug)]
pub struct Mover {
    /// Track at t = 0 (appears at `start_s`).
    pub track: Track,
    /// Appearance time [s].
    pub start_s: f64,
}

/// Statistics of one closed-loop run.
#[derive(Debug, Default, Clone)]
pub struct RunStats {
    pub ticks: usize,
    pub max_lateral_m: f64,
    pub rms_lateral_m: f64,
    pub min_clearance_m: f64,
    pub final_state: [f64; 7],
    pub reached_end: bool,
    pub stops: usize,
    pub fallbacks: usize,
    pub max_brake: f64,
    pub max_iterations: u32,
    pub methods_seen: [bool; 5],
    pub non_finite: bool,
    pub max_vref_step: f64,
    pub max_cd_step: f64,
    pub time_to_end_s: f64,
    pub max_lat_accel: f64,
    pub max_solve_iterations: u32,
}

thread_local! {
    /// Estimate noise σ (position m, heading rad, speed m/s) for [`run`]; zero by default.
    pub static NOISE: std::cell::Cell<(f64, f64, f64)> = const { std::cell::Cell::new((0.0, 0.0, 0.0)) };
}

/// Deterministic pseudo-Gaussian estimate errors, slowly varying like an EKF's.
fn noise(tick: usize) -> (f64, f64, f64, f64) {
    let (sp, sh, sv) = NOISE.with(|n| n.get());
    let t = tick as f64 * 0.02;
    let w = |a: f64, b: f64| (a * t).sin() * 0.8 + (b * t + 1.3).sin() * 0.6;
    (
        sp * w(0.7, 2.3),
        sp * w(0.5, 1.9),
        sh * w(0.9, 3.1),
        sv * w(1.3, 4.7),
    )
}

/// Runs the MPC against the test simulation for `duration_s`.
pub fn run(
    params: &config::Params,
    path: &PathMsg,
    statics: &[(f64, f64, f64)],
    movers: &[Mover],
    start: (f64, f64, f64, f64),
    duration_s: f64,
) -> RunStats {
    let mut mpc = LowLevelMpc::new(params).expect("mpc");
    let model = TruckModel::new(&params.vehicle);
    let fp = params.vehicle.footprint();
    let dt = 1.0 / params.controller.rate_hz;
    let mut x = State::from([start.0, start.1, start.3, start.2, 0.0, 0.0, 0.0]);
    let mut map = MapSnapshot::default();
    for (i, &(ox, oy, r)) in statics.iter().enumerate() {
        map.obstacles[i] = MapObstacle {
            x: ox,
            y: oy,
            radius: r,
            id: i as u32,
            hits: 5,
        };
    }
    map.count = statics.len() as u32;
    map.version = 1;
    let mut out = MpcOutput::default();
    let mut st = RunStats {
        min_clearance_m: f64::INFINITY,
        ..Default::default()
    };
    let end = path.points()[path.count as usize - 1];
    let steps = (duration_s / dt).round() as usize;
    let mut lat2 = 0.0;
    let mut prev_cmd: Option<(f64, f64)> = None;
    for tick in 0..steps {
        let t = tick as f64 * dt;
        let mut tracks = TrackList::default();
        for m in movers {
            if t >= m.start_s {
                let (px, py, ph) = predict(&m.track, t - m.start_s);
                let i = tracks.count as usize;
                tracks.tracks[i] = Track {
                    x: px,
                    y: py,
                    heading: ph,
                    age_s: t - m.start_s,
                    ..m.track
                };
                tracks.count += 1;
            }
        }
        let (nx, ny, nh, nv) = noise(tick);
        let est = EgoEstimate {
            pose: Pose {
                x: x[ix::X] + nx,
                y: x[ix::Y] + ny,
                heading: x[ix::PSI] + nh,
                speed: x[ix::V] + nv,
            },
            curvature: x[ix::C],
            ..Default::default()
        };
        let input = MpcInput {
            estimate: est,
            path,
            map: &map,
            tracks: &tracks,
            tick: tick as u64,
            time_s: t,
        };
        let status = mpc.step(&input, &mut out);
        if std::env::var("MPC_TRACE").is_ok() && tick % 5 == 0 {
            let o = tracks.tracks[0];
            eprintln!(
                "t {t:5.2} x {:6.2} y {:5.2} v {:5.2} | {:?} {:?} slack {:.3} it {} | vref {:.2} bd {:.2} cd {:.3} | obs ({:.1},{:.1}) {:?}",
                x[ix::X], x[ix::Y], x[ix::V], status, out.qp_status, out.max_obstacle_slack_m, out.iterations,
                out.actuation.vref_mps, out.actuation.brake_demand_mps2, out.actuation.curvature_demand_1pm,
                o.x, o.y, out.methods[0].method
            );
        }
        let a = out.actuation;
        if !(a.vref_mps.is_finite()
            && a.brake_demand_mps2.is_finite()
            && a.curvature_demand_1pm.is_finite())
        {
            st.non_finite = true;
            break;
        }
        // vRef ≥ 0 unless the path reverses somewhere (then down to the reverse limit).
        let vref_min = if path.points().iter().any(|q| q.speed < 0.0) {
            params.vehicle.min_speed_mps
        } else {
            0.0
        };
        assert!(a.brake_demand_mps2 >= 0.0 && a.vref_mps >= vref_min);
        assert!(a.curvature_demand_1pm.abs() <= params.vehicle.max_curvature_1pm + 1e-12);
        if let Some((pv, pc)) = prev_cmd {
            st.max_vref_step = st.max_vref_step.max((a.vref_mps - pv).abs());
            st.max_cd_step = st.max_cd_step.max((a.curvature_demand_1pm - pc).abs());
        }
        prev_cmd = Some((a.vref_mps, a.curvature_demand_1pm));
        match status {
            MpcStatus::ControlledStop => st.stops += 1,
            MpcStatus::Fallback => st.fallbacks += 1,
            MpcStatus::Solved => {}
        }
        assert_eq!(
            a.mode == ActuationMode::ControlledStop,
            status == MpcStatus::ControlledStop
        );
        for m in &out.methods[..out.method_count] {
            if let Some(me) = m.method {
                st.methods_seen[me as usize] = true;
            }
        }
        st.max_brake = st.max_brake.max(a.brake_demand_mps2);
        st.max_iterations = st.max_iterations.max(out.iterations);
        let u = Input::from([a.vref_mps, a.curvature_demand_1pm, a.brake_demand_mps2]);
        x = model.integrate_plant(&x, &u, dt, 4);
        st.max_lat_accel = st.max_lat_accel.max((x[ix::V] * x[ix::V] * x[ix::C]).abs());
        // Clearance of the true footprint.
        for &(ox, oy, r) in statics {
            let c = fp.circle_clearance(x[ix::X], x[ix::Y], x[ix::PSI], ox, oy, r);
            st.min_clearance_m = st.min_clearance_m.min(c);
        }
        for m in movers {
            let tn = t + dt;
            if tn >= m.start_s {
                let (px, py, _) = predict(&m.track, tn - m.start_s);
                let c = fp.circle_clearance(x[ix::X], x[ix::Y], x[ix::PSI], px, py, m.track.radius);
                st.min_clearance_m = st.min_clearance_m.min(c);
            }
        }
        let lat = lateral_distance(path, x[ix::X], x[ix::Y]);
        st.max_lateral_m = st.max_lateral_m.max(lat);
        lat2 += lat * lat;
        st.ticks += 1;
        if !st.reached_end
            && (x[ix::X] - end.x).hypot(x[ix::Y] - end.y) < 1.0
            && x[ix::V].abs() < 0.2
        {
            st.reached_end = true;
            st.time_to_end_s = t;
        }
    }
    st.rms_lateral_m = (lat2 / st.ticks.max(1) as f64).sqrt();
    for i in 0..7 {
        st.final_state[i] = x[i];
    }
    st
}

/// A constant-velocity track.
pub fn cv_track(id: u32, x: f64, y: f64, heading: f64, speed: f64, radius: f64) -> Track {
    Track {
        x,
        y,
        heading,
        speed,
        radius,
        id,
        model: MotionModel::ConstantVelocity,
        ..Default::default()
    }
}
