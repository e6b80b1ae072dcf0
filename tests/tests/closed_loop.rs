//! End to end through the three processes: the straight scenario reaches its goal.
use std::time::Duration;
use tests::*;

#[test]
fn straight_scenario_reaches_the_goal_through_three_processes() {
    let out = out_dir("straight");
    let o = truck_sim(
        &[
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "truck-sim failed: {stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("straight: goal_reached"), "{stdout}");
    let r = report(&out);
    assert_eq!(r["outcome"], "goal_reached");
    let l = config::load_scenario(&scenario("straight")).unwrap();
    let tol = &l.params.controller.goal;
    assert!(num(&r, &["goal_error", "position_m"]) <= tol.position_m);
    assert!(num(&r, &["goal_error", "heading_rad"]) <= tol.heading_rad);
    assert!(num(&r, &["goal_error", "speed_mps"]) < tol.speed_mps);
    assert_eq!(count(&r, &["collisions"]), 0);
    assert!(count(&r, &["controller", "ticks"]) > 100);
    // Nothing after init, iceoryx2 included (see README, "Allocations"): the controller
    // connects all its ports during init and its loans come from the fixed pool.
    assert_controller_allocates_nothing(&r);
    assert!(out.join("trajectory.svg").exists());
    for t in [
        "sensors",
        "actuation",
        "plan_request",
        "path",
        "controller_state",
        "truth",
    ] {
        assert!(
            out.join("log")
                .join(format!("{t}.bin"))
                .metadata()
                .unwrap()
                .len()
                > 0,
            "{t}"
        );
    }
}
