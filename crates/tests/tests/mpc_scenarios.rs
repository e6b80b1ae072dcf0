//! Issue 5 through the three processes: every moving-obstacle scenario (and `busy_road`), at its
//! own seed and method, reaches the goal without collision, keeps the MPC's moving-obstacle
//! margin, and the `methodN` scenarios really engage Method N (report.json `controller.method_ticks`).
use tests::*;

fn run(name: &str) -> serde_json::Value {
    run_report(&scenario(name), &out_dir(&format!("mpc-{name}")))
}

#[test]
fn moving_obstacle_scenarios_reach_the_goal_with_the_margin() {
    // config/controller.toml [mpc] moving_margin_m, less 5 cm: the constraints are soft and the
    // MPC plans on the estimate (crossing_right keeps 0.98 m at seed 7).
    let margin = 1.0 - 0.05;
    for (name, method) in [
        ("crossing_left", None),
        ("crossing_right", None),
        ("oncoming", None),
        ("cut_in", None),
        ("method1", Some(1)),
        ("method2", Some(2)),
        ("method3", Some(3)),
        ("method4", Some(4)),
        // The deadline report's load case: 10 static and 3 moving obstacles.
        ("busy_road", None),
    ] {
        let r = run(name);
        let ticks = &r["controller"]["method_ticks"];
        println!(
            "{name}: {} in {} s, min clearance {} m, method ticks {ticks}",
            r["outcome"], r["sim_time_s"], r["min_clearance_m"]
        );
        assert_eq!(r["controller_kind"], "mpc", "{name}");
        assert_eq!(r["outcome"], "goal_reached", "{name}: {r}");
        assert_eq!(r["collisions"], 0, "{name}");
        let clearance = r["min_clearance_m"].as_f64().unwrap();
        assert!(clearance >= margin, "{name}: min clearance {clearance} m");
        let engaged: Vec<u64> = (0..4).map(|i| ticks[i].as_u64().unwrap()).collect();
        assert!(engaged.iter().sum::<u64>() > 0, "{name}: no method engaged");
        if let Some(m) = method {
            assert!(engaged[m - 1] > 0, "{name}: Method {m} never engaged");
        }
    }
}
