//! Controller-side algorithms and the fixed-rate runtime: the controller's tick
//! ([`tick::ControllerCore`]), path following, and the helpers the controller process
//! (`src/bin/controller.rs`) is built from. The planner process is the `planner` crate.
#![deny(missing_docs)]

pub use ipc_types::alloc_count;
pub mod baseline;
pub mod estimator;
pub mod mpc;
pub mod path;
pub mod supervisor;
pub mod tick;
