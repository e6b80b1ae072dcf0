//! The safety supervisor (issue 15) against the plant's truck model (2.3): a controller that
//! drives straight on at 6 m/s into an obstacle it cannot steer around is stopped before it; a
//! path that grazes an obstacle triggers it, one with room does not; a crosser predicted to run
//! into the truck's path stops it (its allocation test is `supervisor_alloc.rs`, a binary of its
//! own so that no other test's thread is counted).
use controller::baseline::straight_path;
use controller::mpc::PredictedPoint;
use controller::path::TrackedPath;
use controller::supervisor::{Supervisor, SupervisorInput, EVADE_BOUND_MARGIN_M};
use ipc_types::{
    Actuation, ActuationMode, MapSnapshot, MotionModel, PathMsg, Pose, SupervisorReason, Track,
    TrackList, TruckState,
};
use plant_sim::model::{Inputs, Powertrain, TruckModel};

fn params() -> config::Params {
    config::load_scenario(&tests::scenario("straight"))
        .unwrap()
        .params
}

struct Run {
    min_clearance: f64,
    final_speed: f64,
    interventions: u32,
    first_reason: SupervisorReason,
    modes_stop: u32,
    /// Ticks commanded as an evasion.
    modes_evade: u32,
    /// The true position at the end.
    final_x: f64,
    /// When the footprint first touched an obstacle or track [s] (infinite: never).
    t_contact: f64,
    /// The last time before that the truck moved faster than 0.1 m/s [s].
    t_last_moving: f64,
}

/// Closes the loop: the truck model of plant-sim (1 ms RK4 steps), a controller that commands
/// vRef `v` straight on (with its straight prediction), and the supervisor between them, for
/// `secs` seconds. Perfect state knowledge.
fn drive_straight_at(
    p: &config::Params,
    map: &MapSnapshot,
    tracks: &TrackList,
    v: f64,
    secs: f64,
) -> Run {
    drive_straight_in(p, map, None, tracks, v, secs)
}

/// [`drive_straight_at`] with the map's bounds `[x_min, x_max, y_min, y_max]` known to the
/// supervisor.
fn drive_straight_in(
    p: &config::Params,
    map: &MapSnapshot,
    bounds: Option<[f64; 4]>,
    tracks: &TrackList,
    v: f64,
    secs: f64,
) -> Run {
    let model = TruckModel::new(&p.vehicle);
    let fp = p.vehicle.footprint();
    let mut sup = Supervisor::new(p);
    if let Some(b) = bounds {
        sup.set_bounds(b);
    }
    let mut s = TruckState {
        v,
        ..Default::default()
    };
    let path = TrackedPath::default();
    let mut pred = [PredictedPoint::default(); 41];
    let mut run = Run {
        min_clearance: f64::INFINITY,
        final_speed: 0.0,
        interventions: 0,
        first_reason: SupervisorReason::None,
        modes_stop: 0,
        modes_evade: 0,
        final_x: 0.0,
        t_contact: f64::INFINITY,
        t_last_moving: 0.0,
    };
    let ticks = (secs * 50.0) as usize;
    // The tracks at t = 0 (the truth moves them on from there).
    let start = tracks;
    let mut now = *tracks;
    for k in 0..ticks {
        let t = k as f64 * 0.02;
        // The tracks as the tracker would report them now (constant velocity).
        for (tr, t0) in now.tracks.iter_mut().zip(tracks.tracks.iter()) {
            tr.x = t0.x + t0.speed * t0.heading.cos() * t;
            tr.y = t0.y + t0.speed * t0.heading.sin() * t;
        }
        let tracks = &now;
        tests::straight_prediction(&s, v, &mut pred);
        let mut cmd = Actuation {
            vref_mps: v,
            ..Default::default()
        };
        let inp = SupervisorInput {
            x: s.x,
            y: s.y,
            heading: s.psi,
            speed: s.v,
            curvature: s.c,
            prediction: &pred,
            mpc_step_s: 0.1,
            path: &path,
            map,
            tracks,
        };
        let r = sup.step(&inp, |_| {}, &mut cmd);
        if r != SupervisorReason::None {
            if cmd.mode == ActuationMode::SupervisorEvade {
                run.modes_evade += 1;
                assert!(
                    s.v.abs() < 0.1 || run.modes_evade > 1,
                    "evades from standstill"
                );
            } else {
                run.modes_stop += 1;
                assert_eq!(cmd.mode, ActuationMode::SupervisorStop);
                assert_eq!(cmd.vref_mps, 0.0);
            }
            if run.first_reason == SupervisorReason::None {
                run.first_reason = r;
            }
        }
        let u = Inputs {
            vref: cmd.vref_mps,
            brake_demand: cmd.brake_demand_mps2,
            curvature_demand: cmd.curvature_demand_1pm,
            powertrain: Powertrain::CruiseControl,
        };
        for i in 0..20 {
            s = model.rk4_step(&s, &u, 0.001);
            let tt = t + 0.001 * (i + 1) as f64;
            if s.v.abs() > 0.1 && run.t_contact.is_infinite() {
                run.t_last_moving = tt;
            }
            for o in map.obstacles() {
                run.min_clearance = run
                    .min_clearance
                    .min(fp.circle_clearance(s.x, s.y, s.psi, o.x, o.y, o.radius));
            }
            for tr in start.tracks() {
                let (ox, oy) = (
                    tr.x + tr.speed * tr.heading.cos() * tt,
                    tr.y + tr.speed * tr.heading.sin() * tt,
                );
                run.min_clearance = run
                    .min_clearance
                    .min(fp.circle_clearance(s.x, s.y, s.psi, ox, oy, tr.radius));
            }
            if run.min_clearance < 0.0 && run.t_contact.is_infinite() {
                run.t_contact = tt;
            }
        }
    }
    run.final_speed = s.v;
    run.final_x = s.x;
    run.interventions = sup.state().interventions;
    run
}

