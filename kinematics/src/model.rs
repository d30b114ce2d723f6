//! One kinematic tree for every robot description: bodies joined by hinges.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// Mass properties of a body, in its own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in the body frame, m.
    pub com_m: Point3<f64>,
    /// Principal moments about the centre of mass, kg·m² (axes of `principal_axes`).
    pub principal_moments_kg_m2: Vector3<f64>,
    /// Orientation of the principal axes in the body frame.
    pub principal_axes: UnitQuaternion<f64>,
}

impl Inertial {
    /// `add` (given in a frame placed at `at` in the body) merged into `into` (in the body
    /// frame): the mass properties of both rigidly joined, in the body frame.
    pub fn merged(into: Option<Inertial>, add: Inertial, at: &Isometry3<f64>) -> Inertial {
        let add = Inertial {
            com_m: at * add.com_m,
            principal_axes: at.rotation * add.principal_axes,
            ..add
        };
        let Some(into) = into else { return add };
        let mass = into.mass_kg + add.mass_kg;
        let com = Point3::from(
            (into.com_m.coords * into.mass_kg + add.com_m.coords * add.mass_kg) / mass,
        );
        let about_com = |i: &Inertial| {
            let r = i.principal_axes.to_rotation_matrix();
            let d = i.com_m - com;
            r.matrix() * Matrix3::from_diagonal(&i.principal_moments_kg_m2) * r.matrix().transpose()
                + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * i.mass_kg
        };
        let inertia = about_com(&into) + about_com(&add);
        let (moments, axes) =
            principal_axes(&inertia).unwrap_or((Vector3::zeros(), UnitQuaternion::identity()));
        Inertial {
            mass_kg: mass,
            com_m: com,
            principal_moments_kg_m2: moments,
            principal_axes: axes,
        }
    }
}

/// A hinge: the rotation of one body about an axis fixed in it, through an anchor point.
#[derive(Clone, Debug, PartialEq)]
pub struct Hinge {
    /// The joint's name.
    pub name: String,
    /// The body it moves.
    pub body: usize,
    /// Its axis, in the body frame.
    pub axis: Unit<Vector3<f64>>,
    /// The point the axis goes through, in the body frame, m.
    pub anchor_m: Point3<f64>,
    /// Lowest and highest angle, rad (`None`: unlimited).
    pub range_rad: Option<(f64, f64)>,
    /// The actuator's largest torque, N·m, where the description gives one.
    pub max_torque_nm: Option<f64>,
    /// The joint's largest speed, rad/s, where the description gives one.
    pub max_velocity_rad_s: Option<f64>,
    /// Passive dynamics of the joint (zero where the description gives none).
    pub dynamics: JointDynamics,
}

/// The passive dynamics of a hinge, as MJCF's joint attributes give them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointDynamics {
    /// Viscous damping, N·m per rad/s (MJCF `damping`, URDF `<dynamics damping>`).
    pub damping_nm_s_per_rad: f64,
    /// Dry friction, N·m (MJCF `frictionloss`, URDF `<dynamics friction>`).
    pub frictionloss_nm: f64,
    /// Rotor inertia reflected through the gearbox, kg·m² (MJCF `armature`).
    pub armature_kg_m2: f64,
}

/// Simulation options of a description (MJCF `<option>`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhysicsOptions {
    /// Gravity in the world frame, m/s².
    pub gravity_m_s2: Vector3<f64>,
    /// The integration step the description asks for, s.
    pub timestep_s: f64,
}

impl Default for PhysicsOptions {
    /// MuJoCo's defaults: Earth gravity along −z, a 2 ms step.
    fn default() -> Self {
        Self {
            gravity_m_s2: Vector3::new(0.0, 0.0, -9.81),
            timestep_s: 0.002,
        }
    }
}

/// A rigid body of the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// The body's name.
    pub name: String,
    /// The parent body (`None` for the root, which is the world).
    pub parent: Option<usize>,
    /// The body frame in the parent's frame with every joint at zero.
    pub pose_in_parent: Isometry3<f64>,
    /// The hinge that moves it relative to its parent (`None`: welded).
    pub hinge: Option<usize>,
    /// Mass properties, where given.
    pub inertial: Option<Inertial>,
    /// The body's solid shapes, for drawing it (mesh geoms are not kept).
    pub geoms: Vec<Geom>,
}

