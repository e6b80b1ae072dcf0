//! The truck model of 2.3 against closed-form answers.

mod common;

use ipc_types::TruckState;
use plant_sim::{Inputs, Powertrain, TruckModel};

const H: f64 = 1e-3;

fn run(m: &TruckModel, x: &mut TruckState, u: &Inputs, seconds: f64) {
    let n = (seconds / H).round() as usize;
    for _ in 0..n {
        *x = m.rk4_step(x, u, H);
    }
}

fn cruise(vref: f64) -> Inputs {
    Inputs {
        vref,
        ..Default::default()
    }
}

/// Resistance per mass that the powertrain must supply at steady speed `v > 0` (2.2)–(2.4).
fn resistance(p: &config::VehicleParams, v: f64) -> f64 {
    let air = 0.5 * p.c_w * p.front_area_m2 * p.air_density_kgpm3 / p.mass_kg;
    p.c_r1 + p.c_r2 * v * v + air * v * v + p.gravity_mps2 * p.road_slope_rad.sin()
}

#[test]
fn steady_speed_equals_vref_on_a_flat_road() {
    let p = common::vehicle("c_r2 = 0.0002");
    let m = TruckModel::new(&p);
    let mut x = TruckState::default();
    run(&m, &mut x, &cruise(10.0), 200.0);
    assert!((x.v - 10.0).abs() < 1e-6, "v = {}", x.v);
    // The integral holds exactly the resistance: K_i e_i = F_res / m.
    let e_ss = resistance(&p, 10.0) / p.k_i;
    assert!(
        (x.e_i - e_ss).abs() < 1e-4 * e_ss,
        "e_i {} vs {}",
        x.e_i,
        e_ss
    );

    // Without the integral the proportional loop keeps the offset F_res / (m K_p).
    let p0 = common::vehicle("c_r2 = 0.0002\nk_i = 0.0");
    let m0 = TruckModel::new(&p0);
    let mut x0 = TruckState::default();
    run(&m0, &mut x0, &cruise(10.0), 200.0);
    let offset = 10.0 - x0.v;
    let expect = resistance(&p0, x0.v) / p0.k_p;
    assert!(
        (offset - expect).abs() < 1e-6,
        "offset {offset} vs {expect}"
    );
}

#[test]
fn brake_force_reaches_63_percent_after_t_b() {
    let p = common::vehicle("");
    let m = TruckModel::new(&p);
    for v0 in [0.0, 8.0] {
        let mut x = TruckState {
            v: v0,
            ..Default::default()
        };
        let u = Inputs {
            vref: v0,
            brake_demand: 3.0,
            ..Default::default()
        };
        run(&m, &mut x, &u, p.t_b_s);
        let frac = x.f_brake / p.mass_kg / 3.0;
        let expect = 1.0 - (-1.0f64).exp();
        assert!((frac - expect).abs() < 1e-9, "v0 {v0}: {frac} vs {expect}");
    }
}

#[test]
fn curvature_reaches_63_percent_after_t_steer_and_respects_the_rate_limit() {
    let p = common::vehicle("");
    let m = TruckModel::new(&p);
    let c_d = 0.05; // initial rate c_d / T_steer = 0.167 < max_curvature_rate
    assert!(c_d / p.t_steer_s < p.max_curvature_rate_1pms);
    let mut x = TruckState::default();
    let u = Inputs {
        curvature_demand: c_d,
        ..Default::default()
    };
    run(&m, &mut x, &u, p.t_steer_s);
    let frac = x.c / c_d;
    let expect = 1.0 - (-1.0f64).exp();
    assert!((frac - expect).abs() < 1e-9, "{frac} vs {expect}");

    // A large step is rate-limited: c grows linearly at max_curvature_rate at first, and a
    // demand beyond max_curvature is clamped.
    let mut x = TruckState::default();
    let u = Inputs {
        curvature_demand: 1.0,
        ..Default::default()
    };
    run(&m, &mut x, &u, 0.1);
    assert!(
        (x.c - 0.1 * p.max_curvature_rate_1pms).abs() < 1e-12,
        "c {}",
        x.c
    );
    run(&m, &mut x, &u, 20.0);
    assert!((x.c - p.max_curvature_1pm).abs() < 1e-9, "c {}", x.c);
}

