//! Estimator benches (issue 3): EKF predict + update, map update with 30 detections against 50
//! mapped obstacles, tracking of 8 moving obstacles. Criterion prints the median (and its
//! confidence interval) per benchmark; `--save-baseline` keeps the raw samples for p99.

use std::hint::black_box;
use std::time::Instant;

/// Per-call percentiles (criterion reports the mean/median of batches, not a tail): `n` calls
/// of `run(setup())`, each timed alone with `Instant`, the setup outside the timing.
fn percentiles<S, O>(
    name: &str,
    n: usize,
    mut setup: impl FnMut() -> S,
    mut run: impl FnMut(S) -> O,
) {
    let mut ns: Vec<u64> = Vec::with_capacity(n);
    for _ in 0..n {
        let s = setup();
        let t0 = Instant::now();
        let o = run(s);
        ns.push(t0.elapsed().as_nanos() as u64);
        drop(black_box(o));
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((n as f64 - 1.0) * p) as usize] as f64 / 1000.0;
    println!(
        "{name}: per call p50 {:.2} µs, p99 {:.2} µs, max {:.2} µs ({n} calls)",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

use controller::estimator::ekf::{self, EgoEkf};
use controller::estimator::map::{CandidateFit, MapBuilder, MAX_MAP_CANDIDATES};
use controller::estimator::radar::{to_global, EgoAtScan, GlobalDetection, RadarModel};
use controller::estimator::testsim::{
    default_loaded, speed_control, SimObstacle, SimTruck, TruthSim,
};
use controller::estimator::{Estimator, EstimatorOutput, EstimatorSetup};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use ipc_types::{Pose, RadarDetection};

fn ekf_benches(c: &mut Criterion) {
    let loaded = default_loaded();
    let p = &loaded.params;
    let start = Pose {
        speed: 5.0,
        ..Default::default()
    };
    let mut filter = EgoEkf::new(&p.controller.estimator.ekf, &p.sensors, &start).unwrap();
    let mut t = 0u64;
    c.bench_function("ekf/predict_10ms+wheel+imu", |b| {
        b.iter(|| {
            t += 10_000_000;
            filter.predict_to(t);
            filter.update_speed(t, black_box(5.0));
            filter.update_yaw_rate(t, black_box(0.0));
            black_box(filter.estimate())
        })
    });
    let mut f2 = filter.clone();
    let mut t2 = t;
    percentiles(
        "ekf/predict_10ms+wheel+imu",
        20_000,
        || (),
        |_| {
            t2 += 10_000_000;
            f2.predict_to(t2);
            f2.update_speed(t2, black_box(5.0));
            f2.update_yaw_rate(t2, black_box(0.0));
            f2.estimate()
        },
    );
    let mut filter = EgoEkf::new(&p.controller.estimator.ekf, &p.sensors, &start).unwrap();
    let mut t = 0u64;
    c.bench_function("ekf/predict_100ms+gps", |b| {
        b.iter(|| {
            t += 100_000_000;
            filter.predict_to(t);
            let x = 5.0 * t as f64 * 1e-9;
            filter.update_gps(t, black_box(x), black_box(0.0), black_box(0.0));
            black_box(filter.estimate())
        })
    });
    percentiles(
        "ekf/predict_100ms+gps",
        20_000,
        || (),
        |_| {
            t += 100_000_000;
            filter.predict_to(t);
            let x = 5.0 * t as f64 * 1e-9;
            filter.update_gps(t, black_box(x), black_box(0.0), black_box(0.0));
            filter.estimate()
        },
    );
}

fn ego_at(x: f64, y: f64) -> EgoAtScan {
    EgoAtScan {
        x,
        y,
        psi: 0.0,
        v: 5.0,
        w: 0.0,
        cov: nalgebra_free_cov(),
        speed_var: 0.0025,
    }
}

fn nalgebra_free_cov() -> ekf::PoseCovariance {
    // A converged-looking pose covariance: the initial one scaled down.
    let loaded = default_loaded();
    let p = &loaded.params;
    let f = EgoEkf::new(&p.controller.estimator.ekf, &p.sensors, &Pose::default()).unwrap();
    f.pose_covariance() * 0.05
}

fn map_bench(c: &mut Criterion) {
    let loaded = default_loaded();
    let e = &loaded.params.controller.estimator;
    let radar = RadarModel::from_sensors(&loaded.params.sensors);
    let mut map = MapBuilder::new(
        &e.map,
        e.tracker.confirm_hits,
        e.tracker.moving_speed_min_mps,
    )
    .unwrap();
    // 50 obstacles on a 10 × 5 grid ahead of the truck, 6 m apart.
    let ego = ego_at(0.0, 0.0);
    let det_of = |ox: f64, oy: f64, r: f64, t: f64| -> GlobalDetection {
        let (rx, ry) = (radar.mount_x_m, 0.0);
        let (dx, dy) = (ox - rx, oy - ry);
        let d = RadarDetection {
            range_m: dx.hypot(dy) - r,
            bearing_rad: dy.atan2(dx),
            range_rate_mps: -5.0 * dx / dx.hypot(dy),
            radius_m: r,
        };
        to_global(&ego, &radar, &d, t, e.map.range_rate_moving_mps).unwrap()
    };
    let obstacles: Vec<(f64, f64)> = (0..50)
        .map(|i| (15.0 + 6.0 * (i % 10) as f64, -12.0 + 6.0 * (i / 10) as f64))
        .collect();
    let mut buf = [CandidateFit::default(); MAX_MAP_CANDIDATES];
    let mut t = 0.0;
    // Two batches of 25: the candidate list holds MAX_MAP_CANDIDATES (32) at a time. Each
    // batch is scanned long enough for confirmation (`confirm_min_age_s` and `confirm_hits`).
    let scans =
        ((e.map.confirm_min_age_s / 0.05).ceil() as usize + 2).max(e.map.confirm_hits as usize + 1);
    for batch in obstacles.chunks(25) {
        for _ in 0..scans {
            for &(x, y) in batch {
                let g = det_of(x, y, 1.0, t);
                match map.gate(&g) {
                    Some((i, _)) => map.absorb(i, &g),
                    None => map.add_to_candidates(&g),
                }
            }
            map.end_scan(t, &mut buf);
            t += 0.05;
        }
    }
    assert_eq!(map.len(), 50, "50 mapped obstacles");
    let dets: Vec<GlobalDetection> = obstacles[..30]
        .iter()
        .map(|&(x, y)| det_of(x + 0.05, y - 0.05, 1.02, t))
        .collect();
    c.bench_function("map/30_detections_vs_50_obstacles", |b| {
        b.iter_batched(
            || map.clone(),
            |mut m| {
                for g in &dets {
                    match m.gate(g) {
                        Some((i, _)) => m.absorb(i, g),
                        None => m.add_to_candidates(g),
                    }
                }
                let mut buf = [CandidateFit::default(); MAX_MAP_CANDIDATES];
                black_box(m.end_scan(t, &mut buf));
                m
            },
            BatchSize::SmallInput,
        )
    });
    percentiles(
        "map/30_detections_vs_50_obstacles",
        5_000,
        || map.clone(),
        |mut m| {
            for g in &dets {
                match m.gate(g) {
                    Some((i, _)) => m.absorb(i, g),
                    None => m.add_to_candidates(g),
                }
            }
            let mut buf = [CandidateFit::default(); MAX_MAP_CANDIDATES];
            m.end_scan(t, &mut buf);
            m
        },
    );
}

fn tracking_bench(c: &mut Criterion) {
    let loaded = default_loaded();
    let setup = EstimatorSetup::from_loaded(&loaded.params, &loaded.scenario);
    let mut sim = TruthSim::new(
        &loaded.params.sensors,
        loaded.scenario.map.frame(),
        SimTruck::default(),
        3,
    );
    for i in 0..8 {
        let f = i as f64;
        sim.obstacles.push(SimObstacle {
            x: 30.0 + 4.0 * f,
            y: -14.0 + 4.0 * f,
            heading: 0.0,
            speed: 2.5 + 0.3 * f,
            turn_rate: if i % 2 == 0 { 0.0 } else { 0.03 },
            radius: 1.0,
        });
    }
    let mut est = Estimator::new(&setup).unwrap();
    let mut out = EstimatorOutput::default();
    let mut frame;
    for _ in 0..200 {
        frame = sim.tick(20_000_000, speed_control(sim.truck.v, 2.0, 1.0), 0.0);
        est.step(&frame, &mut out);
    }
    // Next frame that carries a radar scan.
    loop {
        frame = sim.tick(20_000_000, speed_control(sim.truck.v, 2.0, 1.0), 0.0);
        if frame.radar.valid {
            break;
        }
        est.step(&frame, &mut out);
    }
    assert_eq!(out.tracks.count, 8, "8 confirmed tracks before the bench");
    c.bench_function("tracking/estimator_step_8_tracks_radar_frame", |b| {
        b.iter_batched(
            || est.clone(),
            |mut e| {
                let mut o = EstimatorOutput::default();
                black_box(e.step(&frame, &mut o));
                e
            },
            BatchSize::SmallInput,
        )
    });
    percentiles(
        "tracking/estimator_step_8_tracks_radar_frame",
        5_000,
        || est.clone(),
        |mut e| {
            let mut o = EstimatorOutput::default();
            e.step(&frame, &mut o);
            e
        },
    );
    // The tracker alone on the same scan.
    let st = est.ekf().state();
    let ego = EgoAtScan {
        x: st[ekf::IX],
        y: st[ekf::IY],
        psi: st[ekf::IPSI],
        v: st[ekf::IV],
        w: st[ekf::IV] * st[ekf::IC],
        cov: est.ekf().pose_covariance(),
        speed_var: est.ekf().speed_variance(),
    };
    let radar = RadarModel::from_sensors(&loaded.params.sensors);
    let t_s = frame.radar.t_ns as f64 * 1e-9;
    let dets: Vec<GlobalDetection> = frame
        .radar
        .detections()
        .iter()
        .filter_map(|d| to_global(&ego, &radar, d, t_s, 0.6))
        .collect();
    let tracker = est.tracker().clone();
    c.bench_function("tracking/tracker_scan_8_tracks", |b| {
        b.iter_batched(
            || tracker.clone(),
            |mut tr| {
                tr.begin_scan(t_s);
                for g in &dets {
                    if let Some((i, _)) = tr.gate(g) {
                        tr.update(i, g);
                    }
                }
                tr.end_scan(t_s, &ego, &radar);
                tr
            },
            BatchSize::SmallInput,
        )
    });
    percentiles(
        "tracking/tracker_scan_8_tracks",
        5_000,
        || tracker.clone(),
        |mut tr| {
            tr.begin_scan(t_s);
            for g in &dets {
                if let Some((i, _)) = tr.gate(g) {
                    tr.update(i, g);
                }
            }
            tr.end_scan(t_s, &ego, &radar);
            tr
        },
    );
}

criterion_group!(benches, ekf_benches, map_bench, tracking_bench);
criterion_main!(benches);
