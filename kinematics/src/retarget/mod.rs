//! Retargeting: a conductor's keypoints to a robot's joint angles, frame by frame.
//!
//! Three methods ([`Method`]): matching the bone directions (upper arm and forearm, lifted to
//! 3D), matching the wrist position scaled to the robot's arm length, and a planar mode that
//! matches the bone directions in the frontal plane only. Each arm is solved by damped least
//! squares ([`PointIk`]) warm-started from the previous frame, with the joint limits, a posture
//! term and bounded steps, so consecutive frames stay close; unreachable targets give the
//! nearest pose and are counted. The head's pan and tilt follow the nose against the ears.
//!
//! Left and right: the camera faces the conductor, so the image's left is the conductor's
//! right. The conductor's right arm (COCO `right_*` keypoints, on the image's left) drives the
//! robot's right arm (`right_*` joints): the robot is the conductor, facing the audience.
//!
//! The robot names its points: `{side}_shoulder` (the shoulder's centre), `{side}_elbow` (or the
//! origin of `{side}_forearm`), `{side}_wrist` (a site or body), and the joints `head_pan` and
//! `head_tilt` when it has a head.

mod lifting;
pub mod metrics;

use firmware_shared::{Joint, KeypointFrame};
use nalgebra::{Point3, Vector3};

pub use lifting::{
    FOREARM_PER_SHOULDER_WIDTH, LiftedArm, Lifter, Side, UPPER_ARM_PER_SHOULDER_WIDTH, image_vector,
};

use crate::ik::{IkOptions, PointIk, PointTask};
use crate::model::RobotModel;

/// How keypoints become joint angles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// Upper arm and forearm point where the conductor's do (lifted to 3D).
    #[default]
    BoneDirection,
    /// The wrist goes where the conductor's is, scaled to the robot's arm length.
    WristPosition,
    /// Bone directions in the frontal plane only (no lifting).
    Planar,
}

impl Method {
    /// Every method.
    pub const ALL: [Method; 3] = [Method::BoneDirection, Method::WristPosition, Method::Planar];

    /// The method's name on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Method::BoneDirection => "bone-direction",
            Method::WristPosition => "wrist-position",
            Method::Planar => "planar",
        }
    }
}

/// A robot that cannot be retargeted to.
#[derive(Debug, thiserror::Error)]
pub enum RetargetError {
    /// A point the method needs is missing.
    #[error("robot {robot:?} has no {what} (a site or body called {names})")]
    MissingPoint {
        /// The robot.
        robot: String,
        /// What was looked for.
        what: String,
        /// The names tried.
        names: String,
    },
}

/// One arm of the robot.
struct ArmRig {
    shoulder: Point3<f64>,
    /// The elbow and the wrist: (body, point in its frame).
    elbow: (usize, Point3<f64>),
    wrist: (usize, Point3<f64>),
    upper_m: f64,
    forearm_m: f64,
    both: PointIk,
    wrist_only: PointIk,
}

/// What retargeting one frame did.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FrameOutcome {
    /// Arms whose target was out of reach (the nearest pose was used).
    pub unreachable_arms: u8,
    /// The frame was not usable (NaN keypoints): the previous pose was kept.
    pub held: bool,
    /// Largest distance of an arm point to its target, m.
    pub worst_error_m: f64,
}

/// Distance beyond which an arm's target counts as unreachable, m.
pub const UNREACHABLE_M: f64 = 0.005;

/// Retargets frames to one robot with one method, keeping the state between frames.
pub struct Retargeter {
    model: RobotModel,
    method: Method,
    arms: Vec<ArmRig>,
    head: (Option<usize>, Option<usize>),
    lifter: Lifter,
    head_half_width: f64,
    q: Vec<f64>,
    rest: Vec<f64>,
    poses: Vec<nalgebra::Isometry3<f64>>,
}

fn find(
    model: &RobotModel,
    what: &str,
    names: &[String],
) -> Result<(usize, Point3<f64>), RetargetError> {
    names
        .iter()
        .find_map(|n| model.point(n))
        .ok_or_else(|| RetargetError::MissingPoint {
            robot: model.name.clone(),
            what: what.to_string(),
            names: names.join(" or "),
        })
}

