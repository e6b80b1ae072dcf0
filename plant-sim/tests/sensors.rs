//! Sensors (2.2) through the plant's per-tick API: radar visibility, noise statistics, rates,
//! faults.

mod common;

use ipc_types::SensorFrame;
use plant_sim::{Plant, PlantInitError};
use std::f64::consts::PI;

/// Runs `ticks` ticks without commands (the truck, starting at rest, stays at rest) and
/// returns the initial frame followed by every tick's frame.
fn frames(l: &config::Loaded, ticks: usize) -> Vec<SensorFrame> {
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut out = Vec::with_capacity(ticks + 1);
    let mut f = SensorFrame::default();
    p.initial_frame(&mut f);
    out.push(f);
    for _ in 0..ticks {
        p.advance(None, &mut f);
        out.push(f);
    }
    assert_eq!(p.state().v, 0.0);
    out
}

/// A static obstacle whose nearest point is `range` from the radar (4.6 m ahead of the origin)
/// at `bearing`.
fn obstacle_at(range: f64, bearing: f64, r: f64) -> String {
    let d = range + r;
    format!(
        "[[static_obstacle]]\nx = {}\ny = {}\nradius = {r}\n",
        4.6 + d * bearing.cos(),
        d * bearing.sin()
    )
}

#[test]
fn radar_sees_only_inside_range_and_field_of_view() {
    // Defaults: range 80 m, field of view ±45° (0.7854 rad).
    let cases = [
        (24.4, 0.0, 1.0, true),
        (79.9, 0.3, 1.0, true),
        (80.1, -0.3, 1.0, false),  // just beyond the range
        (20.0, 0.78, 0.5, true),   // just inside the field of view
        (20.0, -0.82, 0.5, false), // just outside it (its edge too: asin(0.5 / 20.5) = 0.024)
        (30.0, PI, 1.0, false),    // behind
        (5.0, 1.0, 10.0, true),    // its edge reaches into the beam, its centre does not: seen
        (5.0, 1.4, 1.0, false),    // a small one beside the truck, wholly outside the beam
    ];
    let mut text = String::from(common::NO_NOISE);
    for &(r, b, rad, _) in &cases {
        text += &obstacle_at(r, b, rad);
    }
    let l = common::scenario(&text);
    let f = &frames(&l, 0)[0];
    assert!(f.radar.valid);
    let mut expect: Vec<_> = cases.iter().filter(|c| c.3).collect();
    expect.sort_by(|a, b| a.0.total_cmp(&b.0));
    let got = f.radar.detections();
    assert_eq!(got.len(), expect.len(), "{got:?}");
    assert_eq!(f.radar.overflow, 0);
    for (d, e) in got.iter().zip(&expect) {
        assert!((d.range_m - e.0).abs() < 1e-9, "{d:?} vs {e:?}");
        assert!((d.bearing_rad - e.1).abs() < 1e-9, "{d:?} vs {e:?}");
        assert!((d.radius_m - e.2).abs() < 1e-12);
        assert!(d.range_rate_mps.abs() < 1e-12, "static, truck at rest");
    }

    // Capacity 2: the nearest two, the third counted as overflow.
    let l =
        common::scenario(&(text.replace("[sensors.radar]\n", "[sensors.radar]\ncapacity = 2\n")));
    let f = &frames(&l, 0)[0];
    assert_eq!((f.radar.count, f.radar.overflow), (2, 2));
    assert!((f.radar.detections()[1].range_m - 20.0).abs() < 1e-9);
}

