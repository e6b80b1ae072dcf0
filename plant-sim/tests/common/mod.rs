//! Scenario builders shared by the plant tests.
#![allow(dead_code)]

use config::{Loaded, VehicleParams};

/// A scenario on a 400 m × 400 m map with the truck at the origin facing +X, goal far away,
/// plus `extra` TOML (obstacles, override tables) appended.
pub fn scenario(extra: &str) -> Loaded {
    scenario_with(
        "duration_s = 1000.0",
        "x = 150.0\ny = 150.0\nheading = 0.0",
        extra,
    )
}

/// Like [`scenario`] with the duration line and the goal table's body given.
pub fn scenario_with(duration: &str, goal: &str, extra: &str) -> Loaded {
    let text = format!(
        r#"
name = "t"
seed = 7
{duration}
[map]
x_min = -200.0
x_max = 200.0
y_min = -200.0
y_max = 200.0
[start]
x = 0.0
y = 0.0
heading = 0.0
speed = 0.0
[goal]
{goal}
{extra}
"#
    );
    match config::load_scenario_str(&text, "test.toml") {
        Ok(l) => l,
        Err(e) => panic!("test scenario invalid: {e}\n{text}"),
    }
}

/// The default vehicle, optionally with `[vehicle]` overrides.
pub fn vehicle(overrides: &str) -> VehicleParams {
    scenario(&format!("[vehicle]\n{overrides}")).params.vehicle
}

/// Sensor override table that turns every noise source off.
pub const NO_NOISE: &str = r#"
[sensors.gps]
position_std_m = 0.0
heading_std_rad = 0.0
[sensors.wheel_speed]
std_mps = 0.0
[sensors.imu]
yaw_rate_std_radps = 0.0
accel_std_mps2 = 0.0
[sensors.radar]
range_std_m = 0.0
bearing_std_rad = 0.0
range_rate_std_mps = 0.0
radius_std_m = 0.0
[sensors.rear_radar]
range_std_m = 0.0
bearing_std_rad = 0.0
range_rate_std_mps = 0.0
radius_std_m = 0.0
[sensors.left_radar]
range_std_m = 0.0
bearing_std_rad = 0.0
range_rate_std_mps = 0.0
radius_std_m = 0.0
[sensors.right_radar]
range_std_m = 0.0
bearing_std_rad = 0.0
range_rate_std_mps = 0.0
radius_std_m = 0.0
"#;
