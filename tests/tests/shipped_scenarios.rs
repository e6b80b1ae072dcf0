//! Every shipped scenario of `scenarios/` (issue 15), under the default controller (the
//! MPC since issue 19, forward and in reverse: `u_turn`, `parking_lot` and `start_facing_away`
//! among them): through the three processes, each ends as its file says — `no_path*` scenarios with outcome `no_path` (and long before their
//! `duration_s`), every other one at the goal — with 0 collisions, and the safety supervisor
//! never intervenes (a healthy run needs no last line of defence), and neither the controller
//! nor plant-sim allocates after init (issue 16, iceoryx2 included). Missing fields fail.
use tests::*;

/// The `*.toml` files of `scenarios/` (README, "Scenarios and parameters").
const SHIPPED_SCENARIOS: usize = 32;

#[test]
fn every_shipped_scenario_ends_as_intended_without_collision_or_supervisor_stop() {
    let dir = repo().join("scenarios");
    let files = scenario_files(&dir);
    // Exactly the shipped set: a scenario that stops loading, or a new one, changes the count
    // (update it when a scenario is added or moves up from known_failures/).
    assert_eq!(files.len(), SHIPPED_SCENARIOS, "{files:#?}");
    let mut problems = Vec::new();
    for f in &files {
        let name = f.file_stem().unwrap().to_str().unwrap().to_string();
        let out = out_dir(&format!("shipped-{name}"));
        let r = run_report(f, &out);
        let want = if name.starts_with("no_path") {
            "no_path"
        } else {
            "goal_reached"
        };
        let collisions = num(&r, &["collisions"]);
        let interventions = num(&r, &["controller", "supervisor_interventions"]);
        let t = num(&r, &["sim_time_s"]);
        let allocs = count(&r, &["controller", "allocations_after_init"]);
        let plant_allocs = count(&r, &["plant", "allocations_after_init"]);
        let line = format!(
            "{name}: {} after {t:.1} s ({}), {collisions} collisions, {interventions} supervisor interventions, allocations after init: controller {allocs}, plant-sim {plant_allocs}",
            r["outcome"], r["controller_kind"]
        );
        eprintln!("{line}");
        if r["outcome"] != want
            || collisions != 0.0
            || interventions != 0.0
            || allocs != 0
            || plant_allocs != 0
        {
            problems.push(line);
        } else if want == "no_path" && t > 30.0 {
            problems.push(format!("{line}: no_path should end within the retries"));
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!(problems.is_empty(), "{problems:#?}");
}
