//! Issue 15, failure pattern 1 in closed loop: a small obstacle across the edge of a large one
//! (`nested_obstacles`) and a cluster of three overlapping circles (`overlapping_cluster`).
//! Before the map kept overlapping detections apart, it merged them into one averaged circle:
//! 0 of 2 and 0 of 3 obstacles found, a collision at 6 m/s and a 0.11 m graze.
use std::time::Duration;
use tests::*;

fn run(name: &str) {
    let out = out_dir(name);
    let o = truck_sim(
        &[
            "run",
            scenario(name).to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(300),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = report(&out);
    let e = &r["estimator"];
    assert_eq!(r["outcome"], "goal_reached", "{name}: {r}");
    assert_eq!(r["collisions"], 0, "{name}");
    // Every obstacle of the field is mapped once, at its place.
    let truth = e["map_obstacles_true"].as_u64().unwrap();
    let fields = load_scenario(name).static_obstacles.len() as u64;
    assert_eq!(truth, fields, "{name}: {e}");
    assert_eq!(e["map_obstacles_found"], truth, "{name}: {e}");
    assert_eq!(e["map_duplicates"], 0, "{name}: {e}");
    assert_eq!(e["map_false"], 0, "{name}: {e}");
    // The path keeps most of the planner's margin (1.27 and 1.36 m at the scenario seed,
    // 0.95 m and more at seeds 1-5).
    let c = clearance(&r, "min_clearance_static_m", true).expect("static obstacles");
    assert!(c >= 0.5, "{name}: static clearance {c}");
}

fn load_scenario(name: &str) -> config::Scenario {
    config::load_scenario(&scenario(name)).unwrap().scenario
}

#[test]
fn small_obstacle_across_a_large_one_is_mapped_and_avoided() {
    run("nested_obstacles");
}

#[test]
fn cluster_of_overlapping_obstacles_is_mapped_and_avoided() {
    run("overlapping_cluster");
}