#[test]
fn rear_and_side_radars_cover_what_the_front_radar_does_not() {
    // Behind (rear radar at x = -0.5, facing back), left and right (side radars at x = 2.05),
    // each 15 m from its radar's centre-line position; truck at the origin facing +X, at rest.
    let text = format!(
        "{}[[static_obstacle]]\nx = -16.5\ny = 0.0\nradius = 1.0\n\
         [[static_obstacle]]\nx = 2.05\ny = 16.0\nradius = 1.0\n\
         [[static_obstacle]]\nx = 2.05\ny = -16.0\nradius = 1.0\n",
        common::NO_NOISE
    );
    // The radars scan a quarter period (12.5 ms) apart: the first 50 ms hold one scan of each.
    let l = common::scenario(&text);
    let fs = frames(&l, 3);
    let first = |i: usize| fs.iter().map(|f| *f.radar_scan(i)).find(|s| s.valid);
    let front = first(0).expect("a front scan");
    assert_eq!(front.t_ns, 0);
    assert_eq!(front.count, 0, "the front radar sees none of them");
    for (i, bearing) in [(1, PI), (2, 0.5 * PI), (3, -0.5 * PI)] {
        let Some(scan) = first(i) else {
            panic!("radar {i}: no scan in the first 60 ms");
        };
        assert_eq!(scan.t_ns, i as u64 * 12_500_000, "radar {i}: scan time");
        let d = scan.detections();
        assert_eq!(d.len(), 1, "radar {i}: {d:?}");
        assert!((d[0].range_m - 15.0).abs() < 1e-9, "radar {i}: {d:?}");
        let err = ipc_types::geometry::wrap_angle(d[0].bearing_rad - bearing);
        assert!(
            err.abs() < 1e-9,
            "radar {i}: bearing from the heading: {d:?}"
        );
    }

    // Disabled radars produce no scans.
    let off = text
        .replace(
            "[sensors.rear_radar]\n",
            "[sensors.rear_radar]\nenabled = false\n",
        )
        .replace(
            "[sensors.left_radar]\n",
            "[sensors.left_radar]\nenabled = false\n",
        );
    let l = common::scenario(&off);
    let fs = frames(&l, 3);
    assert!(fs
        .iter()
        .all(|f| !f.radar_scan(1).valid && !f.radar_scan(2).valid));
    let right: Vec<_> = fs.iter().filter(|f| f.radar_scan(3).valid).collect();
    assert_eq!(right.len(), 1);
    assert_eq!(right[0].radar_scan(3).count, 1);
}

#[test]
fn radar_range_rate_of_moving_obstacles() {
    let text = format!(
        "{}{}",
        common::NO_NOISE,
        r#"
[[moving_obstacle]]      # straight at the radar at 3 m/s
x = 60.0
y = 0.0
heading = 3.141592653589793
speed = 3.0
radius = 1.0
model = "constant_velocity"

[[moving_obstacle]]      # crossing the beam
x = 30.0
y = -10.0
heading = 1.5707963267948966
speed = 4.0
radius = 1.0
model = "constant_velocity"
"#
    );
    let l = common::scenario(&text);
    let fs = frames(&l, 50);
    for f in fs.iter().filter(|f| f.radar.valid) {
        let t = f.radar.t_ns as f64 * 1e-9;
        let d = f.radar.detections();
        assert_eq!(d.len(), 2);
        // Nearest first; obstacle 0 at range 60 − 3t − 1 − 4.6.
        let head_on = d
            .iter()
            .find(|x| x.bearing_rad.abs() < 1e-9)
            .expect("head-on obstacle");
        assert!((head_on.range_m - (60.0 - 3.0 * t - 1.0 - 4.6)).abs() < 1e-9);
        assert!((head_on.range_rate_mps + 3.0).abs() < 1e-9);
        let crossing = d.iter().find(|x| x.bearing_rad.abs() > 1e-6).unwrap();
        let (dx, dy): (f64, f64) = (30.0 - 4.6, -10.0 + 4.0 * t);
        let rr = dy * 4.0 / dx.hypot(dy);
        assert!((crossing.range_rate_mps - rr).abs() < 1e-9, "t {t}");
        assert!((crossing.bearing_rad - dy.atan2(dx)).abs() < 1e-9);
        assert!(d[0].range_m <= d[1].range_m);
    }
}

