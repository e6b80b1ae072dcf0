//! Reading a scenario: parse, check every key against the known ones, merge the override tables
//! onto the compiled-in defaults, deserialize into typed structs, then check every value.

use crate::scenario::{Goal, ScenarioFile};
use crate::validate::{ConfigError, ConfigErrors, Issues};
use crate::{ControllerParams, Params, PlannerParams, Scenario, SensorParams, VehicleParams};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

const VEHICLE_DEFAULTS: &str = include_str!("../defaults/vehicle.toml");
const SENSORS_DEFAULTS: &str = include_str!("../defaults/sensors.toml");
const CONTROLLER_DEFAULTS: &str = include_str!("../defaults/controller.toml");
const PLANNER_DEFAULTS: &str = include_str!("../defaults/planner.toml");

/// A scenario and the parameters it pulls in, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    /// The file it came from.
    pub file: PathBuf,
    /// The scenario.
    pub scenario: Scenario,
    /// Defaults with the scenario's overrides.
    pub params: Params,
}

/// Reads and validates the scenario at `path`.
pub fn load_scenario(path: &Path) -> Result<Loaded, ConfigErrors> {
    let label = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| {
        ConfigErrors(vec![ConfigError {
            file: label.clone(),
            field: "-".into(),
            value: "-".into(),
            allowed: format!("a readable TOML file ({e})"),
        }])
    })?;
    let mut l = load_scenario_str(&text, &label)?;
    l.file = path.to_path_buf();
    Ok(l)
}

const TOP_KEYS: &[&str] = &[
    "name",
    "seed",
    "duration_s",
    "map",
    "start",
    "goal",
    "static_obstacle",
    "moving_obstacle",
    "vehicle",
    "sensors",
    "controller",
    "planner",
];
const MAP_KEYS: &[&str] = &[
    "x_min",
    "x_max",
    "y_min",
    "y_max",
    "origin_lat",
    "origin_lon",
];
const START_KEYS: &[&str] = &["x", "y", "heading", "speed"];
const GOAL_KEYS: &[&str] = &["x", "y", "lat", "lon", "heading", "speed"];
const STATIC_KEYS: &[&str] = &["x", "y", "radius"];
const MOVING_KEYS: &[&str] = &[
    "x",
    "y",
    "heading",
    "speed",
    "radius",
    "model",
    "turn_rate",
    "start_time_s",
];

/// Reads and validates scenario text; `label` names it in messages.
pub fn load_scenario_str(text: &str, label: &str) -> Result<Loaded, ConfigErrors> {
    let mut iss = Issues::new(label);
    let root: Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(e) => {
            iss.push("-", "-", format!("valid TOML: {}", e.to_string().trim()));
            return Err(ConfigErrors(iss.list));
        }
    };

    // Unknown keys, all of them, before serde stops at the first.
    check_keys(&mut iss, &root, TOP_KEYS, "");
    for (k, allowed) in [
        ("map", MAP_KEYS),
        ("start", START_KEYS),
        ("goal", GOAL_KEYS),
    ] {
        if let Some(Value::Table(t)) = root.get(k) {
            check_keys(&mut iss, t, allowed, k);
        }
    }
    for (k, allowed) in [
        ("static_obstacle", STATIC_KEYS),
        ("moving_obstacle", MOVING_KEYS),
    ] {
        if let Some(Value::Array(a)) = root.get(k) {
            for (i, v) in a.iter().enumerate() {
                if let Value::Table(t) = v {
                    check_keys(&mut iss, t, allowed, &format!("{k}[{i}]"));
                }
            }
        }
    }

    let vehicle: Option<VehicleParams> = section(&mut iss, &root, "vehicle", VEHICLE_DEFAULTS);
    let sensors: Option<SensorParams> = section(&mut iss, &root, "sensors", SENSORS_DEFAULTS);
    let controller: Option<ControllerParams> =
        section(&mut iss, &root, "controller", CONTROLLER_DEFAULTS);
    let planner: Option<PlannerParams> = section(&mut iss, &root, "planner", PLANNER_DEFAULTS);

    let mut file: Option<ScenarioFile> = None;
    if iss.list.is_empty() {
        match Value::Table(root).try_into::<ScenarioFile>() {
            Ok(f) => file = Some(f),
            Err(e) => iss.push("-", "-", serde_message(&e.to_string())),
        }
    }
    let (Some(file), Some(vehicle), Some(sensors), Some(controller), Some(planner)) =
        (file, vehicle, sensors, controller, planner)
    else {
        return Err(ConfigErrors(iss.list));
    };

    vehicle.validate(&mut iss, "vehicle");
    sensors.validate(&mut iss, "sensors");
    controller.validate(&mut iss, "controller");
    planner.validate(&mut iss, "planner");
    let params = Params {
        vehicle,
        sensors,
        controller,
        planner,
    };
    let scenario = validate_scenario(&mut iss, file, &params);
    if iss.list.is_empty() {
        Ok(Loaded {
            file: PathBuf::from(label),
            scenario: scenario.expect("validated scenario"),
            params,
        })
    } else {
        Err(ConfigErrors(iss.list))
    }
}

