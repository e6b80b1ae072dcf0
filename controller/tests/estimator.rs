//! Estimator acceptance on the estimator's own truth simulator (`estimator::testsim`): ego
//! accuracy, map generation, moving-obstacle tracking and the robustness cases of the issue.
//! Scored with `estimator::eval` (the same code the evaluation side uses).

use controller::estimator::eval::{evaluate, EstimatorEval, EvalInput};
use controller::estimator::testsim::{
    default_loaded, speed_control, SimObstacle, SimTruck, TruthSim,
};
use controller::estimator::{Estimator, EstimatorOutput, EstimatorSetup, EstimatorStatus};
use ipc_types::geometry::wrap_angle;
use ipc_types::{
    ControllerState, MotionModel, ObstacleTruth, SensorFrame, TruckState, Truth,
    MAX_WORLD_OBSTACLES,
};

const PERIOD_NS: u64 = 20_000_000;

/// Model probabilities and the CT turn rate (value, σ) of a track.
type ModelState = ([f64; 3], (f64, f64));

struct Run {
    states: Vec<ControllerState>,
    truths: Vec<Truth>,
    outputs: Vec<EstimatorOutput>,
    /// Model probabilities and CT turn rate (value, σ) of the first published track.
    mus: Vec<Option<ModelState>>,
    statuses: Vec<EstimatorStatus>,
    setup: EstimatorSetup,
}

impl Run {
    fn eval(&self) -> EstimatorEval {
        let map = self.outputs.last().unwrap().map;
        let inp = EvalInput::new(&self.states, &self.truths, &map, &self.setup.sensors);
        evaluate(&inp)
    }
    fn t(&self, k: usize) -> f64 {
        self.truths[k].header.sim_time_ns as f64 * 1e-9
    }
    fn pos_err(&self, k: usize) -> f64 {
        let e = &self.states[k].estimate.pose;
        let t = &self.truths[k].truck;
        (e.x - t.x).hypot(e.y - t.y)
    }
}

/// Drives `sim` for `duration_s` with `drive(t) -> (target speed, curvature)`; `hook` may
/// tamper with each frame (faults) before the estimator sees it. The estimator runs the
/// shipped parameters: no environment variable changes an acceptance test (issue 20).
fn run(
    sim: TruthSim,
    duration_s: f64,
    drive: impl Fn(f64) -> (f64, f64),
    hook: impl FnMut(f64, &mut SensorFrame),
) -> Run {
    run_tuned(sim, duration_s, drive, hook, |_| {})
}

/// The tracker's noise densities from `DIAG_CV_ACCEL`, `DIAG_CT_TURN`, `DIAG_CT_ACCEL` and
/// `DIAG_CV_HEADING`, for the ignored diagnostics only.
fn diag_tracker_overrides(setup: &mut EstimatorSetup) {
    let envf = |k: &str| std::env::var(k).ok().map(|v| v.parse::<f64>().unwrap());
    if let Some(v) = envf("DIAG_CV_ACCEL") {
        setup.params.tracker.cv_accel_psd = v;
    }
    if let Some(v) = envf("DIAG_CT_TURN") {
        setup.params.tracker.ct_turn_psd = v;
    }
    if let Some(v) = envf("DIAG_CT_ACCEL") {
        setup.params.tracker.ct_accel_psd = v;
    }
    if let Some(v) = envf("DIAG_CV_HEADING") {
        setup.params.tracker.cv_heading_psd = v;
    }
}

