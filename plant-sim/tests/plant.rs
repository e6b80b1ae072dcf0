//! The per-tick plant API: determinism, outcomes, dense clearance checks, controlled stop.

mod common;

use ipc_types::{Actuation, Outcome, SensorFrame, Truth};
use plant_sim::{Plant, PlantInitError};
use std::f64::consts::FRAC_1_SQRT_2;

fn cmd(vref: f64, brake: f64, curvature: f64) -> Actuation {
    Actuation {
        vref_mps: vref,
        brake_demand_mps2: brake,
        curvature_demand_1pm: curvature,
        ..Default::default()
    }
}

const BUSY: &str = r#"
[sensors.faults]
radar_clutter_probability = 0.3

[[static_obstacle]]
x = 60.0
y = 15.0
radius = 3.0

[[moving_obstacle]]
x = 40.0
y = -20.0
heading = 1.2
speed = 2.0
radius = 1.0
model = "coordinated_turn"
turn_rate = 0.05

[[moving_obstacle]]
x = 70.0
y = 0.0
heading = 3.0
speed = 1.0
radius = 1.0
model = "constant_velocity"
start_time_s = 3.0
"#;

/// Every frame and truth of a 10 s scripted run, as postcard bytes.
fn record(seed: u64) -> Vec<u8> {
    let mut l = common::scenario(BUSY);
    l.scenario.seed = seed;
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    let mut t = Truth::default();
    let mut log = Vec::new();
    p.initial_frame(&mut f);
    log.extend(postcard::to_stdvec(&f).unwrap());
    for k in 0..500u64 {
        let c = cmd(5.0, 0.0, 0.03 * (k as f64 * 0.01).sin());
        // Every 50th command is missing.
        let out = p.advance((k % 50 != 49).then_some(&c), &mut f);
        assert_eq!(out, Outcome::Running);
        p.fill_truth(&mut t);
        log.extend(postcard::to_stdvec(&f).unwrap());
        log.extend(postcard::to_stdvec(&t).unwrap());
    }
    assert!(p.sensor_stats().clutter_detections > 10);
    log
}

#[test]
fn same_seed_is_bit_identical_and_another_seed_differs() {
    let a = record(7);
    let b = record(7);
    assert!(a == b, "same seed, different bytes");
    let c = record(8);
    assert_eq!(a.len(), c.len());
    assert!(a != c, "different seed, same bytes");
}

#[test]
fn straight_drive_path_length_time_and_frames() {
    let l = common::scenario("");
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    assert_eq!((p.period_ns(), p.substeps()), (20_000_000, 20));
    let mut f = SensorFrame::default();
    p.initial_frame(&mut f);
    assert_eq!((f.tick, f.header.sim_time_ns), (0, 0));
    let c = cmd(8.0, 0.0, 0.0);
    for k in 1..=3000u64 {
        p.advance(Some(&c), &mut f);
        assert_eq!((f.tick, f.header.seq, p.tick()), (k, k, k));
        assert_eq!(f.header.sim_time_ns, k * 20_000_000);
    }
    let s = *p.state();
    assert!((s.v - 8.0).abs() < 1e-2, "v {}", s.v);
    assert!(s.y == 0.0 && s.psi == 0.0);
    assert!(
        (p.path_length_m() - s.x).abs() < 1e-9,
        "{} vs {}",
        p.path_length_m(),
        s.x
    );
    let mut t = Truth::default();
    p.fill_truth(&mut t);
    assert_eq!(t.truck, s);
    assert_eq!(
        (t.tick, t.outcome, t.stale_commands),
        (3000, Outcome::Running, 0)
    );
    assert_eq!(t.min_clearance_m, f64::INFINITY);
}

