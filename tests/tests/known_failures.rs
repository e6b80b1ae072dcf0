//! The known failures of issue 15 (`scenarios/known_failures/`, one scenario per
//! failure class; see its README): each should reach its goal without a collision.
//! Ignored because they do not yet; run with `--ignored` to see where a fix stands.
use tests::*;

#[test]
#[ignore = "issue 15: known failures found in session 9 (a 0.3 m/s walker walks into the standing truck; a wide slow crosser followed off the road), session 10 (an edge mover appearing 7 m beside the driving truck) and session 11 (a goal between large obstacles the planner cannot reach on the estimated map) and session 13 (a head-on mover faster than the evasion); passes once each class is fixed"]
fn known_failure_fields_reach_the_goal_without_collision() {
    let dir = repo().join("scenarios/known_failures");
    let files = scenario_files(&dir);
    // One scenario per failure class (known_failures/README.md).
    assert_eq!(files.len(), 5, "{files:#?}");
    let mut bad = Vec::new();
    for f in &files {
        let name = f.file_stem().unwrap().to_str().unwrap().to_string();
        let out = out_dir(&format!("known-{name}"));
        let r = run_report(f, &out);
        if r["outcome"] != "goal_reached" || count(&r, &["collisions"]) != 0 {
            bad.push(format!(
                "{name}: {} ({} collisions)",
                r["outcome"], r["collisions"]
            ));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}
