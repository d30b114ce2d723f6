//! MJCF (MuJoCo's format): bodies, hinge joints, inertials, actuators' force ranges and
//! per-joint speed limits from `<custom>`.
//!
//! What is not kinematics (geoms, sites, cameras, lights, assets, options) is ignored; what
//! would change the kinematics but is not supported (`<default>` classes, `<include>`, free,
//! ball and slide joints, `<frame>`, orientation by `xyaxes` or `zaxis`) is an error naming the
//! element and its line, so that a model is never read wrongly in silence.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use roxmltree::{Document, Node};

use crate::error::DescriptionError;
use crate::model::{Body, Hinge, Inertial, JointDynamics, PhysicsOptions, RobotModel, Site};

/// Prefix of the `<custom><numeric>` entries that give a joint's speed limit in rad/s:
/// `<numeric name="max_velocity:right_elbow" data="6.4"/>`.
pub const MAX_VELOCITY_PREFIX: &str = "max_velocity:";

struct Parser<'a> {
    path: &'a Path,
    doc: &'a Document<'a>,
    degrees: bool,
}

impl<'a> Parser<'a> {
    fn error(&self, node: Node<'_, '_>, message: impl Into<String>) -> DescriptionError {
        let pos = self.doc.text_pos_at(node.range().start);
        DescriptionError::Element {
            path: self.path.to_path_buf(),
            line: pos.row,
            column: pos.col,
            element: node.tag_name().name().to_string(),
            message: message.into(),
        }
    }

    fn numbers<const N: usize>(
        &self,
        node: Node<'_, '_>,
        attribute: &str,
    ) -> Result<Option<[f64; N]>, DescriptionError> {
        let Some(text) = node.attribute(attribute) else {
            return Ok(None);
        };
        let values: Result<Vec<f64>, _> = text.split_whitespace().map(str::parse::<f64>).collect();
        match values {
            Ok(v) if v.len() == N && v.iter().all(|x| x.is_finite()) => {
                let mut out = [0.0; N];
                out.copy_from_slice(&v);
                Ok(Some(out))
            }
            _ => Err(self.error(
                node,
                format!("{attribute}=\"{text}\" is not {N} finite numbers"),
            )),
        }
    }

    fn angle(&self, value: f64) -> f64 {
        if self.degrees {
            value.to_radians()
        } else {
            value
        }
    }

