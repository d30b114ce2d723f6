//! Measures of a retargeted performance, for comparing methods and robots.

use firmware_shared::{Joint, KeypointFrame};
use nalgebra::{Point3, Vector3};

use super::{Lifter, Retargeter, Side, image_vector};

/// Everything measured over a performance.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RetargetReport {
    /// Frames retargeted.
    pub frames: usize,
    /// Frames in which an arm's target was out of reach.
    pub unreachable_frames: usize,
    /// Frames with NaN keypoints (the previous pose was held).
    pub held_frames: usize,
    /// Frames in which the motion bounds ([`Retargeter::bound_motion`]) held some joint back.
    pub bounded_frames: usize,
    /// Mean distance between the robot's elbows and wrists projected into the image (scaled by
    /// the shoulder widths, anchored at the shoulders' midpoint) and the keypoints, image units
    /// (the shoulder width is 0.2).
    pub reprojection_error: f64,
    /// Mean angle between the robot's and the lifted conductor's upper arms and forearms, deg.
    pub bone_direction_error_deg: f64,
    /// Fraction of frames with some joint within 0.5° of a limit.
    pub fraction_at_limit: f64,
    /// Per joint: (name, peak speed rad/s, speed limit rad/s or NaN, peak acceleration rad/s²).
    pub joints: Vec<(String, f64, f64, f64)>,
    /// Strokes' lowest points (ictus) of the conductor's right wrist matched by the robot's
    /// within 0.2 s, and the mean timing difference of the matched ones, s.
    pub ictus_matched: (usize, usize),
    /// Mean |t_robot − t_conductor| of the matched ictus, s.
    pub ictus_offset_s: f64,
    /// The robot's right wrist height per frame, m.
    pub wrist_height_m: Vec<f64>,
}

/// How far the lowest points (ictus) of one height signal moved in another.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IctusShift {
    /// The reference's ictus with one in the other within 0.2 s.
    pub matched: usize,
    /// The reference's ictus.
    pub total: usize,
    /// Median |shift| of the matched, s.
    pub median_s: f64,
    /// Largest |shift| of the matched, s.
    pub largest_s: f64,
    /// Matched ones moved by more than one frame.
    pub beyond_one_frame: usize,
}

/// How far the ictus of the height signal `moved` are from those of `reference` (both at
/// `rate_hz`).
pub fn ictus_shift(reference: &[f64], moved: &[f64], rate_hz: f64) -> IctusShift {
    let (mut shifts, total) = matched_offsets(&ictus(reference), &ictus(moved), rate_hz);
    shifts.sort_by(f64::total_cmp);
    IctusShift {
        matched: shifts.len(),
        total,
        median_s: shifts.get(shifts.len() / 2).copied().unwrap_or(f64::NAN),
        largest_s: shifts.last().copied().unwrap_or(f64::NAN),
        beyond_one_frame: shifts.iter().filter(|&&s| s > 1.5 / rate_hz).count(),
    }
}

/// For each of the `reference` ictus, the |offset| of the nearest `other` one within 0.2 s, s;
/// and how many reference ictus there were.
fn matched_offsets(reference: &[usize], other: &[usize], rate_hz: f64) -> (Vec<f64>, usize) {
    let window = (0.2 * rate_hz).round() as isize;
    let offsets = reference
        .iter()
        .filter_map(|&c| {
            other
                .iter()
                .map(|&r| r as isize - c as isize)
                .filter(|d| d.abs() <= window)
                .min_by_key(|d| d.abs())
                .map(|d| d.unsigned_abs() as f64 / rate_hz)
        })
        .collect();
    (offsets, reference.len())
}

/// Times (frame indices) of the lowest points of a height signal: local minima that are
/// below the mean.
fn ictus(height: &[f64]) -> Vec<usize> {
    if height.len() < 3 {
        return Vec::new();
    }
    let mean = height.iter().sum::<f64>() / height.len() as f64;
    (1..height.len() - 1)
        .filter(|&i| height[i] < height[i - 1] && height[i] <= height[i + 1] && height[i] < mean)
        .collect()
}

