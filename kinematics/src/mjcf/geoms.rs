//! Mass properties from primitive geoms, as MuJoCo's compiler computes them for a body without
//! an `<inertial>` (`compiler inertiafromgeom="auto"`, or for every body with `"true"`): each
//! geom's mass (`mass`, or `density` × volume, 1000 kg/m³ by default) and its solid inertia
//! (a capsule as a cylinder and two hemispheres), placed by `pos` and orientation or `fromto`,
//! summed over the body's geoms. A mesh (or plane, height field, SDF) geom with mass is refused:
//! its inertia needs the mesh.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point3, Translation3, Unit, Vector3};

use super::orientation::z_to;
use super::{Element, Parser};
use crate::error::DescriptionError;
use crate::model::{Geom, Inertial, Shape};

/// MuJoCo's default geom density, kg/m³ (water).
const DEFAULT_DENSITY_KG_M3: f64 = 1000.0;

/// A solid's volume, m³, and its inertia per unit density about its centre (principal axes =
/// the geom's own), m⁵.
fn solid(kind: &str, size: &[f64]) -> Option<(f64, Vector3<f64>)> {
    let at = |i: usize| size.get(i).copied();
    match kind {
        "sphere" => {
            let r = at(0)?;
            let v = 4.0 / 3.0 * PI * r.powi(3);
            Some((v, Vector3::repeat(0.4 * v * r * r)))
        }
        "ellipsoid" => {
            let (a, b, c) = (at(0)?, at(1)?, at(2)?);
            let v = 4.0 / 3.0 * PI * a * b * c;
            Some((
                v,
                Vector3::new(b * b + c * c, a * a + c * c, a * a + b * b) * (v / 5.0),
            ))
        }
        "box" => {
            let (a, b, c) = (at(0)?, at(1)?, at(2)?);
            let v = 8.0 * a * b * c;
            Some((
                v,
                Vector3::new(b * b + c * c, a * a + c * c, a * a + b * b) * (v / 3.0),
            ))
        }
        "cylinder" => {
            let (r, half) = (at(0)?, at(1)?);
            let v = PI * r * r * 2.0 * half;
            let across = v * (3.0 * r * r + 4.0 * half * half) / 12.0;
            Some((v, Vector3::new(across, across, v * r * r / 2.0)))
        }
        "capsule" => {
            let (r, height) = (at(0)?, 2.0 * at(1)?);
            let cylinder = PI * r * r * height;
            let sphere = 4.0 / 3.0 * PI * r.powi(3);
            let across = cylinder * (3.0 * r * r + height * height) / 12.0
                + sphere * (0.4 * r * r + height * height / 4.0 + 3.0 * height * r / 8.0);
            Some((
                cylinder + sphere,
                Vector3::new(
                    across,
                    across,
                    cylinder * r * r / 2.0 + sphere * 0.4 * r * r,
                ),
            ))
        }
        _ => None,
    }
}

/// The primitive shapes MuJoCo computes (and conductor draws); the others need a mesh or are
/// not solids.
const PRIMITIVES: [&str; 5] = ["sphere", "ellipsoid", "box", "cylinder", "capsule"];

/// The shape of a primitive with MuJoCo's `size` values; `None` with too few of them.
fn shape(kind: &str, size: &[f64]) -> Option<Shape> {
    let at = |i: usize| size.get(i).copied();
    let vector = || Some(Vector3::new(at(0)?, at(1)?, at(2)?));
    Some(match kind {
        "sphere" => Shape::Sphere { radius_m: at(0)? },
        "ellipsoid" => Shape::Ellipsoid { radii_m: vector()? },
        "box" => Shape::Box {
            half_size_m: vector()?,
        },
        "cylinder" => Shape::Cylinder {
            radius_m: at(0)?,
            half_length_m: at(1)?,
        },
        "capsule" => Shape::Capsule {
            radius_m: at(0)?,
            half_length_m: at(1)?,
        },
        _ => return None,
    })
}