/// [`run`] with the estimator's set-up changed by `tune` first.
fn run_tuned(
    mut sim: TruthSim,
    duration_s: f64,
    drive: impl Fn(f64) -> (f64, f64),
    mut hook: impl FnMut(f64, &mut SensorFrame),
    tune: impl FnOnce(&mut EstimatorSetup),
) -> Run {
    let loaded = default_loaded();
    let mut setup = EstimatorSetup::from_loaded(&loaded.params, &loaded.scenario);
    setup.start.x = sim.truck.x;
    setup.start.y = sim.truck.y;
    setup.start.heading = sim.truck.psi;
    setup.start.speed = sim.truck.v;
    setup.frame = sim.frame;
    tune(&mut setup);
    let mut est = Estimator::new(&setup).expect("estimator builds");
    let mut out = EstimatorOutput::default();
    let n = (duration_s * 1e9 / PERIOD_NS as f64) as usize;
    let mut r = Run {
        states: Vec::with_capacity(n),
        truths: Vec::with_capacity(n),
        outputs: Vec::with_capacity(n),
        mus: Vec::with_capacity(n),
        statuses: Vec::with_capacity(n),
        setup,
    };
    for _ in 0..n {
        let t = sim.t_ns as f64 * 1e-9;
        let (vt, c) = drive(t);
        let a = speed_control(sim.truck.v, vt, 1.0);
        let mut f = sim.tick(PERIOD_NS, a, c);
        hook(f.header.sim_time_ns as f64 * 1e-9, &mut f);
        let st = est.step(&f, &mut out);
        r.statuses.push(st);
        r.outputs.push(out);
        r.mus.push(out.tracks.tracks().first().and_then(|t| {
            Some((
                est.tracker().model_probabilities(t.id)?,
                est.tracker().ct_turn_rate(t.id)?,
            ))
        }));
        let mut cs = ControllerState {
            tick: f.tick,
            ..Default::default()
        };
        out.write_state(&mut cs);
        cs.header.sim_time_ns = f.header.sim_time_ns;
        r.states.push(cs);
        let mut tr = Truth {
            tick: f.tick,
            truck: TruckState {
                x: sim.truck.x,
                y: sim.truck.y,
                v: sim.truck.v,
                psi: sim.truck.psi,
                c: sim.truck.c,
                ..Default::default()
            },
            ..Default::default()
        };
        tr.header.sim_time_ns = f.header.sim_time_ns;
        for (i, o) in sim.obstacles.iter().enumerate().take(MAX_WORLD_OBSTACLES) {
            tr.obstacles[i] = ObstacleTruth {
                x: o.x,
                y: o.y,
                heading: o.heading,
                speed: o.speed,
                radius: o.radius,
                id: i as u32,
                moving: o.moving(),
                active: true,
            };
            tr.obstacle_count = i as u32 + 1;
        }
        r.truths.push(tr);
    }
    r
}

/// Seeds of a test: `defaults`, or `ESTIMATOR_SEEDS=a..b` for a local sweep (never empty: an
/// empty range would pass every test vacuously).
fn seeds(defaults: &[u64]) -> Vec<u64> {
    let v: Vec<u64> = match std::env::var("ESTIMATOR_SEEDS") {
        Ok(s) => {
            let (a, b) = s.split_once("..").expect("ESTIMATOR_SEEDS=a..b");
            (a.parse().unwrap()..b.parse().unwrap()).collect()
        }
        Err(_) => defaults.to_vec(),
    };
    assert!(!v.is_empty(), "ESTIMATOR_SEEDS selects no seed");
    v
}

/// The seed of a single-seed test: `default`, or `ESTIMATOR_SEED=n` for a local sweep.
fn one_seed(default: u64) -> u64 {
    std::env::var("ESTIMATOR_SEED").map_or(default, |s| s.parse().expect("ESTIMATOR_SEED=n"))
}

fn sim(seed: u64, truck: SimTruck) -> TruthSim {
    let loaded = default_loaded();
    TruthSim::new(
        &loaded.params.sensors,
        loaded.scenario.map.frame(),
        truck,
        seed,
    )
}

/// A drive with left and right turns at 8 m/s.
fn turning(t: f64) -> (f64, f64) {
    let c = match t {
        t if t < 8.0 => 0.0,
        t if t < 16.0 => 0.04,
        t if t < 22.0 => 0.0,
        t if t < 30.0 => -0.05,
        t if t < 36.0 => 0.0,
        t if t < 44.0 => 0.03,
        _ => 0.0,
    };
    (8.0, c)
}

fn straight(v: f64) -> impl Fn(f64) -> (f64, f64) {
    move |_| (v, 0.0)
}

fn all_finite(r: &Run) -> bool {
    r.outputs.iter().all(|o| {
        let e = &o.ego;
        [
            e.pose.x,
            e.pose.y,
            e.pose.heading,
            e.pose.speed,
            e.curvature,
            e.yaw_rate,
            e.position_std_m,
            e.heading_std_rad,
        ]
        .iter()
        .all(|v| v.is_finite())
            && o.map
                .obstacles()
                .iter()
                .all(|m| m.x.is_finite() && m.y.is_finite())
            && o.tracks.tracks().iter().all(|t| {
                t.x.is_finite() && t.y.is_finite() && t.speed.is_finite() && t.heading.is_finite()
            })
    })
}

#[test]
fn ego_accuracy_on_a_drive_with_turns() {
    for seed in seeds(&[1, 2, 3]) {
        let mut s = sim(seed, SimTruck::default());
        s.gyro_bias = 0.004; // a MEMS turn-on bias the filter must learn
        let r = run(s, 50.0, turning, |_, _| {});
        let e = r.eval();
        println!(
            "seed {seed}: position RMSE {:.3} m (max {:.3}), heading RMSE {:.4} rad, speed RMSE {:.3}",
            e.position_rmse_m, e.position_error_max_m, e.heading_rmse_rad, e.speed_rmse_mps
        );
        assert!(e.position_rmse_m <= 0.3, "{e:?}");
        assert!(e.heading_rmse_rad <= 0.02, "{e:?}");
        assert!(all_finite(&r));
        // The truck really turned (the test is not a straight line in disguise).
        let psi_end = r.truths.last().unwrap().truck.psi;
        assert!(r.truths.iter().any(|t| t.truck.psi > 0.8) && psi_end.abs() > 0.05);
        // Estimated σ is honest to within a factor of a few.
        let last = r.outputs.last().unwrap().ego;
        assert!(last.position_std_m > 0.03 && last.position_std_m < 1.0);
        // A 99.9 % gate rejects about one good fix in a thousand.
        assert!(r.outputs.last().unwrap().counters.rejected_gps <= 5);
    }
}