impl Retargeter {
    /// A retargeter for `model`; the rest pose is every joint at 0 clamped into its range.
    pub fn new(model: RobotModel, method: Method) -> Result<Self, RetargetError> {
        let rest = model.rest_pose_rad();
        let mut poses = Vec::new();
        model.forward(&rest, &mut poses);
        let world = |(body, point): (usize, Point3<f64>)| poses[body] * point;
        let mut arms = Vec::new();
        for side in Side::BOTH {
            let s = side.name();
            let shoulder = find(&model, &format!("{s} shoulder"), &[format!("{s}_shoulder")])?;
            let elbow = find(
                &model,
                &format!("{s} elbow"),
                &[format!("{s}_elbow"), format!("{s}_forearm")],
            )?;
            let wrist = find(&model, &format!("{s} wrist"), &[format!("{s}_wrist")])?;
            let tasks = [
                PointTask {
                    body: elbow.0,
                    point_in_body: elbow.1,
                    weight: 1.0,
                },
                PointTask {
                    body: wrist.0,
                    point_in_body: wrist.1,
                    weight: 1.0,
                },
            ];
            arms.push(ArmRig {
                shoulder: world(shoulder),
                elbow,
                wrist,
                upper_m: (world(elbow) - world(shoulder)).norm(),
                forearm_m: (world(wrist) - world(elbow)).norm(),
                both: PointIk::with_tasks(&model, &tasks, IkOptions::default()),
                wrist_only: PointIk::with_tasks(&model, &tasks[1..], IkOptions::default()),
            });
        }
        let head = (
            model.hinge_index("head_pan"),
            model.hinge_index("head_tilt"),
        );
        Ok(Self {
            method,
            arms,
            head,
            lifter: Lifter::new(method == Method::Planar),
            head_half_width: 0.0,
            q: rest.clone(),
            rest,
            poses,
            model,
        })
    }

    /// The robot.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The rest pose, rad.
    pub fn rest(&self) -> &[f64] {
        &self.rest
    }

    /// The robot's shoulder centre of `side` and its upper-arm and forearm lengths, m.
    pub fn arm_geometry(&self, side: Side) -> (Point3<f64>, f64, f64) {
        let arm = &self.arms[side as usize];
        (arm.shoulder, arm.upper_m, arm.forearm_m)
    }

    /// Retargets one frame into `q_out` (one angle per joint, rad). A frame with NaN keeps the
    /// previous pose.
    pub fn retarget(&mut self, frame: &KeypointFrame, q_out: &mut [f64]) -> FrameOutcome {
        let mut outcome = FrameOutcome::default();
        match self.lifter.lift(frame) {
            None => outcome.held = true,
            Some(lifted) => {
                for (arm, bones) in self.arms.iter_mut().zip(&lifted) {
                    let result = match self.method {
                        Method::BoneDirection | Method::Planar => {
                            let elbow = arm.shoulder + bones.upper.into_inner() * arm.upper_m;
                            let wrist = elbow + bones.forearm.into_inner() * arm.forearm_m;
                            arm.both
                                .solve(&self.model, &[elbow, wrist], &self.rest, &mut self.q)
                        }
                        Method::WristPosition => {
                            let scale =
                                (arm.upper_m + arm.forearm_m) / (bones.lengths.0 + bones.lengths.1);
                            let wrist = arm.shoulder + bones.reach * scale;
                            arm.wrist_only
                                .solve(&self.model, &[wrist], &self.rest, &mut self.q)
                        }
                    };
                    outcome.worst_error_m = outcome.worst_error_m.max(result.error_m);
                    if result.error_m > UNREACHABLE_M {
                        outcome.unreachable_arms += 1;
                    }
                }
                self.head_pose(frame);
            }
        }
        q_out.copy_from_slice(&self.q);
        outcome
    }

    /// Pan from the nose's offset between the ears, tilt from its height below them.
    fn head_pose(&mut self, frame: &KeypointFrame) {
        let nose = frame.joint(Joint::Nose);
        let (l, r) = (frame.joint(Joint::LeftEar), frame.joint(Joint::RightEar));
        let half = 0.5 * f64::from(((l[0] - r[0]).powi(2) + (l[1] - r[1]).powi(2)).sqrt());
        self.head_half_width = self.head_half_width.max(half);
        if self.head_half_width < 1e-6 {
            return;
        }
        let mid = [0.5 * (l[0] + r[0]), 0.5 * (l[1] + r[1])];
        let sideways = f64::from(nose[0] - mid[0]) / self.head_half_width;
        // Facing the camera, the nose sits about a third of the head's half-width below the ears.
        let down = f64::from(nose[1] - mid[1]) / self.head_half_width - 0.35;
        for (joint, angle) in [
            (self.head.0, sideways.clamp(-1.0, 1.0).asin()),
            (self.head.1, down.clamp(-1.0, 1.0).asin()),
        ] {
            if let Some(h) = joint {
                let (low, high) = self.model.hinges[h].range_rad.unwrap_or((-1.5, 1.5));
                self.q[h] = angle.clamp(low, high);
            }
        }
    }

    /// World positions of the robot's (elbow, wrist) of each arm for joint angles `q`.
    pub fn arm_points(&mut self, q: &[f64]) -> [(Point3<f64>, Point3<f64>); 2] {
        // One forward pass for all four points.
        self.model.forward(q, &mut self.poses);
        let at = |(body, point): (usize, Point3<f64>)| self.poses[body] * point;
        let mut out = [(Point3::origin(), Point3::origin()); 2];
        for (slot, arm) in out.iter_mut().zip(&self.arms) {
            *slot = (at(arm.elbow), at(arm.wrist));
        }
        out
    }

    /// The robot's direction for the image's axes: image x is the robot's +y, image y its −z.
    pub fn to_image_plane(v: &Vector3<f64>) -> [f64; 2] {
        [v.y, -v.z]
    }
}
