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
//! Which of the robot's points are its shoulders, elbows and wrists, which joints move each arm
//! and which turn its head is the [`RetargetMap`]: found from the description's names and tree,
//! or written beside it. Each arm's solver moves only that arm's joints.

mod lifting;
mod map;
pub mod metrics;
mod motion;

use firmware_shared::safety::JointLimits;
use firmware_shared::{Joint, KeypointFrame};
use nalgebra::{Point3, Vector3};

pub use lifting::{
    FOREARM_PER_SHOULDER_WIDTH, LiftedArm, Lifter, Side, UPPER_ARM_PER_SHOULDER_WIDTH, image_vector,
};
pub use map::{ArmMap, FoundMap, HeadMap, PointRef, RetargetError, RetargetMap};
pub use motion::MOTION_MARGIN;
use motion::MotionBounds;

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

    /// What the method does on the arms of `map`, for the report. An arm of fewer than four
    /// joints (a two-joint shoulder and an elbow) cannot point both bones where the conductor's
    /// point: bone-direction then matches the elbow and the wrist in least squares, which on the
    /// official motions keeps the bones nearer than wrist-position does, with about as many
    /// ictus (README, "Bring your own robot").
    pub fn on_arms(self, map: &RetargetMap) -> String {
        let joints = map.fewest_arm_joints();
        let arms = if joints >= 4 {
            format!("arms of {joints} joints or more")
        } else {
            format!("an arm of {joints} joints, too few to point both bones exactly")
        };
        let how = match (self, joints >= 4) {
            (Method::BoneDirection, true) => "upper arm and forearm point where the conductor's do",
            (Method::BoneDirection, false) => "the elbow and the wrist matched in least squares",
            (Method::WristPosition, _) => "the wrist where the conductor's is, scaled to the arm",
            (Method::Planar, _) => "bone directions in the frontal plane",
        };
        format!("{}: {arms}; {how}", self.name())
    }

    /// The method's name on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Method::BoneDirection => "bone-direction",
            Method::WristPosition => "wrist-position",
            Method::Planar => "planar",
        }
    }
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
    /// This frame's targets: the elbow and the wrist (bone directions), or the wrist alone.
    targets: [Point3<f64>; 2],
}

impl ArmRig {
    /// The solver and the targets of `method`.
    fn task(&mut self, method: Method) -> (&mut PointIk, &[Point3<f64>]) {
        match method {
            Method::BoneDirection | Method::Planar => (&mut self.both, &self.targets[..]),
            Method::WristPosition => (&mut self.wrist_only, &self.targets[..1]),
        }
    }
}

/// What retargeting one frame did.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FrameOutcome {
    /// Arms whose target was out of reach (the nearest pose was used).
    pub unreachable_arms: u8,
    /// The frame was not usable (NaN keypoints): the previous pose was kept.
    pub held: bool,
    /// Largest distance of an arm point to its target, m (of the pose the robot's reach
    /// allows, before the motion bounds).
    pub worst_error_m: f64,
    /// Joints the motion bounds held back from that pose ([`Retargeter::retarget_within`]).
    pub bounded_joints: u8,
}

/// Distance beyond which an arm's target counts as unreachable, m.
pub const UNREACHABLE_M: f64 = 0.005;

/// Retargets frames to one robot with one method, keeping the state between frames.
pub struct Retargeter {
    model: RobotModel,
    method: Method,
    arms: Vec<ArmRig>,
    /// The head's (pan, tilt) joints, each with the sign that makes positive turn left (about
    /// the world's +z) and tilt down (about +y): descriptions differ.
    head: [Option<(usize, f64)>; 2],
    lifter: Lifter,
    head_half_width: f64,
    q: Vec<f64>,
    rest: Vec<f64>,
    poses: Vec<nalgebra::Isometry3<f64>>,
    /// The servos' bounds, when the output must be one they can follow.
    motion: Option<MotionBounds>,
    /// The unbounded solution of the present frame.
    unbounded: Vec<f64>,
}

impl Retargeter {
    /// A retargeter for `model` with the map found from its names and tree
    /// ([`RetargetMap::find`]); the rest pose is every joint at 0 clamped into its range.
    pub fn new(model: RobotModel, method: Method) -> Result<Self, RetargetError> {
        let map = RetargetMap::find(&model)?.map;
        Self::with_map(model, &map, method)
    }