#[test]
fn driving_into_an_obstacle_is_a_collision() {
    let l = common::scenario("[[static_obstacle]]\nx = 30.0\ny = 0.0\nradius = 2.0\n");
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    let c = cmd(6.0, 0.0, 0.0);
    let mut ticks = 0;
    let out = loop {
        let o = p.advance(Some(&c), &mut f);
        ticks += 1;
        if o != Outcome::Running || ticks > 2000 {
            break o;
        }
    };
    assert_eq!(out, Outcome::Collision);
    assert!(f.end_of_run);
    assert_eq!(p.collisions(), 1);
    assert!(p.min_clearance_m() < 0.0);
    assert_eq!(p.min_clearance_static_m(), p.min_clearance_m());
    assert_eq!(p.min_clearance_moving_m(), f64::INFINITY);
    // The bumper (4.6 m ahead) touched the circle (starts at 28 m) within the last tick.
    let x = p.state().x;
    assert!(
        x + 4.6 >= 28.0 && x + 4.6 - 28.0 < 6.0 * 0.02 + 1e-9,
        "x {x}"
    );
    // Latched.
    assert_eq!(p.advance(Some(&c), &mut f), Outcome::Collision);
}

/// Runs `c` until the outcome is latched (at most 2000 ticks).
fn run_until_end(p: &mut Plant, c: &Actuation) -> Outcome {
    let mut f = SensorFrame::default();
    for _ in 0..2000 {
        let o = p.advance(Some(c), &mut f);
        if o != Outcome::Running {
            return o;
        }
    }
    Outcome::Running
}

#[test]
fn a_moving_obstacle_running_into_a_standing_truck_is_not_at_fault() {
    // The truck holds still with the brake on; a 3 m/s crosser comes at its front head-on and
    // touches the bumper (4.6 m ahead) at about 4.8 s.
    let l = common::scenario(
        "[[moving_obstacle]]\nx = 20.0\ny = 0.0\nheading = 3.141592653589793\nspeed = 3.0\nradius = 1.0\nmodel = \"constant_velocity\"\n",
    );
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    assert_eq!(
        run_until_end(&mut p, &cmd(0.0, 2.0, 0.0)),
        Outcome::Collision
    );
    assert_eq!((p.collisions(), p.collisions_at_fault()), (1, 0));
    assert!(p.state().v.abs() <= ipc_types::STANDSTILL_SPEED_MPS);
    let mut t = Truth::default();
    p.fill_truth(&mut t);
    assert_eq!((t.collisions, t.collisions_at_fault), (1, 0));
}

#[test]
fn driving_into_a_static_obstacle_is_at_fault() {
    let l = common::scenario("[[static_obstacle]]\nx = 30.0\ny = 0.0\nradius = 2.0\n");
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    assert_eq!(
        run_until_end(&mut p, &cmd(6.0, 0.0, 0.0)),
        Outcome::Collision
    );
    assert_eq!((p.collisions(), p.collisions_at_fault()), (1, 1));
    let mut t = Truth::default();
    p.fill_truth(&mut t);
    assert_eq!((t.collisions, t.collisions_at_fault), (1, 1));
}

#[test]
fn hitting_a_moving_obstacle_while_driving_is_at_fault() {
    // The same crosser as above, but the truck drives at it.
    let l = common::scenario(
        "[[moving_obstacle]]\nx = 40.0\ny = 0.0\nheading = 3.141592653589793\nspeed = 3.0\nradius = 1.0\nmodel = \"constant_velocity\"\n",
    );
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    assert_eq!(
        run_until_end(&mut p, &cmd(5.0, 0.0, 0.0)),
        Outcome::Collision
    );
    assert!(p.state().v > 1.0, "v {}", p.state().v);
    assert_eq!((p.collisions(), p.collisions_at_fault()), (1, 1));
}

#[test]
fn a_truck_stopped_for_less_than_half_a_second_is_at_fault() {
    // The truck stands still until the crosser is 0.3 s from its bumper, then creeps off and
    // stops again 0.2 s before the contact: it has not stood still for 0.5 s.
    let l = common::scenario(
        "[[moving_obstacle]]\nx = 20.0\ny = 0.0\nheading = 3.141592653589793\nspeed = 3.0\nradius = 1.0\nmodel = \"constant_velocity\"\n",
    );
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    // Hold still for 4.0 s, then a short push with brake 0 (v rises above 0.1 m/s).
    for _ in 0..200 {
        assert_eq!(
            p.advance(Some(&cmd(0.0, 2.0, 0.0)), &mut f),
            Outcome::Running
        );
    }
    let mut out = Outcome::Running;
    let mut moved = false;
    for _ in 0..100 {
        let c = if p.state().v > 0.15 {
            moved = true;
            cmd(0.0, 6.0, 0.0)
        } else if moved {
            cmd(0.0, 6.0, 0.0)
        } else {
            cmd(3.0, 0.0, 0.0)
        };
        out = p.advance(Some(&c), &mut f);
        if out != Outcome::Running {
            break;
        }
    }
    assert!(moved);
    assert_eq!(out, Outcome::Collision);
    // Standing at the contact, but not for long enough.
    assert!(
        p.state().v.abs() <= ipc_types::STANDSTILL_SPEED_MPS,
        "v {}",
        p.state().v
    );
    assert_eq!((p.collisions(), p.collisions_at_fault()), (1, 1));
}