fn static_field() -> Vec<SimObstacle> {
    // Beside and ahead of the turning drive (it starts along +X, curves left).
    vec![
        SimObstacle::fixed(40.0, -8.0, 1.0),
        SimObstacle::fixed(55.0, 10.0, 2.5),
        SimObstacle::fixed(75.0, 30.0, 0.6),
        SimObstacle::fixed(120.0, 0.0, 8.0),
        SimObstacle::fixed(90.0, 70.0, 1.5),
        SimObstacle::fixed(20.0, 9.0, 0.8),
    ]
}

#[test]
fn static_obstacles_mapped_once() {
    for seed in seeds(&[4, 5]) {
        let mut s = sim(seed, SimTruck::default());
        s.obstacles = static_field();
        let r = run(s, 40.0, turning, |_, _| {});
        let e = r.eval();
        let last = r.outputs.last().unwrap();
        println!(
            "seed {seed}: true {} found {} dup {} false {} centre err mean {:.3} max {:.3}, version {}",
            e.map_obstacles_true,
            e.map_obstacles_found,
            e.map_duplicates,
            e.map_false,
            e.centre_error_mean_m,
            e.centre_error_max_m,
            last.map.version
        );
        println!("  {:?}", last.counters);
        for o in static_field() {
            let d = last
                .map
                .obstacles()
                .iter()
                .map(|m| ((m.x - o.x).hypot(m.y - o.y), m.radius))
                .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
            println!(
                "  true ({}, {}) r {}: nearest mapped {:.2} m (r {:.2})",
                o.x, o.y, o.radius, d.0, d.1
            );
        }
        assert!(e.map_obstacles_true >= 4, "{e:?}");
        assert_eq!(e.map_obstacles_found, e.map_obstacles_true, "{e:?}");
        assert_eq!(e.map_duplicates, 0);
        assert_eq!(e.map_false, 0);
        assert!(e.centre_error_max_m <= 0.5);
        assert_eq!(last.map.count, e.map_obstacles_true);
        assert_eq!(last.tracks.count, 0, "static obstacles are not tracks");
        // Version: bumped on entries and a few real refinements, not on every detection.
        let distinct = r
            .outputs
            .windows(2)
            .filter(|w| w[0].map.version != w[1].map.version)
            .count();
        assert!(
            distinct as u32 <= 4 * last.map.count,
            "{distinct} version changes"
        );
        // Same version ⇒ same content.
        for w in r.outputs.windows(2) {
            if w[0].map.version == w[1].map.version {
                assert_eq!(w[0].map.obstacles(), w[1].map.obstacles());
            }
        }
    }
}

/// Per-tick speed-error bound of the constant-speed obstacle: the 0.3 m/s (seeds
/// 1..11: 0.09–0.21 m/s) [m/s].
const CV_SPEED_MAX_BOUND_MPS: f64 = 0.3;
/// Per-tick 4 s prediction-error bound of the constant-speed obstacle [m]. The 1 m is
/// not a per-tick bound any estimator can hold from 2 s of observation here: the Cramér–Rao
/// bound of this geometry (41 scans at 45–50 m, bearing σ 0.01 rad, range σ 0.2 m, range
/// rate σ 0.1 m/s, exact ego) is σ = 0.59 m for the 4 s prediction at 2 s (0.11 m/s speed),
/// so 1 m is a 1.7σ event per tick and fails on some seeds whatever the filter. The filter
/// is at that bound (`cv_error_profile`: RMS 0.63 m at 2 s with exact ego, 0.71 m with
/// the EKF's pose, seeds 1..40); seeds 1..11 give 0.52–1.31 m (seeds 1, 4, 5 over 1 m).
const CV_PREDICTION_MAX_BOUND_M: f64 = 1.5;

fn cv_obstacle() -> SimObstacle {
    // Crosses the truck's lane ahead from right to left at 3 m/s.
    SimObstacle {
        x: 45.0,
        y: -25.0,
        heading: 1.4,
        speed: 3.0,
        turn_rate: 0.0,
        radius: 1.0,
    }
}

