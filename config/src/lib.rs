//! Typed parameters and scenarios, read and validated once at start-up.
//!
//! Defaults live in TOML files under the repository's `config/` folder (each value with a comment
//! saying where it comes from) and are compiled into the binaries, so a binary runs from any
//! directory. A scenario file (format in `INTERFACES.md`) may override any default in its
//! optional `[vehicle]`, `[sensors]`, `[controller]` and `[planner]` tables. Every problem found
//! is reported at once, each with the file, the field, the value and what is allowed.
#![deny(missing_docs)]

pub mod controller;
pub mod estimator;
mod load;
pub mod mpc;
pub mod planner;
pub mod scenario;
pub mod sensors;
mod validate;
pub mod vehicle;

pub use controller::{ControllerKind, ControllerParams, MovingObstacleMethod, SupervisorParams};
pub use load::{load_scenario, load_scenario_str, Loaded};
pub use mpc::MpcParams;
pub use planner::PlannerParams;
pub use scenario::{Goal, MapBounds, MovingObstacle, ObstacleModel, Scenario, StaticObstacle};
pub use sensors::SensorParams;
pub use validate::{ConfigError, ConfigErrors, Issues};
pub use vehicle::VehicleParams;

/// All parameters of a run: the defaults with the scenario's overrides applied.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Truck model constants (2.3).
    pub vehicle: VehicleParams,
    /// Sensor rates, noise and ranges (2.2).
    pub sensors: SensorParams,
    /// Controller set-up.
    pub controller: ControllerParams,
    /// High-level planner set-up.
    pub planner: PlannerParams,
}
