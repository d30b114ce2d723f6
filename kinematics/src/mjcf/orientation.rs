//! MJCF's orientation forms, as MuJoCo's compiler reads them: `quat` (w x y z), `axisangle`,
//! `euler` (in the compiler's `eulerseq`), `xyaxes` and `zaxis`; at most one per element.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

use super::{Element, Parser};
use crate::error::DescriptionError;

/// The axes of an Euler rotation, in order: lower case about the rotating frame's axes
/// (intrinsic), upper case about the fixed frame's (extrinsic). MuJoCo's default is `xyz`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct EulerSequence([u8; 3]);

impl Default for EulerSequence {
    fn default() -> Self {
        Self(*b"xyz")
    }
}

impl EulerSequence {
    /// Three of `xyzXYZ`.
    pub(super) fn parse(text: &str) -> Option<Self> {
        let bytes: [u8; 3] = text.as_bytes().try_into().ok()?;
        bytes
            .iter()
            .all(|b| b"xyzXYZ".contains(b))
            .then_some(Self(bytes))
    }

    fn rotation(self, angles_rad: [f64; 3]) -> UnitQuaternion<f64> {
        let mut q = UnitQuaternion::identity();
        for (axis, angle) in self.0.iter().zip(angles_rad) {
            let unit = match axis.to_ascii_lowercase() {
                b'x' => Vector3::x_axis(),
                b'y' => Vector3::y_axis(),
                _ => Vector3::z_axis(),
            };
            let r = UnitQuaternion::from_axis_angle(&unit, angle);
            q = if axis.is_ascii_lowercase() {
                q * r
            } else {
                r * q
            };
        }
        q
    }
}

/// The rotation taking +z to `z` by the shortest arc (MuJoCo's `zaxis`; a half turn about x
/// for −z).
pub(super) fn z_to(z: Unit<Vector3<f64>>) -> UnitQuaternion<f64> {
    let cross = Vector3::z().cross(&z);
    let angle = cross.norm().atan2(z.z);
    let axis = Unit::try_new(cross, 1e-10).unwrap_or_else(Vector3::x_axis);
    UnitQuaternion::from_axis_angle(&axis, angle)
}

impl<'a, 't> Parser<'a, 't> {
    /// The orientation `e` gives (identity if none).
    pub(super) fn orientation(
        &self,
        e: Element<'a, 't>,
    ) -> Result<UnitQuaternion<f64>, DescriptionError> {
        let node = e.node;
        let forms = ["quat", "axisangle", "euler", "xyaxes", "zaxis"];
        let given: Vec<&str> = forms
            .into_iter()
            .filter(|a| node.attribute(*a).is_some())
            .collect();
        if given.len() > 1 {
            return Err(self.error(
                node,
                format!("more than one orientation: {}", given.join(", ")),
            ));
        }
        if let Some([w, x, y, z]) = self.numbers::<4>(e, "quat")? {
            let q = nalgebra::Quaternion::new(w, x, y, z);
            if q.norm() < 1e-12 {
                return Err(self.error(node, "quat has zero length"));
            }
            return Ok(UnitQuaternion::from_quaternion(q));
        }
        if let Some([x, y, z, angle]) = self.numbers::<4>(e, "axisangle")? {
            let axis = Unit::try_new(Vector3::new(x, y, z), 1e-12)
                .ok_or_else(|| self.error(node, "axisangle has a zero axis"))?;
            return Ok(UnitQuaternion::from_axis_angle(&axis, self.angle(angle)));
        }
        if let Some([a, b, c]) = self.numbers::<3>(e, "euler")? {
            return Ok(self
                .euler
                .rotation([self.angle(a), self.angle(b), self.angle(c)]));
        }
        if let Some([x1, x2, x3, y1, y2, y3]) = self.numbers::<6>(e, "xyaxes")? {
            let x = Unit::try_new(Vector3::new(x1, x2, x3), 1e-12)
                .ok_or_else(|| self.error(node, "xyaxes: the x axis has zero length"))?;
            let y = Vector3::new(y1, y2, y3);
            let y = Unit::try_new(y - x.into_inner() * x.dot(&y), 1e-12)
                .ok_or_else(|| self.error(node, "xyaxes: the y axis is parallel to x"))?;
            let z = x.cross(&y);
            let matrix = Matrix3::from_columns(&[x.into_inner(), y.into_inner(), z]);
            return Ok(UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(matrix),
            ));
        }
        if let Some(z) = self.numbers::<3>(e, "zaxis")? {
            let z = Unit::try_new(Vector3::from(z), 1e-12)
                .ok_or_else(|| self.error(node, "zaxis has zero length"))?;
            return Ok(z_to(z));
        }
        Ok(UnitQuaternion::identity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsic_and_extrinsic_sequences_compose_in_opposite_orders() {
        let angles = [0.3, -0.7, 1.1];
        let intrinsic = EulerSequence::parse("xyz").expect("valid").rotation(angles);
        let extrinsic = EulerSequence::parse("ZYX")
            .expect("valid")
            .rotation([angles[2], angles[1], angles[0]]);
        // x then y' then z'' about moving axes = Z then Y then X about fixed axes.
        assert!(intrinsic.angle_to(&extrinsic) < 1e-12);
        assert!(EulerSequence::parse("xyw").is_none());
        assert!(EulerSequence::parse("xy").is_none());
    }

    #[test]
    fn zaxis_is_the_shortest_arc() {
        for z in [Vector3::new(0.3, -0.2, 0.9), -Vector3::z(), Vector3::z()] {
            let z = Unit::new_normalize(z);
            let q = z_to(z);
            assert!((q * Vector3::z() - z.into_inner()).norm() < 1e-12);
            // The shortest arc keeps the axis perpendicular to both fixed.
            let angle = Vector3::z().angle(&z);
            assert!((q.angle() - angle).abs() < 1e-12);
        }
    }
}