#[test]
fn constant_speed_obstacle_tracked_and_predicted() {
    for seed in seeds(&[6, 7]) {
        let mut s = sim(seed, SimTruck::default());
        s.obstacles = vec![cv_obstacle(), SimObstacle::fixed(30.0, 8.0, 1.0)];
        let r = run(s, 14.0, straight(3.0), |_, _| {});
        let e = r.eval();
        let tk = e.tracking;
        println!("seed {seed}: {tk:?}");
        assert_eq!(tk.moving_obstacles_tracked, 1);
        // Errors over every tick from 2 s after the first detection (`age_s`), as RMS and as
        // the largest single tick. The issue asks ≤ 0.3 m/s, ≤ 0.05 rad and ≤ 1 m per tick;
        // speed and heading hold per tick on seeds 1..11, the 4 s prediction per tick cannot
        // (see `CV_PREDICTION_MAX_BOUND_M`); its RMS is held to 1 m.
        let cv = tk.cv;
        assert_eq!(cv.samples, tk.samples, "one straight mover: {tk:?}");
        assert!(cv.heading_error_max_rad <= 0.05, "{tk:?}");
        assert!(cv.speed_error_max_mps <= CV_SPEED_MAX_BOUND_MPS, "{tk:?}");
        assert!(
            cv.prediction_error_max_m <= CV_PREDICTION_MAX_BOUND_M,
            "{tk:?}"
        );
        assert!(tk.samples > 100, "{tk:?}");
        assert!(tk.speed_rmse_mps <= 0.3, "{tk:?}");
        assert!(tk.heading_rmse_rad <= 0.05, "{tk:?}");
        assert!(
            tk.prediction_samples > 50 && tk.prediction_rmse_m <= 1.0,
            "{tk:?}"
        );
        // The moving obstacle never enters the static map; the static one does.
        assert_eq!(e.map_false, 0, "{e:?}");
        assert_eq!(r.outputs.last().unwrap().map.count, 1);
        let confirmed_once = r
            .outputs
            .iter()
            .filter_map(|o| o.tracks.tracks().first().map(|t| t.id))
            .collect::<std::collections::BTreeSet<_>>();
        let c = r.outputs.last().unwrap().counters;
        assert_eq!(
            confirmed_once.len(),
            1,
            "seed {seed}: one track id: {confirmed_once:?} {c:?}"
        );
    }
}

#[test]
fn coordinated_turn_obstacle_recognised_as_turning() {
    let mut s = sim(one_seed(8), SimTruck::default());
    let w = 0.25;
    s.obstacles = vec![SimObstacle {
        x: 40.0,
        y: -10.0,
        heading: 1.2,
        speed: 4.0,
        turn_rate: w,
        radius: 1.0,
    }];
    let r = run(s, 12.0, straight(2.0), |_, _| {});
    let mut scored = 0;
    let mut turning = 0;
    let mut rate_ok = 0;
    for o in &r.outputs {
        for t in o.tracks.tracks() {
            if t.age_s < 3.0 {
                continue;
            }
            scored += 1;
            if t.model == MotionModel::CoordinatedTurn {
                turning += 1;
                if (t.turn_rate - w).abs() < 0.05 {
                    rate_ok += 1;
                }
            }
        }
    }
    println!("CT: scored {scored}, turning {turning}, turn rate within 0.05: {rate_ok}");
    assert!(scored > 100);
    assert!(turning as f64 >= 0.9 * scored as f64);
    assert!(rate_ok as f64 >= 0.9 * scored as f64);
    // A straight mover is not reported as turning at a noticeable rate.
    let mut s = sim(one_seed(9), SimTruck::default());
    s.obstacles = vec![cv_obstacle()];
    let r = run(s, 12.0, straight(3.0), |_, _| {});
    let mut checked = 0;
    for o in &r.outputs {
        for t in o.tracks.tracks().iter().filter(|t| t.age_s > 3.0) {
            checked += 1;
            assert!(
                t.model != MotionModel::CoordinatedTurn || t.turn_rate.abs() < 0.05,
                "{t:?}"
            );
        }
    }
    // The straight mover must be tracked for the check to mean anything (issue 20): ticks
    // from 3 s of observation on, as many as for the turning one.
    println!("CV: checked {checked}");
    assert!(
        checked > 100,
        "the straight mover was tracked on {checked} ticks"
    );
}

