//! Issue 5's infeasible situation through the real plant: the truck drives at 15 m/s with the
//! MPC and a standing obstacle appears 5 m ahead of its front bumper, far inside its stopping
//! distance (15² / (2 · 6) ≈ 19 m at full brake). The controller must answer with the controlled
//! stop (full stop brake, finite, in-range, rate-limited commands), not a crash or a NaN.
//!
//! In-process lockstep: the real plant (sensors, radar, brake and steering lags) and the whole
//! controller tick (estimator, map, tracker, MPC). The planner's side is the straight path at
//! 15 m/s; to the re-plan requests that follow the obstacle it answers "keep the current path",
//! so the MPC alone has to handle the obstacle. (The planner process is not in this loop: at a
//! cruise speed of 15 m/s it plans for seconds and slows down early, so the situation would not
//! arise.) A collision may still follow, since no command can stop the truck in 5 m; it is
//! reported, and the run must not end in anything but a stop or that collision.
use controller::baseline::straight_path;
use controller::mpc::StopReason;
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{ActuationMode, Outcome, PathMsg, PathStatus, SensorFrame, Truth};
use plant_sim::Plant;

const APPEAR_S: f64 = 2.0;
const SPEED: f64 = 15.0;

/// Front bumper ahead of the reference point (rear axle) for the default vehicle.
fn front_m(p: &config::Params) -> f64 {
    p.vehicle.length_m - p.vehicle.rear_overhang_m
}

fn scenario_file(obstacle_x: f64) -> std::path::PathBuf {
    let dir = tests::out_dir("infeasible-stop");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("sudden_obstacle.toml");
    let toml = format!(
        r#"
name = "sudden_obstacle"
seed = 7
duration_s = 12.0

[map]
x_min = -20.0
x_max = 260.0
y_min = -30.0
y_max = 30.0

[start]
x = 0.0
y = 0.0
heading = 0.0
speed = {SPEED}

[goal]
x = 240.0
y = 0.0
heading = 0.0
speed = 0.0

# Standing, and absent until it appears: a "moving" obstacle with speed 0.
[[moving_obstacle]]
x = {obstacle_x}
y = 0.0
heading = 0.0
speed = 0.0
radius = 1.0
model = "constant_velocity"
turn_rate = 0.0
start_time_s = {APPEAR_S}

[controller]
kind = "mpc"
[controller.replan]
initial_position_std_m = 1.0   # plan at once: the truck is already at speed
"#
    );
    std::fs::write(&f, toml).unwrap();
    f
}

