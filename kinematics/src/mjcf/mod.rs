//! MJCF (MuJoCo's format), read as MuJoCo reads it for kinematics, inertia and joint
//! properties: bodies and `<frame>`s, hinge joints, inertials, sites, actuators' force ranges and
//! per-joint speed limits from `<custom>`; `<default>` classes with nesting and `childclass`
//! ([`defaults`]), `<include>` ([`files`]), every orientation form ([`orientation`]), inertia
//! from primitive geoms where a body has no `<inertial>` ([`geoms`]) and the `<compiler>`'s
//! `angle`, `eulerseq`, `autolimits` and `inertiafromgeom`.
//!
//! A free joint (`<freejoint>` or `type="free"`) is welded: its body stays where the description
//! puts it, and [`RobotModel::floating_base`] names it. Primitive geoms are kept for drawing
//! ([`Body::geoms`]); what else is not kinematics (mesh geoms, cameras, lights, assets,
//! sensors, keyframes) is ignored; what would change the kinematics but
//! is not supported (ball and slide joints, the inertia of a mesh geom in a body without
//! `<inertial>`) is an error naming the file, the element and its line, so that a model is
//! never read wrongly in silence.

mod defaults;
mod files;
mod geoms;
mod orientation;

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, Vector3};
use roxmltree::Node;

use crate::error::DescriptionError;
use crate::model::{
    Body, Hinge, Inertial, JointDynamics, PhysicsOptions, RobotModel, Site, check_moments,
    principal_axes,
};
use defaults::{Class, Defaults, MAIN};
use files::{Files, Tree};
use orientation::EulerSequence;

/// Prefix of the `<custom><numeric>` entries that give a joint's speed limit in rad/s:
/// `<numeric name="max_velocity:right_elbow" data="6.4"/>`.
pub const MAX_VELOCITY_PREFIX: &str = "max_velocity:";

/// An element and the default class it takes missing attributes from.
#[derive(Clone, Copy)]
struct Element<'a, 't> {
    node: Node<'a, 't>,
    class: Class,
}

/// What a body holds, its `<frame>`s flattened into it.
#[derive(Default)]
struct Contents<'a, 't> {
    joints: Vec<Element<'a, 't>>,
    free: Option<Node<'a, 't>>,
    inertial: Option<Node<'a, 't>>,
    sites: Vec<(String, Point3<f64>)>,
    /// (body, the pose of the frame it is in relative to the body holding it, its childclass).
    bodies: Vec<(Node<'a, 't>, Isometry3<f64>, Class)>,
    /// The geoms, each with the pose of the frame it is in (their mass, where the body has no
    /// `<inertial>`).
    geoms: Vec<(Element<'a, 't>, Isometry3<f64>)>,
}

struct Parser<'a, 't> {
    tree: &'a Tree<'t>,
    defaults: Defaults<'a, 't>,
    degrees: bool,
    euler: EulerSequence,
    autolimits: bool,
    /// `compiler inertiafromgeom`: `None` for auto (where a body has no `<inertial>`).
    inertia_from_geoms: Option<bool>,
}

impl<'a, 't> Parser<'a, 't> {
    fn error(&self, node: Node<'_, '_>, message: impl Into<String>) -> DescriptionError {
        self.tree.error(node, message)
    }