/// A solid primitive, centred on its frame's origin; the round ones' axis is the frame's z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A ball of `radius_m`.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// An ellipsoid with these semi-axes along x, y, z, m.
    Ellipsoid {
        /// Semi-axes, m.
        radii_m: Vector3<f64>,
    },
    /// A box with these half-sizes along x, y, z, m.
    Box {
        /// Half the box's size along each axis, m.
        half_size_m: Vector3<f64>,
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Half its length, m.
        half_length_m: f64,
    },
    /// A cylinder along z capped by two half-balls of its radius.
    Capsule {
        /// Radius, m.
        radius_m: f64,
        /// Half the length of its cylindrical part, m.
        half_length_m: f64,
    },
}

impl Shape {
    /// Its MJCF geom type (`"sphere"`, `"box"`, ...).
    pub fn mjcf_type(&self) -> &'static str {
        match self {
            Shape::Sphere { .. } => "sphere",
            Shape::Ellipsoid { .. } => "ellipsoid",
            Shape::Box { .. } => "box",
            Shape::Cylinder { .. } => "cylinder",
            Shape::Capsule { .. } => "capsule",
        }
    }

    /// Its sizes as MJCF's `size` gives them, m: a ball's radius; an ellipsoid's radii or a
    /// box's half sizes; a cylinder's or capsule's radius and half length.
    pub fn mjcf_size_m(&self) -> Vec<f64> {
        match *self {
            Shape::Sphere { radius_m } => vec![radius_m],
            Shape::Ellipsoid { radii_m: v } | Shape::Box { half_size_m: v } => {
                vec![v.x, v.y, v.z]
            }
            Shape::Cylinder {
                radius_m,
                half_length_m,
            }
            | Shape::Capsule {
                radius_m,
                half_length_m,
            } => vec![radius_m, half_length_m],
        }
    }
}

/// A shape placed in its body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geom {
    /// What it is.
    pub shape: Shape,
    /// Where it is in the body frame.
    pub pose_in_body: Isometry3<f64>,
    /// Its colour as the description gives it (red, green, blue, alpha in 0–1), if it does.
    pub rgba: Option<[f64; 4]>,
}

/// A named point fixed in a body (an MJCF `<site>`).
#[derive(Clone, Debug, PartialEq)]
pub struct Site {
    /// The site's name.
    pub name: String,
    /// The body it is fixed in.
    pub body: usize,
    /// Its position in the body frame, m.
    pub position_m: Point3<f64>,
}

/// A robot's kinematic tree. Body 0 is the world; every other body comes after its parent.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    /// The robot's name.
    pub name: String,
    /// The bodies, parents first.
    pub bodies: Vec<Body>,
    /// The hinges, in description order: the order of joint vectors everywhere.
    pub hinges: Vec<Hinge>,
    /// Named points.
    pub sites: Vec<Site>,
    /// Gravity and time step.
    pub physics: PhysicsOptions,
    /// The body the description lets move freely (a free joint, a floating base), welded here
    /// where the description puts it: conductor's robots stand fixed.
    pub floating_base: Option<String>,
}

impl RobotModel {
    /// Number of joints (hinges).
    pub fn dof(&self) -> usize {
        self.hinges.len()
    }

    /// The index of the body called `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// The index of the hinge called `name`.
    pub fn hinge_index(&self, name: &str) -> Option<usize> {
        self.hinges.iter().position(|h| h.name == name)
    }

    /// A named point: a site, or the origin of a body of that name; (body, point in its frame).
    pub fn point(&self, name: &str) -> Option<(usize, Point3<f64>)> {
        self.sites
            .iter()
            .find(|s| s.name == name)
            .map(|s| (s.body, s.position_m))
            .or_else(|| self.body_index(name).map(|b| (b, Point3::origin())))
    }