    fn orientation(&self, node: Node<'_, '_>) -> Result<UnitQuaternion<f64>, DescriptionError> {
        for unsupported in ["xyaxes", "zaxis", "childclass", "class"] {
            if node.attribute(unsupported).is_some() {
                return Err(self.error(
                    node,
                    format!("the {unsupported} attribute is not supported"),
                ));
            }
        }
        let given = ["quat", "euler", "axisangle"]
            .iter()
            .filter(|a| node.attribute(**a).is_some())
            .count();
        if given > 1 {
            return Err(self.error(node, "more than one of quat, euler, axisangle"));
        }
        if let Some([w, x, y, z]) = self.numbers::<4>(node, "quat")? {
            let q = nalgebra::Quaternion::new(w, x, y, z);
            if q.norm() < 1e-12 {
                return Err(self.error(node, "quat has zero length"));
            }
            return Ok(UnitQuaternion::from_quaternion(q));
        }
        if let Some([a, b, c]) = self.numbers::<3>(node, "euler")? {
            // MuJoCo's default eulerseq "xyz": rotations about the moving x, y, z axes.
            let (a, b, c) = (self.angle(a), self.angle(b), self.angle(c));
            return Ok(UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)
                * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c));
        }
        if let Some([x, y, z, angle]) = self.numbers::<4>(node, "axisangle")? {
            let axis = Unit::try_new(Vector3::new(x, y, z), 1e-12)
                .ok_or_else(|| self.error(node, "axisangle has a zero axis"))?;
            return Ok(UnitQuaternion::from_axis_angle(&axis, self.angle(angle)));
        }
        Ok(UnitQuaternion::identity())
    }

    fn pose(&self, node: Node<'_, '_>) -> Result<Isometry3<f64>, DescriptionError> {
        let [x, y, z] = self.numbers::<3>(node, "pos")?.unwrap_or([0.0; 3]);
        Ok(Isometry3::from_parts(
            Translation3::new(x, y, z),
            self.orientation(node)?,
        ))
    }

    fn hinge(
        &self,
        node: Node<'_, '_>,
        body: usize,
        index: usize,
    ) -> Result<Hinge, DescriptionError> {
        if let Some(kind) = node.attribute("type")
            && kind != "hinge"
        {
            return Err(self.error(
                node,
                format!("joint type \"{kind}\" is not supported (hinges only)"),
            ));
        }
        if node.attribute("class").is_some() {
            return Err(self.error(node, "the class attribute is not supported"));
        }
        let name = node
            .attribute("name")
            .map_or_else(|| format!("joint{index}"), str::to_string);
        let [ax, ay, az] = self.numbers::<3>(node, "axis")?.unwrap_or([0.0, 0.0, 1.0]);
        let axis = Unit::try_new(Vector3::new(ax, ay, az), 1e-12)
            .ok_or_else(|| self.error(node, "axis has zero length"))?;
        let [px, py, pz] = self.numbers::<3>(node, "pos")?.unwrap_or([0.0; 3]);
        let limited = node.attribute("limited").unwrap_or("auto");
        let range = self.numbers::<2>(node, "range")?;
        let range_rad = match (limited, range) {
            ("false", _) | (_, None) => {
                if limited == "true" {
                    return Err(self.error(node, "limited=\"true\" without a range"));
                }
                None
            }
            (_, Some([low, high])) => {
                let (low, high) = (self.angle(low), self.angle(high));
                if low >= high {
                    return Err(self.error(node, format!("range {low}..{high} rad is empty")));
                }
                Some((low, high))
            }
        };
        let non_negative = |attribute: &str| -> Result<f64, DescriptionError> {
            match self.numbers::<1>(node, attribute)? {
                None => Ok(0.0),
                Some([v]) if v >= 0.0 => Ok(v),
                Some([v]) => Err(self.error(node, format!("{attribute}=\"{v}\" is negative"))),
            }
        };
        Ok(Hinge {
            name,
            body,
            axis,
            anchor_m: Point3::new(px, py, pz),
            range_rad,
            max_torque_nm: None,
            max_velocity_rad_s: None,
            dynamics: JointDynamics {
                damping_nm_s_per_rad: non_negative("damping")?,
                frictionloss_nm: non_negative("frictionloss")?,
                armature_kg_m2: non_negative("armature")?,
            },
        })
    }

    fn inertial(&self, node: Node<'_, '_>) -> Result<Inertial, DescriptionError> {
        if node.attribute("fullinertia").is_some() {
            return Err(self.error(
                node,
                "fullinertia is not supported: give diaginertia and quat",
            ));
        }
        let [x, y, z] = self.numbers::<3>(node, "pos")?.unwrap_or([0.0; 3]);
        let [mass] = self
            .numbers::<1>(node, "mass")?
            .ok_or_else(|| self.error(node, "mass is missing"))?;
        let [ix, iy, iz] = self
            .numbers::<3>(node, "diaginertia")?
            .ok_or_else(|| self.error(node, "diaginertia is missing"))?;
        if mass <= 0.0 || ix < 0.0 || iy < 0.0 || iz < 0.0 {
            return Err(self.error(node, "mass must be positive and inertias not negative"));
        }
        // A rigid body's principal moments satisfy the triangle inequality (MuJoCo checks it
        // too); a description that breaks it has a typo, and its dynamics would be unphysical.
        let tolerance = 1e-12 * (ix + iy + iz);
        if ix + iy + tolerance < iz || iy + iz + tolerance < ix || iz + ix + tolerance < iy {
            return Err(self.error(
                node,
                format!("diaginertia {ix} {iy} {iz} breaks A + B ≥ C: no rigid body has it"),
            ));
        }
        Ok(Inertial {
            mass_kg: mass,
            com_m: Point3::new(x, y, z),
            principal_moments_kg_m2: Vector3::new(ix, iy, iz),
            principal_axes: self.orientation(node)?,
        })
    }

    fn body(
        &self,
        node: Node<'_, '_>,
        parent: usize,
        model: &mut RobotModel,
    ) -> Result<(), DescriptionError> {
        let name = node
            .attribute("name")
            .map_or_else(|| format!("body{}", model.bodies.len()), str::to_string);
        let pose = self.pose(node)?;
        let mut inertial = None;
        let mut joints = Vec::new();
        let mut sites = Vec::new();
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "joint" => joints.push(child),
                "site" => {
                    let [x, y, z] = self.numbers::<3>(child, "pos")?.unwrap_or([0.0; 3]);
                    if let Some(site) = child.attribute("name") {
                        sites.push((site.to_string(), Point3::new(x, y, z)));
                    }
                }
                "freejoint" => {
                    return Err(
                        self.error(child, "free joints are not supported: the robot is fixed")
                    );
                }
                "inertial" => inertial = Some(self.inertial(child)?),
                "frame" | "include" | "composite" | "flexcomp" => {
                    return Err(self.error(child, "not supported"));
                }
                _ => {}
            }
        }
        // Several joints in one body act in order: give each but the last its own massless
        // body at the same place, so that every body has at most one hinge.
        let mut at = parent;
        let mut pose_in_parent = pose;
        for (k, joint) in joints.iter().enumerate() {
            let last = k + 1 == joints.len();
            let body_index = model.bodies.len();
            let hinge = self.hinge(*joint, body_index, model.hinges.len())?;
            if model.hinges.iter().any(|h| h.name == hinge.name) {
                return Err(self.error(*joint, format!("joint name \"{}\" used twice", hinge.name)));
            }
            model.bodies.push(Body {
                name: if last {
                    name.clone()
                } else {
                    format!("{name}#{}", hinge.name)
                },
                parent: Some(at),
                pose_in_parent,
                hinge: Some(model.hinges.len()),
                inertial: if last { inertial } else { None },
            });
            model.hinges.push(hinge);
            at = body_index;
            pose_in_parent = Isometry3::identity();
        }
        if joints.is_empty() {
            model.bodies.push(Body {
                name,
                parent: Some(parent),
                pose_in_parent: pose,
                hinge: None,
                inertial,
            });
            at = model.bodies.len() - 1;
        }
        model
            .sites
            .extend(sites.into_iter().map(|(name, position_m)| Site {
                name,
                body: at,
                position_m,
            }));
        for child in node.children().filter(|c| c.has_tag_name("body")) {
            self.body(child, at, model)?;
        }
        Ok(())
    }

    fn actuators(
        &self,
        node: Node<'_, '_>,
        model: &mut RobotModel,
    ) -> Result<(), DescriptionError> {
        for actuator in node.children().filter(Node::is_element) {
            let Some(joint) = actuator.attribute("joint") else {
                return Err(self.error(actuator, "only joint actuators are supported"));
            };
            let index = model
                .hinge_index(joint)
                .ok_or_else(|| self.error(actuator, format!("no joint \"{joint}\"")))?;
            let [gear] = match self.numbers::<6>(actuator, "gear") {
                Ok(Some(g)) => [g[0]],
                _ => self.numbers::<1>(actuator, "gear")?.unwrap_or([1.0]),
            };
            let torque = match actuator.tag_name().name() {
                // A position servo's torque is its force range.
                "position" | "velocity" | "general" => self.numbers::<2>(actuator, "forcerange")?,
                "motor" => self
                    .numbers::<2>(actuator, "ctrlrange")?
                    .map(|[a, b]| [a * gear, b * gear]),
                other => {
                    return Err(self.error(
                        actuator,
                        format!("actuator type <{other}> is not supported"),
                    ));
                }
            };
            if let Some([low, high]) = torque {
                model.hinges[index].max_torque_nm = Some(low.abs().max(high.abs()));
            }
        }
        Ok(())
    }

    fn custom(&self, node: Node<'_, '_>, model: &mut RobotModel) -> Result<(), DescriptionError> {
        for numeric in node.children().filter(|c| c.has_tag_name("numeric")) {
            let Some(joint) = numeric
                .attribute("name")
                .and_then(|n| n.strip_prefix(MAX_VELOCITY_PREFIX))
            else {
                continue;
            };
            let index = model
                .hinge_index(joint)
                .ok_or_else(|| self.error(numeric, format!("no joint \"{joint}\"")))?;
            let [v] = self
                .numbers::<1>(numeric, "data")?
                .ok_or_else(|| self.error(numeric, "data is missing"))?;
            if v <= 0.0 {
                return Err(self.error(numeric, "a speed limit must be positive"));
            }
            model.hinges[index].max_velocity_rad_s = Some(v);
        }
        Ok(())
    }
}

