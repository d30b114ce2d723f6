//! Position inverse kinematics: damped least squares with joint limits, a posture term in the
//! null space, warm starts and bounded steps.

use nalgebra::{Point3, Vector3};

use crate::linalg::{cholesky_in_place, cholesky_solve};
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
    /// Largest joint step below which the solve stops, rad: the nearest pose to an unreachable
    /// target is found (a least-squares optimum), more iterations would not move it.
    pub converged_step_rad: f64,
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
            converged_step_rad: 1e-5,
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
/// reach targets (weighted least squares over all the points). Every buffer a solve needs is
/// kept in the solver: solving allocates nothing.
pub struct PointIk {
    tasks: Vec<PointTask>,
    joints: Vec<usize>,
    /// Row-major tasks × joints: whether the joint is on the way to the task's body.
    moves: Vec<bool>,
    options: IkOptions,
    poses: Vec<nalgebra::Isometry3<f64>>,
    scratch: Scratch,
}

/// The solver's buffers: m = 3 × tasks rows, n = its joints.
struct Scratch {
    /// The stacked, weighted Jacobian, row-major m × n.
    j: Vec<f64>,
    /// The weighted error, m.
    error: Vec<f64>,
    /// An m × m system, factorised in place.
    system: Vec<f64>,
    /// An m-vector solved for.
    y: Vec<f64>,
    /// The step and the null-space pull, n.
    step: Vec<f64>,
    pull: Vec<f64>,
    locked: Vec<bool>,
    /// The warm start and the best pose found, one per joint of the model.
    start: Vec<f64>,
    best: Vec<f64>,
}

impl Scratch {
    /// `system` = J Jᵀ + `regulariser` I.
    fn gram(&mut self, m: usize, n: usize, regulariser: f64) {
        for r in 0..m {
            for c in 0..m {
                let mut v = if r == c { regulariser } else { 0.0 };
                for k in 0..n {
                    v += self.j[r * n + k] * self.j[c * n + k];
                }
                self.system[r * m + c] = v;
            }
        }
    }

    /// `out` += `scale` · Jᵀ y.
    fn add_jt_y(&mut self, m: usize, n: usize, scale: f64, into_pull: bool) {
        for k in 0..n {
            let mut v = 0.0;
            for r in 0..m {
                v += self.j[r * n + k] * self.y[r];
            }
            if into_pull {
                self.pull[k] += scale * v;
            } else {
                self.step[k] += scale * v;
            }
        }
    }

    /// One damped-least-squares step into `step`: `Jᵀ (J Jᵀ + λ² I)⁻¹ e`, plus the pull toward
    /// the rest posture and the warm start (in `pull`, unlocked joints only) projected onto
    /// the null space of the undamped Jacobian, which keeps it out of the task:
    /// `p − Jᵀ (J Jᵀ)⁻¹ J p` (with a vanishing regulariser). `false` if the damped system
    /// cannot be solved.
    fn dls_step(&mut self, m: usize, n: usize, damping_m: f64) -> bool {
        self.gram(m, n, damping_m * damping_m);
        self.y[..m].copy_from_slice(&self.error[..m]);
        if !cholesky_in_place(&mut self.system, m) {
            return false;
        }
        cholesky_solve(&self.system, m, &mut self.y);
        self.step[..n].fill(0.0);
        self.add_jt_y(m, n, 1.0, false);
        self.gram(m, n, NULL_SPACE_EPSILON);
        for r in 0..m {
            self.y[r] = (0..n).map(|k| self.j[r * n + k] * self.pull[k]).sum();
        }
        if cholesky_in_place(&mut self.system, m) {
            cholesky_solve(&self.system, m, &mut self.y);
            self.add_jt_y(m, n, -1.0, true);
            for k in 0..n {
                self.step[k] += self.pull[k];
            }
        }
        true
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
        Self::build(model, tasks.to_vec(), joints, options)
    }

    fn build(
        model: &RobotModel,
        tasks: Vec<PointTask>,
        joints: Vec<usize>,
        options: IkOptions,
    ) -> Self {
        let (m, n) = (3 * tasks.len(), joints.len());
        let moves = tasks
            .iter()
            .flat_map(|t| {
                let chain = model.chain_to(t.body);
                joints
                    .iter()
                    .map(move |h| chain.contains(h))
                    .collect::<Vec<_>>()
            })
            .collect();
        Self {
            tasks,
            joints,
            moves,
            options,
            poses: Vec::with_capacity(model.bodies.len()),
            scratch: Scratch {
                j: vec![0.0; m * n],
                error: vec![0.0; m],
                system: vec![0.0; m * m],
                y: vec![0.0; m],
                step: vec![0.0; n],
                pull: vec![0.0; n],
                locked: vec![false; n],
                start: vec![0.0; model.dof()],
                best: vec![0.0; model.dof()],
            },
        }
    }

