//! Acceptance tests of the high-level planner (section 4.2, Algorithm 3).
//!
//! The checks here are independent of the planner's own checks: collision is tested with
//! `Footprint::circle_clearance` on the published points interpolated every 5 cm, dynamic
//! consistency by integrating the point-mass model (4.4) with a fine Runge–Kutta scheme.
//! The heavy cases run in release builds only (the README's `cargo test --release`, where all
//! four take well under a second); a debug `cargo test` skips them, and
//! `one_obstacle_debug_path_is_safe_and_consistent` covers the planner there.

use ipc_types::geometry::wrap_angle;
use ipc_types::msg::{MapObstacle, MapSnapshot, PathMsg, PathStatus, Pose};
use planner::warm::Trajectory;
use planner::*;
use std::path::PathBuf;

const SCENARIOS: [&str; 6] = [
    "free_space",
    "one_obstacle",
    "two_obstacles",
    "narrow_passage",
    "u_turn",
    "parking_lot",
];

fn load(name: &str) -> config::Loaded {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    config::load_scenario(&p).unwrap_or_else(|e| panic!("{name}: {e:?}"))
}

fn obstacles(s: &config::Scenario) -> Vec<MapObstacle> {
    s.static_obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| MapObstacle {
            x: o.x,
            y: o.y,
            radius: o.radius,
            id: i as u32,
            hits: 1,
        })
        .collect()
}

fn pose_of_start(s: &config::Scenario) -> Pose {
    Pose {
        x: s.start.x,
        y: s.start.y,
        heading: s.start.heading,
        speed: s.start.speed,
    }
}
fn pose_of_goal(s: &config::Scenario) -> Pose {
    Pose {
        x: s.goal.x,
        y: s.goal.y,
        heading: s.goal.heading,
        speed: s.goal.speed,
    }
}

/// Smallest exact clearance along the published path (points interpolated every 5 cm), against
/// the obstacles and the map bounds.
fn independent_clearance(
    path: &PathMsg,
    s: &config::Scenario,
    fp: &ipc_types::geometry::Footprint,
) -> f64 {
    let pts = path.points();
    let mut m = f64::INFINITY;
    let check = |x: f64, y: f64, h: f64| {
        let mut c = f64::INFINITY;
        for o in &s.static_obstacles {
            c = c.min(fp.circle_clearance(x, y, h, o.x, o.y, o.radius));
        }
        let (sn, cs) = h.sin_cos();
        for (lx, ly) in [
            (fp.front_m, fp.half_width_m),
            (fp.front_m, -fp.half_width_m),
            (-fp.rear_m, fp.half_width_m),
            (-fp.rear_m, -fp.half_width_m),
        ] {
            let px = x + cs * lx - sn * ly;
            let py = y + sn * lx + cs * ly;
            c = c
                .min(px - s.map.x_min)
                .min(s.map.x_max - px)
                .min(py - s.map.y_min)
                .min(s.map.y_max - py);
        }
        c
    };
    for w in pts.windows(2) {
        let d = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
        let dh = wrap_angle(w[1].heading - w[0].heading);
        let n = ((d.max(5.0 * dh.abs()) / 0.05).ceil() as usize).max(1);
        for i in 0..=n {
            let f = i as f64 / n as f64;
            m = m.min(check(
                w[0].x + f * (w[1].x - w[0].x),
                w[0].y + f * (w[1].y - w[0].y),
                w[0].heading + f * dh,
            ));
        }
    }
    m
}

fn rhs(x: &[f64; 4], a: f64, kappa_or_delta: f64, l: Option<f64>) -> [f64; 4] {
    let curv = match l {
        Some(l) => kappa_or_delta.tan() / l,
        None => kappa_or_delta,
    };
    [x[3] * x[2].cos(), x[3] * x[2].sin(), x[3] * curv, a]
}