#[test]
fn constant_curvature_drives_a_circle_of_radius_one_over_c() {
    let p = common::vehicle("");
    let m = TruckModel::new(&p);
    let (c, v) = (0.05, 5.0);
    let mut x = TruckState {
        v,
        c,
        e_i: resistance(&p, v) / p.k_i,
        ..Default::default()
    };
    let u = Inputs {
        vref: v,
        curvature_demand: c,
        ..Default::default()
    };
    let (cx, cy, r) = (0.0, 1.0 / c, 1.0 / c);
    let lap = 2.0 * std::f64::consts::PI * r / v;
    let n = (lap / H).round() as usize;
    let mut worst = 0.0f64;
    for _ in 0..n {
        x = m.rk4_step(&x, &u, H);
        worst = worst.max(((x.x - cx).hypot(x.y - cy) - r).abs());
    }
    assert!(worst < 1e-6, "radius error {worst}");
    // Back at the start after one lap (time rounded to the step).
    assert!(x.x.hypot(x.y) < v * H, "end ({}, {})", x.x, x.y);
    assert!((x.v - v).abs() < 1e-9);
}

#[test]
fn coasting_truck_decelerates_as_2_1_to_2_4_say() {
    for (slope, c_r2) in [(0.0f64, 0.0f64), (0.02, 1e-4), (-0.005, 3e-4)] {
        let p = common::vehicle(&format!("road_slope_rad = {slope}\nc_r2 = {c_r2}"));
        let m = TruckModel::new(&p);
        let coast = Inputs {
            powertrain: Powertrain::Coast,
            ..Default::default()
        };
        let air = 0.5 * p.c_w * p.front_area_m2 * p.air_density_kgpm3 / p.mass_kg;
        for v in [1.0, 5.0, 12.0, 20.0] {
            let x = TruckState {
                v,
                e_i: 3.0,
                ..Default::default()
            };
            let a = m.derivative(&x, &coast).v;
            let expect = -(p.c_r1 + p.c_r2 * v * v) - air * v * v - p.gravity_mps2 * slope.sin();
            assert!(
                (a - expect).abs() < 1e-12,
                "slope {slope} v {v}: {a} vs {expect}"
            );
            assert!((m.coasting_accel(v) - expect).abs() < 1e-12);
            assert_eq!(m.derivative(&x, &coast).e_i, 0.0, "integrator frozen");
        }
        // Integrated: v̇ = −a0 − k v² has v(t) = √(a0/k) tan(atan(v0 √(k/a0)) − √(a0 k) t).
        let a0 = p.c_r1 + p.gravity_mps2 * slope.sin();
        let k = p.c_r2 + air;
        let (v0, t) = (20.0, 10.0);
        let mut x = TruckState {
            v: v0,
            ..Default::default()
        };
        run(&m, &mut x, &coast, t);
        let closed = (a0 / k).sqrt() * ((v0 * (k / a0).sqrt()).atan() - (a0 * k).sqrt() * t).tan();
        assert!(
            (x.v - closed).abs() < 1e-9,
            "slope {slope}: {} vs {closed}",
            x.v
        );
    }
}

#[test]
fn backward_euler_and_rk4_agree_at_small_h() {
    let p = common::vehicle("c_r2 = 0.0001\nroad_slope_rad = 0.01");
    let m = TruckModel::new(&p);
    // A smooth point: moving, cruise controller unsaturated, brake and steering in transit.
    let x = TruckState {
        x: 3.0,
        y: -2.0,
        v: 10.0,
        psi: 0.4,
        c: 0.02,
        e_i: 2.0,
        f_brake: 500.0,
    };
    let u = Inputs {
        vref: 11.0,
        brake_demand: 0.2,
        curvature_demand: 0.04,
        ..Default::default()
    };
    let scale = [1.0, 1.0, 1.0, 1.0, 0.01, 1.0, p.mass_kg];
    let diff = |h: f64| {
        let a = m.rk4_step(&x, &u, h);
        let (b, st) = m.backward_euler_step(&x, &u, h);
        assert!(st.converged, "Newton did not converge at h = {h}: {st:?}");
        let av = [a.x, a.y, a.v, a.psi, a.c, a.e_i, a.f_brake];
        let bv = [b.x, b.y, b.v, b.psi, b.c, b.e_i, b.f_brake];
        (0..7)
            .map(|i| ((av[i] - bv[i]) / scale[i]).abs())
            .fold(0.0, f64::max)
    };
    let d = [diff(0.02), diff(0.01), diff(0.005), diff(0.0025)];
    eprintln!("max scaled |BE - RK4| after one step, h = 20, 10, 5, 2.5 ms: {d:?}");
    for w in d.windows(2) {
        let ratio = w[0] / w[1];
        assert!((3.6..4.4).contains(&ratio), "not O(h²): {d:?}");
    }
    assert!(d[3] < 1e-3, "{d:?}");
}

