//! Issue 4 in closed loop with the baseline controller: the six planner scenarios reach their
//! goals without collision, the obstacles being found by the radar during the run and the
//! planner re-planning where they cut the path.
use tests::*;

fn run(name: &str) -> serde_json::Value {
    run_report(&scenario(name), &out_dir(&format!("plan-{name}")))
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
