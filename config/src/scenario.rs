//! The scenario file of `INTERFACES.md`: map bounds, start, goal, static and moving obstacles.

use serde::Deserialize;

/// Map bounds and the optional WGS84 origin of the local frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapBounds {
    /// Smallest X [m].
    pub x_min: f64,
    /// Largest X [m].
    pub x_max: f64,
    /// Smallest Y [m].
    pub y_min: f64,
    /// Largest Y [m].
    pub y_max: f64,
    /// Latitude of the local origin [deg].
    #[serde(default = "default_lat")]
    pub origin_lat: f64,
    /// Longitude of the local origin [deg].
    #[serde(default = "default_lon")]
    pub origin_lon: f64,
}

fn default_lat() -> f64 {
    // Södertälje, home of the reference's truck maker.
    59.1955
}
fn default_lon() -> f64 {
    17.6253
}

impl MapBounds {
    /// The local frame of this map.
    pub fn frame(&self) -> ipc_types::geometry::LocalFrame {
        ipc_types::geometry::LocalFrame {
            origin_lat_deg: self.origin_lat,
            origin_lon_deg: self.origin_lon,
        }
    }

    /// True when `(x, y)` lies inside the bounds.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.x_min..=self.x_max).contains(&x) && (self.y_min..=self.y_max).contains(&y)
    }
}

/// Start state.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartState {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    #[serde(default)]
    pub speed: f64,
}

/// Goal as written: x/y or lat/lon.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// X [m].
    pub x: Option<f64>,
    /// Y [m].
    pub y: Option<f64>,
    /// Latitude [deg].
    pub lat: Option<f64>,
    /// Longitude [deg].
    pub lon: Option<f64>,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    #[serde(default)]
    pub speed: f64,
}

/// Resolved goal in the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
}

/// A static circular obstacle (physical size).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticObstacle {
    /// Centre X [m].
    pub x: f64,
    /// Centre Y [m].
    pub y: f64,
    /// Radius [m].
    pub radius: f64,
}

/// Motion model of a moving obstacle (3.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleModel {
    /// 3.7.1.
    ConstantPosition,
    /// 3.7.2.
    ConstantVelocity,
    /// 3.7.3.
    CoordinatedTurn,
}

/// A moving circular obstacle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MovingObstacle {
    /// Initial X [m].
    pub x: f64,
    /// Initial Y [m].
    pub y: f64,
    /// Initial heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Radius [m].
    pub radius: f64,
    /// Motion model.
    pub model: ObstacleModel,
    /// Turn rate [rad/s] (coordinated turn).
    #[serde(default)]
    pub turn_rate: f64,
    /// Time at which it appears [s].
    #[serde(default)]
    pub start_time_s: f64,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name (used for the default output folder).
    pub name: String,
    /// Seed all noise derives from.
    pub seed: u64,
    /// Sim time after which the run ends as `timeout` [s].
    pub duration_s: f64,
    /// Map bounds.
    pub map: MapBounds,
    /// Start state.
    pub start: StartState,
    /// Goal in the local frame.
    pub goal: Goal,
    /// Static obstacles.
    pub static_obstacles: Vec<StaticObstacle>,
    /// Moving obstacles.
    pub moving_obstacles: Vec<MovingObstacle>,
}

/// The file's top level as written (override tables kept raw for merging).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScenarioFile {
    pub name: String,
    pub seed: u64,
    pub duration_s: f64,
    pub map: MapBounds,
    pub start: StartState,
    pub goal: GoalSpec,
    #[serde(default)]
    pub static_obstacle: Vec<StaticObstacle>,
    #[serde(default)]
    pub moving_obstacle: Vec<MovingObstacle>,
    // The override tables are merged from the raw TOML before this struct is built; they are
    // declared here so that `deny_unknown_fields` accepts them.
    #[allow(dead_code)]
    pub vehicle: Option<toml::Table>,
    #[allow(dead_code)]
    pub sensors: Option<toml::Table>,
    #[allow(dead_code)]
    pub controller: Option<toml::Table>,
    #[allow(dead_code)]
    pub planner: Option<toml::Table>,
}