/// Retargets `frames` (at `rate_hz`, within the retargeter's motion bounds if it has them) and
/// measures the result; returns the joint angles too, `(frames, dof)` row-major.
pub fn retarget_and_measure(
    retargeter: &mut Retargeter,
    frames: &[KeypointFrame],
    rate_hz: f64,
) -> (Vec<f64>, RetargetReport) {
    let dof = retargeter.model().dof();
    let mut q_all = vec![0.0; frames.len() * dof];
    let mut report = RetargetReport {
        frames: frames.len(),
        ..RetargetReport::default()
    };
    let mut lifter = Lifter::new(false);
    let (mut reprojection, mut reprojection_n) = (0.0, 0usize);
    let (mut direction, mut direction_n) = (0.0, 0usize);
    let mut at_limit = 0usize;
    let mut conductor_height = Vec::with_capacity(frames.len());
    let mut robot_height = Vec::with_capacity(frames.len());
    let (right_shoulder, ..) = retargeter.arm_geometry(Side::Right);
    let (left_shoulder, ..) = retargeter.arm_geometry(Side::Left);
    let robot_mid = Point3::from((right_shoulder.coords + left_shoulder.coords) * 0.5);
    let robot_width = (left_shoulder - right_shoulder).norm();
    for (t, frame) in frames.iter().enumerate() {
        let q = &mut q_all[t * dof..(t + 1) * dof];
        let outcome = retargeter.retarget_within(frame, 1.0 / rate_hz, q);
        report.unreachable_frames += usize::from(outcome.unreachable_arms > 0);
        report.held_frames += usize::from(outcome.held);
        report.bounded_frames += usize::from(outcome.bounded_joints > 0);
        let limit = 0.5f64.to_radians();
        if retargeter
            .model()
            .hinges
            .iter()
            .zip(q.iter())
            .any(|(h, v)| {
                h.range_rad
                    .is_some_and(|(low, high)| *v - low < limit || high - *v < limit)
            })
        {
            at_limit += 1;
        }
        let points = retargeter.arm_points(q);
        robot_height.push(points[0].1.z);
        conductor_height.push(if frame.is_finite() {
            -f64::from(frame.joint(Joint::RightWrist)[1])
        } else {
            f64::NAN
        });
        if outcome.held {
            continue;
        }
        // Reprojection: robot points into the image around the shoulders' midpoint.
        let image_width = image_vector(frame, Joint::RightShoulder, Joint::LeftShoulder).norm();
        let [rs, ls] = [
            frame.joint(Joint::RightShoulder),
            frame.joint(Joint::LeftShoulder),
        ];
        let image_mid = [
            0.5 * f64::from(rs[0] + ls[0]),
            0.5 * f64::from(rs[1] + ls[1]),
        ];
        let scale = image_width / robot_width;
        for (side, (elbow, wrist)) in Side::BOTH.into_iter().zip(points) {
            let keys = match side {
                Side::Right => [Joint::RightElbow, Joint::RightWrist],
                Side::Left => [Joint::LeftElbow, Joint::LeftWrist],
            };
            for (point, key) in [elbow, wrist].into_iter().zip(keys) {
                let v: Vector3<f64> = point - robot_mid;
                let [x, y] = Retargeter::to_image_plane(&v);
                let [kx, ky] = frame.joint(key);
                let projected = [image_mid[0] + x * scale, image_mid[1] + y * scale];
                reprojection += ((projected[0] - f64::from(kx)).powi(2)
                    + (projected[1] - f64::from(ky)).powi(2))
                .sqrt();
                reprojection_n += 1;
            }
        }
        if let Some(lifted) = lifter.lift(frame) {
            for ((side, bones), (elbow, wrist)) in Side::BOTH.into_iter().zip(lifted).zip(points) {
                let (shoulder, ..) = retargeter.arm_geometry(side);
                for (robot, human) in [
                    (elbow - shoulder, bones.upper),
                    (wrist - elbow, bones.forearm),
                ] {
                    if let Some(robot) = nalgebra::Unit::try_new(robot, 1e-9) {
                        direction += robot.dot(&human).clamp(-1.0, 1.0).acos().to_degrees();
                        direction_n += 1;
                    }
                }
            }
        }
    }
    report.reprojection_error = reprojection / reprojection_n.max(1) as f64;
    report.bone_direction_error_deg = direction / direction_n.max(1) as f64;
    report.fraction_at_limit = at_limit as f64 / frames.len().max(1) as f64;
    let dt = 1.0 / rate_hz;
    for (j, hinge) in retargeter.model().hinges.iter().enumerate() {
        let series: Vec<f64> = (0..frames.len()).map(|t| q_all[t * dof + j]).collect();
        let speed: Vec<f64> = series.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
        let peak_speed = speed.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let peak_accel = speed
            .windows(2)
            .fold(0.0f64, |m, w| m.max(((w[1] - w[0]) / dt).abs()));
        report.joints.push((
            hinge.name.clone(),
            peak_speed,
            hinge.max_velocity_rad_s.unwrap_or(f64::NAN),
            peak_accel,
        ));
    }
    let (offsets, total) =
        matched_offsets(&ictus(&conductor_height), &ictus(&robot_height), rate_hz);
    report.ictus_matched = (offsets.len(), total);
    report.ictus_offset_s = offsets.iter().sum::<f64>() / offsets.len().max(1) as f64;
    report.wrist_height_m = robot_height;
    (q_all, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ictus_are_the_low_points() {
        let h: Vec<f64> = (0..100).map(|i| (i as f64 * 0.2).cos()).collect();
        let found = ictus(&h);
        // cos(0.2 i) is lowest at i = 5π(2k + 1): 15.7, 47.1, 78.5.
        assert_eq!(found, [16, 47, 79]);
    }
}