    /// `attribute` of `e`, written on it or given by its class.
    fn value(&self, e: Element<'a, 't>, attribute: &str) -> Option<&'a str> {
        e.node.attribute(attribute).or_else(|| {
            self.defaults
                .value(e.class, e.node.tag_name().name(), attribute)
        })
    }

    fn numbers<const N: usize>(
        &self,
        e: Element<'a, 't>,
        attribute: &str,
    ) -> Result<Option<[f64; N]>, DescriptionError> {
        self.value(e, attribute)
            .map(|text| {
                crate::error::parse_numbers(text, attribute).map_err(|m| self.error(e.node, m))
            })
            .transpose()
    }

    /// A flag attribute: `true`/`false`, or `auto` (`None`).
    fn flag(&self, e: Element<'a, 't>, attribute: &str) -> Result<Option<bool>, DescriptionError> {
        match self.value(e, attribute) {
            None | Some("auto") => Ok(None),
            Some("true") => Ok(Some(true)),
            Some("false") => Ok(Some(false)),
            Some(other) => Err(self.error(
                e.node,
                format!("{attribute}=\"{other}\" is not true, false or auto"),
            )),
        }
    }

    /// A range attribute and its `…limited` flag, as `autolimits` reads them.
    fn limited_range(
        &self,
        e: Element<'a, 't>,
        range: &str,
        limited: &str,
    ) -> Result<Option<[f64; 2]>, DescriptionError> {
        let values = self.numbers::<2>(e, range)?;
        match (self.flag(e, limited)?, values) {
            (Some(true), None) => {
                Err(self.error(e.node, format!("{limited}=\"true\" without a {range}")))
            }
            (Some(false), _) | (_, None) => Ok(None),
            (None, _) if !self.autolimits => Ok(None),
            (_, Some(v)) => Ok(Some(v)),
        }
    }

    fn angle(&self, value: f64) -> f64 {
        if self.degrees {
            value.to_radians()
        } else {
            value
        }
    }

    fn pose(&self, e: Element<'a, 't>) -> Result<Isometry3<f64>, DescriptionError> {
        let [x, y, z] = self.numbers::<3>(e, "pos")?.unwrap_or([0.0; 3]);
        Ok(Isometry3::from_parts(
            Translation3::new(x, y, z),
            self.orientation(e)?,
        ))
    }

    fn hinge(
        &self,
        e: Element<'a, 't>,
        body: usize,
        index: usize,
    ) -> Result<Hinge, DescriptionError> {
        let node = e.node;
        let name = node
            .attribute("name")
            .map_or_else(|| format!("joint{index}"), str::to_string);
        match self.value(e, "type").unwrap_or("hinge") {
            "hinge" => {}
            kind @ ("ball" | "slide") => {
                return Err(self.error(
                    node,
                    format!("joint \"{name}\": {kind} joints are not supported (hinges only)"),
                ));
            }
            other => {
                return Err(self.error(node, format!("joint type \"{other}\" does not exist")));
            }
        }
        if let Some([r]) = self.numbers::<1>(e, "ref")?
            && r != 0.0
        {
            return Err(self.error(
                node,
                format!("joint \"{name}\": a nonzero ref is not supported"),
            ));
        }
        let [ax, ay, az] = self.numbers::<3>(e, "axis")?.unwrap_or([0.0, 0.0, 1.0]);
        let axis = Unit::try_new(Vector3::new(ax, ay, az), 1e-12)
            .ok_or_else(|| self.error(node, format!("joint \"{name}\": axis has zero length")))?;
        let [px, py, pz] = self.numbers::<3>(e, "pos")?.unwrap_or([0.0; 3]);
        let range_rad = match self.limited_range(e, "range", "limited")? {
            None => None,
            Some([low, high]) => {
                let (low, high) = (self.angle(low), self.angle(high));
                if low >= high {
                    return Err(self.error(node, format!("range {low}..{high} rad is empty")));
                }
                Some((low, high))
            }
        };
        let non_negative = |attribute: &str| -> Result<f64, DescriptionError> {
            match self.numbers::<1>(e, attribute)? {
                None => Ok(0.0),
                Some([v]) if v >= 0.0 => Ok(v),
                Some([v]) => Err(self.error(node, format!("{attribute}=\"{v}\" is negative"))),
            }
        };
        let max_torque_nm = self
            .limited_range(e, "actuatorfrcrange", "actuatorfrclimited")?
            .map(|[low, high]| low.abs().max(high.abs()));
        Ok(Hinge {
            name,
            body,
            axis,
            anchor_m: Point3::new(px, py, pz),
            range_rad,
            max_torque_nm,
            max_velocity_rad_s: None,
            dynamics: JointDynamics {
                damping_nm_s_per_rad: non_negative("damping")?,
                frictionloss_nm: non_negative("frictionloss")?,
                armature_kg_m2: non_negative("armature")?,
            },
        })
    }

    fn inertial(&self, node: Node<'a, 't>) -> Result<Inertial, DescriptionError> {
        let e = Element { node, class: MAIN };
        let [x, y, z] = self.numbers::<3>(e, "pos")?.unwrap_or([0.0; 3]);
        let [mass] = self
            .numbers::<1>(e, "mass")?
            .ok_or_else(|| self.error(node, "mass is missing"))?;
        if mass <= 0.0 {
            return Err(self.error(node, "mass must be positive"));
        }
        let (moments, axes) = match (
            self.numbers::<3>(e, "diaginertia")?,
            self.numbers::<6>(e, "fullinertia")?,
        ) {
            (Some(_), Some(_)) => {
                return Err(self.error(node, "both diaginertia and fullinertia"));
            }
            (None, None) => return Err(self.error(node, "diaginertia or fullinertia is missing")),
            (Some(d), None) => (Vector3::from(d), self.orientation(e)?),
            (None, Some([ixx, iyy, izz, ixy, ixz, iyz])) => {
                if ["quat", "axisangle", "euler", "xyaxes", "zaxis"]
                    .iter()
                    .any(|a| node.attribute(*a).is_some())
                {
                    return Err(self.error(node, "fullinertia takes no orientation"));
                }
                principal_axes(&Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz))
                    .ok_or_else(|| {
                        self.error(node, "fullinertia has a negative principal moment")
                    })?
            }
        };
        check_moments(&moments).map_err(|m| self.error(node, m))?;
        Ok(Inertial {
            mass_kg: mass,
            com_m: Point3::new(x, y, z),
            principal_moments_kg_m2: moments,
            principal_axes: axes,
        })
    }

    /// Gathers what `node` holds into `out`, its frames flattened: `frame` is the pose of the
    /// frame being read relative to the body, `class` the childclass in force.
    fn gather(
        &self,
        node: Node<'a, 't>,
        frame: Isometry3<f64>,
        class: Class,
        in_frame: bool,
        out: &mut Contents<'a, 't>,
    ) -> Result<(), DescriptionError> {
        for child in self.tree.children(node) {
            let tag = child.tag_name().name();
            let element = Element {
                node: child,
                class: self.defaults.class_of(self.tree, child, "class", class)?,
            };
            match tag {
                "frame" => {
                    let inner = self
                        .defaults
                        .class_of(self.tree, child, "childclass", class)?;
                    let pose = frame * self.pose(element)?;
                    self.gather(child, pose, inner, true, out)?;
                }
                "body" => {
                    let inner = self
                        .defaults
                        .class_of(self.tree, child, "childclass", class)?;
                    out.bodies.push((child, frame, inner));
                }
                "joint" | "freejoint" | "inertial" if in_frame => {
                    return Err(self.error(child, format!("<{tag}> cannot be inside a <frame>")));
                }
                "freejoint" => out.free = Some(child),
                "joint" if self.value(element, "type") == Some("free") => out.free = Some(child),
                "joint" => out.joints.push(element),
                "inertial" => out.inertial = Some(child),
                "site" => {
                    if let Some(name) = child.attribute("name") {
                        let [x, y, z] = self.numbers::<3>(element, "pos")?.unwrap_or([0.0; 3]);
                        out.sites
                            .push((name.to_string(), frame * Point3::new(x, y, z)));
                    }
                }
                "geom" => out.geoms.push((element, frame)),
                "composite" | "flexcomp" | "replicate" | "attach" => {
                    return Err(self.error(child, "not supported"));
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn body(
        &self,
        node: Node<'a, 't>,
        parent: usize,
        frame: Isometry3<f64>,
        class: Class,
        model: &mut RobotModel,
    ) -> Result<(), DescriptionError> {
        let name = node
            .attribute("name")
            .map_or_else(|| format!("body{}", model.bodies.len()), str::to_string);
        let pose = frame * self.pose(Element { node, class: MAIN })?;
        let mut contents = Contents::default();
        self.gather(node, Isometry3::identity(), class, false, &mut contents)?;
        if let Some(free) = contents.free {
            if parent != 0 {
                return Err(self.error(free, "a free joint must be in a top-level body"));
            }
            if !contents.joints.is_empty() || model.floating_base.is_some() {
                return Err(
                    self.error(free, "only one free joint, alone in its body, is supported")
                );
            }
            model.floating_base = Some(name.clone());
        }
        let given = contents.inertial.map(|n| self.inertial(n)).transpose()?;
        let from_geoms = match (self.inertia_from_geoms, given) {
            (Some(false), _) | (None, Some(_)) => false,
            (Some(true), _) | (None, None) => true,
        };
        let inertial = if from_geoms {
            let mut total = None;
            for (geom, frame) in &contents.geoms {
                if let Some(part) = self.geom_inertial(*geom, frame)? {
                    total = Some(Inertial::merged(total, part, &Isometry3::identity()));
                }
            }
            total
        } else {
            given
        };
        let mut geoms = Vec::new();
        for (geom, frame) in &contents.geoms {
            geoms.extend(self.geom(*geom, frame)?);
        }
        // Several joints in one body act in order: give each but the last its own massless
        // body at the same place, so that every body has at most one hinge.
        let mut at = parent;
        let mut pose_in_parent = pose;
        let count = contents.joints.len();
        for (k, joint) in contents.joints.iter().enumerate() {
            let last = k + 1 == count;
            let body_index = model.bodies.len();
            let hinge = self.hinge(*joint, body_index, model.hinges.len())?;
            if model.hinges.iter().any(|h| h.name == hinge.name) {
                return Err(self.error(
                    joint.node,
                    format!("joint name \"{}\" used twice", hinge.name),
                ));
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
                geoms: if last {
                    std::mem::take(&mut geoms)
                } else {
                    Vec::new()
                },
            });
            model.hinges.push(hinge);
            at = body_index;
            pose_in_parent = Isometry3::identity();
        }
        if count == 0 {
            model.bodies.push(Body {
                name,
                parent: Some(parent),
                pose_in_parent: pose,
                hinge: None,
                inertial,
                geoms,
            });
            at = model.bodies.len() - 1;
        }
        model
            .sites
            .extend(contents.sites.into_iter().map(|(name, position_m)| Site {
                name,
                body: at,
                position_m,
            }));
        for (child, frame, class) in contents.bodies {
            self.body(child, at, frame, class, model)?;
        }
        Ok(())
    }

    fn worldbody(
        &self,
        node: Node<'a, 't>,
        model: &mut RobotModel,
    ) -> Result<(), DescriptionError> {
        let mut contents = Contents::default();
        self.gather(node, Isometry3::identity(), MAIN, false, &mut contents)?;
        if let Some(joint) = contents.free.or(contents.joints.first().map(|j| j.node)) {
            return Err(self.error(joint, "a joint must be inside a body"));
        }
        model
            .sites
            .extend(contents.sites.into_iter().map(|(name, position_m)| Site {
                name,
                body: 0,
                position_m,
            }));
        for (child, frame, class) in contents.bodies {
            self.body(child, 0, frame, class, model)?;
        }
        Ok(())
    }

    fn actuators(
        &self,
        node: Node<'a, 't>,
        model: &mut RobotModel,
    ) -> Result<(), DescriptionError> {
        for actuator in self.tree.children(node) {
            let e = Element {
                node: actuator,
                class: self.defaults.class_of(self.tree, actuator, "class", MAIN)?,
            };
            let Some(joint) = self.value(e, "joint") else {
                return Err(self.error(actuator, "only joint actuators are supported"));
            };
            let index = model
                .hinge_index(joint)
                .ok_or_else(|| self.error(actuator, format!("no joint \"{joint}\"")))?;
            let gear = match self.numbers::<6>(e, "gear") {
                Ok(Some(g)) => g[0],
                _ => self.numbers::<1>(e, "gear")?.map_or(1.0, |[g]| g),
            };
            let torque = match actuator.tag_name().name() {
                // A position servo's torque is its force range.
                "position" | "velocity" | "general" | "intvelocity" => {
                    self.limited_range(e, "forcerange", "forcelimited")?
                }
                "motor" => self
                    .limited_range(e, "ctrlrange", "ctrllimited")?
                    .map(|[a, b]| [a * gear, b * gear]),
                other => {
                    return Err(self.error(
                        actuator,
                        format!("actuator type <{other}> is not supported"),
                    ));
                }
            };
            if let Some([low, high]) = torque {
                let limit = low.abs().max(high.abs());
                let hinge = &mut model.hinges[index];
                hinge.max_torque_nm = Some(hinge.max_torque_nm.map_or(limit, |t| t.min(limit)));
            }
        }
        Ok(())
    }

    fn custom(&self, node: Node<'a, 't>, model: &mut RobotModel) -> Result<(), DescriptionError> {
        for numeric in self.tree.children(node) {
            if !numeric.has_tag_name("numeric") {
                continue;
            }
            let Some(joint) = numeric
                .attribute("name")
                .and_then(|n| n.strip_prefix(MAX_VELOCITY_PREFIX))
            else {
                continue;
            };
            let index = model
                .hinge_index(joint)
                .ok_or_else(|| self.error(numeric, format!("no joint \"{joint}\"")))?;
            let e = Element {
                node: numeric,
                class: MAIN,
            };
            let [v] = self
                .numbers::<1>(e, "data")?
                .ok_or_else(|| self.error(numeric, "data is missing"))?;
            if v <= 0.0 {
                return Err(self.error(numeric, "a speed limit must be positive"));
            }
            model.hinges[index].max_velocity_rad_s = Some(v);
        }
        Ok(())
    }

    fn compiler(&mut self, node: Node<'a, 't>) -> Result<(), DescriptionError> {
        match node.attribute("angle") {
            None | Some("degree") => {}
            Some("radian") => self.degrees = false,
            Some(other) => {
                return Err(self.error(
                    node,
                    format!("angle=\"{other}\" is neither degree nor radian"),
                ));
            }
        }
        if let Some(seq) = node.attribute("eulerseq") {
            self.euler = EulerSequence::parse(seq).ok_or_else(|| {
                self.error(
                    node,
                    format!("eulerseq=\"{seq}\" is not three of x, y, z, X, Y, Z"),
                )
            })?;
        }
        match node.attribute("autolimits") {
            None | Some("true") => self.autolimits = true,
            Some("false") => self.autolimits = false,
            Some(other) => {
                return Err(
                    self.error(node, format!("autolimits=\"{other}\" is not true or false"))
                );
            }
        }
        self.inertia_from_geoms = match node.attribute("inertiafromgeom") {
            None | Some("auto") => None,
            Some("true") => Some(true),
            Some("false") => Some(false),
            Some(other) => {
                return Err(self.error(
                    node,
                    format!("inertiafromgeom=\"{other}\" is not true, false or auto"),
                ));
            }
        };
        Ok(())
    }
}

/// Reads an MJCF model from text; `path` names it in errors, and `<include>`d files are read
/// relative to its folder.
pub fn parse(text: &str, path: &Path) -> Result<RobotModel, DescriptionError> {
    let files = Files::read(text, path)?;
    let tree = files.parse()?;
    let root = tree.root();
    if !root.has_tag_name("mujoco") {
        return Err(tree.error(root, "the root element of MJCF is <mujoco>"));
    }
    let mut parser = Parser {
        tree: &tree,
        defaults: Defaults::read(&tree)?,
        degrees: true,
        euler: EulerSequence::default(),
        autolimits: true,
        inertia_from_geoms: None,
    };
    let sections = tree.children(root);
    for compiler in sections.iter().filter(|c| c.has_tag_name("compiler")) {
        parser.compiler(*compiler)?;
    }
    let mut model = RobotModel {
        name: root.attribute("model").unwrap_or("robot").to_string(),
        bodies: vec![Body {
            name: "world".into(),
            parent: None,
            pose_in_parent: Isometry3::identity(),
            hinge: None,
            inertial: None,
            // The world's own geoms (a floor, a table) are not the robot.
            geoms: Vec::new(),
        }],
        hinges: Vec::new(),
        sites: Vec::new(),
        physics: PhysicsOptions::default(),
        floating_base: None,
    };
    for &section in &sections {
        match section.tag_name().name() {
            "option" => {
                let e = Element {
                    node: section,
                    class: MAIN,
                };
                if let Some(g) = parser.numbers::<3>(e, "gravity")? {
                    model.physics.gravity_m_s2 = Vector3::from(g);
                }
                match parser.numbers::<1>(e, "timestep")? {
                    Some([t]) if t <= 0.0 => {
                        return Err(
                            parser.error(section, format!("timestep=\"{t}\" is not positive"))
                        );
                    }
                    Some([t]) => model.physics.timestep_s = t,
                    None => {}
                }
            }
            "worldbody" => parser.worldbody(section, &mut model)?,
            _ => {}
        }
    }
    // Actuators and custom data refer to joints: read them once every joint is known.
    for &section in &sections {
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
    use nalgebra::UnitQuaternion;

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
            m.contains("<joint>: joint \"wrist\": slide joints are not supported"),
            "{m}"
        );
        let m = message(&ARM.replace(
            "<joint name=\"wrist\"",
            "<joint class=\"arm\" name=\"wrist\"",
        ));
        assert!(
            m.starts_with("robot.xml:11:11: <joint>: class=\"arm\": no <default> class"),
            "{m}"
        );
        let m = message(&ARM.replace(
            "<compiler angle=\"degree\"/>",
            "<compiler angle=\"degree\"/><include file=\"missing.xml\"/>",
        ));
        assert!(
            m.starts_with("robot.xml:2:29: <include>: cannot read missing.xml"),
            "{m}"
        );
        let m = message(&ARM.replace(r#"axis="1 0 0" pos"#, r#"axis="0 0 0" pos"#));
        assert!(m.contains("joint \"wrist\": axis has zero length"), "{m}");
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
        let m = message(&ARM.replace(
            r#"<body name="upper" pos="0 0 0">"#,
            r#"<body name="upper" pos="0 0 0"><freejoint/>"#,
        ));
        assert!(
            m.contains("a free joint must be in a top-level body"),
            "{m}"
        );
        let m = message(
            &ARM.replace(
                r#"<geom type="capsule""#,
                r#"<geom type="mesh" mesh="upper_arm"/><geom type="capsule""#,
            )
            .replace(
                r#"<inertial pos="0.15 0 0" mass="0.3" diaginertia="0.001 0.002 0.002"/>"#,
                "",
            ),
        );
        assert!(
            m.contains("<geom>: a mesh geom with mass in a body without <inertial>"),
            "{m}"
        );
        let m = message("<mujoco><worldbody><body></mujoco>");
        assert!(m.contains("not well-formed XML"), "{m}");
        let m = message("<robot name=\"r\"/>");
        assert!(m.contains("root element of MJCF"), "{m}");
    }

    /// The forms of one rotation, 90° about z then 90° about the new x: every form gives it.
    #[test]
    fn every_orientation_form_gives_the_same_rotation() {
        let forms = [
            r#"quat="0.5 0.5 0.5 0.5""#,
            r#"axisangle="1 1 1 120""#,
            r#"euler="0 90 90""#,
            r#"xyaxes="0 1 0 0 0 1""#,
        ];
        let expected =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.5, 0.5, 0.5, 0.5));
        for form in forms {
            let text = format!(
                r#"<mujoco><worldbody><body name="b" {form}><joint axis="0 0 1"/></body></worldbody></mujoco>"#
            );
            let model = load(&text).unwrap_or_else(|e| panic!("{form}: {e}"));
            let rotation = model.bodies[1].pose_in_parent.rotation;
            assert!(rotation.angle_to(&expected) < 1e-12, "{form}: {rotation:?}");
        }
        // An extrinsic sequence in the compiler, and zaxis: +z to +x is a quarter turn about y.
        let text = r#"<mujoco><compiler eulerseq="ZYX" angle="radian"/><worldbody>
            <body name="a" euler="1.5707963267948966 0 0"/><body name="b" zaxis="1 0 0"/>
            </worldbody></mujoco>"#;
        let model = load(text).expect("valid");
        let about_z =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        assert!(model.bodies[1].pose_in_parent.rotation.angle_to(&about_z) < 1e-12);
        assert!(
            (model.bodies[2].pose_in_parent.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12
        );
        let m = load(&text.replace(r#"zaxis="1 0 0""#, r#"zaxis="1 0 0" quat="1 0 0 0""#))
            .expect_err("two forms")
            .to_string();
        assert!(m.contains("more than one orientation: quat, zaxis"), "{m}");
    }

    const CLASSES: &str = r#"<mujoco model="classes">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <joint damping="1" axis="0 1 0"/>
    <position forcerange="-5 5"/>
    <default class="arm">
      <joint range="-1 1" armature="0.01"/>
      <default class="wrist">
        <joint damping="0.5"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <frame pos="0 0.2 0" euler="0 0 1.5707963267948966" childclass="arm">
        <site name="mount" pos="0.1 0 0"/>
        <body name="upper" pos="0.1 0 0">
          <joint name="shoulder"/>
          <inertial pos="0 0 -0.1" mass="0.2" fullinertia="0.003 0.004 0.002 0.0005 0 0"/>
          <body name="fore" pos="0 0 -0.2">
            <joint name="elbow" class="wrist" actuatorfrcrange="-2 2"/>
            <joint name="twist" class="main" axis="0 0 1"/>
          </body>
        </body>
      </frame>
    </body>
  </worldbody>
  <actuator>
    <position joint="shoulder"/>
    <position joint="elbow" forcerange="-3 3"/>
  </actuator>
</mujoco>"#;

    #[test]
    fn classes_frames_and_free_joints_read_as_mujoco_reads_them() {
        let model = load(CLASSES).expect("valid");
        assert_eq!(model.floating_base.as_deref(), Some("base"));
        let joint = |name: &str| &model.hinges[model.hinge_index(name).expect("joint")];
        // The childclass of the frame reaches the bodies inside it; a class overrides it.
        let shoulder = joint("shoulder");
        assert_eq!(shoulder.range_rad, Some((-1.0, 1.0)));
        assert_eq!(shoulder.dynamics.damping_nm_s_per_rad, 1.0);
        assert_eq!(shoulder.dynamics.armature_kg_m2, 0.01);
        assert_eq!(shoulder.axis, Vector3::y_axis());
        assert_eq!(shoulder.max_torque_nm, Some(5.0));
        let elbow = joint("elbow");
        assert_eq!(elbow.dynamics.damping_nm_s_per_rad, 0.5);
        assert_eq!(elbow.range_rad, Some((-1.0, 1.0)));
        // The smaller of the joint's actuator force range and its actuator's.
        assert_eq!(elbow.max_torque_nm, Some(2.0));
        let twist = joint("twist");
        assert_eq!(twist.range_rad, None);
        assert_eq!(twist.dynamics.armature_kg_m2, 0.0);
        // The frame turns the arm a quarter turn about z, 0.2 m to the left of the base.
        let upper = model.body_index("upper").expect("body");
        let pose = model.body_pose(&[0.0; 3], upper);
        assert!((pose.translation.vector - Vector3::new(0.0, 0.3, 1.0)).norm() < 1e-12);
        let (body, point) = model.point("mount").expect("site");
        assert_eq!(body, model.body_index("base").expect("body"));
        assert!((point - Point3::new(0.0, 0.3, 0.0)).norm() < 1e-12);
        // fullinertia is diagonalised: the moments are its eigenvalues, the tensor unchanged.
        let inertial = model.bodies[upper].inertial.expect("inertial");
        let r = inertial.principal_axes.to_rotation_matrix();
        let tensor = r.matrix()
            * Matrix3::from_diagonal(&inertial.principal_moments_kg_m2)
            * r.matrix().transpose();
        let given = Matrix3::new(0.003, 0.0005, 0.0, 0.0005, 0.004, 0.0, 0.0, 0.0, 0.002);
        assert!((tensor - given).norm() < 1e-15, "{tensor}");
        // Without autolimits a range alone does not limit.
        let model =
            load(&CLASSES.replace(r#"autolimits="true""#, r#"autolimits="false""#)).expect("valid");
        assert_eq!(model.hinges[0].range_rad, None);
    }

    #[test]
    fn included_files_are_read_beside_the_main_file_and_errors_name_them() {
        let folder = std::env::temp_dir().join(format!("mjcf-include-{}", std::process::id()));
        std::fs::create_dir_all(&folder).expect("temp dir");
        std::fs::write(
            folder.join("defaults.xml"),
            r#"<mujoco><default><joint damping="2"/></default></mujoco>"#,
        )
        .expect("write");
        std::fs::write(
            folder.join("arm.xml"),
            "<mujoco>\n  <body name=\"arm\">\n    <joint name=\"j\" axis=\"0 0 0\"/>\n  </body>\n</mujoco>",
        )
        .expect("write");
        let main = r#"<mujoco><include file="defaults.xml"/><worldbody><include file="arm.xml"/></worldbody></mujoco>"#;
        let path = folder.join("robot.xml");
        let m = parse(main, &path).expect_err("zero axis").to_string();
        assert!(
            m.starts_with(&format!(
                "{}:3:5: <joint>: joint \"j\": axis has zero length",
                folder.join("arm.xml").display()
            )),
            "{m}"
        );
        std::fs::write(
            folder.join("arm.xml"),
            r#"<mujoco><body name="arm"><joint name="j" axis="1 0 0"/></body></mujoco>"#,
        )
        .expect("write");
        let model = parse(main, &path).expect("valid");
        assert_eq!(model.hinges[0].dynamics.damping_nm_s_per_rad, 2.0);
        let m = parse(&main.replace("arm.xml", "defaults.xml"), &path)
            .expect_err("twice")
            .to_string();
        assert!(m.contains("is included twice"), "{m}");
        std::fs::remove_dir_all(&folder).ok();
    }
}