fn serde_message(msg: &str) -> String {
    // toml's messages span several lines with a source excerpt; keep them on one.
    let one: Vec<&str> = msg
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    format!("a value of the right type ({})", one.join(" "))
}

fn check_keys(iss: &mut Issues, t: &Table, allowed: &[&str], prefix: &str) {
    for k in t.keys() {
        if !allowed.contains(&k.as_str()) {
            let field = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            iss.push(
                field,
                "(unknown field)",
                format!("one of: {}", allowed.join(", ")),
            );
        }
    }
}

/// Checks `over` against the keys of `defaults` recursively, then merges it in.
fn merge(iss: &mut Issues, defaults: &mut Table, over: &Table, prefix: &str) {
    for (k, v) in over {
        let field = format!("{prefix}.{k}");
        match (defaults.get_mut(k), v) {
            (None, _) => {
                let allowed: Vec<&str> = defaults.keys().map(String::as_str).collect();
                iss.push(
                    field,
                    "(unknown field)",
                    format!("one of: {}", allowed.join(", ")),
                );
            }
            (Some(Value::Table(d)), Value::Table(o)) => merge(iss, d, o, &field),
            (Some(Value::Table(_)), other) => {
                iss.push(field, other, "a table");
            }
            (Some(slot), v) => *slot = v.clone(),
        }
    }
}

fn section<T: DeserializeOwned>(
    iss: &mut Issues,
    root: &Table,
    name: &str,
    defaults_text: &str,
) -> Option<T> {
    let mut defaults: Table = toml::from_str(defaults_text)
        .unwrap_or_else(|e| panic!("compiled-in config/{name}.toml is not valid TOML: {e}"));
    match root.get(name) {
        None => {}
        Some(Value::Table(over)) => {
            let before = iss.list.len();
            merge(iss, &mut defaults, over, name);
            if iss.list.len() != before {
                return None;
            }
        }
        Some(other) => {
            iss.push(name, other, "a table");
            return None;
        }
    }
    match Value::Table(defaults).try_into::<T>() {
        Ok(v) => Some(v),
        Err(e) => {
            iss.push(name, "-", serde_message(&e.to_string()));
            None
        }
    }
}

/// Longest `duration_s` a scenario may ask for [s] (24 h of sim time).
pub const MAX_DURATION_S: f64 = 86_400.0;

