//! The robot and the conductor's figure as Foxglove's 3D panel draws them: a frame per body
//! (`foxglove.FrameTransforms`), twice — `measured/…` from the angles read back and
//! `commanded/…` from the angles sent — the bodies' primitive shapes locked to those frames
//! (`foxglove.SceneUpdate`, the commanded robot a translucent ghost), and the keypoint figure
//! standing beside the robot, at the robot's size, in the frame `figure`.

use conductor_kinematics::retarget::{Retargeter, Side};
use conductor_kinematics::{RobotModel, Shape};
use firmware_shared::Joint;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use serde_json::{Value, json};

/// The colour of a shape whose description gives none.
pub const GEOM_RGBA: [f64; 4] = [0.85, 0.55, 0.2, 1.0];

/// The two robots drawn: as measured (solid) and as commanded (a ghost).
pub const TREES: [&str; 2] = ["measured", "commanded"];

/// The keypoint figure's bones, as pairs of keypoints (the page draws the same figure).
pub const FIGURE_BONES: [(Joint, Joint); 12] = [
    (Joint::Nose, Joint::LeftEye),
    (Joint::Nose, Joint::RightEye),
    (Joint::LeftEye, Joint::LeftEar),
    (Joint::RightEye, Joint::RightEar),
    (Joint::LeftShoulder, Joint::RightShoulder),
    (Joint::LeftShoulder, Joint::LeftElbow),
    (Joint::LeftElbow, Joint::LeftWrist),
    (Joint::RightShoulder, Joint::RightElbow),
    (Joint::RightElbow, Joint::RightWrist),
    (Joint::LeftShoulder, Joint::LeftHip),
    (Joint::RightShoulder, Joint::RightHip),
    (Joint::LeftHip, Joint::RightHip),
];

/// A time as Foxglove's schemas write it.
pub fn stamp(time_ns: u64) -> Value {
    json!({"sec": time_ns / 1_000_000_000, "nsec": time_ns % 1_000_000_000})
}

