//! Closed-loop tests of the low-level MPC against the test-only 7-state simulation.
//! Slow in debug builds (the controller crate is not optimised there): run with `--release`.
#![allow(clippy::needless_range_loop)]

mod mpc_common;
use mpc_common::*;
use std::f64::consts::FRAC_PI_2;

fn mpc_params(method: &str, extra: &str) -> config::Params {
    params(&format!(
        "[controller]\nkind = \"mpc\"\nmoving_obstacle_method = {method}\n{extra}"
    ))
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn tracks_a_straight_reference() {
    let p = mpc_params("\"auto\"", "");
    let path = straight_path(80.0, 8.0, 0.0);
    let st = run(&p, &path, &[], &[], (0.0, 0.5, 0.05, 0.0), 40.0);
    eprintln!("{st:?}");
    assert!(!st.non_finite);
    assert!(st.reached_end, "{st:?}");
    assert_eq!(st.stops + st.fallbacks, 0);
}

fn crossing(method: &str, from_left: bool) -> RunStats {
    let p = mpc_params(method, "");
    let path = straight_path(100.0, 8.0, 8.0);
    let (y0, h) = if from_left {
        (19.0, -FRAC_PI_2)
    } else {
        (-19.0, FRAC_PI_2)
    };
    let movers = [Mover {
        track: cv_track(7, 50.0, y0, h, 3.0, 1.0),
        start_s: 0.0,
    }];
    let st = run(&p, &path, &[], &movers, (0.0, 0.0, 0.0, 8.0), 40.0);
    eprintln!("method {method} left {from_left}: {st:?}");
    st
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn crossing_each_method() {
    for m in ["1", "2", "3", "4", "\"auto\""] {
        for left in [true, false] {
            let st = crossing(m, left);
            assert!(!st.non_finite);
            assert!(st.reached_end, "method {m}: {st:?}");
            assert!(st.min_clearance_m >= 1.0 - 0.05, "method {m}: {st:?}");
        }
    }
}

/// A path reversing `len` metres along −X (heading 0: the rear leads) at up to 2 m/s.
fn reverse_path(len: f64) -> ipc_types::PathMsg {
    let mut path = path_from(len, 2.0, 0.6, 0.0, |s| (-s, 0.0, 0.0, 0.0));
    for q in path.points[..path.count as usize].iter_mut() {
        q.speed = -q.speed;
    }
    path
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn tracks_a_reverse_reference_and_stops_at_its_end() {
    let p = mpc_params("\"auto\"", "");
    let path = reverse_path(40.0);
    let st = run(&p, &path, &[], &[], (0.0, 0.5, 0.05, 0.0), 40.0);
    eprintln!("{st:?}");
    assert!(!st.non_finite);
    assert!(st.reached_end, "{st:?}");
    assert_eq!(st.stops + st.fallbacks, 0);
    let (x, y, v) = (st.final_state[0], st.final_state[1], st.final_state[2]);
    assert!((x + 40.0).hypot(y) < 0.3 && v.abs() < 0.05, "{st:?}");
}

/// Reversing 40 m along −X (heading 0, so the rear leads) at 2 m/s while a crosser passes
/// 20 m behind the start: the truck's rear meets it about when it crosses.
fn reverse_crossing(method: &str, from_left: bool) -> RunStats {
    let p = mpc_params(method, "");
    let path = reverse_path(40.0);
    let (y0, h) = if from_left {
        (12.0, -FRAC_PI_2)
    } else {
        (-12.0, FRAC_PI_2)
    };
    let movers = [Mover {
        track: cv_track(7, -20.0, y0, h, 1.0, 1.0),
        start_s: 0.0,
    }];
    let st = run(&p, &path, &[], &movers, (0.0, 0.0, 0.0, 0.0), 60.0);
    eprintln!("reverse, method {method} left {from_left}: {st:?}");
    st
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn reversing_past_a_crosser_each_method_keeps_the_margin() {
    // Issue 19: the methods work with the rear as the leading edge.
    for m in ["1", "2", "3", "4", "\"auto\""] {
        for left in [true, false] {
            let st = reverse_crossing(m, left);
            assert!(!st.non_finite);
            assert!(st.reached_end, "method {m}: {st:?}");
            assert!(st.final_state[2].abs() < 0.2, "method {m}: {st:?}");
            assert!(st.min_clearance_m >= 1.0 - 0.05, "method {m}: {st:?}");
            let engaged = st.methods_seen.iter().any(|&b| b);
            assert!(engaged, "method {m}: no method engaged: {st:?}");
        }
    }
}

#[test]
#[ignore = "diagnostic trace: MPC_TRACE=1 cargo test --release --test mpc_closed_loop trace -- --ignored"]
fn trace_crossing() {
    let m = std::env::var("MPC_METHOD").unwrap_or("1".into());
    crossing(&m, true);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn tracks_a_curved_reference() {
    let p = mpc_params("\"auto\"", "");
    // Radius 25 m left arc (curvature 0.04 of the 0.17 limit) at 6 m/s.
    let path = curved_path(25.0, 35.0, 6.0);
    let st = run(&p, &path, &[], &[], (0.0, 0.0, 0.0, 0.0), 40.0);
    eprintln!("curved: {st:?}");
    assert!(st.reached_end, "{st:?}");
    assert!(st.max_lateral_m < 0.35 && st.rms_lateral_m < 0.15, "{st:?}");
    assert_eq!(st.stops + st.fallbacks, 0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn static_obstacles_beside_the_path_keep_the_margin() {
    let p = mpc_params("\"auto\"", "");
    let path = straight_path(90.0, 8.0, 0.0);
    // Physical clearance to the path's footprint: 4.0 - 1.0 - 1.275 = 1.725 m > margin 1.0.
    let statics = [(30.0, 4.0, 1.0), (50.0, -4.0, 1.0), (70.0, 4.2, 1.2)];
    let st = run(&p, &path, &statics, &[], (0.0, 0.0, 0.0, 0.0), 40.0);
    eprintln!("statics: {st:?}");
    assert!(st.reached_end && st.min_clearance_m >= 1.0, "{st:?}");
    assert!(st.max_lateral_m < 0.3, "{st:?}");
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn obstacle_on_the_path_is_avoided_around_it() {
    // A standing obstacle 1 m left of the path (the planner did not know it): the MPC steers
    // around it by its hyperplanes and keeps its own static margin (smaller than the planner's,
    // which re-plans with its full margin once the obstacle is in the map).
    let p = mpc_params("\"auto\"", "");
    let path = straight_path(90.0, 6.0, 0.0);
    let statics = [(45.0, 1.5, 1.0)];
    let st = run(&p, &path, &statics, &[], (0.0, 0.0, 0.0, 0.0), 45.0);
    eprintln!("on path: {st:?}");
    assert!(st.reached_end, "{st:?}");
    let margin = p.controller.mpc.static_margin_m;
    assert!(
        st.min_clearance_m >= margin - 0.05,
        "margin {margin}: {st:?}"
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn move_blocking_and_no_blocking_both_work() {
    let path = straight_path(90.0, 8.0, 0.0);
    let statics = [(30.0, 4.0, 1.0), (60.0, 1.8, 1.0)];
    for extra in ["", "[controller.mpc]\nmove_blocking = false"] {
        let p = mpc_params("\"auto\"", extra);
        let st = run(&p, &path, &statics, &[], (0.0, 0.0, 0.0, 0.0), 40.0);
        eprintln!("blocking {}: {st:?}", extra.is_empty());
        assert!(st.reached_end, "{extra}: {st:?}");
        let margin = p.controller.mpc.static_margin_m;
        assert!(st.min_clearance_m >= margin - 0.05, "{extra}: {st:?}");
        assert_eq!(st.fallbacks + st.stops, 0, "{extra}: {st:?}");
    }
}

#[test]
fn obstacle_appearing_5_m_ahead_at_15_mps_gives_a_controlled_stop() {
    let p = mpc_params("\"auto\"", "");
    let path = straight_path(200.0, 15.0, 15.0);
    // The truck passes x = 30 at t = 2 s; an obstacle appears then 5 m ahead of the bumper.
    let bumper = p.vehicle.length_m - p.vehicle.rear_overhang_m;
    let mover = Mover {
        track: cv_track(9, 30.0 + bumper + 5.0, 0.0, 0.0, 0.0, 1.0),
        start_s: 2.0,
    };
    let mut mpc = controller::mpc::LowLevelMpc::new(&p).unwrap();
    let mut out = controller::mpc::MpcOutput::default();
    let model = controller::mpc::model::TruckModel::new(&p.vehicle);
    let mut x = controller::mpc::model::State::from([0.0, 0.0, 15.0, 0.0, 0.0, 0.0, 0.0]);
    let map = ipc_types::MapSnapshot::default();
    let mut stopped_at = None;
    for tick in 0..400u64 {
        let t = tick as f64 * 0.02;
        let mut tracks = ipc_types::TrackList::default();
        if t >= mover.start_s {
            tracks.tracks[0] = mover.track;
            tracks.count = 1;
        }
        let est = ipc_types::EgoEstimate {
            pose: ipc_types::Pose {
                x: x[0],
                y: x[1],
                heading: x[3],
                speed: x[2],
            },
            curvature: x[4],
            ..Default::default()
        };
        let input = controller::mpc::MpcInput {
            estimate: est,
            path: &path,
            map: &map,
            tracks: &tracks,
            tick,
            time_s: t,
        };
        let st = mpc.step(&input, &mut out);
        let a = out.actuation;
        assert!(a.vref_mps.is_finite() && a.brake_demand_mps2.is_finite());
        assert!(a.curvature_demand_1pm.is_finite());
        assert!(
            a.brake_demand_mps2 >= 0.0 && a.brake_demand_mps2 <= p.vehicle.max_brake_demand_mps2
        );
        if t >= mover.start_s && stopped_at.is_none() {
            assert_eq!(st, controller::mpc::MpcStatus::ControlledStop, "t {t}");
            assert_eq!(out.stop_reason, controller::mpc::StopReason::Infeasible);
            assert_eq!(a.mode, ipc_types::ActuationMode::ControlledStop);
            assert_eq!(a.vref_mps, 0.0);
            stopped_at = Some(tick);
        }
        if t < mover.start_s {
            assert_eq!(st, controller::mpc::MpcStatus::Solved, "t {t}");
        }
        let u = controller::mpc::model::Input::from([
            a.vref_mps,
            a.curvature_demand_1pm,
            a.brake_demand_mps2,
        ]);
        x = model.integrate_plant(&x, &u, 0.02, 4);
    }
    assert!(stopped_at.is_some());
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(x[2].abs() < 0.2, "the truck comes to a stop: v = {}", x[2]);
}

/// Runs a scenario file of `scenarios/` in the test simulation, with a straight path
/// from start to goal (cruise 6 m/s, 0.6 m/s², as the scenarios assume of the planner).
fn run_scenario(name: &str, method_override: Option<&str>) -> RunStats {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    let mut l = config::load_scenario(&file).unwrap_or_else(|e| panic!("{e}"));
    if let Some(m) = method_override {
        l.params.controller.moving_obstacle_method = match m {
            "auto" => config::controller::MovingObstacleMethod::Auto,
            _ => unreachable!(),
        };
    }
    let sc = &l.scenario;
    let (dx, dy) = (sc.goal.x - sc.start.x, sc.goal.y - sc.start.y);
    let len = dx.hypot(dy);
    let h = dy.atan2(dx);
    let (x0, y0) = (sc.start.x, sc.start.y);
    let path = path_from(len, l.params.planner.cruise_speed_mps, 0.6, 0.0, move |s| {
        (x0 + s * h.cos(), y0 + s * h.sin(), h, 0.0)
    });
    let statics: Vec<(f64, f64, f64)> = sc
        .static_obstacles
        .iter()
        .map(|o| (o.x, o.y, o.radius))
        .collect();
    let movers: Vec<Mover> = sc
        .moving_obstacles
        .iter()
        .map(|m| Mover {
            track: ipc_types::Track {
                x: m.x,
                y: m.y,
                heading: m.heading,
                speed: m.speed,
                turn_rate: m.turn_rate,
                radius: m.radius,
                id: 1,
                model: match m.model {
                    config::ObstacleModel::ConstantPosition => {
                        ipc_types::MotionModel::ConstantPosition
                    }
                    config::ObstacleModel::ConstantVelocity => {
                        ipc_types::MotionModel::ConstantVelocity
                    }
                    config::ObstacleModel::CoordinatedTurn => {
                        ipc_types::MotionModel::CoordinatedTurn
                    }
                },
                ..Default::default()
            },
            start_s: m.start_time_s,
        })
        .collect();
    let st = run(
        &l.params,
        &path,
        &statics,
        &movers,
        (sc.start.x, sc.start.y, sc.start.heading, sc.start.speed),
        sc.duration_s,
    );
    let methods: Vec<usize> = (1..5).filter(|&m| st.methods_seen[m]).collect();
    eprintln!(
        "| {name} | {} | {} | {:.1} | {:.2} | {:.1} | {:.2} | {} | {:?} |",
        method_override.unwrap_or("file"),
        st.reached_end,
        st.time_to_end_s,
        st.min_clearance_m,
        st.max_brake,
        st.max_lat_accel,
        st.stops,
        methods
    );
    st
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn scenario_files_in_the_test_simulation() {
    let margin = 1.0;
    for name in [
        "crossing_left",
        "crossing_right",
        "oncoming",
        "cut_in",
        "method1",
        "method2",
        "method3",
        "method4",
    ] {
        for ov in [None, Some("auto")] {
            let st = run_scenario(name, ov);
            assert!(!st.non_finite, "{name}");
            assert!(st.reached_end, "{name} {ov:?}: {st:?}");
            assert!(st.min_clearance_m >= margin - 0.05, "{name} {ov:?}: {st:?}");
        }
    }
}

#[test]
#[ignore = "diagnostic trace: MPC_TRACE=1 MPC_SCENARIO=method1 cargo test --release --test mpc_closed_loop trace_scenario -- --ignored"]
fn trace_scenario() {
    run_scenario(
        &std::env::var("MPC_SCENARIO").unwrap_or("method1".into()),
        None,
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn noisy_estimates_do_not_cause_stops() {
    NOISE.with(|n| n.set((0.15, 0.01, 0.05)));
    let p = mpc_params("\"auto\"", "");
    let path = curved_path(25.0, 35.0, 6.0);
    let st = run(
        &p,
        &path,
        &[(45.0, 6.0, 1.0)],
        &[],
        (0.0, 0.0, 0.0, 0.0),
        40.0,
    );
    NOISE.with(|n| n.set((0.0, 0.0, 0.0)));
    eprintln!("noisy: {st:?}");
    assert!(st.reached_end, "{st:?}");
    assert_eq!(st.stops + st.fallbacks, 0, "{st:?}");
    assert!(st.rms_lateral_m < 0.3, "{st:?}");
}

#[test]
fn solver_failure_gives_the_shifted_plan_then_a_controlled_stop() {
    use controller::mpc::{MpcStatus, StopReason};
    let p = mpc_params("\"auto\"", "");
    let mut mpc = controller::mpc::LowLevelMpc::new(&p).unwrap();
    let mut out = controller::mpc::MpcOutput::default();
    let path = straight_path(100.0, 8.0, 8.0);
    let mut map = ipc_types::MapSnapshot::default();
    map.obstacles[0] = ipc_types::MapObstacle {
        x: 25.0,
        y: 2.0,
        radius: 1.0,
        id: 0,
        hits: 3,
    };
    map.count = 1;
    let tracks = ipc_types::TrackList::default();
    let mut seen = Vec::new();
    for tick in 0..40u64 {
        if tick == 20 {
            mpc.set_max_iterations(1);
        }
        let t = tick as f64 * 0.02;
        let est = ipc_types::EgoEstimate {
            pose: ipc_types::Pose {
                x: 8.0 * t,
                y: 0.0,
                heading: 0.0,
                speed: 8.0,
            },
            ..Default::default()
        };
        let input = controller::mpc::MpcInput {
            estimate: est,
            path: &path,
            map: &map,
            tracks: &tracks,
            tick,
            time_s: t,
        };
        let st = mpc.step(&input, &mut out);
        let a = out.actuation;
        assert!(a.vref_mps.is_finite() && a.brake_demand_mps2.is_finite());
        seen.push((st, out.stop_reason, a.mode));
    }
    assert!(seen[..20].iter().all(|s| s.0 == MpcStatus::Solved));
    let fallbacks = seen[20..]
        .iter()
        .filter(|s| s.0 == MpcStatus::Fallback)
        .count();
    assert_eq!(
        fallbacks, p.controller.mpc.fallback_max_ticks as usize,
        "{seen:?}"
    );
    assert!(seen[20..30]
        .iter()
        .all(|s| s.2 == ipc_types::ActuationMode::Fallback));
    assert!(seen[30..]
        .iter()
        .all(|s| s.0 == MpcStatus::ControlledStop && s.1 == StopReason::SolverFailure));
}

#[test]
fn non_finite_inputs_never_give_non_finite_commands() {
    use controller::mpc::{MpcStatus, StopReason};
    let p = mpc_params("\"auto\"", "");
    let mut mpc = controller::mpc::LowLevelMpc::new(&p).unwrap();
    let mut out = controller::mpc::MpcOutput::default();
    let path = straight_path(100.0, 8.0, 8.0);
    let mut map = ipc_types::MapSnapshot::default();
    map.obstacles[0] = ipc_types::MapObstacle {
        x: f64::NAN,
        y: 2.0,
        radius: 1.0,
        id: 0,
        hits: 3,
    };
    map.count = 1;
    let mut tracks = ipc_types::TrackList::default();
    tracks.tracks[0] = cv_track(1, 30.0, f64::INFINITY, 0.0, 1.0, 1.0);
    tracks.count = 1;
    let empty = ipc_types::PathMsg::default();
    for tick in 0..30u64 {
        let t = tick as f64 * 0.02;
        let bad = tick % 3 == 1;
        let est = ipc_types::EgoEstimate {
            pose: ipc_types::Pose {
                x: if bad { f64::NAN } else { 8.0 * t },
                y: 0.0,
                heading: 0.0,
                speed: 8.0,
            },
            ..Default::default()
        };
        let no_path = tick % 3 == 2;
        let input = controller::mpc::MpcInput {
            estimate: est,
            path: if no_path { &empty } else { &path },
            map: &map,
            tracks: &tracks,
            tick,
            time_s: t,
        };
        let st = mpc.step(&input, &mut out);
        let a = out.actuation;
        assert!(a.vref_mps.is_finite() && a.brake_demand_mps2.is_finite());
        assert!(a.curvature_demand_1pm.is_finite());
        if bad {
            assert_eq!(
                (st, out.stop_reason),
                (MpcStatus::ControlledStop, StopReason::BadInput)
            );
        } else if no_path {
            assert_eq!(
                (st, out.stop_reason),
                (MpcStatus::ControlledStop, StopReason::NoPath)
            );
        } else {
            assert_ne!(out.stop_reason, StopReason::BadInput);
        }
    }
}

#[test]
#[ignore = "diagnostic trace: MPC_TRACE=1 cargo test --release --test mpc_closed_loop trace_reverse -- --ignored"]
fn trace_reverse_crossing() {
    let m = std::env::var("MPC_METHOD").unwrap_or("4".into());
    reverse_crossing(&m, true);
}
