//! Issue 5's tracking criterion through the three processes: on `two_obstacles` the low-level MPC
//! follows the planned path with at most 0.3 m lateral RMS and at most half of the pure-pursuit
//! baseline's, on the same scenario and seed.
use tests::*;

fn run(kind: &str) -> serde_json::Value {
    let out = out_dir(&format!("tracking-{kind}"));
    std::fs::create_dir_all(&out).unwrap();
    let text = std::fs::read_to_string(scenario("two_obstacles")).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("kind = "))
        .expect("two_obstacles.toml sets [controller] kind");
    let file = out.join("two_obstacles.toml");
    let text = text.replace(line, &format!("kind = \"{kind}\""));
    std::fs::write(&file, text).unwrap();
    run_report(&file, &out)
}

#[test]
fn mpc_tracks_two_obstacles_at_most_half_as_far_off_as_pure_pursuit() {
    let pp = run("pure_pursuit");
    let mpc = run("mpc");
    for r in [&pp, &mpc] {
        assert_eq!(r["outcome"], "goal_reached", "{r}");
        assert_eq!(r["collisions"], 0);
    }
    let lat_pp = pp["tracking"]["lateral_rms_m"].as_f64().unwrap();
    let lat_mpc = mpc["tracking"]["lateral_rms_m"].as_f64().unwrap();
    println!(
        "two_obstacles lateral RMS: pure pursuit {lat_pp:.4} m, MPC {lat_mpc:.4} m (ratio {:.2}); \
         min clearance {} / {} m",
        lat_mpc / lat_pp,
        pp["min_clearance_m"],
        mpc["min_clearance_m"]
    );
    assert!(lat_mpc <= 0.3, "MPC lateral RMS {lat_mpc} m");
    assert!(
        lat_mpc <= 0.5 * lat_pp,
        "MPC {lat_mpc} m against pure pursuit {lat_pp} m"
    );
}
