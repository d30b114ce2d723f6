//! Position inverse kinematics: damped least squares with joint limits, a posture term in the
//! null space, warm starts and bounded steps.

use nalgebra::{DMatrix, DVector, Point3, Vector3};

use crate::model::RobotModel;

/// Regulariser of the null-space projector, m²: small against any non-singular J Jᵀ.
const NULL_SPACE_EPSILON: f64 = 1e-12;

/// Settings of the solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOptions {
    /// Damping λ of the least squares, m: keeps steps finite near singularities.
    pub damping_m: f64,
    /// Gain of the pull toward the rest posture, in the task's null space (0 to 1).
    pub posture_gain: f64,
    /// Gain of the pull toward the warm start (the previous frame's pose), in the task's null
    /// space (0 to 1): the smoothness term, which keeps redundant joints from drifting.
    pub smoothness_gain: f64,
    /// Largest change of one joint in one iteration, rad.
    pub max_step_rad: f64,
    /// Iterations at most.
    pub max_iterations: usize,
    /// Position error at which the solve stops, m.
    pub tolerance_m: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            damping_m: 0.02,
            posture_gain: 0.1,
            smoothness_gain: 0.1,
            max_step_rad: 0.3,
            max_iterations: 60,
            tolerance_m: 1e-4,
        }
    }
}

/// The result of one solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOutcome {
    /// Whether the target was reached within the tolerance.
    pub reached: bool,
    /// The remaining position error, m (the distance to the nearest reachable point found).
    pub error_m: f64,
    /// Iterations used.
    pub iterations: usize,
}

/// One point the solver moves: a point fixed in a body, with the weight of its error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointTask {
    /// The body.
    pub body: usize,
    /// The point, in the body's frame, m.
    pub point_in_body: Point3<f64>,
    /// Weight of its position error (1 for the main task).
    pub weight: f64,
}

/// Solves for the joints between the world and some bodies so that points of those bodies
/// reach targets (weighted least squares over all the points).
pub struct PointIk {
    tasks: Vec<PointTask>,
    joints: Vec<usize>,
    options: IkOptions,
    poses: Vec<nalgebra::Isometry3<f64>>,
}

impl PointIk {
    /// One damped-least-squares step for the stacked Jacobian `j` and error `e`:
    /// `Jᵀ (J Jᵀ + λ² I)⁻¹ e`, plus the pulls toward `rest` and the warm start `start`
    /// (unlocked joints only) projected onto the null space of the undamped Jacobian, which
    /// keeps them out of the task.
    fn step(
        &self,
        j: &DMatrix<f64>,
        e: &DVector<f64>,
        (rest, start): (&[f64], &[f64]),
        q: &[f64],
        locked: &[bool],
    ) -> Option<DVector<f64>> {
        let (m, n) = j.shape();
        let o = self.options;
        let jjt = j * j.transpose() + DMatrix::identity(m, m) * (o.damping_m * o.damping_m);
        let pseudo = j.transpose() * jjt.cholesky()?.inverse();
        let mut step = &pseudo * e;
        let posture = DVector::from_iterator(
            n,
            self.joints.iter().zip(locked).map(|(&h, &lock)| {
                if lock {
                    0.0
                } else {
                    o.posture_gain * (rest[h] - q[h]) + o.smoothness_gain * (start[h] - q[h])
                }
            }),
        );
        // J⁺ = Jᵀ (J Jᵀ)⁻¹ with a vanishing regulariser: the projector of the undamped
        // Jacobian at the cost of one m × m Cholesky (an SVD per iteration cost more than the
        // rest of the solve).
        let gram = j * j.transpose() + DMatrix::identity(m, m) * NULL_SPACE_EPSILON;
        if let Some(cholesky) = gram.cholesky() {
            let exact = j.transpose() * cholesky.inverse();
            let null = DMatrix::identity(n, n) - exact * j;
            step += null * posture;
        }
        Some(step)
    }
}

/// The single-point solver: [`PointIk`] with one task.
pub type PositionIk = PointIk;