fn validate_scenario(iss: &mut Issues, f: ScenarioFile, params: &Params) -> Option<Scenario> {
    if f.name.trim().is_empty()
        || !f
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        iss.push(
            "name",
            format!("{:?}", f.name),
            "a non-empty name of letters, digits, '_' and '-'",
        );
    }
    // A day of sim time at most: longer is a typo (1e308 would never end), not a scenario.
    iss.positive("duration_s", f.duration_s);
    if f.duration_s.is_finite() && f.duration_s > MAX_DURATION_S {
        iss.push(
            "duration_s",
            f.duration_s,
            format!("at most {MAX_DURATION_S} s (24 h of sim time)"),
        );
    }
    let m = &f.map;
    for (k, v) in [
        ("map.x_min", m.x_min),
        ("map.x_max", m.x_max),
        ("map.y_min", m.y_min),
        ("map.y_max", m.y_max),
    ] {
        iss.finite(k, v);
    }
    if m.x_min >= m.x_max {
        iss.push(
            "map.x_max",
            m.x_max,
            format!("greater than map.x_min ({})", m.x_min),
        );
    }
    if m.y_min >= m.y_max {
        iss.push(
            "map.y_max",
            m.y_max,
            format!("greater than map.y_min ({})", m.y_min),
        );
    }
    iss.range("map.origin_lat", m.origin_lat, -89.0, 89.0);
    iss.range("map.origin_lon", m.origin_lon, -180.0, 180.0);

    let s = &f.start;
    for (k, v) in [
        ("start.x", s.x),
        ("start.y", s.y),
        ("start.heading", s.heading),
    ] {
        iss.finite(k, v);
    }
    let v = &params.vehicle;
    iss.range("start.speed", s.speed, v.min_speed_mps, v.max_speed_mps);
    if s.x.is_finite() && s.y.is_finite() && !m.contains(s.x, s.y) {
        iss.push(
            "start",
            format!("({}, {})", s.x, s.y),
            "a position inside the map bounds",
        );
    }

    let g = &f.goal;
    let goal_xy = match (g.x, g.y, g.lat, g.lon) {
        (Some(x), Some(y), None, None) => Some((x, y)),
        (None, None, Some(lat), Some(lon)) => {
            iss.range("goal.lat", lat, -90.0, 90.0);
            iss.range("goal.lon", lon, -180.0, 180.0);
            Some(m.frame().to_local(lat, lon))
        }
        (Some(_), Some(_), Some(_), Some(_))
        | (Some(_), _, Some(_), _)
        | (Some(_), _, _, Some(_))
        | (_, Some(_), Some(_), _)
        | (_, Some(_), _, Some(_)) => {
            iss.push(
                "goal",
                "x/y and lat/lon",
                "either x and y, or lat and lon, not both",
            );
            None
        }
        _ => {
            iss.push("goal", "-", "both x and y, or both lat and lon");
            None
        }
    };
    iss.finite("goal.heading", g.heading);
    iss.range("goal.speed", g.speed, v.min_speed_mps, v.max_speed_mps);
    if let Some((x, y)) = goal_xy {
        iss.finite("goal.x", x);
        iss.finite("goal.y", y);
        if x.is_finite() && y.is_finite() && !m.contains(x, y) {
            iss.push(
                "goal",
                format!("({x:.2}, {y:.2})"),
                "a position inside the map bounds",
            );
        }
    }

    let fp = v.footprint();
    for (i, o) in f.static_obstacle.iter().enumerate() {
        let p = format!("static_obstacle[{i}]");
        iss.finite(&format!("{p}.x"), o.x);
        iss.finite(&format!("{p}.y"), o.y);
        iss.positive(&format!("{p}.radius"), o.radius);
        if !(o.x.is_finite() && o.y.is_finite() && o.radius.is_finite()) {
            continue;
        }
        if s.x.is_finite() && fp.circle_clearance(s.x, s.y, s.heading, o.x, o.y, o.radius) < 0.0 {
            iss.push(
                &p,
                format!("({}, {}, r {})", o.x, o.y, o.radius),
                "an obstacle that does not overlap the truck at the start",
            );
        }
        if let Some((gx, gy)) = goal_xy {
            if fp.circle_clearance(gx, gy, g.heading, o.x, o.y, o.radius) < 0.0 {
                iss.push(
                    &p,
                    format!("({}, {}, r {})", o.x, o.y, o.radius),
                    "an obstacle that does not overlap the truck at the goal",
                );
            }
        }
    }
    if f.static_obstacle.len() + f.moving_obstacle.len() > ipc_types::MAX_WORLD_OBSTACLES {
        iss.push(
            "static_obstacle + moving_obstacle",
            f.static_obstacle.len() + f.moving_obstacle.len(),
            format!(
                "at most {} obstacles in all",
                ipc_types::MAX_WORLD_OBSTACLES
            ),
        );
    }
    for (i, o) in f.moving_obstacle.iter().enumerate() {
        let p = format!("moving_obstacle[{i}]");
        iss.finite(&format!("{p}.x"), o.x);
        iss.finite(&format!("{p}.y"), o.y);
        iss.finite(&format!("{p}.heading"), o.heading);
        iss.range(&format!("{p}.speed"), o.speed, 0.0, 40.0);
        iss.positive(&format!("{p}.radius"), o.radius);
        iss.range(&format!("{p}.turn_rate"), o.turn_rate, -2.0, 2.0);
        iss.non_negative(&format!("{p}.start_time_s"), o.start_time_s);
    }

    let goal = goal_xy.map(|(x, y)| Goal {
        x,
        y,
        heading: g.heading,
        speed: g.speed,
    })?;
    Some(Scenario {
        name: f.name,
        seed: f.seed,
        duration_s: f.duration_s,
        map: f.map,
        start: f.start,
        goal,
        static_obstacles: f.static_obstacle,
        moving_obstacles: f.moving_obstacle,
    })
}
