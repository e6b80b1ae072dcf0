use std::path::Path;

#[test]
fn straight_scenario_loads_with_defaults() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/straight.toml");
    let l = config::load_scenario(&root).unwrap();
    assert_eq!(l.scenario.name, "straight");
    assert_eq!(l.params.vehicle.mass_kg, 8000.0);
    assert_eq!(l.params.controller.period_ns(), 20_000_000);
}

#[test]
fn override_and_unknown_fields() {
    let text = r#"
name = "x"
seed = 1
duration_s = 10.0
bogus = 3
[map]
x_min = 0.0
x_max = 10.0
y_min = 0.0
y_max = 10.0
[start]
x = 1.0
y = 1.0
heading = 0.0
[goal]
x = 9.0
y = 9.0
heading = 0.0
[vehicle]
mass_kg = 9000.0
wheel_count = 6
"#;
    let e = config::load_scenario_str(text, "t.toml").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("t.toml: bogus"), "{msg}");
    assert!(msg.contains("vehicle.wheel_count"), "{msg}");
    let ok = text
        .replace("bogus = 3\n", "")
        .replace("wheel_count = 6\n", "");
    let l = config::load_scenario_str(&ok, "t.toml").unwrap();
    assert_eq!(l.params.vehicle.mass_kg, 9000.0);
}

#[test]
fn moving_obstacle_method_parses_from_a_command_line_word() {
    use config::MovingObstacleMethod as M;
    for (s, m) in [
        ("1", M::PassBehind),
        ("2", M::Yield),
        ("3", M::PassAhead),
        ("4", M::TimeVarying),
        ("auto", M::Auto),
    ] {
        assert_eq!(s.parse::<M>(), Ok(m), "{s}");
        assert_eq!(m.as_str(), s);
    }
    for s in ["0", "5", "Auto", "", "two"] {
        let e = s.parse::<M>().unwrap_err();
        assert!(e.contains("allowed 1, 2, 3, 4 or \"auto\""), "{s}: {e}");
    }
}
