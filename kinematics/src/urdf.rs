//! URDF as real ones are written: links become bodies, revolute and continuous joints hinges;
//! a link on a fixed joint is merged into its parent (its inertia added, its frame kept as a
//! site of that name), as MuJoCo's URDF import does. Joint effort and velocity limits and
//! dynamics are kept; full inertia tensors are diagonalised; the visuals' primitive shapes are
//! kept for drawing (the collisions' where no visual is one); meshes (`package://`, relative),
//! materials, transmissions and `<gazebo>`/`<mujoco>` blocks are ignored; a `<mimic>` joint is read as a joint of its own (as MuJoCo reads it). Prismatic,
//! planar and floating joints are errors. Every error names the file, the element and its line.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use roxmltree::{Document, Node};

use crate::error::DescriptionError;
use crate::model::{
    Body, Geom, Hinge, Inertial, JointDynamics, PhysicsOptions, RobotModel, Shape, Site,
    principal_axes,
};

struct Reader<'a> {
    path: &'a Path,
}

impl Reader<'_> {
    fn error(&self, node: Node<'_, '_>, message: impl Into<String>) -> DescriptionError {
        crate::error::element_error(self.path, node, message)
    }

    fn numbers<const N: usize>(
        &self,
        node: Node<'_, '_>,
        attribute: &str,
    ) -> Result<Option<[f64; N]>, DescriptionError> {
        node.attribute(attribute)
            .map(|text| {
                crate::error::parse_numbers(text, attribute).map_err(|m| self.error(node, m))
            })
            .transpose()
    }

    fn number(&self, node: Node<'_, '_>, attribute: &str) -> Result<Option<f64>, DescriptionError> {
        Ok(self.numbers::<1>(node, attribute)?.map(|[v]| v))
    }

    /// `<origin xyz rpy>` of `parent` (identity if absent): rpy about the fixed x, y, z axes.
    fn origin(&self, parent: Node<'_, '_>) -> Result<Isometry3<f64>, DescriptionError> {
        let Some(origin) = child(parent, "origin") else {
            return Ok(Isometry3::identity());
        };
        let [x, y, z] = self.numbers::<3>(origin, "xyz")?.unwrap_or([0.0; 3]);
        let [roll, pitch, yaw] = self.numbers::<3>(origin, "rpy")?.unwrap_or([0.0; 3]);
        Ok(Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        ))
    }

    fn inertial(&self, link: Node<'_, '_>) -> Result<Option<Inertial>, DescriptionError> {
        let Some(inertial) = child(link, "inertial") else {
            return Ok(None);
        };
        let origin = self.origin(inertial)?;
        let mass = child(inertial, "mass")
            .map(|m| self.number(m, "value"))
            .transpose()?
            .flatten()
            .ok_or_else(|| self.error(inertial, "<mass value> is missing"))?;
        if mass < 0.0 {
            return Err(self.error(inertial, format!("mass {mass} is negative")));
        }
        if mass == 0.0 {
            return Ok(None);
        }
        let tensor = child(inertial, "inertia")
            .ok_or_else(|| self.error(inertial, "<inertia> is missing"))?;
        let value = |name: &str| -> Result<f64, DescriptionError> {
            self.number(tensor, name).map(|v| v.unwrap_or(0.0))
        };
        let (ixx, iyy, izz) = (value("ixx")?, value("iyy")?, value("izz")?);
        let (ixy, ixz, iyz) = (value("ixy")?, value("ixz")?, value("iyz")?);
        let inertia = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let (moments, axes) = principal_axes(&inertia)
            .ok_or_else(|| self.error(tensor, "the inertia has a negative principal moment"))?;
        crate::model::check_moments(&moments).map_err(|m| self.error(tensor, m))?;
        Ok(Some(Inertial {
            mass_kg: mass,
            com_m: Point3::from(origin.translation.vector),
            principal_moments_kg_m2: moments,
            principal_axes: origin.rotation * axes,
        }))
    }
}

