//! Robot descriptions, forward and inverse kinematics, and retargeting of the conductor's
//! keypoints ([`firmware_shared::KeypointFrame`]) to a robot's joint angles.
//!
//! Nothing is implemented here yet: the kinematics issue builds this crate. It is a workspace
//! member now so that the dependency graph of `../shared/DESIGN.md` holds from the start.
#![warn(missing_docs)]
