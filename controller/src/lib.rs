//! Controller-side algorithms and the fixed-rate runtime: the controller's tick
//! ([`tick::ControllerCore`]), path following, and the helpers the controller and planner
//! processes (`src/bin/`) are built from.
#![deny(missing_docs)]

pub use ipc_types::alloc_count;
pub mod baseline;
pub mod estimator;
pub mod mpc;
pub mod path;
pub mod planner;
pub mod supervisor;
pub mod tick;