impl Reader<'_> {
    /// The primitive shapes of `link`'s `<visual>`s (its `<collision>`s where no visual is
    /// one), placed in the body at `frame`; meshes are not kept.
    fn geoms(
        &self,
        link: Node<'_, '_>,
        frame: &Isometry3<f64>,
    ) -> Result<Vec<Geom>, DescriptionError> {
        for kind in ["visual", "collision"] {
            let mut geoms = Vec::new();
            for element in link.children().filter(|c| c.has_tag_name(kind)) {
                let Some(geometry) = child(element, "geometry") else {
                    continue;
                };
                for solid in geometry.children().filter(Node::is_element) {
                    let number = |attribute: &str| {
                        self.number(solid, attribute)?
                            .ok_or_else(|| self.error(solid, format!("{attribute} is missing")))
                    };
                    let shape = match solid.tag_name().name() {
                        "box" => {
                            let [x, y, z] = self
                                .numbers::<3>(solid, "size")?
                                .ok_or_else(|| self.error(solid, "size is missing"))?;
                            Shape::Box {
                                half_size_m: Vector3::new(x, y, z) / 2.0,
                            }
                        }
                        "sphere" => Shape::Sphere {
                            radius_m: number("radius")?,
                        },
                        "cylinder" => Shape::Cylinder {
                            radius_m: number("radius")?,
                            half_length_m: number("length")? / 2.0,
                        },
                        // Not in the URDF specification, but written by some exporters.
                        "capsule" => Shape::Capsule {
                            radius_m: number("radius")?,
                            half_length_m: number("length")? / 2.0,
                        },
                        _ => continue,
                    };
                    geoms.push(Geom {
                        shape,
                        pose_in_body: frame * self.origin(element)?,
                        rgba: self.color(element)?,
                    });
                }
            }
            if !geoms.is_empty() {
                return Ok(geoms);
            }
        }
        Ok(Vec::new())
    }

    /// A visual's `<material>` colour: its own `<color rgba>`, or that of the robot's
    /// top-level material of its name.
    fn color(&self, visual: Node<'_, '_>) -> Result<Option<[f64; 4]>, DescriptionError> {
        let Some(material) = child(visual, "material") else {
            return Ok(None);
        };
        let named = || {
            let name = material.attribute("name")?;
            let robot = visual.ancestors().find(|n| n.has_tag_name("robot"))?;
            robot
                .children()
                .find(|m| m.has_tag_name("material") && m.attribute("name") == Some(name))
        };
        match child(material, "color").or_else(|| named().and_then(|m| child(m, "color"))) {
            Some(color) => self.numbers::<4>(color, "rgba"),
            None => Ok(None),
        }
    }
}

fn child<'a, 'i>(node: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    node.children().find(|c| c.has_tag_name(tag))
}

/// A URDF joint, read.
struct Joint<'a, 'i> {
    node: Node<'a, 'i>,
    name: &'a str,
    parent: &'a str,
    child: &'a str,
    origin: Isometry3<f64>,
}