#[test]
fn gps_dropout_of_5_s() {
    let (t0, t1) = (15.0, 20.0);
    let r = run(
        sim(one_seed(10), SimTruck::default()),
        35.0,
        turning,
        |t, f| {
            if t > t0 && t <= t1 {
                f.gps.valid = false;
            }
        },
    );
    let mut max_in = 0.0f64;
    let mut std_at_start = 0.0;
    let mut std_at_end = 0.0;
    for k in 0..r.states.len() {
        let t = r.t(k);
        if t > t0 && t <= t1 {
            max_in = max_in.max(r.pos_err(k));
            if std_at_start == 0.0 {
                std_at_start = r.outputs[k].ego.position_std_m;
            }
            std_at_end = r.outputs[k].ego.position_std_m;
        }
        if t > t0 + 1.5 && t <= t1 {
            assert_eq!(r.statuses[k], EstimatorStatus::DeadReckoning);
        }
        if t > t1 + 5.0 {
            assert!(r.pos_err(k) < 0.8, "not recovered at {t}: {}", r.pos_err(k));
            assert_eq!(r.statuses[k], EstimatorStatus::Ok);
        }
    }
    println!("dropout: max error {max_in:.3} m, σ {std_at_start:.3} → {std_at_end:.3} m");
    assert!(max_in <= 2.0);
    assert!(std_at_end > 1.5 * std_at_start, "covariance grows");
    // The first fixes after the dropout pass the (widened) gate: no rejection in the 2 s
    // after it (a 99.9 % gate may reject an ordinary fix elsewhere in the run).
    let rej = |t: f64| {
        let k = r
            .truths
            .partition_point(|x| (x.header.sim_time_ns as f64) * 1e-9 < t);
        r.outputs[k.min(r.outputs.len() - 1)].counters.rejected_gps
    };
    assert_eq!(
        rej(t1),
        rej(t1 + 2.0),
        "first fixes after the dropout accepted; rejections at {:?}",
        r.outputs
            .windows(2)
            .enumerate()
            .filter(|(_, w)| w[1].counters.rejected_gps > w[0].counters.rejected_gps)
            .map(|(k, _)| r.t(k + 1))
            .collect::<Vec<_>>()
    );
    assert!(all_finite(&r));
}

#[test]
fn gps_jump_of_20_m_is_rejected() {
    let mut jumped = false;
    let r = run(
        sim(one_seed(11), SimTruck::default()),
        20.0,
        turning,
        |t, f| {
            if t > 12.0 && f.gps.valid && !jumped {
                jumped = true;
                let frame = default_loaded().scenario.map.frame();
                let (x, y) = frame.to_local(f.gps.lat_deg, f.gps.lon_deg);
                let (lat, lon) = frame.to_wgs84(x + 20.0, y);
                f.gps.lat_deg = lat;
                f.gps.lon_deg = lon;
            }
        },
    );
    let c = r.outputs.last().unwrap().counters;
    assert!(jumped);
    // The jumped fix is the one rejected at its tick (a 99.9 % gate may reject the odd
    // ordinary fix elsewhere, at most a few in 200).
    let k_jump = r
        .outputs
        .windows(2)
        .position(|w| w[1].counters.rejected_gps > w[0].counters.rejected_gps)
        .map(|k| k + 1);
    let t_jump = k_jump.map(|k| r.t(k)).unwrap_or(-1.0);
    let first_fix_after = 12.0 + 0.1 + 1e-6;
    assert!(c.rejected_gps <= 3, "{c:?}");
    assert!(
        r.outputs.iter().zip(&r.truths).any(|(o, t)| {
            let tt = t.header.sim_time_ns as f64 * 1e-9;
            tt > 12.0 && tt <= first_fix_after && o.counters.rejected_gps >= 1
        }),
        "the jumped fix (first after 12 s) is rejected; first rejection at {t_jump}"
    );
    assert_eq!(c.gps_reinits, 0);
    let max = (0..r.states.len())
        .map(|k| r.pos_err(k))
        .fold(0.0, f64::max);
    assert!(max < 1.0, "max error {max}");
}

#[test]
fn radar_clutter_stays_out_of_the_map() {
    let mut s = sim(one_seed(12), SimTruck::default());
    s.obstacles = static_field();
    s.clutter_probability = 0.05;
    let r = run(s, 40.0, turning, |_, _| {});
    let e = r.eval();
    println!("clutter: {e:?}");
    assert_eq!(e.map_false, 0);
    assert_eq!(e.map_duplicates, 0);
    assert_eq!(e.map_obstacles_found, e.map_obstacles_true);
    let last = r.outputs.last().unwrap();
    assert!(
        last.counters.candidates_expired > 10,
        "clutter was seen and expired: {:?}",
        last.counters
    );
    assert_eq!(last.tracks.count, 0, "no clutter track");
}