#[test]
fn clearance_is_checked_at_every_sub_step() {
    // The truck stands still; a small obstacle passes its front-left corner (4.6, 1.275) on a
    // 45° line at distance D from it, closest at t* = 1.0105 s (between two control ticks).
    let (dist, r, v, t_star) = (0.5, 0.3, 10.0, 1.0105);
    let s0 = -v * t_star;
    let cx = 4.6 + dist * FRAC_1_SQRT_2 + s0 * FRAC_1_SQRT_2;
    let cy = 1.275 + dist * FRAC_1_SQRT_2 - s0 * FRAC_1_SQRT_2;
    let l = common::scenario(&format!(
        "[[moving_obstacle]]\nx = {cx}\ny = {cy}\nheading = {}\nspeed = {v}\nradius = {r}\nmodel = \"constant_velocity\"\n",
        -std::f64::consts::FRAC_PI_4
    ));
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    for _ in 0..150 {
        assert_eq!(p.advance(None, &mut f), Outcome::Running);
    }
    // Sampled every 1 ms the error is ≤ (v·0.5 ms)² / (2 D) ≈ 2.5e-5 m; sampled only at the
    // control ticks it would be ≈ (v·9.5 ms)² / (2 D) ≈ 9e-3 m.
    let expect = dist - r;
    assert!(
        (p.min_clearance_m() - expect).abs() < 1e-4,
        "{} vs {expect}",
        p.min_clearance_m()
    );
    assert_eq!(p.min_clearance_moving_m(), p.min_clearance_m());
    assert_eq!(p.min_clearance_static_m(), f64::INFINITY);
    let mut t = Truth::default();
    p.fill_truth(&mut t);
    assert_eq!(
        (t.min_clearance_static_m, t.min_clearance_moving_m),
        (f64::INFINITY, p.min_clearance_m())
    );
    assert_eq!(p.collisions(), 0);
}

#[test]
fn goal_reached_when_within_tolerance_and_stopped() {
    let l = common::scenario_with("duration_s = 100.0", "x = 30.0\ny = 0.0\nheading = 0.0", "");
    let tol = l.params.controller.goal.clone();
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    let out = loop {
        let s = *p.state();
        // A simple stop-at-the-goal law: proportional speed profile, brake on overspeed.
        let vref = (0.5 * (30.0 - s.x)).clamp(0.0, 4.0);
        let c = cmd(vref, (2.0 * (s.v - vref)).clamp(0.0, 3.0), 0.0);
        let o = p.advance(Some(&c), &mut f);
        if o != Outcome::Running {
            break o;
        }
    };
    assert_eq!(out, Outcome::GoalReached, "{:?}", p.state());
    let e = p.goal_error();
    assert!(e.position_m <= tol.position_m && e.speed_mps < tol.speed_mps);
    assert!(p.sim_time_ns() < 100_000_000_000);
}

#[test]
fn timeout_at_duration() {
    let l = common::scenario_with("duration_s = 1.0", "x = 30.0\ny = 0.0\nheading = 0.0", "");
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    for _ in 0..49 {
        assert_eq!(p.advance(None, &mut f), Outcome::Running);
    }
    assert_eq!(p.advance(None, &mut f), Outcome::Timeout);
    assert!(f.end_of_run);
    assert_eq!(p.sim_time_ns(), 1_000_000_000);
}