    /// Joint names in order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.hinges.iter().map(|h| h.name.as_str())
    }

    /// The hinges between the world and `body`, root first.
    pub fn chain_to(&self, body: usize) -> Vec<usize> {
        let mut chain = Vec::new();
        let mut at = Some(body);
        while let Some(b) = at {
            if let Some(h) = self.bodies[b].hinge {
                chain.push(h);
            }
            at = self.bodies[b].parent;
        }
        chain.reverse();
        chain
    }

    /// World poses of every body for joint angles `q_rad` (one per hinge), into `poses`.
    ///
    /// # Panics
    /// Never for well-formed models; `q_rad` and `poses` must have [`dof`](Self::dof) and
    /// `bodies.len()` entries (checked by the callers in this crate).
    pub fn forward(&self, q_rad: &[f64], poses: &mut Vec<Isometry3<f64>>) {
        poses.clear();
        for body in &self.bodies {
            let parent = body.parent.map_or_else(Isometry3::identity, |p| poses[p]);
            let mut pose = parent * body.pose_in_parent;
            if let Some(h) = body.hinge {
                pose *= hinge_motion(&self.hinges[h], q_rad[h]);
            }
            poses.push(pose);
        }
    }

    /// World pose of one body.
    pub fn body_pose(&self, q_rad: &[f64], body: usize) -> Isometry3<f64> {
        let mut poses = Vec::with_capacity(self.bodies.len());
        self.forward(q_rad, &mut poses);
        poses[body]
    }

    /// The geometric Jacobian of a point fixed in `body` (given in the body frame): a 6 × dof
    /// matrix whose columns are each joint's contribution to the point's linear velocity
    /// (rows 0–2, m/s per rad/s) and the body's angular velocity (rows 3–5), in the world
    /// frame. Joints outside the body's chain have zero columns.
    pub fn jacobian(
        &self,
        poses: &[Isometry3<f64>],
        body: usize,
        point_in_body: &Point3<f64>,
    ) -> nalgebra::Matrix6xX<f64> {
        let mut j = nalgebra::Matrix6xX::zeros(self.dof());
        let point = poses[body] * point_in_body;
        for h in self.chain_to(body) {
            let hinge = &self.hinges[h];
            let frame = &poses[hinge.body];
            let axis = frame.rotation * hinge.axis.into_inner();
            let anchor = frame * hinge.anchor_m;
            let linear = axis.cross(&(point - anchor));
            j.fixed_view_mut::<3, 1>(0, h).copy_from(&linear);
            j.fixed_view_mut::<3, 1>(3, h).copy_from(&axis);
        }
        j
    }

    /// The rest pose: every joint at 0 rad, or the nearest angle inside its range.
    pub fn rest_pose_rad(&self) -> Vec<f64> {
        self.hinges
            .iter()
            .map(|h| {
                h.range_rad
                    .map_or(0.0, |(low, high)| 0.0f64.clamp(low, high))
            })
            .collect()
    }

    /// The same robot with the hinges in `locked` welded at their angles in `q_rad` (one per
    /// hinge): what stands still because nothing drives it, as a conducting robot's legs.
    /// The other hinges keep their order.
    pub fn with_locked(&self, locked: &[usize], q_rad: &[f64]) -> RobotModel {
        let mut model = self.clone();
        let mut renumbered = Vec::with_capacity(self.hinges.len());
        model.hinges.clear();
        for (h, hinge) in self.hinges.iter().enumerate() {
            if locked.contains(&h) {
                renumbered.push(None);
            } else {
                renumbered.push(Some(model.hinges.len()));
                model.hinges.push(hinge.clone());
            }
        }
        for body in &mut model.bodies {
            if let Some(h) = body.hinge {
                body.hinge = renumbered[h];
                if body.hinge.is_none() {
                    body.pose_in_parent *= hinge_motion(&self.hinges[h], q_rad[h]);
                }
            }
        }
        model
    }

    /// Total mass of the bodies that give one, kg.
    pub fn mass_kg(&self) -> f64 {
        self.bodies
            .iter()
            .filter_map(|b| b.inertial.map(|i| i.mass_kg))
            .sum()
    }
}