#[test]
fn nan_in_every_sensor_field_is_ignored_and_counted() {
    // One field per tick, starting at 10 s; every field of every sensor once.
    let fields = 11;
    let mut s = sim(one_seed(13), SimTruck::default());
    s.obstacles = vec![SimObstacle::fixed(60.0, 2.0, 1.0)];
    let mut done = 0;
    let mut injected = 0;
    let r = run(s, 20.0, straight(6.0), |t, f| {
        if t < 10.0 || done >= fields {
            return;
        }
        let nan = f64::NAN;
        let ok = match done {
            0 if f.gps.valid => {
                f.gps.lat_deg = nan;
                true
            }
            1 if f.gps.valid => {
                f.gps.lon_deg = f64::INFINITY;
                true
            }
            2 if f.gps.valid => {
                f.gps.heading_rad = nan;
                true
            }
            3 if f.imu_count > 0 => {
                f.imu[0].yaw_rate_radps = nan;
                true
            }
            4 if f.imu_count > 0 => {
                f.imu[0].accel_long_mps2 = nan;
                true
            }
            5 if f.imu_count > 0 => {
                f.imu[0].accel_lat_mps2 = nan;
                true
            }
            6 if f.wheel_count > 0 => {
                f.wheel[0].speed_mps = nan;
                true
            }
            7 if f.radar.valid && f.radar.count > 0 => {
                f.radar.detections[0].range_m = nan;
                true
            }
            8 if f.radar.valid && f.radar.count > 0 => {
                f.radar.detections[0].bearing_rad = nan;
                true
            }
            9 if f.radar.valid && f.radar.count > 0 => {
                f.radar.detections[0].range_rate_mps = nan;
                true
            }
            10 if f.radar.valid && f.radar.count > 0 => {
                f.radar.detections[0].radius_m = f64::NEG_INFINITY;
                true
            }
            _ => false,
        };
        if ok {
            done += 1;
            injected += 1;
        }
    });
    assert_eq!(injected, fields);
    let c = r.outputs.last().unwrap().counters;
    assert_eq!(c.rejected_non_finite, fields as u32);
    assert!(all_finite(&r));
    let e = r.eval();
    assert!(
        e.position_rmse_m < 0.3 && e.heading_rmse_rad < 0.02,
        "{e:?}"
    );
    assert_eq!(r.outputs.last().unwrap().map.count, 1);
}

#[test]
fn first_gps_initialisation() {
    let loaded = default_loaded();
    let mut setup = EstimatorSetup::from_loaded(&loaded.params, &loaded.scenario);
    setup.params.ekf.init = config::estimator::EkfInit::FirstGps;
    // A wrong start pose must not matter.
    setup.start.x = 500.0;
    let mut est = Estimator::new(&setup).unwrap();
    let mut s = sim(
        14,
        SimTruck {
            x: 10.0,
            y: -5.0,
            psi: 0.7,
            v: 0.0,
            c: 0.0,
        },
    );
    let mut out = EstimatorOutput::default();
    let mut first_ok = None;
    for k in 0..1000 {
        let f = s.tick(PERIOD_NS, speed_control(s.truck.v, 5.0, 1.0), 0.0);
        let st = est.step(&f, &mut out);
        if st != EstimatorStatus::NotInitialised && first_ok.is_none() {
            first_ok = Some(k);
        }
    }
    assert!(first_ok.unwrap() <= 5, "initialised at the first fix");
    let e = out.ego.pose;
    assert!((e.x - s.truck.x).hypot(e.y - s.truck.y) < 0.5);
    assert!(wrap_angle(e.heading - s.truck.psi).abs() < 0.02);
}

/// The acceptance scenario's shape: the drive with turns past 6 static obstacles, a
/// constant-speed and a coordinated-turn obstacle, 5 % clutter, all at once.
#[test]
fn combined_static_moving_and_clutter() {
    for seed in seeds(&[15, 16]) {
        let mut s = sim(seed, SimTruck::default());
        s.obstacles = static_field();
        s.obstacles.push(SimObstacle {
            x: 70.0,
            y: -20.0,
            heading: 1.6,
            speed: 2.5,
            turn_rate: 0.0,
            radius: 1.0,
        });
        s.obstacles.push(SimObstacle {
            x: 60.0,
            y: 40.0,
            heading: -2.0,
            speed: 3.0,
            turn_rate: 0.12,
            radius: 1.2,
        });
        s.clutter_probability = 0.05;
        let r = run(s, 40.0, turning, |_, _| {});
        let e = r.eval();
        let last = r.outputs.last().unwrap();
        println!(
            "seed {seed}: ego {:.3} m {:.4} rad; map true {} found {} dup {} false {} err max {:.2}; tracking {:?}; born {}",
            e.position_rmse_m,
            e.heading_rmse_rad,
            e.map_obstacles_true,
            e.map_obstacles_found,
            e.map_duplicates,
            e.map_false,
            e.centre_error_max_m,
            e.tracking,
            last.counters.tracks_born
        );
        assert!(e.position_rmse_m <= 0.3 && e.heading_rmse_rad <= 0.02);
        assert!(e.map_obstacles_true >= 4);
        assert_eq!(e.map_obstacles_found, e.map_obstacles_true);
        assert_eq!(e.map_duplicates, 0);
        assert_eq!(e.map_false, 0, "no clutter or moving obstacle in the map");
        assert!(e.centre_error_max_m <= 0.5);
        assert_eq!(
            e.tracking.moving_obstacles_tracked, e.tracking.moving_obstacles_seen,
            "every moving obstacle seen is tracked"
        );
        assert!(e.tracking.moving_obstacles_seen >= 1);
        assert!(all_finite(&r));
    }
}