/// Reads a URDF model from text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<RobotModel, DescriptionError> {
    let doc = Document::parse(text).map_err(|e| DescriptionError::Xml {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let reader = Reader { path };
    let root = doc.root_element();
    if !root.has_tag_name("robot") {
        return Err(reader.error(root, "the root element of URDF is <robot>"));
    }
    let mut links: HashMap<&str, Node<'_, '_>> = HashMap::new();
    let mut link_order = Vec::new();
    for link in root.children().filter(|c| c.has_tag_name("link")) {
        let name = link
            .attribute("name")
            .ok_or_else(|| reader.error(link, "a link needs a name"))?;
        if links.insert(name, link).is_some() {
            return Err(reader.error(link, format!("link \"{name}\" is defined twice")));
        }
        link_order.push(name);
    }
    let mut joints = Vec::new();
    for node in root.children().filter(|c| c.has_tag_name("joint")) {
        let name = node
            .attribute("name")
            .ok_or_else(|| reader.error(node, "a joint needs a name"))?;
        let end = |tag: &str| -> Result<&str, DescriptionError> {
            let link = child(node, tag)
                .and_then(|n| n.attribute("link"))
                .ok_or_else(|| {
                    reader.error(node, format!("joint \"{name}\" has no <{tag} link>"))
                })?;
            if !links.contains_key(link) {
                return Err(reader.error(
                    node,
                    format!("joint \"{name}\" names {tag} link \"{link}\", which does not exist"),
                ));
            }
            Ok(link)
        };
        let joint = Joint {
            node,
            name,
            parent: end("parent")?,
            child: end("child")?,
            origin: reader.origin(node)?,
        };
        if let Some(other) = joints
            .iter()
            .find(|j: &&Joint<'_, '_>| j.child == joint.child)
        {
            return Err(reader.error(
                node,
                format!(
                    "link \"{}\" is the child of joints \"{}\" and \"{name}\"",
                    joint.child, other.name
                ),
            ));
        }
        if joints.iter().any(|j: &Joint<'_, '_>| j.name == name) {
            return Err(reader.error(node, format!("joint \"{name}\" is defined twice")));
        }
        joints.push(joint);
    }
    // The root is the one link that is no joint's child.
    let roots: Vec<&str> = link_order
        .iter()
        .copied()
        .filter(|l| !joints.iter().any(|j| j.child == *l))
        .collect();
    let [root_link] = roots.as_slice() else {
        return Err(reader.error(
            root,
            format!(
                "expected one root link (a link that is no joint's child), found {}: {}",
                roots.len(),
                roots.join(", ")
            ),
        ));
    };
    let mut model = RobotModel {
        name: root.attribute("name").unwrap_or("robot").to_string(),
        bodies: vec![Body {
            name: root_link.to_string(),
            parent: None,
            pose_in_parent: Isometry3::identity(),
            hinge: None,
            inertial: reader.inertial(links[root_link])?,
            geoms: reader.geoms(links[root_link], &Isometry3::identity())?,
        }],
        hinges: Vec::new(),
        sites: Vec::new(),
        physics: PhysicsOptions::default(),
        floating_base: None,
    };
    let mut placed = HashSet::from([*root_link]);
    place(
        &reader,
        &Tree {
            links: &links,
            joints: &joints,
        },
        (root_link, 0, Isometry3::identity()),
        &mut model,
        &mut placed,
    )?;
    if let Some(lost) = link_order.iter().find(|l| !placed.contains(*l)) {
        return Err(reader.error(
            links[lost],
            format!("link \"{lost}\" is not connected to the root \"{root_link}\": the joints form a cycle"),
        ));
    }
    Ok(model)
}

/// The links and joints of a file.
struct Tree<'r, 'a, 'i> {
    links: &'r HashMap<&'a str, Node<'a, 'i>>,
    joints: &'r [Joint<'a, 'i>],
}

/// Adds the subtree below `link` (which belongs to `body`, with its frame at `frame` in it),
/// depth first and in file order, as MuJoCo orders bodies.
fn place<'a>(
    reader: &Reader<'_>,
    tree: &Tree<'_, 'a, '_>,
    (link, body, frame): (&'a str, usize, Isometry3<f64>),
    model: &mut RobotModel,
    placed: &mut HashSet<&'a str>,
) -> Result<(), DescriptionError> {
    for joint in tree.joints.iter().filter(|j| j.parent == link) {
        let child_link = tree.links[joint.child];
        let child_frame = frame * joint.origin;
        let kind = joint.node.attribute("type").unwrap_or("");
        let (child_body, frame_in_body) = match kind {
            "fixed" => {
                if let Some(inertial) = reader.inertial(child_link)? {
                    let b = &mut model.bodies[body];
                    b.inertial = Some(Inertial::merged(b.inertial, inertial, &child_frame));
                }
                let geoms = reader.geoms(child_link, &child_frame)?;
                model.bodies[body].geoms.extend(geoms);
                model.sites.push(Site {
                    name: joint.child.to_string(),
                    body,
                    position_m: Point3::from(child_frame.translation.vector),
                });
                (body, child_frame)
            }
            "revolute" | "continuous" => {
                let index = model.bodies.len();
                let hinge = hinge(reader, joint, index, kind == "revolute")?;
                model.hinges.push(hinge);
                model.bodies.push(Body {
                    name: joint.child.to_string(),
                    parent: Some(body),
                    pose_in_parent: child_frame,
                    hinge: Some(model.hinges.len() - 1),
                    inertial: reader.inertial(child_link)?,
                    geoms: reader.geoms(child_link, &Isometry3::identity())?,
                });
                (index, Isometry3::identity())
            }
            "prismatic" | "planar" | "floating" => {
                return Err(reader.error(
                    joint.node,
                    format!(
                        "joint \"{}\": {kind} joints are not supported (revolute, continuous \
                         and fixed only)",
                        joint.name
                    ),
                ));
            }
            other => {
                return Err(reader.error(
                    joint.node,
                    format!("joint \"{}\": type \"{other}\" does not exist", joint.name),
                ));
            }
        };
        placed.insert(joint.child);
        place(
            reader,
            tree,
            (joint.child, child_body, frame_in_body),
            model,
            placed,
        )?;
    }
    Ok(())
}