#[test]
fn stopped_truck_with_zero_vref_stays_stopped() {
    let p = common::vehicle("");
    let m = TruckModel::new(&p);
    // Decelerate from 5 m/s with vRef = 0 (engine braking and rolling resistance only): the
    // speed reaches exactly 0 and never goes negative.
    let mut x = TruckState {
        v: 5.0,
        e_i: resistance(&p, 5.0) / p.k_i,
        ..Default::default()
    };
    let u = cruise(0.0);
    let mut stopped_at = None;
    for i in 0..60_000 {
        x = m.rk4_step(&x, &u, H);
        assert!(x.v >= 0.0, "reversed at step {i}: {}", x.v);
        if x.v == 0.0 && stopped_at.is_none() {
            stopped_at = Some(i);
        }
        if stopped_at.is_some() {
            assert_eq!(x.v, 0.0, "moved again at step {i}");
        }
    }
    assert!(stopped_at.is_some());
    let at_rest = x;
    // With a wound-up integrator of either sign it still stays put.
    for e_i in [-30.0, 30.0] {
        let mut y = TruckState { e_i, ..at_rest };
        run(&m, &mut y, &u, 10.0);
        assert_eq!((y.v, y.x, y.y), (0.0, at_rest.x, at_rest.y), "e_i {e_i}");
    }
}

#[test]
fn slope_rolls_back_without_brake_and_holds_with_it() {
    let slope: f64 = 0.05; // g sin α = 0.49 m/s² > c_r1
    let p = common::vehicle(&format!("road_slope_rad = {slope}"));
    let m = TruckModel::new(&p);
    let g_sin = p.gravity_mps2 * slope.sin();
    let held = Inputs {
        brake_demand: g_sin, // the brake (plus rolling resistance) holds the truck
        ..Default::default()
    };
    let mut x = TruckState {
        f_brake: g_sin * p.mass_kg,
        ..Default::default()
    };
    run(&m, &mut x, &held, 20.0);
    assert_eq!(x.v, 0.0);
    // Brake released: rolls back downhill at (c_r1 − g sin α) at first.
    let a = m.derivative(&TruckState::default(), &cruise(0.0)).v;
    assert!((a - (p.c_r1 - g_sin)).abs() < 1e-12, "a {a}");
    let mut y = TruckState::default();
    run(&m, &mut y, &cruise(0.0), 2.0);
    assert!(y.v < -0.1, "v {}", y.v);
}

#[test]
fn negative_vref_stops_then_reverses_and_speed_stays_in_range() {
    let p = common::vehicle("");
    let m = TruckModel::new(&p);
    let mut x = TruckState {
        v: 3.0,
        ..Default::default()
    };
    run(&m, &mut x, &cruise(-2.0), 120.0);
    assert!((x.v + 2.0).abs() < 1e-6, "v {}", x.v);
    // Asking for more than the limits gives the limits.
    run(&m, &mut x, &cruise(-10.0), 60.0);
    assert!((x.v - p.min_speed_mps).abs() < 1e-9, "v {}", x.v);
    let mut y = TruckState::default();
    run(&m, &mut y, &cruise(40.0), 300.0);
    assert!(
        (y.v - p.max_speed_mps).abs() < 1e-9 && y.v <= p.max_speed_mps,
        "v {}",
        y.v
    );
}