impl<'a, 't> Parser<'a, 't> {
    /// Geom `e`'s type, its sizes and its pose in its body's frame (`frame` being the pose of
    /// the `<frame>` it is in), `fromto` applied.
    fn placed(
        &self,
        e: Element<'a, 't>,
        frame: &Isometry3<f64>,
    ) -> Result<(&'a str, Vec<f64>, Isometry3<f64>), DescriptionError> {
        let node = e.node;
        let kind = self.value(e, "type").unwrap_or("sphere");
        let mut size: Vec<f64> = match self.value(e, "size") {
            None => Vec::new(),
            Some(text) => text
                .split_whitespace()
                .map(|w| w.parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| self.error(node, format!("size=\"{text}\" is not sizes")))?,
        };
        let pose = match self.numbers::<6>(e, "fromto")? {
            Some([x1, y1, z1, x2, y2, z2]) => {
                let (from, to) = (Point3::new(x1, y1, z1), Point3::new(x2, y2, z2));
                let axis = Unit::try_new(to - from, 1e-12)
                    .ok_or_else(|| self.error(node, "fromto has zero length"))?;
                let half = 0.5 * (to - from).norm();
                // The length along the axis is the fromto's; the other sizes stay.
                let keep = match kind {
                    "capsule" | "cylinder" => 1,
                    "box" | "ellipsoid" => 2,
                    _ => return Err(self.error(node, format!("a {kind} takes no fromto"))),
                };
                size.truncate(keep);
                size.push(half);
                Isometry3::from_parts(
                    Translation3::from(from.coords.lerp(&to.coords, 0.5)),
                    z_to(axis),
                )
            }
            None => self.pose(e)?,
        };
        Ok((kind, size, frame * pose))
    }

    fn too_few_sizes(&self, e: Element<'a, 't>, kind: &str) -> DescriptionError {
        self.error(
            e.node,
            format!(
                "a {kind} needs more sizes than size=\"{}\"",
                self.value(e, "size").unwrap_or("")
            ),
        )
    }

    /// Geom `e` as drawn, in its body's frame; `None` for a mesh, plane, height field or SDF.
    pub(super) fn geom(
        &self,
        e: Element<'a, 't>,
        frame: &Isometry3<f64>,
    ) -> Result<Option<Geom>, DescriptionError> {
        if !PRIMITIVES.contains(&self.value(e, "type").unwrap_or("sphere")) {
            return Ok(None);
        }
        let (kind, size, pose_in_body) = self.placed(e, frame)?;
        let shape = shape(kind, &size).ok_or_else(|| self.too_few_sizes(e, kind))?;
        Ok(Some(Geom {
            shape,
            pose_in_body,
            rgba: self.numbers::<4>(e, "rgba")?,
        }))
    }