fn hinge(
    reader: &Reader<'_>,
    joint: &Joint<'_, '_>,
    body: usize,
    limited: bool,
) -> Result<Hinge, DescriptionError> {
    let node = joint.node;
    let name = joint.name;
    let [x, y, z] = child(node, "axis")
        .map(|a| reader.numbers::<3>(a, "xyz"))
        .transpose()?
        .flatten()
        .unwrap_or([1.0, 0.0, 0.0]);
    let axis = Unit::try_new(Vector3::new(x, y, z), 1e-12)
        .ok_or_else(|| reader.error(node, format!("joint \"{name}\" has a zero axis")))?;
    let limit = child(node, "limit");
    let value = |attribute: &str| -> Result<Option<f64>, DescriptionError> {
        limit.map_or(Ok(None), |l| reader.number(l, attribute))
    };
    let range_rad = if limited {
        let (Some(lower), Some(upper)) = (value("lower")?, value("upper")?) else {
            return Err(reader.error(
                node,
                format!("revolute joint \"{name}\" needs <limit lower upper>"),
            ));
        };
        if lower >= upper {
            return Err(reader.error(node, format!("joint \"{name}\" has an empty range")));
        }
        Some((lower, upper))
    } else {
        None
    };
    let positive = |v: Option<f64>| v.filter(|v| *v > 0.0);
    let dynamics = child(node, "dynamics");
    let dynamic = |attribute: &str| -> Result<f64, DescriptionError> {
        Ok(dynamics
            .map(|d| reader.number(d, attribute))
            .transpose()?
            .flatten()
            .unwrap_or(0.0)
            .max(0.0))
    };
    Ok(Hinge {
        name: name.to_string(),
        body,
        axis,
        anchor_m: Point3::origin(),
        range_rad,
        max_torque_nm: positive(value("effort")?),
        max_velocity_rad_s: positive(value("velocity")?),
        dynamics: JointDynamics {
            damping_nm_s_per_rad: dynamic("damping")?,
            frictionloss_nm: dynamic("friction")?,
            armature_kg_m2: 0.0,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, UnitQuaternion};

    const ARM: &str = r#"<robot name="arm">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
  </link>
  <link name="fore"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="3" velocity="6"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="0 1 0"/>
  </joint>
</robot>"#;

    #[test]
    fn visuals_are_kept_as_shapes_and_move_with_a_merged_link() {
        let text = r#"<robot name="shapes">
  <material name="steel"><color rgba="0.6 0.6 0.7 1"/></material>
  <link name="base"><visual><geometry><box size="0.2 0.4 0.6"/></geometry>
    <material name="steel"/></visual></link>
  <link name="upper">
    <visual><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="red"><color rgba="1 0 0 1"/></material></visual>
    <visual><geometry><mesh filename="package://arm/upper.stl"/></geometry></visual>
    <collision><geometry><sphere radius="0.5"/></geometry></collision>
  </link>
  <link name="hand"><collision><geometry><sphere radius="0.04"/></geometry></collision></link>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 1"/><axis xyz="0 1 0"/></joint>
  <joint name="wrist_mount" type="fixed"><parent link="upper"/><child link="hand"/>
    <origin xyz="0 0 -0.3"/></joint>
</robot>"#;
        let model = parse(text, Path::new("shapes.urdf")).expect("valid");
        let base = &model.bodies[0].geoms;
        assert_eq!(base.len(), 1);
        assert_eq!(
            base[0].shape,
            Shape::Box {
                half_size_m: Vector3::new(0.1, 0.2, 0.3)
            }
        );
        assert_eq!(base[0].rgba, Some([0.6, 0.6, 0.7, 1.0]), "a named material");
        // The visual cylinder, not the collision ball (the mesh is not kept); the fixed link's
        // collision ball (it has no visual) merged at the link's place.
        let upper = &model.bodies[model.body_index("upper").expect("a body")].geoms;
        assert_eq!(upper.len(), 2);
        assert_eq!(
            upper[0].shape,
            Shape::Cylinder {
                radius_m: 0.03,
                half_length_m: 0.1
            }
        );
        assert_eq!(upper[0].rgba, Some([1.0, 0.0, 0.0, 1.0]));
        assert!((upper[0].pose_in_body.translation.vector.z + 0.1).abs() < 1e-12);
        assert_eq!(upper[1].shape, Shape::Sphere { radius_m: 0.04 });
        assert!((upper[1].pose_in_body.translation.vector.z + 0.3).abs() < 1e-12);
        // A shape without its size names its element and line.
        let broken = text.replace(r#"<sphere radius="0.04"/>"#, "<sphere/>");
        let e = parse(&broken, Path::new("shapes.urdf")).expect_err("no radius");
        let m = e.to_string();
        assert!(
            m.contains("shapes.urdf:11") && m.contains("<sphere>: radius is missing"),
            "{m}"
        );
    }

    #[test]
    fn links_and_joints_become_the_tree() {
        let model = parse(ARM, Path::new("arm.urdf")).expect("valid");
        assert_eq!(
            model.joint_names().collect::<Vec<_>>(),
            ["shoulder", "elbow"]
        );
        assert_eq!(model.hinges[0].range_rad, Some((-1.5, 1.5)));
        assert_eq!(model.hinges[0].max_velocity_rad_s, Some(6.0));
        assert_eq!(model.hinges[1].range_rad, None);
        let fore = model.body_index("fore").expect("present");
        let pose = model.body_pose(&[0.0, 0.0], fore);
        assert!((pose.translation.vector - Vector3::new(0.3, 0.0, 1.0)).norm() < 1e-12);
        assert!((pose.rotation * Vector3::x() - Vector3::y()).norm() < 1e-9);
        assert!((model.mass_kg() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn broken_trees_are_errors_naming_the_joint() {
        let message = |text: &str| {
            parse(text, Path::new("arm.urdf"))
                .expect_err("invalid")
                .to_string()
        };
        let m = message(&ARM.replace(r#"<child link="fore"/>"#, r#"<child link="hand"/>"#));
        assert!(
            m.starts_with("arm.urdf:12:3: <joint>: joint \"elbow\" names child link \"hand\""),
            "{m}"
        );
        let m = message(&ARM.replace(r#"lower="-1.5" upper="1.5""#, r#"lower="1.5" upper="-1.5""#));
        assert!(m.contains("\"shoulder\" has an empty range"), "{m}");
        let m = message(&ARM.replace("type=\"continuous\"", "type=\"prismatic\""));
        assert!(m.contains("prismatic joints are not supported"), "{m}");
        assert!(
            message("<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/></robot>")
                .contains("no joint's child), found 2: a, b")
        );
        assert!(message("<robot").starts_with("arm.urdf: "));
    }

    /// A hand on a fixed joint, a full inertia tensor, CRLF line ends, a mimic joint and
    /// meshes by package path, as real URDFs have them.
    const REAL: &str = "<robot name=\"real\">\r\n\
  <link name=\"base\"/>\r\n\
  <link name=\"fore\">\r\n\
    <inertial><origin xyz=\"0.1 0 0\" rpy=\"0 0 0.3\"/><mass value=\"0.5\"/>\
<inertia ixx=\"0.002\" ixy=\"0.0003\" ixz=\"0\" iyy=\"0.003\" iyz=\"0.0001\" izz=\"0.004\"/></inertial>\r\n\
    <visual><geometry><mesh filename=\"package://real/meshes/fore.STL\"/></geometry></visual>\r\n\
  </link>\r\n\
  <link name=\"hand\">\r\n\
    <inertial><origin xyz=\"0.02 0 0\"/><mass value=\"0.1\"/><inertia ixx=\"1e-4\" iyy=\"1e-4\" izz=\"1e-4\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial>\r\n\
    <collision><geometry><mesh filename=\"meshes/hand.STL\"/></geometry></collision>\r\n\
  </link>\r\n\
  <link name=\"finger\"/>\r\n\
  <joint name=\"elbow\" type=\"revolute\"><parent link=\"base\"/><child link=\"fore\"/>\
<axis xyz=\"0 0 2\"/><limit lower=\"-1\" upper=\"1\" effort=\"2\" velocity=\"3\"/></joint>\r\n\
  <joint name=\"palm\" type=\"fixed\"><parent link=\"fore\"/><child link=\"hand\"/>\
<origin xyz=\"0.2 0 0\" rpy=\"0 1.5707963267948966 0\"/></joint>\r\n\
  <joint name=\"grip\" type=\"continuous\"><parent link=\"hand\"/><child link=\"finger\"/>\
<origin xyz=\"0 0 0.05\"/><mimic joint=\"elbow\" multiplier=\"2\"/></joint>\r\n\
</robot>\r\n";

    #[test]
    fn fixed_links_merge_into_their_parent_as_mujoco_fuses_them() {
        let model = parse(REAL, Path::new("real.urdf")).expect("valid");
        assert_eq!(model.joint_names().collect::<Vec<_>>(), ["elbow", "grip"]);
        assert_eq!(
            model
                .bodies
                .iter()
                .map(|b| b.name.as_str())
                .collect::<Vec<_>>(),
            ["base", "fore", "finger"]
        );
        assert_eq!(model.hinges[0].axis, Vector3::z_axis());
        // The hand is a site of the forearm, and the finger hangs from the forearm through it:
        // the hand's frame is turned 90° about y, so its z is the forearm's −x.
        let fore = model.body_index("fore").expect("body");
        assert_eq!(
            model.point("hand"),
            Some((fore, Point3::new(0.2, 0.0, 0.0)))
        );
        let finger = model.body_index("finger").expect("body");
        assert_eq!(model.bodies[finger].parent, Some(fore));
        let at = model.body_pose(&[0.0, 0.0], finger).translation.vector;
        assert!((at - Vector3::new(0.25, 0.0, 0.0)).norm() < 1e-12, "{at}");
        // Mass and first moment add up; the tensor about the joint centre of mass is the sum of
        // both parts' (parallel axes), whatever the principal axes chosen.
        let inertial = model.bodies[fore].inertial.expect("merged");
        assert!((inertial.mass_kg - 0.6).abs() < 1e-12);
        let com = (Vector3::new(0.1, 0.0, 0.0) * 0.5 + Vector3::new(0.2, 0.0, -0.02) * 0.1) / 0.6;
        assert!(
            (inertial.com_m.coords - com).norm() < 1e-12,
            "{}",
            inertial.com_m
        );
        let r = inertial.principal_axes.to_rotation_matrix();
        let tensor = r.matrix()
            * Matrix3::from_diagonal(&inertial.principal_moments_kg_m2)
            * r.matrix().transpose();
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3).to_rotation_matrix();
        let own = Matrix3::new(
            0.002, 0.0003, 0.0, 0.0003, 0.003, 0.0001, 0.0, 0.0001, 0.004,
        );
        let shifted = |d: Vector3<f64>, m: f64| {
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m
        };
        let expected = turn.matrix() * own * turn.matrix().transpose()
            + shifted(Vector3::new(0.1, 0.0, 0.0) - com, 0.5)
            + Matrix3::identity() * 1e-4
            + shifted(Vector3::new(0.2, 0.0, -0.02) - com, 0.1);
        assert!((tensor - expected).norm() < 1e-15, "{tensor} vs {expected}");
    }

    #[test]
    fn bad_files_name_the_element_and_its_line() {
        let message = |text: &str| {
            parse(text, Path::new("real.urdf"))
                .expect_err("bad")
                .to_string()
        };
        let m = message(&REAL.replace("<axis xyz=\"0 0 2\"/>", "<axis xyz=\"0 0 0\"/>"));
        assert!(
            m.starts_with("real.urdf:12:1: <joint>: joint \"elbow\" has a zero axis"),
            "{m}"
        );
        let m = message(&REAL.replace(
            "<limit lower=\"-1\" upper=\"1\" effort=\"2\" velocity=\"3\"/>",
            "",
        ));
        assert!(
            m.contains("revolute joint \"elbow\" needs <limit lower upper>"),
            "{m}"
        );
        // The forearm hung from the finger: fore → hand → finger → fore, cut off from the root.
        let m = message(&REAL.replace(
            "<parent link=\"base\"/><child link=\"fore\"/>",
            "<parent link=\"finger\"/><child link=\"fore\"/>",
        ));
        assert!(
            m.starts_with("real.urdf:3:1: <link>: link \"fore\" is not connected to the root \"base\": the joints form a cycle"),
            "{m}"
        );
        let m = message(&REAL.replace("type=\"continuous\"", "type=\"floating\""));
        assert!(m.contains("floating joints are not supported"), "{m}");
    }
}
