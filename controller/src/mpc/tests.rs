//! Unit tests of the low-level MPC (module [`super`]): the tick's iteration budget, static
//! obstacles far from the plan, the steering-rate rows.

use super::*;
use ipc_types::{MapObstacle, MotionModel, PathPoint, Track, MAX_PATH_POINTS};

fn mpc(method: &str) -> LowLevelMpc {
    let text = format!(
        "name = \"t\"\nseed = 1\nduration_s = 60.0\n[map]\nx_min = -50.0\nx_max = 250.0\n\
         y_min = -100.0\ny_max = 100.0\n[start]\nx = 0.0\ny = 0.0\nheading = 0.0\n\
         [goal]\nx = 150.0\ny = 0.0\nheading = 0.0\n[controller]\nkind = \"mpc\"\n\
         moving_obstacle_method = {method}\n"
    );
    let loaded = config::load_scenario_str(&text, "t.toml").expect("scenario");
    LowLevelMpc::new(&loaded.params).expect("mpc")
}

/// A straight path along `y` at 6 m/s, points every 0.5 m.
fn lane(y: f64) -> PathMsg {
    let mut p = PathMsg {
        request_id: 1,
        status: PathStatus::NewPath,
        ..Default::default()
    };
    let n = 400.min(MAX_PATH_POINTS);
    for i in 0..n {
        p.points[i] = PathPoint {
            t: i as f64 * 0.5 / 6.0,
            x: i as f64 * 0.5,
            y,
            heading: 0.0,
            speed: 6.0,
            curvature: 0.0,
        };
    }
    p.count = n as u32;
    p
}

fn track(x: f64, y: f64, heading: f64, speed: f64) -> TrackList {
    let mut t = TrackList::default();
    t.tracks[0] = Track {
        x,
        y,
        heading,
        speed,
        radius: 1.0,
        id: 7,
        model: MotionModel::ConstantVelocity,
        ..Default::default()
    };
    t.count = 1;
    t
}

fn input<'a>(
    x: f64,
    y: f64,
    v: f64,
    path: &'a PathMsg,
    map: &'a MapSnapshot,
    tracks: &'a TrackList,
    tick: u64,
) -> MpcInput<'a> {
    let mut estimate = EgoEstimate::default();
    estimate.pose.x = x;
    estimate.pose.y = y;
    estimate.pose.speed = v;
    MpcInput {
        estimate,
        path,
        map,
        tracks,
        tick,
        time_s: tick as f64 * 0.02,
    }
}

#[test]
fn all_solves_of_a_tick_share_the_iteration_budget() {
    // With `auto` a new conflict costs an extra candidate solve; with a tight budget the
    // two solves together never use more than it.
    let mut m = mpc("\"auto\"");
    let budget = 12;
    m.set_max_iterations(budget);
    let path = lane(0.0);
    let map = MapSnapshot::default();
    let mut out = MpcOutput::default();
    let mut two = 0;
    for tick in 0..40u64 {
        let t = tick as f64 * 0.02;
        // Crossing from the left 20 m ahead, into the truck's way.
        let tracks = track(20.0, 8.0 - 2.0 * t, -std::f64::consts::FRAC_PI_2, 2.0);
        m.step(
            &input(6.0 * t, 0.0, 6.0, &path, &map, &tracks, tick),
            &mut out,
        );
        assert!(
            out.iterations <= budget as u32,
            "tick {tick}: {}",
            out.iterations
        );
        if out.solves == 2 {
            two += 1;
        }
    }
    assert!(two > 0, "no tick evaluated a candidate method");
}

#[test]
fn selected_obstacles_far_from_the_plan_add_no_variable_and_change_nothing() {
    // One obstacle beside the lane, within activation_m of the plan, and six within
    // obstacle_range_m of the truck but 25 m to the side: the six are selected, get no
    // row and (now) no slack, and the commands are those of the map without them.
    let mut near = MapSnapshot::default();
    near.obstacles[0] = MapObstacle {
        x: 25.0,
        y: 3.5,
        radius: 1.0,
        ..Default::default()
    };
    near.count = 1;
    let mut crowded = near;
    for i in 0..6 {
        crowded.obstacles[1 + i] = MapObstacle {
            x: 20.0 + 8.0 * i as f64,
            y: if i % 2 == 0 { 25.0 } else { -25.0 },
            radius: 1.0,
            ..Default::default()
        };
    }
    crowded.count = 7;
    let path = lane(0.0);
    let tracks = TrackList::default();
    let (mut a, mut b) = (mpc("\"auto\""), mpc("\"auto\""));
    let (mut oa, mut ob) = (MpcOutput::default(), MpcOutput::default());
    for tick in 0..50u64 {
        let x = 6.0 * tick as f64 * 0.02;
        a.step(&input(x, 0.0, 6.0, &path, &near, &tracks, tick), &mut oa);
        b.step(&input(x, 0.0, 6.0, &path, &crowded, &tracks, tick), &mut ob);
        assert_eq!(oa.status, MpcStatus::Solved, "tick {tick}");
        assert_eq!(b.static_sel.len(), 7, "tick {tick}: all seven are selected");
        // State-limit slack, the near obstacle's slack, 8 blocks of 3 inputs.
        assert_eq!((oa.qp_vars, ob.qp_vars), (26, 26), "tick {tick}");
        assert_eq!(oa.qp_rows, ob.qp_rows, "tick {tick}");
        assert_eq!(oa.actuation, ob.actuation, "tick {tick}");
    }
}

#[test]
fn steering_rate_holds_at_every_step_with_rows_only_at_block_starts() {
    // A 3.5 m lane change at 6 m/s asks for the steering rate's limit. The QP has the
    // steering-rate rows only at the first step of each block; the solution must keep
    // |c_d − c_k| ≤ T_steer ċ_max (+ the state slack) at every step all the same.
    let mut m = mpc("\"auto\"");
    let path = lane(3.5);
    let (map, tracks) = (MapSnapshot::default(), TrackList::default());
    let mut out = MpcOutput::default();
    let mdl = m.model;
    let cap = mdl.t_steer * mdl.max_curvature_rate;
    let mut tightest: f64 = 0.0;
    let mut est_c = 0.0;
    for tick in 0..100u64 {
        let mut inp = input(
            6.0 * tick as f64 * 0.02,
            0.0,
            6.0,
            &path,
            &map,
            &tracks,
            tick,
        );
        inp.estimate.curvature = est_c;
        m.step(&inp, &mut out);
        assert_eq!(out.status, MpcStatus::Solved, "tick {tick}");
        let s0 = m.sol[0];
        let mut c = est_c.clamp(-mdl.max_curvature, mdl.max_curvature);
        let r = m.h / mdl.t_steer;
        for k in 1..=m.n {
            let cd = m.sol_input(m.block_of[k - 1])[iu::CD];
            c = (c + r * cd) / (1.0 + r);
            let used = (cd - c).abs() / cap;
            assert!(used <= 1.0 + s0 + 1e-7, "tick {tick} step {k}: {used}");
            tightest = tightest.max(used);
        }
        // The truck follows its own curvature demand with the steering lag.
        let cd0 = out.actuation.curvature_demand_1pm;
        est_c += (cd0 - est_c) * (0.02 / mdl.t_steer);
    }
    assert!(
        tightest > 0.9,
        "the lane change never came near the limit: {tightest}"
    );
}