    /// A retargeter for `model` with `map`.
    pub fn with_map(
        model: RobotModel,
        map: &RetargetMap,
        method: Method,
    ) -> Result<Self, RetargetError> {
        let map::Resolved {
            arms: resolved,
            head,
        } = map.resolve(&model)?;
        let rest = model.rest_pose_rad();
        let mut poses = Vec::new();
        model.forward(&rest, &mut poses);
        let world = |(body, point): (usize, Point3<f64>)| poses[body] * point;
        let signed = |h: Option<usize>, up: Vector3<f64>| {
            h.map(|h| {
                let hinge = &model.hinges[h];
                let axis = poses[hinge.body].rotation * hinge.axis.into_inner();
                (h, if axis.dot(&up) < 0.0 { -1.0 } else { 1.0 })
            })
        };
        let head = [signed(head.0, Vector3::z()), signed(head.1, Vector3::y())];
        let mut arms = Vec::new();
        for arm in resolved {
            let tasks = [
                PointTask {
                    body: arm.elbow.0,
                    point_in_body: arm.elbow.1,
                    weight: 1.0,
                },
                PointTask {
                    body: arm.wrist.0,
                    point_in_body: arm.wrist.1,
                    weight: 1.0,
                },
            ];
            let solver = |tasks: &[PointTask]| {
                PointIk::with_tasks(&model, tasks, IkOptions::default())
                    .restricted_to(&model, &arm.joints)
            };
            arms.push(ArmRig {
                shoulder: world(arm.shoulder),
                elbow: arm.elbow,
                wrist: arm.wrist,
                upper_m: (world(arm.elbow) - world(arm.shoulder)).norm(),
                forearm_m: (world(arm.wrist) - world(arm.elbow)).norm(),
                both: solver(&tasks),
                wrist_only: solver(&tasks[1..]),
                targets: [Point3::origin(); 2],
            });
        }
        Ok(Self {
            method,
            arms,
            head,
            lifter: Lifter::new(method == Method::Planar),
            head_half_width: 0.0,
            q: rest.clone(),
            unbounded: rest.clone(),
            rest,
            poses,
            model,
            motion: None,
        })
    }

    /// Keeps the output within each joint's speed and acceleration bounds (one per joint of
    /// the model, `None` for a joint without; positions stay in the model's ranges), using
    /// [`MOTION_MARGIN`] of them, for [`retarget_within`](Self::retarget_within). The motion
    /// starts at rest in the present pose.
    pub fn bound_motion(&mut self, limits: Vec<Option<JointLimits>>) {
        self.motion = Some(MotionBounds::new(limits, &self.q));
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
        let outcome = self.solve(frame);
        q_out.copy_from_slice(&self.q);
        outcome
    }

    /// Retargets one frame `dt_s` after the last into `q_out`, within the motion bounds of
    /// [`bound_motion`](Self::bound_motion) (as [`retarget`](Self::retarget) without them):
    /// every joint moves toward the pose the keypoints ask for as fast as its bounds allow
    /// without overshooting it; where one is held back, the other joints of its arm take over
    /// as much of the task as one step lets them. A `dt_s` that is not a positive number of
    /// seconds moves no bounded joint.
    pub fn retarget_within(
        &mut self,
        frame: &KeypointFrame,
        dt_s: f64,
        q_out: &mut [f64],
    ) -> FrameOutcome {
        let mut outcome = self.solve(frame);
        if let Some(motion) = &mut self.motion
            && !(dt_s.is_finite() && dt_s > 0.0)
        {
            // No time has passed: every bounded joint stays where it is.
            motion.hold(&mut self.q);
        } else if let Some(motion) = &mut self.motion {
            self.unbounded.copy_from_slice(&self.q);
            let model = &self.model;
            let range = |h: usize| {
                model.hinges[h]
                    .range_rad
                    .unwrap_or((f64::NEG_INFINITY, f64::INFINITY))
            };
            let held = motion.step(&self.unbounded, range, dt_s, &mut self.q);
            outcome.bounded_joints = held.min(usize::from(u8::MAX)) as u8;
            if held > 0 && !outcome.held {
                for arm in &mut self.arms {
                    let (solver, targets) = arm.task(self.method);
                    if solver.joints().iter().any(|&h| motion.held(h)) {
                        solver.solve_within(
                            model,
                            targets,
                            &self.rest,
                            motion.reach(),
                            &mut self.q,
                        );
                    }
                }
            }
            motion.commit(&self.q, dt_s);
        }
        q_out.copy_from_slice(&self.q);
        outcome
    }

    /// Solves one frame into `self.q`, warm-started from it.
    fn solve(&mut self, frame: &KeypointFrame) -> FrameOutcome {
        let mut outcome = FrameOutcome::default();
        let Some(lifted) = self.lifter.lift(frame) else {
            outcome.held = true;
            return outcome;
        };
        for (arm, bones) in self.arms.iter_mut().zip(&lifted) {
            arm.targets = match self.method {
                Method::BoneDirection | Method::Planar => {
                    let elbow = arm.shoulder + bones.upper.into_inner() * arm.upper_m;
                    [elbow, elbow + bones.forearm.into_inner() * arm.forearm_m]
                }
                Method::WristPosition => {
                    let scale = (arm.upper_m + arm.forearm_m) / (bones.lengths.0 + bones.lengths.1);
                    [arm.shoulder + bones.reach * scale, Point3::origin()]
                }
            };
            let (solver, targets) = arm.task(self.method);
            let result = solver.solve(&self.model, targets, &self.rest, &mut self.q);
            outcome.worst_error_m = outcome.worst_error_m.max(result.error_m);
            if result.error_m > UNREACHABLE_M {
                outcome.unreachable_arms += 1;
            }
        }
        self.head_pose(frame);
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
        for (joint, angle) in self.head.into_iter().zip([
            sideways.clamp(-1.0, 1.0).asin(),
            down.clamp(-1.0, 1.0).asin(),
        ]) {
            if let Some((h, sign)) = joint {
                let (low, high) = self.model.hinges[h].range_rad.unwrap_or((-1.5, 1.5));
                self.q[h] = (sign * angle).clamp(low, high);
            }
        }
    }

    /// The wrist point of each arm (right, left): (body, point in its frame, m).
    pub fn wrists(&self) -> [(usize, Point3<f64>); 2] {
        [self.arms[0].wrist, self.arms[1].wrist]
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