/// One 1 m track at `(x, y)` heading south (−Y) at `speed`, constant velocity.
fn crosser_from_the_left(x: f64, y: f64, speed: f64) -> TrackList {
    let mut tracks = TrackList::default();
    tracks.tracks[0] = Track {
        x,
        y,
        heading: -std::f64::consts::FRAC_PI_2,
        speed,
        turn_rate: 0.0,
        radius: 1.0,
        age_s: 2.0,
        id: 1,
        model: MotionModel::ConstantVelocity,
    };
    tracks.count = 1;
    tracks
}

/// A 1 m crosser from the left at 2 m/s whose line passes 1 m behind the standing truck's front
/// bumper (4.6 m ahead of the rear axle): it will run into the truck where it stands in about
/// 5 s.
fn crosser_into_the_standing_truck() -> TrackList {
    crosser_from_the_left(3.6, 12.0, 2.0)
}

#[test]
fn a_standing_truck_a_crosser_would_run_into_backs_out_of_its_way() {
    let p = params();
    let run = drive_straight_at(
        &p,
        &MapSnapshot::default(),
        &crosser_into_the_standing_truck(),
        0.0,
        10.0,
    );
    assert!(run.modes_evade > 0, "no evasion");
    assert!(run.final_x < -1.0, "backed out: x {:.2} m", run.final_x);
    assert!(
        run.final_speed.abs() < 0.1,
        "stopped again: {}",
        run.final_speed
    );
    assert!(
        run.min_clearance > 0.0,
        "clearance {:.3} m",
        run.min_clearance
    );
    // The same truck with an obstacle right behind it: no clear line back, and straight on
    // runs into the crosser; a forward arc turns the front out of the crosser's way.
    let map = tests::map_of(&[(-3.0, 0.0, 1.5)]);
    let run = drive_straight_at(&p, &map, &crosser_into_the_standing_truck(), 0.0, 10.0);
    assert!(run.modes_evade > 0, "no evasion");
    assert!(run.final_x > 1.0, "evaded forward: x {:.2} m", run.final_x);
    assert!(
        run.min_clearance > 0.0,
        "clearance {:.3} m",
        run.min_clearance
    );
    // Boxed in, an obstacle behind and one ahead: no evasion is clear; it stands (and is hit:
    // not at fault, nothing better was possible).
    let map = tests::map_of(&[(-3.0, 0.0, 1.5), (7.0, 0.0, 1.5)]);
    let run = drive_straight_at(&p, &map, &crosser_into_the_standing_truck(), 0.0, 10.0);
    assert_eq!(run.modes_evade, 0);
    assert!(
        run.min_clearance < 0.0,
        "clearance {:.3}",
        run.min_clearance
    );
}

/// A 1.25 m track running head-on at 3.6 m/s (faster than any evasion) along a line 0.8 m to
/// the left of the standing truck's, its front 18 m ahead of the truck's front bumper (field
/// gen_20501_0270 of session 13's report campaign).
fn head_on_faster_than_an_evasion(p: &config::Params) -> TrackList {
    let mut tracks = crosser_from_the_left(p.vehicle.footprint().front_m + 19.25, 0.8, 3.6);
    tracks.tracks[0].heading = std::f64::consts::PI;
    tracks.tracks[0].radius = 1.25;
    tracks
}

/// A lane 7 m wide behind and beside the truck, lined by 1.5 m obstacles 3 m apart: no arc
/// gets out of it, only straight back or on.
fn lane_behind() -> MapSnapshot {
    let mut obstacles = Vec::new();
    for k in 0..11 {
        let x = 3.0 - 3.0 * k as f64;
        obstacles.push((x, 3.5, 1.5));
        obstacles.push((x, -3.5, 1.5));
    }
    tests::map_of(&obstacles)
}