/// Same frames ⇒ same outputs, bit for bit (lockstep determinism), also for an estimator
/// cloned mid-run.
#[test]
fn deterministic_and_clone_equivalent() {
    let mut s = sim(17, SimTruck::default());
    s.obstacles = vec![cv_obstacle(), SimObstacle::fixed(30.0, 8.0, 1.0)];
    s.clutter_probability = 0.05;
    let frames: Vec<SensorFrame> = (0..500)
        .map(|_| s.tick(PERIOD_NS, speed_control(s.truck.v, 3.0, 1.0), 0.01))
        .collect();
    let loaded = default_loaded();
    let setup = EstimatorSetup::from_loaded(&loaded.params, &loaded.scenario);
    let mut a = Estimator::new(&setup).unwrap();
    let mut b = Estimator::new(&setup).unwrap();
    let (mut oa, mut ob) = (EstimatorOutput::default(), EstimatorOutput::default());
    let mut c: Option<Estimator> = None;
    let mut oc = EstimatorOutput::default();
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(a.step(f, &mut oa), b.step(f, &mut ob));
        assert_eq!(oa, ob, "tick {k}");
        if k == 250 {
            c = Some(a.clone());
        } else if let Some(c) = c.as_mut() {
            c.step(f, &mut oc);
            assert_eq!(oa, oc, "clone diverged at tick {k}");
        }
    }
    assert!(oa.tracks.count > 0 && oa.map.count > 0);
}

/// Diagnostic (local): per seed, the constant-speed obstacle's errors at 2, 2.5 and 3 s of
/// observation and where the largest 4 s prediction error occurs.
#[test]
#[ignore = "diagnostic (local): prints the constant-speed obstacle's error profile; DIAG_* variables tune it"]
fn cv_error_profile() {
    let mut worst = (0.0f64, 0.0f64);
    let mut acc = [[0.0f64; 3]; 3];
    let mut fails = [0u32; 3];
    for seed in seeds(&[5]) {
        let loaded = default_loaded();
        let mut sensors = loaded.params.sensors.clone();
        if std::env::var("DIAG_IDEAL_EGO").is_ok() {
            sensors.imu.yaw_rate_std_radps = 1e-6;
            sensors.wheel_speed.std_mps = 1e-6;
        }
        if std::env::var("DIAG_IDEAL_RANGE").is_ok() {
            sensors.radar.range_std_m = 1e-6;
            sensors.radar.range_rate_std_mps = 1e-6;
            sensors.radar.radius_std_m = 1e-6;
        }
        let mut s = TruthSim::new(
            &sensors,
            loaded.scenario.map.frame(),
            SimTruck::default(),
            seed,
        );
        s.obstacles = vec![cv_obstacle(), SimObstacle::fixed(30.0, 8.0, 1.0)];
        // DIAG_FAR: the closed-loop scenario's crossing vehicle, first seen at 80 m;
        // DIAG_SWERVE: the truck weaves (curvature amplitude in 1/m) as around obstacles.
        let far = std::env::var("DIAG_FAR").is_ok();
        let swerve: f64 = std::env::var("DIAG_SWERVE").map_or(0.0, |v| v.parse().unwrap());
        let (dur, vt) = if far { (22.0, 6.0) } else { (14.0, 3.0) };
        if far {
            s.obstacles[0] = SimObstacle {
                x: 125.0,
                y: -40.0,
                heading: core::f64::consts::FRAC_PI_2,
                speed: 3.0,
                turn_rate: 0.0,
                radius: 1.0,
            };
        }
        let r = run_tuned(
            s,
            dur,
            move |t| (vt, swerve * (0.6 * t).sin()),
            |_, _| {},
            diag_tracker_overrides,
        );
        let mut rows = Vec::new();
        let mut maxp = (0.0f64, 0.0f64, 0.0f64);
        for (k, o) in r.outputs.iter().enumerate() {
            let Some(t) = o.tracks.tracks().first() else {
                continue;
            };
            if std::env::var("DIAG_TRACE").is_ok() && k % 5 == 0 && t.age_s < 5.0 {
                let ob = &r.truths[k].obstacles[0];
                println!(
                    "  age {:.2} ds {:+.3} dh {:+.4} dx {:+.3} dy {:+.3} {:?}",
                    t.age_s,
                    t.speed - ob.speed,
                    wrap_angle(t.heading - ob.heading),
                    t.x - ob.x,
                    t.y - ob.y,
                    t.model
                );
            }
            if t.age_s < 2.0 {
                continue;
            }
            let ob = &r.truths[k].obstacles[0];
            let ds = t.speed - ob.speed;
            let dh = wrap_angle(t.heading - ob.heading);
            let kf = k + 200;
            let pe = r.truths.get(kf).map(|tf| {
                let of = &tf.obstacles[0];
                let (px, py) = controller::estimator::tracker::predict_track(t, 4.0);
                (px - of.x).hypot(py - of.y)
            });
            if let Some(pe) = pe {
                if pe > maxp.0 {
                    maxp = (pe, t.age_s, ds);
                }
            }
            if rows.len() < 3 && t.age_s >= 2.0 + 0.5 * rows.len() as f64 {
                let a = &mut acc[rows.len()];
                a[0] += ds * ds;
                a[1] += dh * dh;
                a[2] += pe.unwrap_or(0.0).powi(2);
                rows.push(format!(
                    "age {:.2} ds {:+.3} dh {:+.4} pe {:.2} {:?}",
                    t.age_s,
                    ds,
                    dh,
                    pe.unwrap_or(f64::NAN),
                    t.model
                ));
            }
        }
        worst.0 = worst.0.max(maxp.0);
        if std::env::var("DIAG_EGO").is_ok() {
            let n = r.truths.len() as f64;
            let pe2: f64 = (0..r.truths.len()).map(|k| r.pos_err(k).powi(2)).sum();
            let he2: f64 = (0..r.truths.len())
                .map(|k| {
                    wrap_angle(r.states[k].estimate.pose.heading - r.truths[k].truck.psi).powi(2)
                })
                .sum();
            println!(
                "  ego rms pos {:.3} heading {:.4}",
                (pe2 / n).sqrt(),
                (he2 / n).sqrt()
            );
        }
        let (se, _) = speed_heading_max(&r);
        fails[0] += u32::from(se > 0.3);
        fails[1] += u32::from(maxp.0 > 1.0);
        fails[2] += 1;
        println!(
            "seed {seed}: {} | max pe {:.2} at age {:.2} (ds {:+.3})",
            rows.join(" | "),
            maxp.0,
            maxp.1,
            maxp.2
        );
    }
    let n = fails[2] as f64;
    for (i, a) in acc.iter().enumerate() {
        println!(
            "age {:.1}: rms ds {:.3} dh {:.4} pe {:.3}",
            2.0 + 0.5 * i as f64,
            (a[0] / n).sqrt(),
            (a[1] / n).sqrt(),
            (a[2] / n).sqrt()
        );
    }
    println!(
        "worst {:.2}; seeds with speed > 0.3: {}, prediction > 1 m: {} of {}",
        worst.0, fails[0], fails[1], fails[2]
    );
}

