//! The world's motion models (3.7) against closed form.

mod common;

use ipc_types::{Truth, MAX_WORLD_OBSTACLES};
use plant_sim::World;

const MOVERS: &str = r#"
[[static_obstacle]]
x = 50.0
y = 50.0
radius = 3.0

[[moving_obstacle]]          # id 1
x = 10.0
y = -20.0
heading = 0.3
speed = 4.0
radius = 1.0
model = "constant_position"

[[moving_obstacle]]          # id 2
x = -30.0
y = 20.0
heading = -0.7
speed = 3.0
radius = 1.5
model = "constant_velocity"

[[moving_obstacle]]          # id 3
x = 20.0
y = 40.0
heading = 2.0
speed = 5.0
radius = 1.0
model = "coordinated_turn"
turn_rate = 0.25

[[moving_obstacle]]          # id 4: appears at 12.5 s
x = -50.0
y = -50.0
heading = 0.0
speed = 2.0
radius = 1.0
model = "constant_velocity"
start_time_s = 12.5

[[moving_obstacle]]          # id 5: coordinated turn with ω = 0 is a straight line
x = 0.0
y = 100.0
heading = 1.0
speed = 2.0
radius = 1.0
model = "coordinated_turn"
turn_rate = 0.0
"#;

#[test]
fn motion_models_match_closed_form() {
    let l = common::scenario(MOVERS);
    let mut w = World::new(&l.scenario).unwrap();
    assert_eq!(w.len(), 6);
    // Coordinated turn: centre of the circle, radius v/ω, to the left for ω > 0.
    let (v, om, h0) = (5.0, 0.25, 2.0f64);
    let r = v / om;
    let (ccx, ccy) = (20.0 - r * h0.sin(), 40.0 + r * h0.cos());
    let mut t: f64 = 0.0;
    while t <= 60.0 {
        w.set_time(t);
        let s = w.states();
        // Static and constant position never move.
        assert_eq!((s[0].x, s[0].y, s[0].speed), (50.0, 50.0, 0.0));
        assert_eq!((s[1].x, s[1].y, s[1].speed), (10.0, -20.0, 0.0));
        // Constant velocity (3.12).
        let (px, py) = (
            -30.0 + 3.0 * t * (-0.7f64).cos(),
            20.0 + 3.0 * t * (-0.7f64).sin(),
        );
        assert!(
            (s[2].x - px).abs() < 1e-9 && (s[2].y - py).abs() < 1e-9,
            "t {t}"
        );
        // Coordinated turn (3.13): on the circle, heading ψ0 + ωt, tangent velocity.
        let d = (s[3].x - ccx).hypot(s[3].y - ccy);
        assert!((d - r).abs() < 1e-9, "t {t}: radius {d} vs {r}");
        let hd = ipc_types::geometry::wrap_angle(s[3].heading - (h0 + om * t));
        assert!(hd.abs() < 1e-9, "t {t}: heading");
        let expect_x = ccx + r * (h0 + om * t).sin();
        let expect_y = ccy - r * (h0 + om * t).cos();
        assert!((s[3].x - expect_x).abs() < 1e-9 && (s[3].y - expect_y).abs() < 1e-9);
        assert!((s[3].vx.hypot(s[3].vy) - v).abs() < 1e-12);
        // Late appearance: inactive before 12.5 s, then moves from its scenario position.
        assert_eq!(s[4].active, t >= 12.5, "t {t}");
        let tau = (t - 12.5).max(0.0);
        assert!((s[4].x - (-50.0 + 2.0 * tau)).abs() < 1e-9);
        // ω = 0 coordinated turn = constant velocity.
        assert!((s[5].x - 2.0 * t * 1.0f64.cos()).abs() < 1e-9);
        assert!((s[5].y - (100.0 + 2.0 * t * 1.0f64.sin())).abs() < 1e-9);
        t += 0.37;
    }
    // One full turn brings the CT obstacle back to its start.
    w.set_time(2.0 * std::f64::consts::PI / om);
    let s = w.states()[3];
    assert!((s.x - 20.0).abs() < 1e-9 && (s.y - 40.0).abs() < 1e-9);
}

#[test]
fn truth_lists_every_obstacle() {
    let l = common::scenario(MOVERS);
    let mut w = World::new(&l.scenario).unwrap();
    w.set_time(5.0);
    let mut t = Truth::default();
    let n = w.fill_truth(&mut t.obstacles);
    assert_eq!(n, 6);
    let o = &t.obstacles[..n];
    assert!(!o[0].moving && o[0].active && o[0].radius == 3.0);
    assert!(o[2].moving && o[2].speed == 3.0 && o[2].id == 2);
    assert!(!o[4].active);
    assert_eq!(o[1].speed, 0.0);
    assert!(n <= MAX_WORLD_OBSTACLES);
}