#[test]
fn missing_commands_bring_the_truck_to_a_controlled_stop() {
    let mut l = common::scenario("");
    l.scenario.start.speed = 10.0;
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    // Cruising at 10 m/s with a gentle left curve, then the commands stop arriving.
    let c = cmd(10.0, 0.0, 0.01);
    for _ in 0..100 {
        p.advance(Some(&c), &mut f);
    }
    assert!(
        (p.state().v - 10.0).abs() < 0.05,
        "start cruising {}",
        p.state().v
    );
    let c_before = p.state().c;
    let mut last_v = p.state().v;
    let mut stop_tick = None;
    for k in 0..500 {
        p.advance(None, &mut f);
        let s = *p.state();
        assert!(s.v <= last_v + 1e-12, "speed rose at tick {k}");
        assert!(s.v >= 0.0);
        // The last demand (0.01) is held: c keeps converging to it, never away.
        assert!(
            (s.c - 0.01).abs() <= (c_before - 0.01).abs() + 1e-15,
            "curvature held"
        );
        last_v = s.v;
        if s.v == 0.0 && stop_tick.is_none() {
            stop_tick = Some(k);
        }
    }
    // vRef ramps at 2 m/s² and the brake adds 1.5 m/s²: 10 m/s are gone in about 3–5 s.
    let k = stop_tick.expect("stopped");
    assert!((100..=300).contains(&k), "stopped after {k} ticks");
    assert_eq!(p.stale_commands(), 500);
    // A non-finite command is a missing one too.
    p.advance(Some(&cmd(f64::NAN, 0.0, 0.0)), &mut f);
    assert_eq!((p.stale_commands(), p.state().v), (501, 0.0));
    // And a good command resumes driving.
    for _ in 0..100 {
        p.advance(Some(&cmd(3.0, 0.0, 0.0)), &mut f);
    }
    assert!(p.state().v > 1.0);
}

#[test]
fn sub_steps_must_divide_the_period_and_reach_200_hz() {
    let l = common::scenario("");
    for n in [0u32, 3, 7, 2] {
        assert!(
            matches!(
                Plant::with_substeps(&l.scenario, &l.params, n),
                Err(PlantInitError::Substeps { .. })
            ),
            "{n}"
        );
    }
    assert_eq!(
        Plant::with_substeps(&l.scenario, &l.params, 4)
            .unwrap()
            .substeps(),
        4
    );
    // A 30 Hz control rate does not give a whole number of ns; 40 Hz (25 ms) gives 25 × 1 ms.
    let l = common::scenario("[controller]\nrate_hz = 40.0\n");
    assert_eq!(Plant::new(&l.scenario, &l.params).unwrap().substeps(), 25);
    // Coarser sub-steps stay close to the 1 kHz reference over a tick sequence.
    let l = common::scenario("");
    let mut a = Plant::new(&l.scenario, &l.params).unwrap();
    let mut b = Plant::with_substeps(&l.scenario, &l.params, 4).unwrap();
    let mut f = SensorFrame::default();
    for _ in 0..500 {
        let c = cmd(6.0, 0.0, 0.05);
        a.advance(Some(&c), &mut f);
        b.advance(Some(&c), &mut f);
    }
    let (sa, sb) = (a.state(), b.state());
    assert!(
        (sa.x - sb.x).abs() < 1e-3 && (sa.y - sb.y).abs() < 1e-3,
        "{sa:?} {sb:?}"
    );
}

#[test]
fn straight_scenario_file_reaches_its_goal_with_a_simple_stop_law() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/straight.toml");
    let l = config::load_scenario(&path).unwrap();
    let g = l.scenario.goal;
    let mut p = Plant::new(&l.scenario, &l.params).unwrap();
    let mut f = SensorFrame::default();
    p.initial_frame(&mut f);
    let out = loop {
        let s = *p.state();
        let d = g.x - s.x;
        // Decelerate at 0.8 m/s² towards the goal: v = √(2 a d), brake on overspeed.
        let vref = (2.0 * 0.8 * d.max(0.0))
            .sqrt()
            .min(8.0)
            .min(0.5 * d.max(0.0));
        let c = cmd(vref, (2.0 * (s.v - vref)).clamp(0.0, 3.0), 0.0);
        let o = p.advance(Some(&c), &mut f);
        if o != Outcome::Running {
            break o;
        }
    };
    assert_eq!(out, Outcome::GoalReached, "{:?}", p.state());
    assert!(p.goal_error().position_m <= l.params.controller.goal.position_m);
    assert!((p.path_length_m() - p.state().x).abs() < 1e-9);
}
