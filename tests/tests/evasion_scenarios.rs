//! The evasion scenarios of issue 15 (`scenarios/evasion/`): campaign fields where only
//! the safety supervisor's evasion keeps a moving obstacle from running into the standing truck.
//! Each failed before the change its header names (a collision or a timeout) and must now reach
//! the goal with 0 collisions, after at least one evasion. (The shipped scenarios of
//! `scenarios/` must pass without any intervention; these need one.)
use tests::*;

/// The `*.toml` files of `scenarios/evasion/`.
const EVASION_SCENARIOS: usize = 3;

#[test]
fn every_evasion_scenario_reaches_the_goal_after_an_evasion_without_collision() {
    let dir = repo().join("scenarios/evasion");
    let files = scenario_files(&dir);
    assert_eq!(files.len(), EVASION_SCENARIOS, "{files:#?}");
    let mut problems = Vec::new();
    for f in &files {
        let name = f.file_stem().unwrap().to_str().unwrap().to_string();
        let out = out_dir(&format!("evasion-{name}"));
        let r = run_report(f, &out);
        let collisions = count(&r, &["collisions"]);
        let evasions = count(&r, &["controller", "supervisor_evasions"]);
        let line = format!(
            "{name}: {} after {:.1} s, {collisions} collisions, {evasions} evasions",
            r["outcome"],
            num(&r, &["sim_time_s"])
        );
        eprintln!("{line}");
        if r["outcome"] != "goal_reached" || collisions != 0 || evasions == 0 {
            problems.push(line);
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!(problems.is_empty(), "{problems:#?}");
}