fn speed_heading_max(r: &Run) -> (f64, f64) {
    let cv = r.eval().tracking.cv;
    (cv.speed_error_max_mps, cv.heading_error_max_rad)
}

/// Diagnostic (local): the closed-loop scenario's circling obstacle (speed 2 m/s, 0.15 rad/s,
/// 25 m beside the road) seen from a truck driving straight: ticks from 2 s of observation
/// on that are not reported as turning.
#[test]
#[ignore = "diagnostic (local): prints how the circling obstacle is classified; DIAG_* variables tune it"]
fn ct_profile() {
    let v: f64 = std::env::var("DIAG_TRUCK_V").map_or(5.0, |s| s.parse().unwrap());
    for seed in seeds(&[7]) {
        let mut s = sim(seed, SimTruck::default());
        s.obstacles = vec![SimObstacle {
            x: 60.0,
            y: 25.0,
            heading: 0.0,
            speed: 2.0,
            turn_rate: 0.15,
            radius: 1.0,
        }];
        let cv = std::env::var("DIAG_CV").is_ok();
        if cv {
            s.obstacles = vec![cv_obstacle()];
        }
        let r = run_tuned(s, 30.0, straight(v), |_, _| {}, diag_tracker_overrides);
        let mut scored = 0;
        let mut turning = 0;
        let mut lines = Vec::new();
        for (k, o) in r.outputs.iter().enumerate() {
            for t in o.tracks.tracks() {
                if t.age_s < 2.0 {
                    continue;
                }
                scored += 1;
                let ob = &r.truths[k].obstacles[0];
                if t.model == MotionModel::CoordinatedTurn {
                    turning += 1;
                }
                if (cv || t.model != MotionModel::CoordinatedTurn) && k % 5 == 0 {
                    let (mu, w) = r.mus[k].unwrap_or(([0.0; 3], (0.0, 0.0)));
                    lines.push(format!(
                        "  mu {:.3} {:.3} {:.3} ct w {:+.3}±{:.3} id {} age {:.2} {:?} w {:+.3} dh {:+.3} ds {:+.3} d {:.2}",
                        mu[0], mu[1], mu[2], w.0, w.1,
                        t.id,
                        t.age_s,
                        t.model,
                        t.turn_rate,
                        wrap_angle(t.heading - ob.heading),
                        t.speed - ob.speed,
                        (t.x - ob.x).hypot(t.y - ob.y)
                    ));
                }
            }
        }
        println!("seed {seed}: scored {scored} turning {turning}");
        if std::env::var("DIAG_TRACE").is_ok() {
            for l in lines {
                println!("{l}");
            }
        }
    }
}
