//! Code shared by the host, the simulator and servo-side firmware: no allocation, no I/O.
//!
//! Today it holds the message types of the data path that every crate agrees on: the 13-joint
//! keypoint layout of a conductor's upper body. The Dynamixel codec, unit conversions and the
//! safety limiter join it as they are built.
//!
//! The crate is `no_std` outside its tests, so that it can run on a microcontroller.
#![cfg_attr(not(test), no_std)]
#![warn(missing_docs)]

pub mod keypoints;

pub use keypoints::{Joint, KEYPOINT_COUNT, KeypointFrame};