#[test]
fn obstacle_appearing_5m_ahead_at_15mps_gives_the_controlled_stop() {
    let defaults = config::load_scenario(&tests::scenario("straight")).unwrap();
    // Where the bumper will be at APPEAR_S at 15 m/s, plus the 5 m gap and the radius.
    let obstacle_x = SPEED * APPEAR_S + front_m(&defaults.params) + 5.0 + 1.0;
    let loaded = config::load_scenario(&scenario_file(obstacle_x)).unwrap();
    let p = &loaded.params;
    let v = &p.vehicle;
    let dt = 1.0 / p.controller.rate_hz;
    let mut plant = Plant::new(&loaded.scenario, p).unwrap();
    let mut core = ControllerCore::new(&loaded, true).unwrap();
    let mut frame: Box<SensorFrame> = Box::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut answer: Box<PathMsg> = Box::default();
    let mut truth: Box<Truth> = Box::default();
    plant.initial_frame(&mut frame);

    let mut appeared: Option<(u64, f64, f64)> = None; // (tick, gap, speed)
    let mut first_stop: Option<(u64, f64)> = None; // (tick, truck speed)
    let mut last_curv = 0.0_f64;
    let mut outcome = Outcome::Running;
    let mut last_speed = SPEED;
    let mut ticks = 0u64;
    while outcome == Outcome::Running {
        let k = frame.tick;
        core.step(&frame, &mut out);
        if out.request_ready {
            let r = &out.request;
            if k == 0 || core.path().msg.count == 0 {
                straight_path(&r.ego.pose, &r.goal, SPEED, 2.0, &mut answer);
            } else {
                answer.status = PathStatus::KeepCurrent;
            }
            answer.request_id = r.request_id;
            answer.effective_tick = r.effective_tick;
            core.on_path(&answer);
        }
        let a = out.actuation;
        assert!(
            a.vref_mps.is_finite()
                && a.brake_demand_mps2.is_finite()
                && a.curvature_demand_1pm.is_finite(),
            "tick {k}: non-finite command {a:?}"
        );
        assert!(
            (v.min_speed_mps..=v.max_speed_mps).contains(&a.vref_mps),
            "tick {k}: {a:?}"
        );
        assert!(
            (0.0..=v.max_brake_demand_mps2).contains(&a.brake_demand_mps2),
            "tick {k}: {a:?}"
        );
        assert!(
            a.curvature_demand_1pm.abs() <= v.max_curvature_1pm + 1e-12,
            "tick {k}: {a:?}"
        );
        assert!(
            (a.curvature_demand_1pm - last_curv).abs() <= v.max_curvature_rate_1pms * dt + 1e-12,
            "tick {k}: curvature rate {a:?}"
        );
        last_curv = a.curvature_demand_1pm;
        let stopping = matches!(
            a.mode,
            ActuationMode::ControlledStop | ActuationMode::SupervisorStop
        );
        if appeared.is_some() && first_stop.is_none() && stopping {
            // The MPC's infeasible stop, or the safety supervisor's, whichever comes first
            // (the supervisor sees the unconfirmed candidate detections too).
            if a.mode == ActuationMode::ControlledStop {
                let reason = core.mpc_output().map(|m| m.stop_reason);
                assert_eq!(reason, Some(StopReason::Infeasible), "tick {k}");
            }
            first_stop = Some((k, last_speed));
        }
        if let Some((s, _)) = first_stop {
            // Once stopping, the truck keeps braking hard with the set point at most its speed.
            if k < s + 10 {
                assert!(stopping, "tick {k}: {a:?}");
            }
            if stopping {
                assert!(
                    a.brake_demand_mps2 >= p.controller.mpc.stop_brake_mps2 - 1e-9,
                    "tick {k}: {a:?}"
                );
                assert!(a.vref_mps <= last_speed + 1e-9, "tick {k}: {a:?}");
            }
        }

        outcome = plant.advance(Some(&a), &mut frame);
        plant.fill_truth(&mut truth);
        last_speed = truth.truck.v;
        ticks += 1;
        if appeared.is_none() && truth.obstacles[0].active {
            let o = &truth.obstacles[0];
            let gap = o.x - o.radius - (truth.truck.x + front_m(p));
            appeared = Some((truth.tick, gap, truth.truck.v));
        }
    }

    let (t_app, gap, v_app) = appeared.expect("the obstacle appeared");
    // The set-up must be the situation it claims to be.
    assert!((4.0..=6.0).contains(&gap), "gap at appearance {gap:.2} m");
    assert!(v_app >= SPEED - 0.5, "speed at appearance {v_app:.2} m/s");
    let (t_stop, v_stop) = first_stop.unwrap_or_else(|| {
        panic!("no controlled stop after the obstacle appeared at tick {t_app} ({outcome:?} after {ticks} ticks)")
    });
    let reaction_s = (t_stop - t_app) as f64 * dt;
    println!(
        "obstacle at {gap:.2} m ahead at {v_app:.2} m/s (tick {t_app}); controlled stop at tick {t_stop} \
         ({reaction_s:.2} s later, at {v_stop:.2} m/s); run ended {outcome:?} at {:.2} m/s after {ticks} ticks",
        truth.truck.v
    );
    // The radar must see it and the map/tracker confirm it first: a few detections.
    assert!(
        reaction_s <= 0.3,
        "controlled stop {reaction_s:.2} s after appearance"
    );
    assert!(
        matches!(outcome, Outcome::Collision) || truth.truck.v.abs() < 0.1,
        "ended {outcome:?} at {:.2} m/s",
        truth.truck.v
    );
    assert!(
        truth.truck.v < v_stop,
        "no deceleration after the stop command"
    );
}