#[test]
fn an_evasion_that_only_delays_a_faster_track_is_given_up_while_the_truck_can_stand() {
    // gen_20501_0270: the truck fled backwards along the track's line, the track kept closing,
    // and the evasion ended in an emergency stop 0.1 s before the hit: at fault (a truck is
    // not at fault only when it has stood 0.5 s). Fleeing only delays such a hit; the
    // supervisor gives it up while the truck can still stand EVADE_STAND_S (1 s) before it.
    let p = params();
    let tracks = head_on_faster_than_an_evasion(&p);
    let run = drive_straight_at(&p, &lane_behind(), &tracks, 0.0, 12.0);
    assert!(run.t_contact.is_finite(), "no way out, yet no hit");
    assert!(run.modes_evade > 0, "it did flee while the track was far");
    let stood = run.t_contact - run.t_last_moving;
    assert!(
        stood >= 0.8,
        "stood {stood:.2} s before the hit at {:.2} s",
        run.t_contact
    );
    // In the open the same track is escaped: an arc takes the truck out of its line.
    let run = drive_straight_at(&p, &MapSnapshot::default(), &tracks, 0.0, 12.0);
    assert!(run.modes_evade > 0, "no evasion");
    assert!(
        run.min_clearance > 0.0,
        "clearance {:.3} m",
        run.min_clearance
    );
}

#[test]
fn an_evasion_stays_inside_the_map() {
    // The crosser of the test above, with the map's edge 1.5 m behind the rear end (the truck
    // backs out 3.5 m without it): reversing would leave the map, where the planner finds no
    // path from; the evasion goes forward, on an arc, or not at all, and never backs the
    // footprint closer than EVADE_BOUND_MARGIN_M to the edge.
    let p = params();
    let rear = p.vehicle.footprint().rear_m;
    let bounds = [-rear - 1.5, 200.0, -100.0, 100.0];
    let run = drive_straight_in(
        &p,
        &MapSnapshot::default(),
        Some(bounds),
        &crosser_into_the_standing_truck(),
        0.0,
        10.0,
    );
    let min_x = bounds[0] + EVADE_BOUND_MARGIN_M + rear - 0.05;
    assert!(
        run.final_x >= min_x,
        "backed to x {:.2} m (at least {min_x:.2} m), the edge at {:.2} m",
        run.final_x,
        bounds[0]
    );
    assert!(run.modes_evade > 0, "no evasion");
    assert!(
        run.min_clearance > 0.0,
        "clearance {:.3} m",
        run.min_clearance
    );
}

#[test]
fn without_evasion_the_crosser_runs_into_the_standing_truck() {
    // The test above is not passing by accident.
    let mut p = params();
    p.controller.supervisor.evade_speed_mps = 0.0;
    let run = drive_straight_at(
        &p,
        &MapSnapshot::default(),
        &crosser_into_the_standing_truck(),
        0.0,
        10.0,
    );
    assert_eq!(run.modes_evade, 0);
    assert!(
        run.min_clearance < 0.0,
        "clearance {:.3}",
        run.min_clearance
    );
}

#[test]
fn a_truck_at_6_mps_towards_a_wall_it_cannot_steer_around_stops_before_it() {
    let p = params();
    // A 6 m obstacle centred on the lane, its near edge 20 m ahead of the rear axle (about
    // 16 m ahead of the front bumper): no steering gets round it at 6 m/s.
    let map = tests::map_of(&[(26.0, 0.0, 6.0)]);
    let run = drive_straight_at(&p, &map, &TrackList::default(), 6.0, 12.0);
    assert!(
        run.min_clearance > 0.0,
        "hit the obstacle: clearance {:.3} m",
        run.min_clearance
    );
    assert!(run.final_speed.abs() < 0.1, "speed {}", run.final_speed);
    assert_eq!(run.interventions, 1, "one stop, held to standstill");
    assert_eq!(run.first_reason, SupervisorReason::Static);
    // It started braking within its horizon (the time to stop at the comfort deceleration
    // plus lags and 0.5 s: 2.8 s, 17 m at 6 m/s), not when the obstacle first came in sight:
    // it stops about 9 m short.
    assert!(
        run.min_clearance < 17.0,
        "stopped {:.2} m short",
        run.min_clearance
    );
}

#[test]
fn the_same_drive_without_the_supervisor_hits_the_obstacle() {
    // The test above is not passing by accident: switched off, the same run collides.
    let mut p = params();
    p.controller.supervisor.enabled = false;
    let map = tests::map_of(&[(26.0, 0.0, 6.0)]);
    let run = drive_straight_at(&p, &map, &TrackList::default(), 6.0, 12.0);
    assert!(run.min_clearance < 0.0, "clearance {}", run.min_clearance);
    assert_eq!(run.interventions, 0);
    assert_eq!(run.modes_stop, 0);
}

