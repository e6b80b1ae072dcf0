//! Issue 5 through the three processes: every moving-obstacle scenario (and `busy_road`), at its
//! own seed and method and under every forced method (`truck-sim run --method M`), reaches the
//! goal without collision and keeps the MPC's margins, and the `methodN` scenarios really engage
//! Method N (report.json `controller.method_ticks`).
use tests::*;

/// config/defaults/controller.toml `[mpc] static_margin_m` and `moving_margin_m`.
const STATIC_MARGIN_M: f64 = 0.5;
const MOVING_MARGIN_M: f64 = 1.0;

/// The moving-obstacle scenarios with the method their file sets (`None`: "auto").
const SCENARIOS: [(&str, Option<usize>); 9] = [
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
];

/// `truck-sim run` of scenario `name`, with `--method` and `--seed` when given; the report and
/// the output folder.
fn run_with(
    name: &str,
    method: Option<&str>,
    seed: Option<&str>,
) -> (serde_json::Value, std::path::PathBuf) {
    let file = scenario(name);
    let out = out_dir(&format!(
        "mpc-{name}-{}-{}",
        method.unwrap_or("own"),
        seed.unwrap_or("own")
    ));
    let mut args = vec![
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(m) = method {
        args.extend(["--method", m]);
    }
    if let Some(s) = seed {
        args.extend(["--seed", s]);
    }
    let o = truck_sim(&args, std::time::Duration::from_secs(600));
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    (report(&out), out)
}

fn run(name: &str, method: Option<&str>) -> serde_json::Value {
    run_with(name, method, None).0
}

/// Whether scenario `name` has static and moving obstacles.
fn kinds(name: &str) -> (bool, bool) {
    let s = config::load_scenario(&scenario(name)).unwrap().scenario;
    (
        !s.static_obstacles.is_empty(),
        !s.moving_obstacles.is_empty(),
    )
}

/// What is wrong with one run's report (empty when nothing is).
fn problems(r: &serde_json::Value) -> Vec<String> {
    let mut p = Vec::new();
    if r["controller_kind"] != "mpc" {
        p.push(format!("controller {}", r["controller_kind"]));
    }
    if r["outcome"] != "goal_reached" {
        p.push(format!("outcome {}", r["outcome"]));
    }
    if count(r, &["collisions"]) != 0 {
        p.push(format!("{} collisions", r["collisions"]));
    }
    // `null` only for a kind of obstacle the scenario does not have; missing or non-finite
    // figures fail (`tests::clearance`).
    let name = r["scenario"].as_str().expect("scenario name");
    let (has_static, has_moving) = kinds(name);
    assert!(has_moving, "{name}: a moving-obstacle scenario without one");
    if let Some(s) = clearance(r, "min_clearance_static_m", has_static) {
        if s < STATIC_MARGIN_M {
            p.push(format!("static clearance {s:.3} m < {STATIC_MARGIN_M}"));
        }
    }
    if let Some(m) = clearance(r, "min_clearance_moving_m", has_moving) {
        if m < MOVING_MARGIN_M {
            p.push(format!("moving clearance {m:.3} m < {MOVING_MARGIN_M}"));
        }
    }
    p
}

fn summary(r: &serde_json::Value) -> String {
    format!(
        "{} in {} s, clearance static {} / moving {} m, method ticks {}",
        r["outcome"],
        r["sim_time_s"],
        r["min_clearance_static_m"],
        r["min_clearance_moving_m"],
        r["controller"]["method_ticks"]
    )
}

#[test]
fn moving_obstacle_scenarios_reach_the_goal_with_the_margin() {
    let mut bad = Vec::new();
    for (name, method) in SCENARIOS {
        let r = run(name, None);
        println!("{name}: {}", summary(&r));
        let ticks = &r["controller"]["method_ticks"];
        let engaged: Vec<u64> = (0..4)
            .map(|i| {
                ticks[i]
                    .as_u64()
                    .unwrap_or_else(|| panic!("{name}: method_ticks = {ticks}"))
            })
            .collect();
        let mut p = problems(&r);
        if engaged.iter().sum::<u64>() == 0 {
            p.push("no method engaged".into());
        }
        // A method engages only through a selection (4.3.6), which report.json times.
        if count(&r, &["controller", "method_selection_ticks"]) == 0 {
            p.push("no method selection reported".into());
        }
        for k in [
            "estimator_us",
            "mpc_prepare_us",
            "qp_build_us",
            "qp_solve_us",
            "method_selection_us",
        ] {
            // Present and finite (a wall time: its value is not checked).
            num(&r, &["controller", k, "p99"]);
        }
        if let Some(m) = method {
            if engaged[m - 1] == 0 {
                p.push(format!("Method {m} never engaged"));
            }
        }
        if !p.is_empty() {
            bad.push(format!("{name}: {}", p.join(", ")));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn every_scenario_under_every_forced_method_keeps_the_margins() {
    // The acceptance's "each method that applies to it and under auto": all four and auto on
    // every scenario (the README's methods table); the scenario's own setting is the test above.
    let mut bad = Vec::new();
    for (name, own) in SCENARIOS {
        for m in ["1", "2", "3", "4", "auto"] {
            if own.map(|n| n.to_string()).as_deref().unwrap_or("auto") == m {
                continue;
            }
            let r = run(name, Some(m));
            println!("{name} --method {m}: {}", summary(&r));
            assert_eq!(r["controller"]["moving_obstacle_method"], m, "{name}");
            let p = problems(&r);
            if !p.is_empty() {
                bad.push(format!("{name} --method {m}: {}", p.join(", ")));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn a_truck_standing_still_away_from_its_goal_asks_for_a_new_plan_and_the_run_goes_on() {
    // `slow_wide_crossing`: the truck yields to a wide vehicle crossing at 1.2 m/s and stands
    // still for longer than `replan.stuck_s`, so it asks for a `Stuck` re-plan from where it
    // stands, and then drives on to the goal. (Sessions 7 and 8 used busy_road under forced
    // methods at other seeds; since session 9's rear and side radars none of busy_road, parking_lot,
    // start_facing_away, u_turn, narrow_passage or two_obstacles at seeds 1-3 under any method
    // stands still any more.) Without the `Stuck` request a truck that stopped beside an
    // obstacle, off its path, stood until the timeout.
    let (r, out) = run_with("slow_wide_crossing", None, None);
    println!("slow_wide_crossing: {}", summary(&r));
    let requests: Vec<ipc_types::msg::PlanRequest> = read_log(&out.join("log/plan_request.bin"));
    let stuck = requests
        .iter()
        .filter(|q| q.reason == ipc_types::msg::ReplanReason::Stuck)
        .count();
    assert!(stuck >= 1, "no Stuck request among {}", requests.len());
    assert_eq!(r["outcome"], "goal_reached", "{r}");
    assert_eq!(r["collisions"], 0);
}
