//! Unit tests of the field generator: determinism, pose clearance, feasibility labels.

use super::*;

#[test]
fn same_seed_and_index_draw_the_same_field_and_keep_the_poses_clear() {
    let params = default_params();
    let chk = Checker::new(&params);
    for i in 0..40 {
        let a = toml_text(&draw_field(5, i, true, &chk), "x");
        let b = toml_text(&draw_field(5, i, true, &chk), "x");
        assert_eq!(a, b);
        let l = config::load_scenario_str(&a, "t").unwrap();
        let fp = params.vehicle.footprint();
        for o in &l.scenario.static_obstacles {
            for (x, y, h) in [
                (
                    l.scenario.start.x,
                    l.scenario.start.y,
                    l.scenario.start.heading,
                ),
                (
                    l.scenario.goal.x,
                    l.scenario.goal.y,
                    l.scenario.goal.heading,
                ),
            ] {
                assert!(fp.circle_clearance(x, y, h, o.x, o.y, o.radius) >= POSE_CLEARANCE_M);
            }
        }
        let s = &l.scenario.start;
        for m in &l.scenario.moving_obstacles {
            assert!(
                fp.circle_clearance(s.x, s.y, s.heading, m.x, m.y, m.radius) >= MOVER_CLEARANCE_M
            );
        }
        let n = l.scenario.static_obstacles.len();
        assert!((4..=18).contains(&n), "{n}");
    }
    let a = toml_text(&draw_field(5, 0, false, &chk), "x");
    let b = toml_text(&draw_field(6, 0, false, &chk), "x");
    assert_ne!(a, b);
}

#[test]
fn a_goal_inside_a_closed_ring_of_obstacles_is_infeasible_and_an_open_field_is_not() {
    let params = default_params();
    let map = config::MapBounds {
        x_min: MAP.x_min,
        x_max: MAP.x_max,
        y_min: MAP.y_min,
        y_max: MAP.y_max,
        origin_lat: 59.0,
        origin_lon: 17.0,
    };
    let mut feas = Feasibility::new(&params, &map).unwrap();
    let mut text = String::from(
        "name = \"ring\"\nseed = 1\nduration_s = 10.0\n[map]\nx_min = 0.0\nx_max = 160.0\ny_min = -50.0\ny_max = 50.0\n[start]\nx = 10.0\ny = 0.0\nheading = 0.0\n[goal]\nx = 100.0\ny = 0.0\nheading = 0.0\n",
    );
    let open = config::load_scenario_str(&text, "open").unwrap();
    let (ok, why, len) = feas.check(&open);
    assert!(ok, "{why}");
    assert!(len.unwrap() >= 90.0);
    for k in 0..16 {
        let a = k as f64 * std::f64::consts::TAU / 16.0;
        text.push_str(&format!(
            "[[static_obstacle]]\nx = {:.3}\ny = {:.3}\nradius = 3.0\n",
            100.0 + 12.0 * a.cos(),
            12.0 * a.sin()
        ));
    }
    let ring = config::load_scenario_str(&text, "ring").unwrap();
    let (ok, why, len) = feas.check(&ring);
    assert!(!ok && len.is_none());
    assert!(why.contains("no margin either"), "{why}");
}

#[test]
fn a_mover_that_runs_into_the_standing_start_at_once_makes_a_field_infeasible() {
    let base = "name = \"m\"\nseed = 1\nduration_s = 10.0\n[map]\nx_min = 0.0\nx_max = 160.0\ny_min = -50.0\ny_max = 50.0\n[start]\nx = 10.0\ny = 0.0\nheading = 0.0\n[goal]\nx = 100.0\ny = 0.0\nheading = 0.0\n";
    // A 1 m mover 4 m left of the truck's middle, crossing at 3 m/s: contact at 0.75 s (half width 1.25 m).
    let mover = |start: f64| {
        format!(
            "[[moving_obstacle]]\nx = 12.0\ny = 4.5\nheading = -1.5708\nspeed = 3.0\nradius = 1.0\nmodel = \"constant_velocity\"\nturn_rate = 0.0\nstart_time_s = {start}\n"
        )
    };
    let l = config::load_scenario_str(&format!("{base}{}", mover(0.0)), "m").unwrap();
    let why = mover_reaches_the_start(&l).expect("infeasible");
    assert!(
        why.contains("moving obstacle 0") && why.contains("t = 0.75 s"),
        "{why}"
    );
    // The same mover appearing 3 s later, after the truck could react: not this rule's.
    let l = config::load_scenario_str(&format!("{base}{}", mover(3.0)), "m").unwrap();
    assert_eq!(mover_reaches_the_start(&l), None);
    // Nothing moving: never.
    let l = config::load_scenario_str(base, "m").unwrap();
    assert_eq!(mover_reaches_the_start(&l), None);
}

#[test]
fn overlap_stats_count_nested_and_overlapping_pairs() {
    let c = |x, y, r| Circle { x, y, r };
    let (n, o, g) = overlap_stats(&[
        c(0.0, 0.0, 5.0),
        c(1.0, 0.0, 2.0),
        c(6.0, 0.0, 2.0),
        c(30.0, 0.0, 1.0),
    ]);
    assert_eq!((n, o, g), (1, 1, 3));
}