#[test]
fn a_crosser_predicted_to_run_into_the_truck_stops_it_before_the_conflict() {
    let p = params();
    // A 1 m crosser coming from the left at 3 m/s, on a course to meet the truck's front
    // about 5 s from now.
    let tracks = crosser_from_the_left(34.0, 15.0, 3.0);
    let run = drive_straight_at(&p, &MapSnapshot::default(), &tracks, 6.0, 12.0);
    assert!(run.interventions >= 1);
    assert_eq!(run.first_reason, SupervisorReason::Moving);
    assert!(
        run.min_clearance > 0.0,
        "clearance {:.3} m",
        run.min_clearance
    );
}

/// The supervisor's verdict, with no prediction (the baseline's case: the followed path ahead),
/// for a truck at 5 m/s on a straight path along y = 0 with one obstacle whose footprint
/// clearance from the path is `clearance` m, 12 m ahead.
fn path_verdict(clearance: f64) -> SupervisorReason {
    let hw = params().vehicle.footprint().half_width_m;
    let r = 1.5;
    verdict_beside_path(0.0, (14.0, hw + clearance + r, r))
}

/// The verdict with no prediction for a truck at 5 m/s heading along a straight path along
/// y = 0, `y0` m to its left, its command straight on (curvature 0), with one obstacle
/// (x, y, radius).
fn verdict_beside_path(y0: f64, obstacle: (f64, f64, f64)) -> SupervisorReason {
    let p = params();
    let map = tests::map_of(&[obstacle]);
    let mut msg: Box<PathMsg> = Box::default();
    let start = Pose {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        speed: 5.0,
    };
    let goal = Pose { x: 80.0, ..start };
    straight_path(&start, &goal, 5.0, 0.5, &mut msg);
    let mut path = TrackedPath::default();
    path.install(&msg);
    let mut sup = Supervisor::new(&p);
    let mut cmd = Actuation {
        vref_mps: 5.0,
        ..Default::default()
    };
    let inp = SupervisorInput {
        x: 0.0,
        y: y0,
        heading: 0.0,
        speed: 5.0,
        curvature: 0.0,
        prediction: &[],
        mpc_step_s: 0.1,
        path: &path,
        map: &map,
        tracks: &TrackList::default(),
    };
    sup.step(&inp, |_| {}, &mut cmd)
}

#[test]
fn a_path_that_grazes_an_obstacle_triggers_it_and_one_with_room_does_not() {
    assert_eq!(path_verdict(0.05), SupervisorReason::Static);
    assert_eq!(path_verdict(-0.2), SupervisorReason::Static);
    assert_eq!(path_verdict(0.3), SupervisorReason::None);
    assert_eq!(path_verdict(1.0), SupervisorReason::None);
}

/// [`verdict_beside_path`] with the obstacle 14 m ahead at y = 4.4 m: in the truck's way at
/// y0 = 4.4, with 1.6 m of room from the path.
fn off_path_verdict(y0: f64) -> SupervisorReason {
    verdict_beside_path(y0, (14.0, 4.4, 1.5))
}

#[test]
fn a_truck_off_its_path_is_checked_along_its_own_command() {
    // Pure pursuit's gen_20001_0402 (session 13): 4.4 m off its path, the truck swept into an
    // obstacle the path kept clear of; the check along the path saw nothing.
    assert_eq!(off_path_verdict(4.4), SupervisorReason::Static);
    assert_eq!(off_path_verdict(0.0), SupervisorReason::None);
    // Within OFF_PATH_M of the path, the path is checked as before (no hit along it).
    assert_eq!(off_path_verdict(0.9), SupervisorReason::None);
}

#[test]
fn unconfirmed_candidates_count_as_obstacles() {
    let p = params();
    let mut sup = Supervisor::new(&p);
    let s = TruckState {
        v: 6.0,
        ..Default::default()
    };
    let mut pred = [PredictedPoint::default(); 41];
    tests::straight_prediction(&s, 6.0, &mut pred);
    let path = TrackedPath::default();
    let map = MapSnapshot::default();
    let tracks = TrackList::default();
    let inp = SupervisorInput {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        speed: 6.0,
        curvature: 0.0,
        prediction: &pred,
        mpc_step_s: 0.1,
        path: &path,
        map: &map,
        tracks: &tracks,
    };
    let mut cmd = Actuation::default();
    assert_eq!(
        sup.step(&inp, |f| f(14.0, 0.5, 1.0), &mut cmd),
        SupervisorReason::Candidate
    );
    let mut sup = Supervisor::new(&p);
    let mut cmd = Actuation::default();
    assert_eq!(
        sup.step(&inp, |f| f(14.0, 8.0, 1.0), &mut cmd),
        SupervisorReason::None
    );
}