fn rk4(x: &[f64; 4], a: f64, c: f64, l: Option<f64>, dt: f64) -> [f64; 4] {
    let add = |p: &[f64; 4], k: &[f64; 4], f: f64| {
        [
            p[0] + f * k[0],
            p[1] + f * k[1],
            p[2] + f * k[2],
            p[3] + f * k[3],
        ]
    };
    let k1 = rhs(x, a, c, l);
    let k2 = rhs(&add(x, &k1, dt / 2.0), a, c, l);
    let k3 = rhs(&add(x, &k2, dt / 2.0), a, c, l);
    let k4 = rhs(&add(x, &k3, dt), a, c, l);
    let mut o = *x;
    for i in 0..4 {
        o[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    o
}

/// Re-simulates the planned inputs (a, δ) with 50 RK4 steps per interval from the start; returns
/// the largest position error against the planned nodes.
fn resim_nodes_error(t: &Trajectory, start: &Pose, l: f64) -> f64 {
    let mut x = [start.x, start.y, start.heading, start.speed];
    let mut e: f64 = 0.0;
    for (k, u) in t.inputs.iter().enumerate() {
        for _ in 0..50 {
            x = rk4(&x, u[0], u[1], Some(l), t.h / 50.0);
        }
        let n = t.nodes[k + 1];
        e = e.max((x[0] - n[0]).hypot(x[1] - n[1]));
    }
    e
}

/// Re-simulates the published path: between two points the curvature is held and the speed is
/// linear in time. Returns the largest position error against the published points.
fn resim_published_error(path: &PathMsg) -> f64 {
    let p = path.points();
    let mut x = [p[0].x, p[0].y, p[0].heading, p[0].speed];
    let mut e: f64 = 0.0;
    for w in p.windows(2) {
        let dt = w[1].t - w[0].t;
        if dt <= 0.0 {
            continue;
        }
        let a = (w[1].speed - w[0].speed) / dt;
        x[3] = w[0].speed;
        let n = ((dt / 0.01).ceil() as usize).max(1);
        for _ in 0..n {
            x = rk4(&x, a, w[0].curvature, None, dt / n as f64);
        }
        e = e.max((x[0] - w[1].x).hypot(x[1] - w[1].y));
    }
    e
}

fn check_plan(
    name: &str,
    params: &config::Params,
) -> (PlanReport, Box<PathMsg>, Option<Trajectory>) {
    let l = load(name);
    let r = plan_offline(&l.scenario, params).unwrap();
    let rep = r.report;
    println!("{name}: {rep:?}");
    assert_eq!(rep.status, PathStatus::NewPath, "{name}");
    let path = r.path;
    let fp = params.vehicle.footprint();
    let c = independent_clearance(&path, &l.scenario, &fp);
    assert!(c >= 0.0, "{name}: collision, clearance {c}");
    assert!(
        c >= params.planner.accept_clearance_m - 0.05,
        "{name}: clearance {c}"
    );
    let pts = path.points();
    let end = pts.last().unwrap();
    let g = &l.scenario.goal;
    assert!(
        (end.x - g.x).hypot(end.y - g.y) <= params.planner.goal_tolerance_m + 1e-9,
        "{name}: end {end:?}"
    );
    assert!(
        wrap_angle(end.heading - g.heading).abs()
            <= params.planner.goal_heading_tolerance_rad + 1e-9
    );
    assert!((pts[0].x - l.scenario.start.x).hypot(pts[0].y - l.scenario.start.y) < 1e-9);
    let e_pub = resim_published_error(&path);
    assert!(
        e_pub < 0.1,
        "{name}: published path re-simulates with error {e_pub}"
    );
    if let Some(t) = &r.trajectory {
        let e = resim_nodes_error(t, &pose_of_start(&l.scenario), params.vehicle.wheelbase_m);
        assert!(e < 0.1, "{name}: planned inputs re-simulate with error {e}");
        // Input limits (4.5).
        let dmax = params.vehicle.max_steer_angle_rad;
        assert!(t.inputs.iter().all(|u| u[1].abs() <= dmax + 1e-3));
        assert!(t
            .nodes
            .iter()
            .all(|x| x[3] <= params.planner.cruise_speed_mps + 0.05));
    }
    assert!(pts
        .iter()
        .all(|p| p.curvature.abs() <= params.vehicle.max_curvature_1pm + 1e-3));
    (rep, path, r.trajectory)
}

#[test]
fn one_obstacle_debug_path_is_safe_and_consistent() {
    let l = load("one_obstacle");
    let mut params = l.params.clone();
    // Debug builds are slow: a generous budget, few iterations.
    params.planner.time_budget_ms = 30_000.0;
    params.planner.scp_max_iterations = 4;
    let (rep, _, _) = check_plan("one_obstacle", &params);
    assert!(
        rep.objective <= rep.warm_objective + 1e-9,
        "the optimiser never returns worse than its start"
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn six_scenarios_are_safe_and_dynamically_consistent() {
    for name in SCENARIOS {
        let l = load(name);
        let mut params = l.params.clone();
        params.planner.time_budget_ms = 5_000.0;
        let (rep, _, traj) = check_plan(name, &params);
        assert_eq!(rep.source, PathSource::Optimised, "{name}");
        assert!(
            rep.best_iteration > 0,
            "{name}: no optimised iterate passed the checks"
        );
        assert!(rep.objective < rep.warm_objective, "{name}");
        assert!(traj.is_some());
    }
}

#[test]
fn a_tiny_budget_still_never_returns_an_unsafe_path() {
    for name in ["one_obstacle", "narrow_passage"] {
        let l = load(name);
        let mut params = l.params.clone();
        params.planner.time_budget_ms = 1.0;
        let r = plan_offline(&l.scenario, &params).unwrap();
        if r.report.status == PathStatus::NewPath {
            let c = independent_clearance(&r.path, &l.scenario, &params.vehicle.footprint());
            assert!(c >= 0.0, "{name}: {c}");
        } else {
            assert_eq!(r.report.status, PathStatus::NoPath);
            assert_eq!(r.path.count, 0);
        }
    }
}

#[test]
fn blocked_goal_gives_no_path() {
    let l = load("one_obstacle");
    let mut s = l.scenario.clone();
    s.static_obstacles.push(config::StaticObstacle {
        x: s.goal.x,
        y: s.goal.y,
        radius: 3.0,
    });
    let r = plan_offline(&s, &l.params).unwrap();
    assert_eq!(r.report.status, PathStatus::NoPath);
    assert_eq!(r.path.count, 0);
}

fn converged_params(l: &config::Loaded) -> config::Params {
    let mut p = l.params.clone();
    p.planner.time_budget_ms = 20_000.0;
    p.planner.scp_max_iterations = 60;
    p
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn minimum_time_is_faster_and_minimum_distance_is_shorter() {
    let l = load("free_space");
    let mut pt = converged_params(&l);
    pt.planner.weight_time = 1.0;
    pt.planner.weight_distance = 0.0;
    pt.planner.weight_steering = 0.01;
    pt.planner.weight_accel = 0.01;
    let mut pd = pt.clone();
    pd.planner.weight_time = 0.01;
    pd.planner.weight_distance = 1.0;
    let (rt, _, _) = check_plan("free_space", &pt);
    let (rd, _, _) = check_plan("free_space", &pd);
    println!(
        "min time: T {} L {}; min distance: T {} L {}",
        rt.duration, rt.length, rd.duration, rd.length
    );
    assert!(rt.duration < rd.duration);
    assert!(rd.length < rt.length);
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn more_steering_weight_gives_less_steering_use() {
    let l = load("one_obstacle");
    let mut lo = converged_params(&l);
    lo.planner.weight_steering = 0.1;
    let mut hi = lo.clone();
    hi.planner.weight_steering = 20.0;
    let (rl, _, _) = check_plan("one_obstacle", &lo);
    let (rh, _, _) = check_plan("one_obstacle", &hi);
    println!(
        "steering use: w=0.1 -> {}, w=20 -> {}",
        rl.steering_use, rh.steering_use
    );
    assert!(rh.steering_use < rl.steering_use);
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn three_warm_starts_of_one_homotopy_agree_within_one_percent() {
    let l = load("one_obstacle");
    let params = converged_params(&l);
    let s = &l.scenario;
    let (start, goal) = (pose_of_start(s), pose_of_goal(s));
    let circ = circles(&obstacles(s));
    let far = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut p1 = HighLevelPlanner::new(&params, &s.map).unwrap();
    let (w1, _) = p1
        .warm_start(&start, 0.0, &goal, &circ, 1.0, None, far)
        .unwrap();
    let n = w1.intervals();
    let (w2, _) = p1
        .warm_start(&start, 0.0, &goal, &circ, 0.6, Some(n), far)
        .unwrap();
    let mut params3 = params.clone();
    params3.planner.grid_resolution_m = 0.7;
    params3.planner.primitive_length_m = 1.6;
    let mut p3 = HighLevelPlanner::new(&params3, &s.map).unwrap();
    let (w3, _) = p3
        .warm_start(&start, 0.0, &goal, &circ, 1.0, Some(n), far)
        .unwrap();
    let mut objs = Vec::new();
    for w in [&w1, &w2, &w3] {
        // Same homotopy: all pass the obstacle on the same side (south: y < 0.5 at x = 40).
        let side = w
            .nodes
            .iter()
            .min_by(|a, b| (a[0] - 40.0).abs().total_cmp(&(b[0] - 40.0).abs()))
            .unwrap()[1];
        assert!(side < 0.5, "warm start passes north");
        let mut out = Box::<PathMsg>::default();
        let rep = p1.plan_circles(&start, 0.0, &goal, &circ, Some(w), &mut out);
        println!(
            "warm {:.3} -> {:?}",
            planner::scp::objective(w, p1.ocp_settings()),
            rep
        );
        assert_eq!(rep.source, PathSource::Optimised);
        assert!(
            rep.converged,
            "not converged: step {} kkt {} violation {}",
            rep.step_norm, rep.kkt_residual, rep.violation
        );
        objs.push(rep.objective);
    }
    let lo = objs.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = objs.iter().cloned().fold(0.0, f64::max);
    assert!((hi - lo) / lo < 0.01, "objectives {objs:?}");
}

#[test]
fn replan_logic_of_algorithm_3() {
    let l = load("free_space");
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 30_000.0;
    params.planner.scp_max_iterations = 2;
    let s = &l.scenario;
    let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
    let start = pose_of_start(s);
    let mut path = Box::<PathMsg>::default();
    let rep = planner.plan(&start, &pose_of_goal(s), &[], &mut path);
    assert_eq!(rep.status, PathStatus::NewPath);
    let mut map = MapSnapshot::default();
    // Same (empty) map, truck on the path: keep it.
    assert!(!planner.needs_replan(&path, &start, &map));
    // An obstacle far away from the path: keep it.
    map.count = 1;
    map.obstacles[0] = MapObstacle {
        x: 90.0,
        y: -25.0,
        radius: 2.0,
        id: 1,
        hits: 3,
    };
    assert!(!planner.needs_replan(&path, &start, &map));
    // An obstacle on the remaining path: re-plan.
    let mid = path.points()[path.count as usize / 2];
    map.count = 2;
    map.obstacles[1] = MapObstacle {
        x: mid.x,
        y: mid.y + 1.0,
        radius: 1.0,
        id: 2,
        hits: 3,
    };
    assert_eq!(
        planner.replan_reason(&path, &start, &map),
        Some(ipc_types::msg::ReplanReason::MapChanged)
    );
    // ... but not once the truck has passed it (only the remaining path counts).
    let late = path.points()[path.count as usize - 3];
    let ego = Pose {
        x: late.x,
        y: late.y,
        heading: late.heading,
        speed: late.speed,
    };
    assert!(!planner.needs_replan(&path, &ego, &map));
    // Truck 3 m off the path: re-plan.
    map.count = 1;
    let off = Pose {
        x: start.x + 5.0,
        y: start.y - 3.0,
        heading: 0.0,
        speed: 1.0,
    };
    assert_eq!(
        planner.replan_reason(&path, &off, &map),
        Some(ipc_types::msg::ReplanReason::OffPath)
    );
    // No current path: plan.
    let none = PathMsg::default();
    assert!(planner.needs_replan(&none, &start, &map));
}

#[test]
fn scenarios_load_and_match_their_description() {
    for name in SCENARIOS {
        let l = load(name);
        assert_eq!(l.scenario.name, name);
        assert!(l
            .scenario
            .map
            .contains(l.scenario.goal.x, l.scenario.goal.y));
    }
    assert!(load("parking_lot").scenario.static_obstacles.len() >= 15);
    let u = load("u_turn").scenario;
    assert!(u.goal.x < u.start.x && wrap_angle(u.goal.heading - u.start.heading).abs() > 3.0);
}

#[test]
fn start_inside_the_margin_of_a_late_obstacle_still_gets_a_safe_path() {
    let l = load("free_space");
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 30_000.0;
    params.planner.scp_max_iterations = 3;
    let s = &l.scenario;
    let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
    // Obstacle 0.6 m beside the truck's left side (margin 1 m): the full-margin search would be
    // blocked at the start.
    let start = pose_of_start(s);
    let r = 1.5;
    let obs = [MapObstacle {
        x: 2.0,
        y: 1.275 + 0.6 + r,
        radius: r,
        id: 0,
        hits: 3,
    }];
    let mut path = Box::<PathMsg>::default();
    let rep = planner.plan(&start, &pose_of_goal(s), &obs, &mut path);
    assert_eq!(rep.status, PathStatus::NewPath);
    let mut sc = s.clone();
    sc.static_obstacles = vec![config::StaticObstacle {
        x: obs[0].x,
        y: obs[0].y,
        radius: r,
    }];
    let c = independent_clearance(&path, &sc, &params.vehicle.footprint());
    assert!(c >= 0.8 * 0.6 - 0.05, "clearance {c}");
    // The same map at the next request: no re-plan storm although the path is closer to the
    // obstacle than replan_clearance_m.
    let mut map = MapSnapshot {
        count: 1,
        ..Default::default()
    };
    map.obstacles[0] = obs[0];
    assert!(!planner.needs_replan(&path, &start, &map));
}

#[test]
fn at_the_goal_the_path_is_the_goal_point() {
    let l = load("free_space");
    let s = &l.scenario;
    let mut planner = HighLevelPlanner::new(&l.params, &s.map).unwrap();
    let goal = pose_of_goal(s);
    let mut path = Box::<PathMsg>::default();
    let rep = planner.plan(&goal, &goal, &[], &mut path);
    assert_eq!(rep.status, PathStatus::NewPath);
    assert_eq!(path.count, 1);
    assert_eq!((path.points[0].x, path.points[0].y), (goal.x, goal.y));
}

#[test]
fn handle_request_keeps_a_good_path_and_replans_when_the_map_cuts_it() {
    let l = load("free_space");
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 30_000.0;
    params.planner.scp_max_iterations = 2;
    let s = &l.scenario;
    let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
    let mut req = ipc_types::msg::PlanRequest {
        header: Default::default(),
        request_id: 1,
        tick: 0,
        effective_tick: 10,
        reason: ipc_types::msg::ReplanReason::Initial,
        ego: Default::default(),
        goal: pose_of_goal(s),
        map: MapSnapshot::default(),
    };
    req.ego.pose = pose_of_start(s);
    let mut current = Box::<PathMsg>::default();
    let rep = planner.handle_request(&req, None, &mut current);
    assert_eq!(rep.status, PathStatus::NewPath);
    assert_eq!((current.request_id, current.effective_tick), (1, 10));
    // The map changed (version bump, far obstacle): keep the path.
    req.request_id = 2;
    req.reason = ipc_types::msg::ReplanReason::MapChanged;
    req.map.version = 1;
    req.map.count = 1;
    req.map.obstacles[0] = MapObstacle {
        x: -15.0,
        y: 35.0,
        radius: 1.0,
        id: 1,
        hits: 3,
    };
    let mut answer = Box::<PathMsg>::default();
    let rep = planner.handle_request(&req, Some(&current), &mut answer);
    assert_eq!(rep.status, PathStatus::KeepCurrent);
    assert_eq!(answer.status, PathStatus::KeepCurrent);
    assert_eq!(answer.count, 0);
    // The same request from a truck that has stood still away from the goal: always a new plan.
    req.reason = ipc_types::msg::ReplanReason::Stuck;
    let mut stuck = Box::<PathMsg>::default();
    let rep = planner.handle_request(&req, Some(&current), &mut stuck);
    assert_eq!(rep.status, PathStatus::NewPath);
    assert!(stuck.count > 1);
    req.reason = ipc_types::msg::ReplanReason::MapChanged;
    // An obstacle on the path: a new, safe path around it.
    let mid = current.points()[current.count as usize / 2];
    req.request_id = 3;
    req.map.version = 2;
    req.map.count = 2;
    req.map.obstacles[1] = MapObstacle {
        x: mid.x,
        y: mid.y,
        radius: 2.0,
        id: 2,
        hits: 3,
    };
    let rep = planner.handle_request(&req, Some(&current), &mut answer);
    assert_eq!(rep.status, PathStatus::NewPath);
    assert_eq!(answer.map_version, 2);
    let mut sc = s.clone();
    sc.static_obstacles = req
        .map
        .obstacles()
        .iter()
        .map(|o| config::StaticObstacle {
            x: o.x,
            y: o.y,
            radius: o.radius,
        })
        .collect();
    assert!(
        independent_clearance(&answer, &sc, &params.vehicle.footprint())
            >= params.planner.accept_clearance_m - 0.05
    );
}

#[test]
fn replanning_from_a_moving_truck_starts_at_its_speed() {
    let l = load("two_obstacles");
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 30_000.0;
    params.planner.scp_max_iterations = 3;
    let s = &l.scenario;
    let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
    // Mid-run: 12 m along, slightly off the axis, driving at 4 m/s; both obstacles on the map.
    let ego = Pose {
        x: 12.0,
        y: -1.0,
        heading: -0.1,
        speed: 4.0,
    };
    let obs = obstacles(s);
    let mut path = Box::<PathMsg>::default();
    let rep = planner.plan(&ego, &pose_of_goal(s), &obs, &mut path);
    println!("{rep:?}");
    assert_eq!(rep.status, PathStatus::NewPath);
    let p0 = path.points[0];
    assert!((p0.x - ego.x).abs() < 1e-9 && (p0.y - ego.y).abs() < 1e-9);
    assert!(
        (p0.speed - ego.speed).abs() < 1e-6,
        "path starts at {} m/s",
        p0.speed
    );
    assert!(
        path.points().iter().all(|p| p.speed >= 0.0),
        "no reversing right after driving forward at speed"
    );
    assert!(
        independent_clearance(&path, s, &params.vehicle.footprint())
            >= params.planner.accept_clearance_m - 0.05
    );
    assert!(resim_published_error(&path) < 0.1);
}

#[test]
fn non_finite_inputs_give_no_path() {
    let l = load("free_space");
    let s = &l.scenario;
    let mut planner = HighLevelPlanner::new(&l.params, &s.map).unwrap();
    let mut path = Box::<PathMsg>::default();
    let mut bad = pose_of_start(s);
    bad.x = f64::NAN;
    assert_eq!(
        planner.plan(&bad, &pose_of_goal(s), &[], &mut path).status,
        PathStatus::NoPath
    );
    let obs = [MapObstacle {
        x: 10.0,
        y: f64::INFINITY,
        radius: 1.0,
        id: 0,
        hits: 1,
    }];
    assert_eq!(
        planner
            .plan(&pose_of_start(s), &pose_of_goal(s), &obs, &mut path)
            .status,
        PathStatus::NoPath
    );
    assert_eq!(path.count, 0);
}

/// Largest excess of the published path over the steering-rate envelope of a truck that drove
/// `kappa0` at the start: for each piece i (curvature held from point i to i + 1) starting
/// within `horizon` seconds, `|c_i − κ₀| − κ̇ (t_i + t_r)` (the first piece may lie up to
/// κ̇ t_r from κ₀, scp::START_REACTION_S).
fn envelope_excess(path: &PathMsg, kappa0: f64, rate: f64, horizon: f64) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for p in path.points().iter().take_while(|p| p.t <= horizon) {
        let reach = rate * (p.t + scp::START_REACTION_S);
        worst = worst.max((p.curvature - kappa0).abs() - reach);
    }
    worst
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn a_replan_while_turning_starts_within_the_steering_rate_envelope() {
    // Issue 15: the truck turns left at +0.15 1/m at 3 m/s and asks for a new path to a goal
    // that lies to its right; the planner used to start such paths at −0.16 1/m.
    for name in ["free_space", "two_obstacles"] {
        let l = load(name);
        let mut params = l.params.clone();
        params.planner.time_budget_ms = 5_000.0;
        let s = &l.scenario;
        let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
        let mut start = pose_of_start(s);
        start.speed = 3.0;
        let mut path = Box::<PathMsg>::default();
        let rep = planner.plan_from(&start, 0.15, &pose_of_goal(s), &obstacles(s), &mut path);
        println!("{name}: {rep:?}");
        assert_eq!(rep.status, PathStatus::NewPath, "{name}");
        let rate = params.vehicle.max_curvature_rate_1pms;
        let first = path.points()[0].curvature;
        assert!(
            (first - 0.15).abs() <= rate * scp::START_REACTION_S + START_CURVATURE_TOLERANCE,
            "{name}: the path starts at {first} 1/m"
        );
        // Over the first 2 s (until the steering could have swung across its range); the rate
        // rows limit the wheel angle's rate, a little more than κ̇ near full lock: 0.02 1/m.
        let e = envelope_excess(&path, 0.15, rate, 2.0);
        assert!(e <= 0.02, "{name}: {e} 1/m outside the envelope");
        assert!(independent_clearance(&path, s, &params.vehicle.footprint()) >= 0.0);
    }
}

/// A standing truck 2 m short of a large obstacle (the bumper 2 m from its edge), in the
/// free_space map.
fn wall_ahead(l: &config::Loaded) -> (Pose, Vec<MapObstacle>) {
    let s = &l.scenario;
    let start = Pose {
        x: s.start.x + 10.0,
        y: s.start.y,
        heading: 0.0,
        speed: 0.0,
    };
    let r = 5.0;
    let front = l.params.vehicle.footprint().front_m;
    let obs = vec![MapObstacle {
        x: start.x + front + 2.0 + r,
        y: start.y,
        radius: r,
        id: 0,
        hits: 5,
    }];
    (start, obs)
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn a_standing_truck_facing_an_obstacle_close_ahead_gets_a_path_it_can_follow() {
    let l = load("free_space");
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 5_000.0;
    let s = &l.scenario;
    let (start, obs) = wall_ahead(&l);
    let rate = params.vehicle.max_curvature_rate_1pms;
    let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
    // Goal behind the truck: the path starts by reversing.
    let behind = Pose {
        x: start.x - 15.0,
        ..start
    };
    let mut path = Box::<PathMsg>::default();
    let rep = planner.plan_from(&start, 0.0, &behind, &obs, &mut path);
    assert_eq!(rep.status, PathStatus::NewPath);
    assert_eq!(first_direction(&path), -1.0);
    // Goal beside the obstacle, the steering at full lock towards the obstacle's far side:
    // turning away at once is not possible, the path must start with what the steering can do.
    let x_obs = obs[0].x;
    for (kappa0, side) in [(-0.17, 1.0), (0.17, -1.0), (0.0, 1.0)] {
        let goal = Pose {
            x: x_obs,
            y: start.y + side * 14.0,
            heading: 0.0,
            speed: 0.0,
        };
        let rep = planner.plan_from(&start, kappa0, &goal, &obs, &mut path);
        println!(
            "κ0 {kappa0}: {rep:?}, first direction {}",
            first_direction(&path)
        );
        assert_eq!(rep.status, PathStatus::NewPath, "κ0 {kappa0}");
        let e = envelope_excess(&path, kappa0, rate, 2.0);
        assert!(e <= 0.02, "κ0 {kappa0}: {e} 1/m outside the envelope");
        let c = independent_clearance(&path, s, &params.vehicle.footprint());
        let c_obs = path
            .points()
            .iter()
            .map(|p| {
                params.vehicle.footprint().circle_clearance(
                    p.x,
                    p.y,
                    p.heading,
                    obs[0].x,
                    obs[0].y,
                    obs[0].radius,
                )
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            c >= 0.0 && c_obs >= 0.5 - 0.05,
            "κ0 {kappa0}: clearance {c_obs}"
        );
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn repeated_stuck_requests_from_one_pose_do_not_get_the_same_path_again() {
    let l = load("free_space");
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 5_000.0;
    let s = &l.scenario;
    // Open space with an obstacle well ahead: a path exists in either direction (where only
    // one direction has a path, the breaker cannot change it and the usual plan is answered).
    let (start, mut obs) = wall_ahead(&l);
    obs[0].x += 25.0;
    let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
    planner.set_break_repeats(true);
    let mut req = ipc_types::msg::PlanRequest {
        header: Default::default(),
        request_id: 1,
        tick: 0,
        effective_tick: 10,
        reason: ipc_types::msg::ReplanReason::Stuck,
        ego: Default::default(),
        goal: Pose {
            x: obs[0].x,
            y: start.y + 14.0,
            heading: 0.0,
            speed: 0.0,
        },
        map: MapSnapshot::default(),
    };
    req.ego.pose = start;
    req.ego.curvature = -0.1;
    req.map.count = 1;
    req.map.obstacles[0] = obs[0];
    let mut answers: Vec<Box<PathMsg>> = Vec::new();
    let mut reports = Vec::new();
    for i in 0..3 {
        req.request_id = 1 + i;
        // The truck has not moved (a few cm of estimation noise).
        req.ego.pose.x = start.x + 0.02 * i as f64;
        let mut out = Box::<PathMsg>::default();
        let rep = planner.handle_request(&req, answers.last().map(|b| &**b), &mut out);
        assert_eq!(rep.status, PathStatus::NewPath);
        reports.push(rep);
        answers.push(out);
    }
    let dirs: Vec<f64> = answers.iter().map(|p| first_direction(p)).collect();
    println!(
        "first directions {dirs:?}, repeats {:?}",
        reports.iter().map(|r| r.repeats).collect::<Vec<_>>()
    );
    assert_eq!(reports[0].repeats, 0);
    assert_eq!((reports[1].repeats, reports[2].repeats), (1, 2));
    // Each repeat starts the other way than the answer before it.
    assert_eq!(dirs[1], -dirs[0]);
    assert_eq!(dirs[2], -dirs[1]);
    // Deterministic: a fresh planner given the same requests answers the same.
    let mut again = HighLevelPlanner::new(&params, &s.map).unwrap();
    again.set_break_repeats(true);
    let mut prev: Option<Box<PathMsg>> = None;
    for (i, a) in answers.iter().enumerate() {
        req.request_id = 1 + i as u64;
        req.ego.pose.x = start.x + 0.02 * i as f64;
        let mut out = Box::<PathMsg>::default();
        again.handle_request(&req, prev.as_deref(), &mut out);
        assert_eq!(out.points(), a.points());
        prev = Some(out);
    }
    // The truck moved away: the next Stuck request is a first one again.
    req.ego.pose.x = start.x - 3.0;
    let mut out = Box::<PathMsg>::default();
    let rep = planner.handle_request(&req, answers.last().map(|b| &**b), &mut out);
    assert_eq!(rep.repeats, 0);
    assert_eq!(rep.forced_dir, 0.0);
}

/// one_obstacle with the truck standing facing west, its rear end `inside` metres inside the
/// map's east edge (negative: past it), 10 m north of the map's middle.
fn facing_west_at_the_east_edge(inside: f64) -> (config::Loaded, config::Scenario) {
    let l = load("one_obstacle");
    let mut s = l.scenario.clone();
    let fp = l.params.vehicle.footprint();
    s.start.x = s.map.x_max - fp.rear_m - inside;
    s.start.y = 0.5 * (s.map.y_min + s.map.y_max) + 10.0;
    s.start.heading = std::f64::consts::PI;
    s.start.speed = 0.0;
    (l, s)
}

#[test]
fn a_start_whose_covering_circles_reach_past_the_map_edge_still_gets_a_path() {
    // one_obstacle with the truck standing facing west, its rear end 0.3 m inside the map's
    // east edge (where an evasion may leave it): its covering circles reach past the edge. The
    // search runs with the bound margin the start allows; the path keeps the footprint inside.
    let (l, s) = facing_west_at_the_east_edge(0.3);
    let fp = l.params.vehicle.footprint();
    let r = plan_offline(&s, &l.params).unwrap();
    assert_eq!(
        r.report.status,
        PathStatus::NewPath,
        "no path from a start 0.3 m inside the edge"
    );
    let pts = &r.path.points[..r.path.count as usize];
    let b = [s.map.x_min, s.map.x_max, s.map.y_min, s.map.y_max];
    let worst = pts
        .iter()
        .map(|p| fp.box_clearance(p.x, p.y, p.heading, b))
        .fold(f64::INFINITY, f64::min);
    assert!(worst > 0.0, "the path leaves the map: {worst:.3} m");
}

#[test]
fn a_start_partly_off_the_map_gets_a_path_back_into_it() {
    // one_obstacle with the truck facing west, its rear end 0.3 m past the map's east edge (an
    // evasion that had nowhere else to go): the path may stay that far off the map for its
    // first OFF_MAP_RELAX_M, and keeps the acceptance clearance inside after that.
    let (l, s) = facing_west_at_the_east_edge(-0.3);
    let fp = l.params.vehicle.footprint();
    let b = [s.map.x_min, s.map.x_max, s.map.y_min, s.map.y_max];
    let c0 = fp.box_clearance(s.start.x, s.start.y, s.start.heading, b);
    assert!(c0 < 0.0, "the start is off the map: {c0:.3}");
    let r = plan_offline(&s, &l.params).unwrap();
    assert_eq!(
        r.report.status,
        PathStatus::NewPath,
        "no path from a start {c0:.2} m off the map"
    );
    let pts = &r.path.points[..r.path.count as usize];
    let mut run = 0.0;
    for w in pts.windows(2) {
        run += (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
        let c = fp.box_clearance(w[1].x, w[1].y, w[1].heading, b);
        let need = if run <= planner::OFF_MAP_RELAX_M + 1.0 {
            c0 - 0.1
        } else {
            0.0
        };
        assert!(
            c >= need,
            "{run:.1} m along: {c:.3} m inside the map (at least {need:.3})"
        );
    }
}

#[test]
fn a_start_wholly_off_the_map_gets_a_path_back_into_it() {
    // one_obstacle with the whole truck standing past the map's east edge, 10 m north of the
    // map's middle: facing away from the map (east) its rear end 0.5 m and 3 m past the edge
    // (footprint 5.6 and 8.1 m off it), and facing north 2 m past it. Before, each got
    // `no_path` (the optimiser's bound rows cannot be met near such a start, and the search
    // path it falls back on was checked against the map's bounds from its first pose). The
    // path may stay as far off the map as the start for its first OFF_MAP_RELAX_M and is
    // inside after that; facing away it starts by reversing.
    let l = load("one_obstacle");
    let fp = l.params.vehicle.footprint();
    for (past, heading) in [(0.5, 0.0), (3.0, 0.0), (2.0, std::f64::consts::FRAC_PI_2)] {
        let mut s = l.scenario.clone();
        s.start.x = s.map.x_max + fp.rear_m + past;
        s.start.y = 0.5 * (s.map.y_min + s.map.y_max) + 10.0;
        s.start.heading = heading;
        s.start.speed = 0.0;
        let b = [s.map.x_min, s.map.x_max, s.map.y_min, s.map.y_max];
        let c0 = fp.box_clearance(s.start.x, s.start.y, s.start.heading, b);
        assert!(c0 < -2.0, "{past} m past, heading {heading}: {c0:.2}");
        let r = plan_offline(&s, &l.params).unwrap();
        assert_eq!(
            r.report.status,
            PathStatus::NewPath,
            "no path from a start {c0:.2} m off the map ({past} m past, heading {heading})"
        );
        let pts = &r.path.points[..r.path.count as usize];
        if heading == 0.0 {
            assert!(pts[1].speed < 0.0, "facing away, the path starts forward");
        }
        let mut run = 0.0;
        for w in pts.windows(2) {
            run += (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            let c = fp.box_clearance(w[1].x, w[1].y, w[1].heading, b);
            let need = if run <= planner::OFF_MAP_RELAX_M + 1.0 {
                c0 - 0.1
            } else {
                0.0
            };
            assert!(
                c >= need,
                "{past} m past: {run:.1} m along, {c:.3} m inside the map (at least {need:.3})"
            );
        }
        assert!(run > 40.0, "{past} m past: a path of {run:.1} m");
    }
}

#[test]
fn a_goal_a_mapped_obstacle_comes_within_the_margin_of_still_gets_a_path() {
    // one_obstacle with an extra obstacle 0.6 m beside the goal's footprint: inside the
    // planner's 1 m margin (as a mapped obstacle's estimated radius and centre may put it), not
    // touching. The search runs with the margin the goal allows (before: GoalBlocked, no_path);
    // the path keeps the acceptance clearance.
    let l = load("one_obstacle");
    let mut s = l.scenario.clone();
    let fp = l.params.vehicle.footprint();
    let (sn, cs) = s.goal.heading.sin_cos();
    // Left of the goal's footprint centre, 0.6 m past its side.
    let r = 1.0;
    let d = fp.half_width_m + 0.6 + r;
    let ahead = fp.centre_offset();
    let (ox, oy) = (
        s.goal.x + ahead * cs - d * sn,
        s.goal.y + ahead * sn + d * cs,
    );
    let c = fp.circle_clearance(s.goal.x, s.goal.y, s.goal.heading, ox, oy, r);
    assert!((c - 0.6).abs() < 1e-9, "clearance to the goal {c}");
    s.static_obstacles.push(config::StaticObstacle {
        x: ox,
        y: oy,
        radius: r,
    });
    let res = plan_offline(&s, &l.params).unwrap();
    assert_eq!(
        res.report.status,
        PathStatus::NewPath,
        "no path to a goal 0.6 m from an obstacle"
    );
    assert!(
        res.report.min_clearance >= l.params.planner.accept_clearance_m - 1e-9,
        "clearance {:.3}",
        res.report.min_clearance
    );
}

#[test]
fn a_truck_standing_just_past_its_goal_near_the_map_edge_backs_onto_it() {
    // Report field gen_19501_0136 (scenarios/past_the_goal_near_the_edge.toml) in small: the
    // goal 7 m from the map's east edge, heading east, and the truck standing 1.16 m past it
    // and 0.27 m to its side (1.19 m from it, outside the 1 m tolerance). The search's analytic
    // expansion must hit the goal pose exactly, so 0.27 m sideways over 1.2 m needs a
    // manoeuvre: in that field, with obstacles beside the goal, it found none (`no_path` on
    // every Stuck re-plan); in this open corridor (8 m wide) it found an 8.2 s one of 18
    // points. Now a straight stretch back onto the goal, in about 2 s.
    let l = load("one_obstacle");
    let mut s = l.scenario.clone();
    s.map.x_max = s.goal.x + 7.0;
    s.map.y_min = s.goal.y - 4.0;
    s.map.y_max = s.goal.y + 4.0;
    let mut planner = HighLevelPlanner::new(&l.params, &s.map).unwrap();
    let goal = pose_of_goal(&s);
    let start = Pose {
        x: goal.x + 1.16,
        y: goal.y - 0.27,
        ..goal
    };
    let mut path = Box::<PathMsg>::default();
    let rep = planner.plan(&start, &goal, &obstacles(&s), &mut path);
    assert_eq!(rep.status, PathStatus::NewPath, "{rep:?}");
    let pts = &path.points[..path.count as usize];
    assert!(pts.len() >= 2);
    assert!(
        pts[1].speed <= 0.0,
        "the truck faces away from a goal behind it"
    );
    let last = pts[pts.len() - 1];
    let err = (last.x - start.x + 1.16).hypot(last.y - start.y);
    assert!(
        err < 0.05,
        "ends {err:.3} m from the point in line with the goal"
    );
    assert!((last.x - goal.x).hypot(last.y - goal.y) < l.params.planner.goal_tolerance_m);
    assert!(last.t < 3.0, "{:.2} s for 1.16 m", last.t);
    for p in pts {
        assert!((p.y - start.y).abs() < 1e-6, "straight: y {:.3}", p.y);
        assert!(wrap_angle(p.heading - start.heading).abs() < 1e-9);
    }
}

#[test]
fn a_truck_wedged_closer_than_the_margin_on_every_side_it_could_move_still_gets_a_path() {
    // Report field gen_21001_0343 (scenarios/wedged_between_obstacles.toml) where the truck
    // stopped: its pose keeps the 1 m margin, but the first step of every search primitive,
    // forward or back, comes inside it. Before: the search expanded the start alone and every
    // re-plan got `no_path`. Now it searches again with a smaller margin.
    let l = load("wedged_between_obstacles");
    let mut s = l.scenario.clone();
    s.start.x = 113.23;
    s.start.y = -24.80;
    s.start.heading = 2.988;
    s.start.speed = 0.0;
    let res = plan_offline(&s, &l.params).unwrap();
    assert_eq!(res.report.status, PathStatus::NewPath, "{:?}", res.report);
    assert!(
        res.report.min_clearance >= l.params.planner.accept_clearance_m - 1e-9,
        "clearance {:.3}",
        res.report.min_clearance
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy in a debug build: run with --release"
)]
fn the_direct_connection_replaces_the_search_in_open_space_only() {
    // free_space: the forward Dubins connection is collision-free, so no search runs, and the
    // path passes every check of the other scenarios.
    let (rep, _, _) = check_plan("free_space", &load("free_space").params);
    assert!(rep.direct, "{rep:?}");
    assert_eq!(rep.source, PathSource::Optimised);
    // parking_lot: the connection clears the row of parked obstacles too.
    let (rep, _, _) = check_plan("parking_lot", &load("parking_lot").params);
    assert!(rep.direct, "{rep:?}");
    // An obstacle on the straight line from start to goal blocks the connection: the warm start
    // then comes from the search, and the path still keeps its clearance around the obstacle.
    let l = load("free_space");
    let mut s = l.scenario.clone();
    s.static_obstacles.push(config::StaticObstacle {
        x: 0.5 * (s.start.x + s.goal.x),
        y: 0.5 * (s.start.y + s.goal.y),
        radius: 2.0,
    });
    let r = plan_offline(&s, &l.params).unwrap();
    assert_eq!(r.report.status, PathStatus::NewPath);
    assert!(!r.report.direct, "{:?}", r.report);
    let c = independent_clearance(&r.path, &s, &l.params.vehicle.footprint());
    assert!(
        c >= l.params.planner.accept_clearance_m - 0.05,
        "clearance {c}"
    );
    // The scenarios whose connection crosses an obstacle or the map's edge search as before.
    for name in ["one_obstacle", "two_obstacles", "narrow_passage", "u_turn"] {
        let (rep, _, _) = check_plan(name, &load(name).params);
        assert!(!rep.direct, "{name}: {rep:?}");
    }
}

#[test]
fn the_direct_connection_needs_every_pose_free_and_a_forward_start() {
    use planner::collision::{Bounds, Circle, Cover};
    use planner::search::{direct_connection, SearchSettings, StartSteer};
    let l = load("free_space");
    let fp = l.params.vehicle.footprint();
    let cover = Cover::new(&fp, 3);
    let b = Bounds {
        x_min: l.scenario.map.x_min,
        x_max: l.scenario.map.x_max,
        y_min: l.scenario.map.y_min,
        y_max: l.scenario.map.y_max,
    };
    let set = SearchSettings {
        resolution: 1.0,
        heading_bins: 72,
        step: 2.0,
        n_curvatures: 5,
        max_kappa: 0.1,
        reverse: true,
        reverse_factor: 2.0,
        switch_cost: 10.0,
        max_expansions: 60_000,
        margin: 1.0,
        rear_overhang: fp.rear_m,
        bound_margin: 0.5,
        kappa_rate: 0.19,
        accel: 1.0,
        v_forward: 6.0,
        v_reverse: 2.0,
    };
    let steer = StartSteer {
        kappa: 0.0,
        speed: 0.0,
        hold: 1.5,
    };
    let (a, g) = ((0.0, 0.0, 0.0), (70.0, 15.0, 0.0));
    let d = direct_connection(a, 0.0, steer, 2.0, g, &[], &cover, &b, &set, 15.0)
        .expect("open space: a connection");
    // It holds the start's curvature first, then ends at the goal.
    assert_eq!(d.segments[0].kappa, 0.0);
    assert!(d.segments[0].length > 0.0);
    let mut p = a;
    for q in &d.segments {
        p = planner::search::arc(p.0, p.1, p.2, q.kappa, q.dir * q.length);
    }
    assert!((p.0 - g.0).hypot(p.1 - g.1) < 1e-6 && wrap_angle(p.2 - g.2).abs() < 1e-6);
    // Every pose along it is free under the search's own test ...
    assert!(planner::search::segments_free(
        a,
        &d.segments,
        &[],
        &cover,
        &b,
        set.margin,
        set.bound_margin
    ));
    // ... and an obstacle on any one of its poses rejects it.
    let mut p = a;
    for q in &d.segments {
        let m = arc_mid(p, q);
        let blocker = [Circle {
            x: m.0,
            y: m.1,
            r: 0.3,
        }];
        assert!(
            direct_connection(a, 0.0, steer, 2.0, g, &blocker, &cover, &b, &set, 15.0).is_none(),
            "obstacle at {m:?}"
        );
        p = planner::search::arc(p.0, p.1, p.2, q.kappa, q.dir * q.length);
    }
    // A truck that must start in reverse, or is reversing, never gets one.
    assert!(direct_connection(a, -1.0, steer, 2.0, g, &[], &cover, &b, &set, 15.0).is_none());
    let back = StartSteer {
        speed: -1.0,
        ..steer
    };
    assert!(direct_connection(a, 0.0, back, 2.0, g, &[], &cover, &b, &set, 15.0).is_none());
}

/// The pose halfway along segment `q` driven from `p`.
fn arc_mid(p: (f64, f64, f64), q: &planner::search::Segment) -> (f64, f64, f64) {
    planner::search::arc(p.0, p.1, p.2, q.kappa, 0.5 * q.dir * q.length)
}
