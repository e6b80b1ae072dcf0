//! A table of invalid scenarios, each with the specific message it must produce. Nothing panics.

const BASE: &str = r#"
name = "t"
seed = 1
duration_s = 30.0
[map]
x_min = -10.0
x_max = 100.0
y_min = -20.0
y_max = 20.0
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = 80.0
y = 0.0
heading = 0.0
"#;

fn with(extra: &str) -> String {
    format!("{BASE}\n{extra}")
}

fn replace(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "{from}");
    BASE.replacen(from, to, 1)
}

#[test]
fn every_invalid_scenario_gets_its_own_message() {
    let cases: Vec<(&str, String, &[&str])> = vec![
        ("unknown top-level field", with("colour = \"red\""), &["colour", "(unknown field)"]),
        ("unknown field in a table", replace("heading = 0.0\n[goal]", "heading = 0.0\nyaw = 1.0\n[goal]"), &["start.yaw", "(unknown field)"]),
        ("unknown override", with("[vehicle]\nwheels = 6"), &["vehicle.wheels", "(unknown field)", "mass_kg"]),
        ("unknown nested override", with("[controller.goal]\nradius = 1.0"), &["controller.goal.radius"]),
        ("NaN", replace("duration_s = 30.0", "duration_s = nan"), &["duration_s", "NaN", "a finite number"]),
        ("infinite", replace("x_max = 100.0", "x_max = inf"), &["map.x_max", "inf", "finite"]),
        ("negative duration", replace("duration_s = 30.0", "duration_s = -5.0"), &["duration_s = -5", "greater than 0"]),
        ("endless duration", replace("duration_s = 30.0", "duration_s = 1e308"), &["duration_s = 1", "at most 86400 s"]),
        ("negative radius", with("[[static_obstacle]]\nx = 40.0\ny = 10.0\nradius = -1.0"), &["static_obstacle[0].radius = -1", "greater than 0"]),
        ("start inside obstacle", with("[[static_obstacle]]\nx = 1.0\ny = 0.0\nradius = 2.0"), &["static_obstacle[0]", "overlap the truck at the start"]),
        ("goal inside obstacle", with("[[static_obstacle]]\nx = 81.0\ny = 0.0\nradius = 2.0"), &["static_obstacle[0]", "overlap the truck at the goal"]),
        ("start outside map", replace("x = 0.0\ny = 0.0\nheading = 0.0\n[goal]", "x = -50.0\ny = 0.0\nheading = 0.0\n[goal]"), &["start = (-50, 0)", "inside the map bounds"]),
        ("goal outside map", replace("x = 80.0\ny = 0.0", "x = 180.0\ny = 0.0"), &["goal = (180.00, 0.00)", "inside the map bounds"]),
        ("goal as x/y and lat/lon", replace("x = 80.0\ny = 0.0", "x = 80.0\ny = 0.0\nlat = 59.2\nlon = 17.6"), &["goal", "not both"]),
        ("goal without position", replace("x = 80.0\ny = 0.0\n", ""), &["goal", "both x and y, or both lat and lon"]),
        ("map bounds reversed", replace("x_max = 100.0", "x_max = -30.0"), &["map.x_max = -30", "greater than map.x_min"]),
        ("wrong type", replace("seed = 1", "seed = \"one\""), &["right type"]),
        ("bad motion model", with("[[moving_obstacle]]\nx = 50.0\ny = 10.0\nheading = 0.0\nspeed = 2.0\nradius = 1.0\nmodel = \"teleport\""), &["teleport"]),
        ("moving obstacle negative start time", with("[[moving_obstacle]]\nx = 50.0\ny = 10.0\nheading = 0.0\nspeed = 2.0\nradius = 1.0\nmodel = \"constant_velocity\"\nstart_time_s = -3.0"), &["moving_obstacle[0].start_time_s = -3", "at least 0"]),
        ("vehicle value out of range", with("[vehicle]\nmass_kg = 10.0"), &["vehicle.mass_kg = 10", "from 500 to 100000"]),
        ("controller rate not a whole ns", with("[controller]\nrate_hz = 30.0"), &["controller.rate_hz = 30", "whole number of nanoseconds"]),
        ("bad method", with("[controller]\nmoving_obstacle_method = 7"), &["moving_obstacle_method 7"]),
        ("syntax error", "name = ".to_string(), &["valid TOML"]),
        ("bad name", replace("name = \"t\"", "name = \"a b\""), &["name = \"a b\"", "letters, digits"]),
    ];
    for (what, text, needles) in cases {
        let r = std::panic::catch_unwind(|| config::load_scenario_str(&text, "case.toml"));
        let r = r.unwrap_or_else(|_| panic!("{what}: the loader panicked"));
        let e = match r {
            Ok(_) => panic!("{what}: accepted an invalid scenario"),
            Err(e) => e.to_string(),
        };
        for n in needles {
            assert!(e.contains(n), "{what}: message lacks {n:?}:\n{e}");
        }
        assert!(e.contains("case.toml"), "{what}: no file name in\n{e}");
    }
}

#[test]
fn all_problems_are_listed_at_once() {
    let text = replace("duration_s = 30.0", "duration_s = -1.0")
        .replace("x = 80.0\ny = 0.0", "x = 500.0\ny = 0.0");
    let e = config::load_scenario_str(&text, "two.toml").unwrap_err();
    assert!(e.0.len() >= 2, "{e}");
}

/// The `*.toml` files of `dir`.
fn scenario_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|f| f.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_shipped_scenario_is_valid() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    // The 32 shipped scenarios, the 5 known failures and the 3 evasion scenarios (README,
    // "Scenarios and parameters"; known_failures/README.md), each loaded. Exact counts: a file that stops being found, or
    // a new one, changes them (update them when a scenario is added or moved).
    for (sub, n) in [("", 32), ("known_failures", 5), ("evasion", 3)] {
        let files = scenario_files(&dir.join(sub));
        for p in &files {
            config::load_scenario(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
        assert_eq!(files.len(), n, "scenarios/{sub}: {files:#?}");
    }
}