    /// The same solver moving only those of its joints that are in `joints` (the others keep
    /// their angles): an arm's own joints, not the waist below its shoulder.
    pub fn restricted_to(self, model: &RobotModel, joints: &[usize]) -> Self {
        let kept: Vec<usize> = self
            .joints
            .iter()
            .copied()
            .filter(|h| joints.contains(h))
            .collect();
        Self::build(model, self.tasks, kept, self.options)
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
        self.solve_in(model, targets, rest, q, |h| model.hinges[h].range_rad)
    }

    /// [`solve`](Self::solve) with each joint kept within `bounds` (low, high, rad; one pair
    /// per joint of the model, inside its range) instead of its range: what one control period
    /// of bounded speed and acceleration can reach from the present pose. A joint whose bounds
    /// are one value is held there and the others take over its share of the task. `q` must
    /// start within the bounds.
    pub fn solve_within(
        &mut self,
        model: &RobotModel,
        targets: &[Point3<f64>],
        rest: &[f64],
        bounds: &[(f64, f64)],
        q: &mut [f64],
    ) -> IkOutcome {
        self.solve_in(model, targets, rest, q, |h| Some(bounds[h]))
    }

    fn solve_in(
        &mut self,
        model: &RobotModel,
        targets: &[Point3<f64>],
        rest: &[f64],
        q: &mut [f64],
        range_of: impl Fn(usize) -> Option<(f64, f64)>,
    ) -> IkOutcome {
        let n = self.joints.len();
        let m = 3 * self.tasks.len();
        let o = self.options;
        let s = &mut self.scratch;
        s.start.copy_from_slice(q);
        s.best.copy_from_slice(q);
        let (mut best_weighted, mut best_worst) = (f64::INFINITY, f64::INFINITY);
        let mut iterations = 0;
        for it in 0..=o.max_iterations {
            iterations = it;
            model.forward(q, &mut self.poses);
            let mut worst: f64 = 0.0;
            let mut weighted = 0.0;
            for (k, (task, target)) in self.tasks.iter().zip(targets).enumerate() {
                let e: Vector3<f64> = target - self.poses[task.body] * task.point_in_body;
                worst = worst.max(e.norm());
                for (row, v) in s.error[3 * k..3 * k + 3].iter_mut().zip(e.iter()) {
                    *row = v * task.weight;
                    weighted += *row * *row;
                }
            }
            let weighted = weighted.sqrt();
            if !weighted.is_finite() {
                break;
            }
            if weighted < best_weighted {
                (best_weighted, best_worst) = (weighted, worst);
                s.best.copy_from_slice(q);
            }
            if worst < o.tolerance_m || it == o.max_iterations || n == 0 {
                break;
            }
            for (k, task) in self.tasks.iter().enumerate() {
                let point = self.poses[task.body] * task.point_in_body;
                for (c, &h) in self.joints.iter().enumerate() {
                    let column = if self.moves[k * n + c] {
                        let hinge = &model.hinges[h];
                        let frame = &self.poses[hinge.body];
                        let axis = frame.rotation * hinge.axis.into_inner();
                        axis.cross(&(point - frame * hinge.anchor_m)) * task.weight
                    } else {
                        Vector3::zeros()
                    };
                    for r in 0..3 {
                        s.j[(3 * k + r) * n + c] = column[r];
                    }
                }
            }
            // A joint at a limit that the step would push further out is locked (its column
            // zeroed) and the step recomputed, so that the other joints take over its share.
            s.locked.fill(false);
            let mut solved = false;
            for _ in 0..=n {
                for (c, &h) in self.joints.iter().enumerate() {
                    if s.locked[c] {
                        for r in 0..m {
                            s.j[r * n + c] = 0.0;
                        }
                        s.pull[c] = 0.0;
                    } else {
                        s.pull[c] = o.posture_gain * (rest[h] - q[h])
                            + o.smoothness_gain * (s.start[h] - q[h]);
                    }
                }
                if !s.dls_step(m, n, o.damping_m) {
                    break;
                }
                solved = true;
                let mut changed = false;
                for (c, &h) in self.joints.iter().enumerate() {
                    if let Some((low, high)) = range_of(h)
                        && !s.locked[c]
                        && ((q[h] <= low && s.step[c] < 0.0) || (q[h] >= high && s.step[c] > 0.0))
                    {
                        s.locked[c] = true;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            if !solved {
                s.step[..n].fill(0.0);
            }
            for (c, &lock) in s.locked.iter().enumerate() {
                if lock {
                    s.step[c] = 0.0;
                }
            }
            let largest = s.step.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if largest < o.converged_step_rad {
                break;
            }
            let scale = if largest > o.max_step_rad {
                o.max_step_rad / largest
            } else {
                1.0
            };
            for (c, &h) in self.joints.iter().enumerate() {
                let mut value = q[h] + s.step[c] * scale;
                if let Some((low, high)) = range_of(h) {
                    value = value.clamp(low, high);
                }
                q[h] = value;
            }
        }
        q.copy_from_slice(&s.best);
        IkOutcome {
            reached: best_worst < o.tolerance_m,
            error_m: best_worst,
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
