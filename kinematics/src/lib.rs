//! Robot descriptions, forward and inverse kinematics, and retargeting of the conductor's
//! keypoints ([`firmware_shared::KeypointFrame`]) to a robot's joint angles.
//!
//! - [`RobotModel`]: one kinematic tree of bodies and hinges, from MJCF ([`mjcf`]) or URDF
//!   ([`urdf`]), with forward kinematics and geometric Jacobians of any chain;
//! - [`PointIk`]: damped-least-squares IK of one or several points, with joint limits, a
//!   posture term and a smoothness term (toward the previous frame) in the null space, warm
//!   starts and bounded steps;
//! - [`retarget`]: lifting the keypoints to 3D, the retargeting methods and their metrics.
#![warn(missing_docs)]

mod error;
pub mod ik;
pub mod linalg;
pub mod mjcf;
mod model;
pub mod retarget;
pub mod urdf;

use std::path::Path;

pub use error::DescriptionError;
pub use ik::{IkOptions, IkOutcome, PointIk, PointTask, PositionIk};
pub use model::{
    Body, Geom, Hinge, Inertial, JointDynamics, PhysicsOptions, RobotModel, Shape, Site,
};

/// Loads a robot description: MJCF (a `<mujoco>` root) or URDF (a `<robot>` root).
pub fn load(path: &Path) -> Result<RobotModel, DescriptionError> {
    let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let start = text.trim_start();
    let body = start
        .strip_prefix("<?xml")
        .and_then(|rest| rest.split_once("?>").map(|(_, r)| r.trim_start()))
        .unwrap_or(start);
    let body = skip_comments(body);
    if body.starts_with("<mujoco") {
        mjcf::parse(&text, path)
    } else if body.starts_with("<robot") {
        urdf::parse(&text, path)
    } else {
        Err(DescriptionError::UnknownFormat {
            path: path.to_path_buf(),
        })
    }
}

fn skip_comments(mut text: &str) -> &str {
    while let Some(rest) = text.strip_prefix("<!--") {
        text = rest.split_once("-->").map_or("", |(_, r)| r.trim_start());
    }
    text
}