fn std_dev(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

#[test]
fn gps_noise_has_the_configured_standard_deviation() {
    let l = common::scenario("");
    let g = &l.params.sensors.gps;
    let frame = l.scenario.map.frame();
    let fs = frames(&l, 10_000); // 200 s, 2001 fixes
    let (mut xs, mut ys, mut hs) = (vec![], vec![], vec![]);
    for f in fs.iter().filter(|f| f.gps.valid) {
        let (x, y) = frame.to_local(f.gps.lat_deg, f.gps.lon_deg);
        xs.push(x);
        ys.push(y);
        hs.push(f.gps.heading_rad);
    }
    assert_eq!(xs.len(), 2001);
    for (name, v, sigma) in [
        ("x", &xs, g.position_std_m),
        ("y", &ys, g.position_std_m),
        ("heading", &hs, g.heading_std_rad),
    ] {
        let (m, s) = std_dev(v);
        assert!((s / sigma - 1.0).abs() < 0.1, "{name}: σ {s} vs {sigma}");
        // The truth is 0: the mean is within 4 standard errors.
        assert!(
            m.abs() < 4.0 * sigma / (v.len() as f64).sqrt(),
            "{name}: mean {m}"
        );
    }
    // Wheel speed and IMU noise likewise (truth 0 at rest).
    let ws: Vec<f64> = fs
        .iter()
        .flat_map(|f| f.wheel().iter().map(|w| w.speed_mps))
        .collect();
    let (_, s) = std_dev(&ws);
    assert!((s / l.params.sensors.wheel_speed.std_mps - 1.0).abs() < 0.1);
    let yr: Vec<f64> = fs
        .iter()
        .flat_map(|f| f.imu().iter().map(|w| w.yaw_rate_radps))
        .collect();
    let (_, s) = std_dev(&yr);
    assert!((s / l.params.sensors.imu.yaw_rate_std_radps - 1.0).abs() < 0.1);
}

fn check_rates(l: &config::Loaded, expect: [usize; 4]) {
    let period = l.params.controller.period_ns();
    let ticks = (10e9 / period as f64) as usize; // 10 s
    let fs = frames(l, ticks);
    let mut counts = [0usize; 4];
    for f in &fs {
        let lo = (f.tick * period).saturating_sub(period);
        let hi = f.tick * period;
        let in_period = |t: u64| (f.tick == 0 && t == 0) || (t > lo && t <= hi);
        if f.gps.valid {
            counts[0] += 1;
            assert!(in_period(f.gps.t_ns));
        }
        counts[1] += f.wheel().len();
        counts[2] += f.imu().len();
        if f.radar.valid {
            counts[3] += 1;
            assert!(in_period(f.radar.t_ns));
        }
        assert!(f.wheel().iter().all(|s| in_period(s.t_ns)));
        assert!(f.imu().iter().all(|s| in_period(s.t_ns)));
        assert!(f.imu().windows(2).all(|w| w[0].t_ns < w[1].t_ns));
        assert_eq!(f.header.sim_time_ns, hi);
    }
    // Samples at 0, P, 2P, ... ≤ 10 s.
    assert_eq!(counts, expect);
}

#[test]
fn sensor_rates_give_the_configured_number_of_samples() {
    // Defaults: GPS 10 Hz, wheel 100 Hz, IMU 100 Hz, radar 20 Hz; 10 s plus the sample at 0.
    check_rates(&common::scenario(""), [101, 1001, 1001, 201]);
    // Periods that are not multiples of the 1 ms sub-step (interpolated samples), and another
    // control rate.
    let l = common::scenario(
        "[sensors.imu]\nrate_hz = 30.0\n[sensors.gps]\nrate_hz = 7.0\n[sensors.radar]\nrate_hz = 13.0\n[controller]\nrate_hz = 25.0\n",
    );
    // Samples n·P ≤ 10 s after the one at 0: IMU P = 33333333 ns → 300; GPS P = 142857143 ns
    // → 69 (70 P is 10 ns past 10 s); radar P = 76923077 ns → 129 (130 P is 10 ns past).
    check_rates(&l, [70, 1001, 301, 130]);
}

#[test]
fn too_many_samples_per_period_is_an_init_error() {
    let l = common::scenario("[sensors.imu]\nrate_hz = 1000.0\n");
    match Plant::new(&l.scenario, &l.params) {
        Err(PlantInitError::SensorRate {
            sensor,
            per_period,
            capacity,
        }) => {
            assert_eq!(
                (sensor, per_period, capacity),
                ("sensors.imu.rate_hz", 20, 8)
            );
        }
        other => panic!("{other:?}"),
    }
    let l = common::scenario("[sensors.gps]\nrate_hz = 60.0\n");
    assert!(matches!(
        Plant::new(&l.scenario, &l.params),
        Err(PlantInitError::SensorRate { .. })
    ));
}

#[test]
fn faults_dropout_jump_nan_and_clutter() {
    let text = format!(
        "{}{}",
        common::NO_NOISE,
        r#"
[sensors.faults]
gps_dropout_start_s = 2.0
gps_dropout_duration_s = 1.0
gps_jump_at_s = 5.0
gps_jump_m = 10.0
nan_at_s = 4.0
radar_clutter_probability = 1.0
"#
    );
    let l = common::scenario(&text);
    let frame = l.scenario.map.frame();
    let fs = frames(&l, 400); // 8 s
    let mut jumps = 0;
    let mut nan_gps = 0;
    for f in fs.iter().filter(|f| f.gps.valid) {
        let t = f.gps.t_ns as f64 * 1e-9;
        assert!(!(2.0..3.0).contains(&t), "fix in the dropout at {t}");
        if f.gps.lat_deg.is_nan() {
            nan_gps += 1;
            assert_eq!(f.gps.t_ns, 4_000_000_000);
            assert!(f.gps.lon_deg.is_nan() && f.gps.heading_rad.is_nan());
            continue;
        }
        let (x, _) = frame.to_local(f.gps.lat_deg, f.gps.lon_deg);
        if (x - 10.0).abs() < 1e-6 {
            jumps += 1;
            assert_eq!(f.gps.t_ns, 5_000_000_000);
        } else {
            assert!(x.abs() < 1e-6);
        }
    }
    assert_eq!((jumps, nan_gps), (1, 1));
    let fixes = fs.iter().filter(|f| f.gps.valid).count();
    assert_eq!(fixes, 81 - 10, "10 fixes lost in the dropout");

    let nan_imu: Vec<u64> = fs
        .iter()
        .flat_map(|f| f.imu().iter())
        .filter(|s| s.yaw_rate_radps.is_nan())
        .map(|s| {
            assert!(s.accel_long_mps2.is_nan() && s.accel_lat_mps2.is_nan());
            s.t_ns
        })
        .collect();
    assert_eq!(nan_imu, vec![4_000_000_000]);
    let nan_wheel = fs
        .iter()
        .flat_map(|f| f.wheel().iter())
        .filter(|s| s.speed_mps.is_nan())
        .count();
    assert_eq!(nan_wheel, 1);

    // No obstacles: every scan holds exactly the clutter detection, inside range and view,
    // except the NaN scan at 4 s.
    let half_fov = 0.5 * l.params.sensors.radar.fov_rad;
    let mut nan_radar = 0;
    for f in fs.iter().filter(|f| f.radar.valid) {
        assert_eq!(f.radar.count, 1);
        let d = f.radar.detections[0];
        if d.range_m.is_nan() {
            nan_radar += 1;
            assert!(d.bearing_rad.is_nan() && d.radius_m.is_nan() && d.range_rate_mps.is_nan());
            continue;
        }
        assert!(d.range_m > 0.5 && d.range_m <= l.params.sensors.radar.range_m);
        assert!(d.bearing_rad.abs() <= half_fov);
    }
    assert_eq!(nan_radar, 1);
}

#[test]
fn nan_in_an_empty_radar_scan() {
    let l = common::scenario("[sensors.faults]\nnan_at_s = 1.0\n");
    let fs = frames(&l, 100);
    let scans: Vec<_> = fs.iter().filter(|f| f.radar.count > 0).collect();
    assert_eq!(scans.len(), 1);
    assert_eq!(scans[0].radar.t_ns, 1_000_000_000);
    assert!(scans[0].radar.detections[0].range_m.is_nan());
}

#[test]
fn noise_free_samples_equal_the_truth_while_turning() {
    let mut l = common::scenario(common::NO_NOISE);
    l.scenario.start.speed = 6.0;
    let frame = l.scenario.map.frame();
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let cmd = ipc_types::Actuation {
        vref_mps: 7.0,
        brake_demand_mps2: 0.3,
        curvature_demand_1pm: 0.04,
        ..Default::default()
    };
    let u = p.model().clamp_inputs(&plant_sim::Inputs {
        vref: 7.0,
        brake_demand: 0.3,
        curvature_demand: 0.04,
        ..Default::default()
    });
    let mut f = SensorFrame::default();
    let mut checked = [0; 4];
    for _ in 0..400 {
        p.advance(Some(&cmd), &mut f);
        let s = *p.state();
        let t = f.header.sim_time_ns;
        // Samples taken exactly at the tick's end see the state the plant ends the tick in.
        if f.gps.valid && f.gps.t_ns == t {
            let (x, y) = frame.to_local(f.gps.lat_deg, f.gps.lon_deg);
            assert!((x - s.x).abs() < 1e-6 && (y - s.y).abs() < 1e-6);
            assert!(ipc_types::geometry::wrap_angle(f.gps.heading_rad - s.psi).abs() < 1e-12);
            checked[0] += 1;
        }
        if let Some(w) = f.wheel().last().filter(|w| w.t_ns == t) {
            assert_eq!(w.speed_mps, s.v);
            checked[1] += 1;
        }
        if let Some(i) = f.imu().last().filter(|i| i.t_ns == t) {
            assert!((i.yaw_rate_radps - s.v * s.c).abs() < 1e-12);
            assert!((i.accel_lat_mps2 - s.v * s.v * s.c).abs() < 1e-12);
            let a = p.model().longitudinal_accel(&s, &u);
            assert!((i.accel_long_mps2 - a).abs() < 1e-12);
            checked[2] += 1;
        }
        if f.radar.valid {
            checked[3] += 1;
        }
    }
    assert_eq!(checked, [80, 400, 400, 160]);
    // And the truck did turn: heading changed by ∫ v c dt.
    assert!(p.state().psi.abs() > 0.5);
}