/// Principal moments (not negative) and axes of a symmetric inertia tensor.
pub(crate) fn principal_axes(
    inertia: &Matrix3<f64>,
) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
    let eigen = inertia.symmetric_eigen();
    let scale = inertia.abs().max().max(f64::MIN_POSITIVE);
    if eigen.eigenvalues.iter().any(|&v| v < -1e-12 * scale) {
        return None;
    }
    let mut axes = eigen.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.column_mut(2).neg_mut();
    }
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(axes);
    Some((
        eigen.eigenvalues.map(|v| v.max(0.0)),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// A rigid body's principal moments are not negative and satisfy the triangle inequality
/// (MuJoCo checks it too); a description that breaks it has a typo.
pub(crate) fn check_moments(m: &Vector3<f64>) -> Result<(), String> {
    let (ix, iy, iz) = (m.x, m.y, m.z);
    if ix < 0.0 || iy < 0.0 || iz < 0.0 {
        return Err("inertias must not be negative".into());
    }
    let tolerance = 1e-12 * (ix + iy + iz);
    if ix + iy + tolerance < iz || iy + iz + tolerance < ix || iz + ix + tolerance < iy {
        return Err(format!(
            "diaginertia {ix} {iy} {iz} breaks A + B ≥ C: no rigid body has it"
        ));
    }
    Ok(())
}

/// The motion of a hinge at angle `q`: a rotation about its axis through its anchor.
fn hinge_motion(hinge: &Hinge, q: f64) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_axis_angle(&hinge.axis, q);
    let anchor = hinge.anchor_m.coords;
    // Translate the anchor to the origin, rotate, translate back.
    Translation3::from(anchor) * rotation * Translation3::from(-anchor)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A planar two-link arm in the x–z plane: hinges about y at the origin and at the end of a
    /// 0.3 m upper link; a 0.2 m forearm.
    pub(crate) fn planar_arm() -> RobotModel {
        let hinge = |name: &str, body| Hinge {
            name: name.into(),
            body,
            axis: Vector3::y_axis(),
            anchor_m: Point3::origin(),
            range_rad: None,
            max_torque_nm: None,
            max_velocity_rad_s: None,
            dynamics: JointDynamics::default(),
        };
        RobotModel {
            name: "planar".into(),
            bodies: vec![
                Body {
                    name: "world".into(),
                    parent: None,
                    pose_in_parent: Isometry3::identity(),
                    hinge: None,
                    inertial: None,
                    geoms: Vec::new(),
                },
                Body {
                    name: "upper".into(),
                    parent: Some(0),
                    pose_in_parent: Isometry3::identity(),
                    hinge: Some(0),
                    inertial: None,
                    geoms: Vec::new(),
                },
                Body {
                    name: "fore".into(),
                    parent: Some(1),
                    pose_in_parent: Isometry3::translation(0.3, 0.0, 0.0),
                    hinge: Some(1),
                    inertial: None,
                    geoms: Vec::new(),
                },
            ],
            hinges: vec![hinge("shoulder", 1), hinge("elbow", 2)],
            sites: Vec::new(),
            physics: PhysicsOptions::default(),
            floating_base: None,
        }
    }

    #[test]
    fn forward_kinematics_of_a_planar_arm_matches_trigonometry() {
        let arm = planar_arm();
        let tip = Point3::new(0.2, 0.0, 0.0);
        for (q1, q2) in [(0.0, 0.0), (0.5, -0.3), (-1.2, 2.0), (3.0, 1.0)] {
            let pose = arm.body_pose(&[q1, q2], 2);
            let p = pose * tip;
            // A rotation about +y by q takes x to (cos q, 0, −sin q).
            let expected = Point3::new(
                0.3 * f64::cos(q1) + 0.2 * f64::cos(q1 + q2),
                0.0,
                -(0.3 * f64::sin(q1) + 0.2 * f64::sin(q1 + q2)),
            );
            assert!(
                (p - expected).norm() < 1e-12,
                "{q1}, {q2}: {p} vs {expected}"
            );
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let arm = planar_arm();
        let tip = Point3::new(0.2, 0.0, 0.0);
        let q = [0.4, -0.9];
        let mut poses = Vec::new();
        arm.forward(&q, &mut poses);
        let j = arm.jacobian(&poses, 2, &tip);
        let h = 1e-6;
        for k in 0..2 {
            let mut plus = q;
            let mut minus = q;
            plus[k] += h;
            minus[k] -= h;
            let d = (arm.body_pose(&plus, 2) * tip - arm.body_pose(&minus, 2) * tip) / (2.0 * h);
            let column = j.fixed_view::<3, 1>(0, k);
            assert!((column - d).norm() < 1e-8, "joint {k}");
            assert_eq!(j.fixed_view::<3, 1>(3, k), Vector3::y());
        }
    }

    #[test]
    fn a_locked_hinge_holds_its_angle_and_the_rest_move_as_before() {
        let arm = planar_arm();
        let locked = arm.with_locked(&[0], &[0.7, 0.0]);
        assert_eq!(locked.joint_names().collect::<Vec<_>>(), ["elbow"]);
        assert_eq!(locked.bodies[2].hinge, Some(0));
        for q2 in [-1.0, 0.0, 0.4] {
            let full = arm.body_pose(&[0.7, q2], 2);
            let held = locked.body_pose(&[q2], 2);
            assert!((full.translation.vector - held.translation.vector).norm() < 1e-12);
            assert!(full.rotation.angle_to(&held.rotation) < 1e-12);
        }
    }

    #[test]
    fn a_hinge_rotates_about_its_anchor() {
        let mut arm = planar_arm();
        arm.hinges[1].anchor_m = Point3::new(0.1, 0.0, 0.0);
        // The anchor itself does not move when its hinge turns.
        let anchor_world = |q2: f64| arm.body_pose(&[0.0, q2], 2) * Point3::new(0.1, 0.0, 0.0);
        assert!((anchor_world(0.0) - anchor_world(1.3)).norm() < 1e-12);
        assert_eq!(arm.chain_to(2), [0, 1]);
        assert_eq!(arm.chain_to(0), Vec::<usize>::new());
    }
}