    /// The mass properties of geom `e` in its body's frame, `frame` being the pose of the
    /// `<frame>` it is in; `None` if it has no mass.
    pub(super) fn geom_inertial(
        &self,
        e: Element<'a, 't>,
        frame: &Isometry3<f64>,
    ) -> Result<Option<Inertial>, DescriptionError> {
        let node = e.node;
        let mass = self.numbers::<1>(e, "mass")?.map(|[m]| m);
        let density = self
            .numbers::<1>(e, "density")?
            .map_or(DEFAULT_DENSITY_KG_M3, |[d]| d);
        if mass == Some(0.0) || (mass.is_none() && density == 0.0) {
            return Ok(None);
        }
        if mass.is_some_and(|m| m < 0.0) || density < 0.0 {
            return Err(self.error(node, "a geom's mass and density must not be negative"));
        }
        if self.value(e, "shellinertia") == Some("true") {
            return Err(self.error(node, "shellinertia is not supported"));
        }
        let (kind, size, placed) = self.placed(e, frame)?;
        let Some((volume, per_density)) = solid(kind, &size) else {
            return Err(if PRIMITIVES.contains(&kind) {
                self.too_few_sizes(e, kind)
            } else {
                self.error(
                    node,
                    format!(
                        "a {kind} geom with mass in a body without <inertial>: its inertia is \
                         not computed here; give the body an <inertial> (or the geom mass=\"0\")"
                    ),
                )
            });
        };
        let density = mass.map_or(density, |m| m / volume);
        Ok(Some(Inertial {
            mass_kg: density * volume,
            com_m: Point3::from(placed.translation.vector),
            principal_moments_kg_m2: per_density * density,
            principal_axes: placed.rotation,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solids_have_their_textbook_volumes_and_inertias() {
        let (v, i) = solid("box", &[0.1, 0.2, 0.3]).expect("box");
        assert!((v - 8.0 * 0.006).abs() < 1e-15);
        assert!((i.x - v * (0.04 + 0.09) / 3.0).abs() < 1e-15);
        // A capsule is a cylinder and a sphere's volume.
        let (v, _) = solid("capsule", &[0.03, 0.1]).expect("capsule");
        let expected = PI * 0.0009 * 0.2 + 4.0 / 3.0 * PI * 0.03f64.powi(3);
        assert!((v - expected).abs() < 1e-15);
        // Too few sizes, or a mesh: no solid.
        assert!(solid("box", &[0.1]).is_none());
        assert!(solid("mesh", &[]).is_none());
        // A shape read from MJCF gives its type and sizes back as MJCF writes them.
        for (kind, size) in [
            ("sphere", vec![0.1]),
            ("ellipsoid", vec![0.1, 0.2, 0.3]),
            ("box", vec![0.1, 0.2, 0.3]),
            ("cylinder", vec![0.1, 0.2]),
            ("capsule", vec![0.1, 0.2]),
        ] {
            let read = shape(kind, &size).expect("a primitive");
            assert_eq!((read.mjcf_type(), read.mjcf_size_m()), (kind, size));
        }
    }

    #[test]
    fn primitive_geoms_are_kept_for_drawing_in_the_body_with_the_name() {
        let text = r#"<mujoco><default><geom rgba="0 0 1 1"/></default>
            <worldbody><geom type="plane" size="1 1 0.1"/>
            <body name="b"><joint name="j1" axis="0 1 0"/><joint name="j2" axis="1 0 0"/>
            <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02" rgba="1 0 0 1"/>
            <geom type="mesh" mesh="m"/>
            <frame pos="0.1 0 0"><geom type="box" size="0.1 0.2 0.3"/></frame>
            </body></worldbody></mujoco>"#;
        let model = crate::mjcf::parse(text, std::path::Path::new("g.xml")).expect("valid");
        // The world's plane is not the robot; of two joints in one body, the second body holds
        // the shapes.
        assert!(model.bodies[0].geoms.is_empty());
        let b = model.body_index("b").expect("the body");
        assert!(model.bodies[b - 1].geoms.is_empty());
        let geoms = &model.bodies[b].geoms;
        assert_eq!(geoms.len(), 2, "the mesh is not kept");
        assert_eq!(
            geoms[0].shape,
            Shape::Capsule {
                radius_m: 0.02,
                half_length_m: 0.1
            }
        );
        assert!((geoms[0].pose_in_body.translation.vector.z + 0.1).abs() < 1e-12);
        assert_eq!(geoms[0].rgba, Some([1.0, 0.0, 0.0, 1.0]));
        assert_eq!(
            geoms[1].rgba,
            Some([0.0, 0.0, 1.0, 1.0]),
            "the class default"
        );
        assert!((geoms[1].pose_in_body.translation.vector.x - 0.1).abs() < 1e-12);
    }

    #[test]
    fn a_body_without_inertial_takes_its_geoms_mass() {
        let text = r#"<mujoco><worldbody><body name="b"><joint axis="0 1 0"/>
            <geom type="box" size="0.1 0.2 0.3" mass="2" pos="0.5 0 0"/>
            <geom type="sphere" size="0.1" mass="1" pos="-0.5 0 0"/>
            <geom type="sphere" size="0.1" density="0"/>
            </body></worldbody></mujoco>"#;
        let model = crate::mjcf::parse(text, std::path::Path::new("g.xml")).expect("valid");
        let inertial = model.bodies[1].inertial.expect("from the geoms");
        assert!((inertial.mass_kg - 3.0).abs() < 1e-12);
        assert!((inertial.com_m - Point3::new(1.0 / 6.0, 0.0, 0.0)).norm() < 1e-12);
    }
}
