//! Plain-data messages shared by the plant simulator, the controller, the planner and the CAN
//! side.
//!
//! Every type here is `#[repr(C)]`, `Copy`, fixed-size and free of pointers, so it can be placed in
//! iceoryx2 shared memory as it is (`ZeroCopySend`) and recorded with postcard (`serde`). Every
//! message starts with a [`Header`]. Capacities are named constants; a producer that has more
//! items than a capacity keeps the first ones and counts the overflow in the message.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
pub mod alloc_count;
#[cfg(feature = "bus")]
pub mod bus;
pub mod can;
pub mod geometry;
#[cfg(feature = "std")]
pub mod latency;
pub mod msg;
#[cfg(feature = "bus")]
pub mod pool_service;
#[cfg(feature = "bus")]
pub mod process;

pub use msg::*;
