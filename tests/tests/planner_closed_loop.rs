//! Issue 4 in closed loop with the baseline controller (pure pursuit, set explicitly: the
//! default is the MPC, which `shipped_scenarios.rs` runs on the same scenarios): the six planner
//! scenarios reach their goals without collision, the obstacles being found by the radar during
//! the run and the planner re-planning where they cut the path.
use tests::*;

fn run(name: &str) -> serde_json::Value {
    let out = out_dir(&format!("plan-{name}"));
    let file = scenario_with_controller(name, "pure_pursuit", &out.with_extension("scenario"));
    let r = run_report(&file, &out);
    assert_eq!(r["controller_kind"], "pure_pursuit", "{name}");
    r
}

#[test]
fn six_planner_scenarios_reach_the_goal_without_collision() {
    for (name, must_replan) in [
        ("free_space", false),
        ("one_obstacle", true),
        ("two_obstacles", true),
        ("narrow_passage", true),
        ("u_turn", false),
        ("parking_lot", false),
    ] {
        let r = run(name);
        println!(
            "{name}: {} in {} s, min clearance {} m, replans {}",
            r["outcome"], r["sim_time_s"], r["min_clearance_m"], r["planner"]["replans"]
        );
        assert_eq!(r["outcome"], "goal_reached", "{name}: {r}");
        assert_eq!(r["collisions"], 0, "{name}");
        if must_replan {
            assert!(
                r["planner"]["replans"].as_u64().unwrap() > 0,
                "{name}: no replan"
            );
        }
    }
}
