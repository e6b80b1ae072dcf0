//! The plant: the truth of a run, as a library the plant-sim process drives once per control
//! tick, plus the CAN side of the truck (`can_io`: SocketCAN and candump logs; `ecu`).
//!
//! - [`model`]: the 7-state truck model of section 2.3 with RK4 and backward-Euler (3.10.2) steps;
//! - [`world`]: static and moving obstacles under the motion models of 3.7, in closed form;
//! - [`sensors`]: GPS, wheel speed, IMU and radar of 2.2 with seeded noise and fault injection;
//! - [`rng`]: the deterministic random numbers behind the noise;
//! - [`plant`]: [`Plant`], which ties them together: `new` once, then `advance` every tick.
#![deny(missing_docs)]

pub mod can_io;
pub mod ecu;
pub mod model;
pub mod plant;
pub mod rng;
pub mod sensors;
pub mod world;

pub use model::{Inputs, Powertrain, TruckModel};
pub use plant::{GoalError, Plant, PlantInitError};
pub use sensors::SensorStats;
pub use world::World;