impl PointIk {
    /// A solver for one point of `body` (in the body's frame).
    pub fn new(
        model: &RobotModel,
        body: usize,
        point_in_body: Point3<f64>,
        options: IkOptions,
    ) -> Self {
        Self::with_tasks(
            model,
            &[PointTask {
                body,
                point_in_body,
                weight: 1.0,
            }],
            options,
        )
    }

    /// A solver for several points; it moves every joint on the way to any of their bodies.
    pub fn with_tasks(model: &RobotModel, tasks: &[PointTask], options: IkOptions) -> Self {
        let mut joints: Vec<usize> = tasks.iter().flat_map(|t| model.chain_to(t.body)).collect();
        joints.sort_unstable();
        joints.dedup();
        Self {
            tasks: tasks.to_vec(),
            joints,
            options,
            poses: Vec::with_capacity(model.bodies.len()),
        }
    }

    /// The same solver moving only those of its joints that are in `joints` (the others keep
    /// their angles): an arm's own joints, not the waist below its shoulder.
    pub fn restricted_to(mut self, joints: &[usize]) -> Self {
        self.joints.retain(|h| joints.contains(h));
        self
    }

    /// The joints it moves.
    pub fn joints(&self) -> &[usize] {
        &self.joints
    }

    /// Where task `task`'s point is for joint angles `q`.
    pub fn point(&mut self, model: &RobotModel, q: &[f64], task: usize) -> Point3<f64> {
        model.forward(q, &mut self.poses);
        let t = &self.tasks[task];
        self.poses[t.body] * t.point_in_body
    }