/// Reads an MJCF model from text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<RobotModel, DescriptionError> {
    let doc = Document::parse(text).map_err(|e| DescriptionError::Xml {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let root = doc.root_element();
    let mut parser = Parser {
        path,
        doc: &doc,
        degrees: true,
    };
    if !root.has_tag_name("mujoco") {
        return Err(parser.error(root, "the root element of MJCF is <mujoco>"));
    }
    for compiler in root.children().filter(|c| c.has_tag_name("compiler")) {
        match compiler.attribute("angle") {
            None | Some("degree") => {}
            Some("radian") => parser.degrees = false,
            Some(other) => {
                return Err(parser.error(
                    compiler,
                    format!("angle=\"{other}\" is neither degree nor radian"),
                ));
            }
        }
        if let Some(seq) = compiler.attribute("eulerseq")
            && seq != "xyz"
        {
            return Err(parser.error(
                compiler,
                format!("eulerseq=\"{seq}\" is not supported (xyz only)"),
            ));
        }
    }
    let mut model = RobotModel {
        name: root.attribute("model").unwrap_or("robot").to_string(),
        bodies: vec![Body {
            name: "world".into(),
            parent: None,
            pose_in_parent: Isometry3::identity(),
            hinge: None,
            inertial: None,
        }],
        hinges: Vec::new(),
        sites: Vec::new(),
        physics: PhysicsOptions::default(),
    };
    for section in root.children().filter(Node::is_element) {
        match section.tag_name().name() {
            "option" => {
                if let Some(g) = parser.numbers::<3>(section, "gravity")? {
                    model.physics.gravity_m_s2 = Vector3::from(g);
                }
                match parser.numbers::<1>(section, "timestep")? {
                    Some([t]) if t <= 0.0 => {
                        return Err(
                            parser.error(section, format!("timestep=\"{t}\" is not positive"))
                        );
                    }
                    Some([t]) => model.physics.timestep_s = t,
                    None => {}
                }
            }
            "default" | "include" => {
                return Err(parser.error(
                    section,
                    "not supported: write the attributes on the elements themselves",
                ));
            }
            "worldbody" => {
                for child in section.children().filter(Node::is_element) {
                    match child.tag_name().name() {
                        "body" => parser.body(child, 0, &mut model)?,
                        "joint" | "freejoint" => {
                            return Err(parser.error(child, "a joint must be inside a body"));
                        }
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
    // Actuators and custom data refer to joints: read them once every joint is known.
    for section in root.children().filter(Node::is_element) {
        match section.tag_name().name() {
            "actuator" => parser.actuators(section, &mut model)?,
            "custom" => parser.custom(section, &mut model)?,
            _ => {}
        }
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<RobotModel, DescriptionError> {
        parse(text, Path::new("robot.xml"))
    }

    const ARM: &str = r#"<mujoco model="arm">
  <compiler angle="degree"/>
  <worldbody>
    <body name="base" pos="0 0 1">
      <body name="upper" pos="0 0 0">
        <joint name="shoulder" axis="0 1 0" range="-90 90"/>
        <inertial pos="0.15 0 0" mass="0.3" diaginertia="0.001 0.002 0.002"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
        <body name="fore" pos="0.3 0 0" euler="0 0 90">
          <joint name="elbow" axis="0 1 0" pos="0 0 0" range="0 150"/>
          <joint name="wrist" axis="1 0 0" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="shoulder" kp="10" forcerange="-3 3"/>
  </actuator>
  <custom>
    <numeric name="max_velocity:elbow" data="6.4"/>
  </custom>
</mujoco>"#;

    #[test]
    fn bodies_joints_inertials_actuators_and_custom_limits() {
        let model = load(ARM).expect("valid");
        assert_eq!(model.name, "arm");
        assert_eq!(
            model.joint_names().collect::<Vec<_>>(),
            ["shoulder", "elbow", "wrist"]
        );
        let shoulder = &model.hinges[0];
        assert_eq!(
            shoulder.range_rad,
            Some((-90f64.to_radians(), 90f64.to_radians()))
        );
        assert_eq!(shoulder.max_torque_nm, Some(3.0));
        assert_eq!(model.hinges[1].max_velocity_rad_s, Some(6.4));
        assert_eq!(model.hinges[2].range_rad, None);
        // Two joints in "fore": a massless body for the elbow, "fore" itself moved by the wrist.
        assert!(model.body_index("fore#elbow").is_some());
        let fore = model.body_index("fore").expect("present");
        assert_eq!(model.chain_to(fore), [0, 1, 2]);
        assert!((model.mass_kg() - 0.3).abs() < 1e-12);
        assert_eq!(
            model.point("upper"),
            Some((model.body_index("upper").expect("body"), Point3::origin()))
        );
        // At zero the forearm frame sits at (0.3, 0, 1), turned 90° about z.
        let pose = model.body_pose(&[0.0; 3], fore);
        assert!((pose.translation.vector - Vector3::new(0.3, 0.0, 1.0)).norm() < 1e-12);
        assert!((pose.rotation * Vector3::x() - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn malformed_and_unsupported_files_name_the_element_and_line() {
        let message = |text: &str| load(text).expect_err("invalid").to_string();
        let m = message(&ARM.replace(
            r#"axis="0 1 0" range="-90 90""#,
            r#"axis="0 1" range="-90 90""#,
        ));
        assert!(
            m.starts_with("robot.xml:6:9: <joint>: axis=\"0 1\" is not 3 finite numbers"),
            "{m}"
        );
        let m = message(&ARM.replace(
            "<joint name=\"wrist\"",
            "<joint type=\"slide\" name=\"wrist\"",
        ));
        assert!(
            m.contains("<joint>: joint type \"slide\" is not supported"),
            "{m}"
        );
        let m = message(&ARM.replace(
            "<compiler angle=\"degree\"/>",
            "<default><joint damping=\"1\"/></default>",
        ));
        assert!(m.starts_with("robot.xml:2:3: <default>"), "{m}");
        let m = message(&ARM.replace("joint=\"shoulder\" kp", "joint=\"hip\" kp"));
        assert!(m.contains("<position>: no joint \"hip\""), "{m}");
        let m = message(&ARM.replace("range=\"0 150\"", "range=\"150 0\""));
        assert!(m.contains("is empty"), "{m}");
        let m = message(&ARM.replace("name=\"wrist\"", "name=\"elbow\""));
        assert!(m.contains("used twice"), "{m}");
        let m = message(&ARM.replace(
            r#"diaginertia="0.001 0.002 0.002""#,
            r#"diaginertia="0.001 0.002 0.004""#,
        ));
        assert!(
            m.contains("<inertial>: diaginertia") && m.contains("A + B"),
            "{m}"
        );
        let m = message(&ARM.replace("name=\"wrist\"", "name=\"wrist\" damping=\"-1\""));
        assert!(m.contains("damping=\"-1\" is negative"), "{m}");
        let m = message("<mujoco><worldbody><body></mujoco>");
        assert!(m.contains("not well-formed XML"), "{m}");
        let m = message("<robot name=\"r\"/>");
        assert!(m.contains("root element of MJCF"), "{m}");
    }
}