fn position(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn orientation(q: &nalgebra::UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

fn pose(p: &Isometry3<f64>) -> Value {
    json!({
        "position": position(&p.translation.vector),
        "orientation": orientation(&p.rotation),
    })
}

fn color(rgb: [f64; 3], alpha: f64) -> Value {
    json!({"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": alpha})
}

/// What the 3D panel needs to know of the robot.
pub struct RobotScene {
    model: RobotModel,
    hinge_of_servo: Vec<usize>,
    /// A configuration of every hinge: the rest pose, the servoed hinges overwritten.
    q_rad: Vec<f64>,
    poses: Vec<Isometry3<f64>>,
    /// The frame names of the bodies, without the tree's prefix.
    frames: Vec<String>,
    /// Where the figure stands in the world.
    figure_at: Isometry3<f64>,
    /// Keypoint image units per metre of the robot (its shoulder width is the figure's).
    image_units_per_m: f64,
}

impl RobotScene {
    /// The scene of `retargeter`'s robot, whose servos move the hinges `hinge_of_servo`.
    pub fn new(retargeter: &Retargeter, hinge_of_servo: &[usize]) -> Self {
        let model = retargeter.model().clone();
        // Body names are unique in a valid description; the index keeps two unnamed apart.
        let mut frames: Vec<String> = Vec::with_capacity(model.bodies.len());
        for (i, body) in model.bodies.iter().enumerate() {
            let name = if frames.contains(&body.name) {
                format!("{}#{i}", body.name)
            } else {
                body.name.clone()
            };
            frames.push(name);
        }
        let (right, _, _) = retargeter.arm_geometry(Side::Right);
        let (left, _, _) = retargeter.arm_geometry(Side::Left);
        let width = (right - left).norm().max(0.05);
        // Beside the robot on its right as the audience sees it (+y), three shoulder widths
        // from its centre, the figure's shoulders at the robot's.
        let centre = nalgebra::center(&right, &left);
        let figure_at = Isometry3::translation(centre.x, centre.y + 3.0 * width, centre.z);
        Self {
            q_rad: model.rest_pose_rad(),
            poses: Vec::with_capacity(model.bodies.len()),
            model,
            hinge_of_servo: hinge_of_servo.to_vec(),
            frames,
            figure_at,
            image_units_per_m: super::analysis::image_units_per_m(retargeter).unwrap_or(1.0),
        }
    }

    fn frame(&self, tree: &str, body: usize) -> String {
        format!("{tree}/{}", self.frames[body])
    }

    /// The transforms of `tree` with the servos at `angles_rad` (servo order), time `time_ns`;
    /// `None` where an angle is not finite (a failed read).
    pub fn transforms(&mut self, tree: &str, angles_rad: &[f32], time_ns: u64) -> Option<Value> {
        let servos = self.hinge_of_servo.len();
        if angles_rad.len() < servos || !angles_rad[..servos].iter().all(|a| a.is_finite()) {
            return None;
        }
        for (&h, &a) in self.hinge_of_servo.iter().zip(angles_rad) {
            self.q_rad[h] = f64::from(a);
        }
        self.model.forward(&self.q_rad, &mut self.poses);
        let mut transforms = Vec::with_capacity(self.model.bodies.len());
        for (i, body) in self.model.bodies.iter().enumerate() {
            let (parent, relative) = match body.parent {
                None => ("world".to_string(), self.poses[i]),
                Some(p) => (self.frame(tree, p), self.poses[p].inv_mul(&self.poses[i])),
            };
            transforms.push(frame_transform(
                time_ns,
                &parent,
                &self.frame(tree, i),
                &relative,
            ));
        }
        Some(json!({ "transforms": transforms }))
    }

    /// The static transform that places the figure, at `time_ns`.
    pub fn figure_transform(&self, time_ns: u64) -> Value {
        json!({"transforms": [frame_transform(time_ns, "world", "figure", &self.figure_at)]})
    }

    /// Both robots' shapes, one entity per body locked to its frame: the primitive geoms, and
    /// a stick from each body's origin to its children's joints (so that a robot drawn with
    /// meshes only still shows its skeleton).
    pub fn robot(&self, time_ns: u64) -> Value {
        let mut entities = Vec::new();
        for (tree, alpha) in TREES.iter().zip([1.0, 0.35]) {
            for (i, body) in self.model.bodies.iter().enumerate() {
                let (mut cubes, mut spheres, mut cylinders) = (Vec::new(), Vec::new(), Vec::new());
                // The description's colours (an invisible geom is not drawn), or orange.
                for geom in &body.geoms {
                    let [r, g, b, a] = geom.rgba.unwrap_or(GEOM_RGBA);
                    if a <= 0.0 {
                        continue;
                    }
                    let paint = color([r, g, b], a * alpha);
                    let at = geom.pose_in_body;
                    match geom.shape {
                        Shape::Sphere { radius_m } => spheres.push(json!({
                            "pose": pose(&at), "size": position(&Vector3::repeat(2.0 * radius_m)),
                            "color": paint,
                        })),
                        Shape::Ellipsoid { radii_m } => spheres.push(json!({
                            "pose": pose(&at), "size": position(&(2.0 * radii_m)), "color": paint,
                        })),
                        Shape::Box { half_size_m } => cubes.push(json!({
                            "pose": pose(&at), "size": position(&(2.0 * half_size_m)),
                            "color": paint,
                        })),
                        Shape::Cylinder {
                            radius_m,
                            half_length_m,
                        }
                        | Shape::Capsule {
                            radius_m,
                            half_length_m,
                        } => {
                            let d = 2.0 * radius_m;
                            cylinders.push(json!({
                                "pose": pose(&at),
                                "size": position(&Vector3::new(d, d, 2.0 * half_length_m)),
                                "bottom_scale": 1.0, "top_scale": 1.0, "color": paint,
                            }));
                            if matches!(geom.shape, Shape::Capsule { .. }) {
                                for end in [-half_length_m, half_length_m] {
                                    let cap = at * Translation3::new(0.0, 0.0, end);
                                    spheres.push(json!({
                                        "pose": pose(&cap),
                                        "size": position(&Vector3::repeat(d)), "color": paint,
                                    }));
                                }
                            }
                        }
                    }
                }
                let mut sticks = Vec::new();
                for child in self.model.bodies.iter().filter(|b| b.parent == Some(i)) {
                    let joint = child.hinge.map_or(Point3::origin(), |h| {
                        child.pose_in_parent * self.model.hinges[h].anchor_m
                    });
                    sticks.push(position(&Vector3::zeros()));
                    sticks.push(position(&joint.coords));
                }
                let lines = if sticks.is_empty() {
                    Vec::new()
                } else {
                    vec![json!({
                        "type": 2, "pose": pose(&Isometry3::identity()), "thickness": 4.0,
                        "scale_invariant": true, "points": sticks,
                        "color": color([0.2, 0.2, 0.2], alpha), "colors": [], "indices": [],
                    })]
                };
                entities.push(entity(
                    &self.frame(tree, i),
                    format!("{tree}/{}", self.frames[i]),
                    time_ns,
                    json!({"cubes": cubes, "spheres": spheres, "cylinders": cylinders,
                           "lines": lines}),
                ));
            }
        }
        json!({"deletions": [], "entities": entities})
    }

    /// The keypoint figure of one frame (26 image values: x right, y down) in the frame
    /// `figure`, its shoulders' midpoint at the origin and the robot's size.
    pub fn figure(&self, values: &[f32], rejected: bool, time_ns: u64) -> Value {
        let scale = 1.0 / self.image_units_per_m;
        let point = |j: Joint| {
            let i = j.index();
            (f64::from(values[2 * i]), f64::from(values[2 * i + 1]))
        };
        let (ls, rs) = (point(Joint::LeftShoulder), point(Joint::RightShoulder));
        let (cx, cy) = ((ls.0 + rs.0) / 2.0, (ls.1 + rs.1) / 2.0);
        // Image x (right) is the world's +y as the audience sees the robot; image y is down.
        let at = |j: Joint| {
            let (x, y) = point(j);
            Vector3::new(0.0, (x - cx) * scale, -(y - cy) * scale)
        };
        let points: Vec<Value> = FIGURE_BONES
            .iter()
            .flat_map(|&(a, b)| [position(&at(a)), position(&at(b))])
            .collect();
        let rgb = if rejected {
            [0.8, 0.1, 0.1]
        } else {
            [0.1, 0.3, 0.8]
        };
        let joints: Vec<Value> = Joint::ALL
            .iter()
            .map(|&j| {
                let v = at(j);
                json!({
                    "pose": pose(&Isometry3::translation(v.x, v.y, v.z)),
                    "size": position(&Vector3::repeat(0.02)), "color": color(rgb, 1.0),
                })
            })
            .collect();
        let lines = [json!({
            "type": 2, "pose": pose(&Isometry3::identity()), "thickness": 4.0,
            "scale_invariant": true, "points": points, "color": color(rgb, 1.0),
            "colors": [], "indices": [],
        })];
        json!({"deletions": [], "entities": [entity(
            "figure",
            "figure".into(),
            time_ns,
            json!({"cubes": [], "spheres": joints, "cylinders": [], "lines": lines}),
        )]})
    }
}

/// A `foxglove.FrameTransform`: frame `child` at `relative` in `parent`, at `time_ns`.
fn frame_transform(time_ns: u64, parent: &str, child: &str, relative: &Isometry3<f64>) -> Value {
    json!({
        "timestamp": stamp(time_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": position(&relative.translation.vector),
        "rotation": orientation(&relative.rotation),
    })
}

/// A `foxglove.SceneEntity` that lasts until replaced, locked to `frame`, with `shapes`'
/// primitive lists.
fn entity(frame: &str, id: String, time_ns: u64, shapes: Value) -> Value {
    let mut e = json!({
        "timestamp": stamp(time_ns),
        "frame_id": frame,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": true,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Value::Object(shapes)) = (e.as_object_mut(), shapes) {
        e.extend(shapes);
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn bundled() -> (Retargeter, Vec<usize>) {
        let robot = crate::robot::find("conductor").expect("bundled");
        let map = robot.servos.clone().expect("a servo map");
        let hinge_of_servo = map
            .joints()
            .iter()
            .map(|j| robot.model.hinge_index(&j.name).expect("a joint"))
            .collect();
        let method = conductor_kinematics::retarget::Method::BoneDirection;
        let retargeter = Retargeter::new(robot.model.clone(), method).expect("retargets");
        (retargeter, hinge_of_servo)
    }

    fn isometry(t: &Value) -> Isometry3<f64> {
        let at = |v: &Value, k: &str| v[k].as_f64().expect("a number");
        let (p, r) = (&t["translation"], &t["rotation"]);
        Isometry3::from_parts(
            Translation3::new(at(p, "x"), at(p, "y"), at(p, "z")),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                at(r, "w"),
                at(r, "x"),
                at(r, "y"),
                at(r, "z"),
            )),
        )
    }

    #[test]
    fn the_transforms_chained_from_the_world_are_the_forward_kinematics() {
        let (retargeter, hinge_of_servo) = bundled();
        let mut scene = RobotScene::new(&retargeter, &hinge_of_servo);
        let angles: Vec<f32> = (0..hinge_of_servo.len())
            .map(|k| 0.3 * (k as f32 + 1.0).sin())
            .collect();
        let message = scene
            .transforms("measured", &angles, 1_500_000_000)
            .expect("finite");
        let transforms = message["transforms"].as_array().expect("a list");
        let model = retargeter.model();
        assert_eq!(transforms.len(), model.bodies.len());
        let mut q = model.rest_pose_rad();
        for (&h, &a) in hinge_of_servo.iter().zip(&angles) {
            q[h] = f64::from(a);
        }
        let mut poses = Vec::new();
        model.forward(&q, &mut poses);
        // Each frame's pose in the world, walking up through its parents.
        let mut world =
            std::collections::HashMap::from([("world".to_string(), Isometry3::identity())]);
        for t in transforms {
            assert_eq!(t["timestamp"], json!({"sec": 1, "nsec": 500_000_000}));
            let parent = world[t["parent_frame_id"].as_str().expect("a name")];
            let child = t["child_frame_id"].as_str().expect("a name").to_string();
            assert!(child.starts_with("measured/"));
            world.insert(child, parent * isometry(t));
        }
        for (i, body) in model.bodies.iter().enumerate() {
            let drawn = world[&format!("measured/{}", body.name)];
            let d = (drawn.translation.vector - poses[i].translation.vector).norm();
            assert!(
                d < 1e-9 && drawn.rotation.angle_to(&poses[i].rotation) < 1e-9,
                "{}",
                body.name
            );
        }
        // A failed read draws nothing rather than a wrong pose.
        let mut lost = angles.clone();
        lost[0] = f32::NAN;
        assert!(scene.transforms("measured", &lost, 0).is_none());
    }

    #[test]
    fn every_geom_and_body_is_drawn_in_both_trees() {
        let (retargeter, hinge_of_servo) = bundled();
        let scene = RobotScene::new(&retargeter, &hinge_of_servo);
        let update = scene.robot(0);
        let entities = update["entities"].as_array().expect("a list");
        let model = retargeter.model();
        assert_eq!(entities.len(), 2 * model.bodies.len());
        let count = |e: &Value, k: &str| e[k].as_array().map_or(0, Vec::len);
        let capsules: usize = model
            .bodies
            .iter()
            .flat_map(|b| &b.geoms)
            .filter(|g| matches!(g.shape, Shape::Capsule { .. }))
            .count();
        let geoms: usize = model.bodies.iter().map(|b| b.geoms.len()).sum();
        assert!(geoms > 0, "the bundled robot has shapes");
        let drawn: usize = entities
            .iter()
            .map(|e| count(e, "cubes") + count(e, "cylinders") + count(e, "spheres"))
            .sum();
        // A capsule is a cylinder and two balls.
        assert_eq!(drawn, 2 * (geoms + 2 * capsules));
        for e in entities {
            assert_eq!(e["frame_id"], e["id"]);
            assert_eq!(e["frame_locked"], true);
        }
    }

    #[test]
    fn the_figure_stands_at_the_robots_size_with_its_shoulders_at_the_origin() {
        let (retargeter, hinge_of_servo) = bundled();
        let scene = RobotScene::new(&retargeter, &hinge_of_servo);
        let mut values = [0.0f32; 26];
        for j in Joint::ALL {
            values[2 * j.index()] = 0.01 * j.index() as f32;
            values[2 * j.index() + 1] = 0.3;
        }
        // Shoulders 0.2 image units apart, as the keypoint contract has them.
        values[2 * Joint::LeftShoulder.index()] = 0.1;
        values[2 * Joint::RightShoulder.index()] = -0.1;
        let update = scene.figure(&values, false, 0);
        let spheres = update["entities"][0]["spheres"].as_array().expect("joints");
        assert_eq!(spheres.len(), 13);
        let y = |j: Joint| {
            spheres[j.index()]["pose"]["position"]["y"]
                .as_f64()
                .expect("y")
        };
        let (right, _, _) = retargeter.arm_geometry(Side::Right);
        let (left, _, _) = retargeter.arm_geometry(Side::Left);
        let width = (right - left).norm();
        assert!((y(Joint::LeftShoulder) - y(Joint::RightShoulder) - width).abs() < 1e-6);
        assert!((y(Joint::LeftShoulder) + y(Joint::RightShoulder)).abs() < 1e-9);
    }
}
