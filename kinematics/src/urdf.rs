//! URDF, through `urdf-rs`: links become bodies, revolute and continuous joints hinges, fixed
//! joints welds; joint velocity and effort limits are kept.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::DescriptionError;
use crate::model::{Body, Hinge, Inertial, JointDynamics, PhysicsOptions, RobotModel};

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = *p.xyz;
    let [roll, pitch, yaw] = *p.rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// Reads a URDF model from text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<RobotModel, DescriptionError> {
    let error = |message: String| DescriptionError::Urdf {
        path: path.to_path_buf(),
        message,
    };
    let robot = urdf_rs::read_from_string(text).map_err(|e| error(e.to_string()))?;
    let link_index = |name: &str| robot.links.iter().position(|l| l.name == name);
    for joint in &robot.joints {
        for link in [&joint.parent.link, &joint.child.link] {
            if link_index(link).is_none() {
                return Err(error(format!(
                    "joint \"{}\" names link \"{link}\", which does not exist",
                    joint.name
                )));
            }
        }
        if robot
            .joints
            .iter()
            .filter(|j| j.child.link == joint.child.link)
            .count()
            > 1
        {
            return Err(error(format!(
                "link \"{}\" is the child of several joints",
                joint.child.link
            )));
        }
    }

    // The root is the one link that is no joint's child.
    let roots: Vec<&urdf_rs::Link> = robot
        .links
        .iter()
        .filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
        .collect();
    let [root] = roots.as_slice() else {
        return Err(error(format!(
            "expected one root link, found {}: {}",
            roots.len(),
            roots
                .iter()
                .map(|l| l.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    let inertial = |link: &urdf_rs::Link| {
        let i = &link.inertial;
        (i.mass.value > 0.0).then(|| Inertial {
            mass_kg: i.mass.value,
            com_m: Point3::from(pose(&i.origin).translation.vector),
            // Off-diagonal products are dropped: the retargeting needs no dynamics.
            principal_moments_kg_m2: Vector3::new(i.inertia.ixx, i.inertia.iyy, i.inertia.izz),
            principal_axes: pose(&i.origin).rotation,
        })
    };
    let mut model = RobotModel {
        name: robot.name.clone(),
        bodies: vec![Body {
            name: root.name.clone(),
            parent: None,
            pose_in_parent: Isometry3::identity(),
            hinge: None,
            inertial: inertial(root),
        }],
        hinges: Vec::new(),
        sites: Vec::new(),
        physics: PhysicsOptions::default(),
    };
    // Breadth first from the root, so that parents come first.
    let mut frontier = vec![(root.name.clone(), 0usize)];
    while let Some((parent_name, parent)) = frontier.pop() {
        for joint in robot.joints.iter().filter(|j| j.parent.link == parent_name) {
            let body = model.bodies.len();
            if body > robot.links.len() {
                return Err(error("the joints form a cycle".into()));
            }
            let hinge = match joint.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let axis =
                        Unit::try_new(Vector3::from(*joint.axis.xyz), 1e-12).ok_or_else(|| {
                            error(format!("joint \"{}\" has a zero axis", joint.name))
                        })?;
                    let limited = joint.joint_type == urdf_rs::JointType::Revolute;
                    if limited && joint.limit.lower >= joint.limit.upper {
                        return Err(error(format!(
                            "joint \"{}\" has an empty range",
                            joint.name
                        )));
                    }
                    model.hinges.push(Hinge {
                        name: joint.name.clone(),
                        body,
                        axis,
                        anchor_m: Point3::origin(),
                        range_rad: limited.then_some((joint.limit.lower, joint.limit.upper)),
                        max_torque_nm: (joint.limit.effort > 0.0).then_some(joint.limit.effort),
                        max_velocity_rad_s: (joint.limit.velocity > 0.0)
                            .then_some(joint.limit.velocity),
                        dynamics: joint.dynamics.as_ref().map_or_else(
                            JointDynamics::default,
                            |d| JointDynamics {
                                damping_nm_s_per_rad: d.damping.max(0.0),
                                frictionloss_nm: d.friction.max(0.0),
                                armature_kg_m2: 0.0,
                            },
                        ),
                    });
                    Some(model.hinges.len() - 1)
                }
                ref other => {
                    return Err(error(format!(
                        "joint \"{}\": type {other:?} is not supported",
                        joint.name
                    )));
                }
            };
            let child = link_index(&joint.child.link).map(|i| &robot.links[i]);
            model.bodies.push(Body {
                name: joint.child.link.clone(),
                parent: Some(parent),
                pose_in_parent: pose(&joint.origin),
                hinge,
                inertial: child.and_then(inertial),
            });
            frontier.push((joint.child.link.clone(), body));
        }
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(m.contains("joint \"elbow\" names link \"hand\""), "{m}");
        let m = message(&ARM.replace(r#"lower="-1.5" upper="1.5""#, r#"lower="1.5" upper="-1.5""#));
        assert!(m.contains("\"shoulder\" has an empty range"), "{m}");
        let m = message(&ARM.replace("type=\"continuous\"", "type=\"prismatic\""));
        assert!(m.contains("type Prismatic is not supported"), "{m}");
        assert!(
            message("<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/></robot>")
                .contains("one root link, found 2")
        );
        assert!(message("<robot").starts_with("arm.urdf: "));
    }
}