    /// Moves `q` (all of the model's joints, warm start in, solution out) toward `targets`
    /// (one per task); joints outside the chains are left alone, every joint stays in its
    /// range, and `rest` (a full joint vector) is the posture preferred where the tasks leave
    /// freedom. Unreachable targets leave `q` at the best pose found (smallest weighted error);
    /// the error reported is the largest distance of any point to its target.
    pub fn solve(
        &mut self,
        model: &RobotModel,
        targets: &[Point3<f64>],
        rest: &[f64],
        q: &mut [f64],
    ) -> IkOutcome {
        let n = self.joints.len();
        let m = 3 * self.tasks.len();
        let o = self.options;
        let mut best = (f64::INFINITY, f64::INFINITY, q.to_vec());
        let start = q.to_vec();
        let mut iterations = 0;
        let mut error = DVector::zeros(m);
        let mut j = DMatrix::zeros(m, n);
        for it in 0..=o.max_iterations {
            iterations = it;
            model.forward(q, &mut self.poses);
            let mut worst: f64 = 0.0;
            for (k, (task, target)) in self.tasks.iter().zip(targets).enumerate() {
                let e: Vector3<f64> = target - self.poses[task.body] * task.point_in_body;
                worst = worst.max(e.norm());
                error
                    .fixed_rows_mut::<3>(3 * k)
                    .copy_from(&(e * task.weight));
            }
            let weighted = error.norm();
            if !weighted.is_finite() {
                break;
            }
            if weighted < best.0 {
                best = (weighted, worst, q.to_vec());
            }
            if worst < o.tolerance_m || it == o.max_iterations || n == 0 {
                break;
            }
            for (k, task) in self.tasks.iter().enumerate() {
                let full = model.jacobian(&self.poses, task.body, &task.point_in_body);
                for (c, &h) in self.joints.iter().enumerate() {
                    let column = full.fixed_view::<3, 1>(0, h) * task.weight;
                    j.fixed_view_mut::<3, 1>(3 * k, c).copy_from(&column);
                }
            }
            // A joint at a limit that the step would push further out is locked (its column
            // zeroed) and the step recomputed, so that the other joints take over its share.
            let mut locked = vec![false; n];
            let mut step = DVector::zeros(n);
            for _ in 0..=n {
                for (c, &lock) in locked.iter().enumerate() {
                    if lock {
                        j.column_mut(c).fill(0.0);
                    }
                }
                let Some(candidate) = self.step(&j, &error, (rest, &start), q, &locked) else {
                    break;
                };
                step = candidate;
                let mut changed = false;
                for (c, &h) in self.joints.iter().enumerate() {
                    if let Some((low, high)) = model.hinges[h].range_rad
                        && !locked[c]
                        && ((q[h] <= low && step[c] < 0.0) || (q[h] >= high && step[c] > 0.0))
                    {
                        locked[c] = true;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            for (c, &lock) in locked.iter().enumerate() {
                if lock {
                    step[c] = 0.0;
                }
            }
            let largest = step.amax();
            if largest > o.max_step_rad {
                step *= o.max_step_rad / largest;
            }
            for (c, &h) in self.joints.iter().enumerate() {
                let mut value = q[h] + step[c];
                if let Some((low, high)) = model.hinges[h].range_rad {
                    value = value.clamp(low, high);
                }
                q[h] = value;
            }
        }
        q.copy_from_slice(&best.2);
        IkOutcome {
            reached: best.1 < o.tolerance_m,
            error_m: best.1,
            iterations,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tests::planar_arm;

    #[test]
    fn reachable_targets_are_reached_from_a_warm_start() {
        let arm = planar_arm();
        let fore = 2;
        let mut ik = PositionIk::new(&arm, fore, Point3::new(0.2, 0.0, 0.0), IkOptions::default());
        let mut q = [0.1, 0.1];
        for (x, z) in [(0.4, 0.0), (0.3, -0.2), (0.1, 0.35), (-0.2, -0.3)] {
            let target = Point3::new(x, 0.0, z);
            let outcome = ik.solve(&arm, &[target], &[0.0, 0.0], &mut q);
            assert!(outcome.reached, "({x}, {z}): {outcome:?}");
            assert!((ik.point(&arm, &q, 0) - target).norm() < 1e-4);
        }
    }

    #[test]
    fn two_points_are_matched_together() {
        let arm = planar_arm();
        let tasks = [
            PointTask {
                body: 1,
                point_in_body: Point3::new(0.3, 0.0, 0.0),
                weight: 1.0,
            },
            PointTask {
                body: 2,
                point_in_body: Point3::new(0.2, 0.0, 0.0),
                weight: 1.0,
            },
        ];
        let mut ik = PointIk::with_tasks(&arm, &tasks, IkOptions::default());
        // The elbow and the wrist of the pose (0.7, −0.4).
        let q_true = [0.7, -0.4];
        let targets = [ik.point(&arm, &q_true, 0), ik.point(&arm, &q_true, 1)];
        let mut q = [0.0, 0.0];
        let outcome = ik.solve(&arm, &targets, &[0.0, 0.0], &mut q);
        assert!(outcome.reached, "{outcome:?}");
        assert!(
            (q[0] - 0.7).abs() < 1e-3 && (q[1] + 0.4).abs() < 1e-3,
            "{q:?}"
        );
    }

    #[test]
    fn unreachable_targets_give_the_nearest_pose_within_limits() {
        let mut arm = planar_arm();
        arm.hinges[1].range_rad = Some((0.0, 2.0));
        let mut ik = PositionIk::new(&arm, 2, Point3::new(0.2, 0.0, 0.0), IkOptions::default());
        let mut q = [0.3, 0.5];
        // 1 m away along x: the arm stretches toward it (reach 0.5 m).
        let outcome = ik.solve(&arm, &[Point3::new(1.0, 0.0, 0.0)], &[0.0, 0.0], &mut q);
        assert!(!outcome.reached);
        // Within a centimetre of the nearest reachable point (the stretched arm, 0.5 m away).
        assert!((outcome.error_m - 0.5).abs() < 0.01, "{outcome:?}");
        assert!(q.iter().all(|v| v.is_finite()));
        assert!((0.0..=2.0).contains(&q[1]));
        // A NaN target never produces NaN joints.
        let before = q;
        let outcome = ik.solve(
            &arm,
            &[Point3::new(f64::NAN, 0.0, 0.0)],
            &[0.0, 0.0],
            &mut q,
        );
        assert!(!outcome.reached);
        assert_eq!(q, before);
    }
}
