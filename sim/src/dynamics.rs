//! Rigid-body dynamics of a robot description: recursive Newton–Euler for the bias forces, the
//! mass matrix column by column, joint damping, dry friction, armature and joint limits, and
//! MuJoCo's semi-implicit Euler step, so that the two agree step for step.
//!
//! The step follows MuJoCo's (`mj_step` with the Euler integrator):
//! 1. smooth forces τ_s = applied − bias(q, q̇) − damping·q̇, with M(q) including the armature;
//! 2. dry friction and joint limits as MuJoCo's soft constraints (default `solref` 0.02 s, 1 and
//!    `solimp` 0.9, 0.95, 0.001, 0.5, 2), solved in their dual by projected Gauss–Seidel;
//! 3. (M + h·D) q̈ = τ_s + τ_c (damping implicit), q̇ += h·q̈, q += h·q̇.
//!
//! Self-collision is not modelled: the safety limiter keeps commands inside the joint ranges,
//! and the bundled robots' ranges keep the arms off the torso.

use conductor_kinematics::RobotModel;
use conductor_kinematics::linalg::{cholesky, cholesky_solve};
use nalgebra::{Isometry3, Matrix3, Vector3};

/// Why a description cannot be simulated.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum DynamicsError {
    /// A joint moves nothing with mass or armature, so its acceleration is undefined.
    #[error("joint \"{0}\" moves no mass and has no armature: its motion is undefined")]
    MasslessJoint(String),
    /// Joint vectors of the wrong length.
    #[error("{what}: {got} values for {dof} joints")]
    Length {
        /// Which vector.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The robot's joint count.
        dof: usize,
    },
    /// A non-finite state or torque.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
}

/// MuJoCo's default constraint reference: time constant, s.
const SOLREF_TIMECONST_S: f64 = 0.02;
/// MuJoCo's default constraint reference: damping ratio.
const SOLREF_DAMPRATIO: f64 = 1.0;
/// MuJoCo's default impedance: (d0, d_width, width, midpoint, power).
const SOLIMP: [f64; 5] = [0.9, 0.95, 0.001, 0.5, 2.0];
/// Gauss–Seidel sweeps at most, and the force change that ends them, N·m.
const PGS_SWEEPS: usize = 200;
const PGS_TOLERANCE_NM: f64 = 1e-11;

/// Mass properties of one body, in its own frame.
#[derive(Clone, Copy, Debug)]
struct BodyMass {
    mass_kg: f64,
    com_m: Vector3<f64>,
    inertia_kg_m2: Matrix3<f64>,
}

/// One active constraint row: on joint `dof`, pushing with sign `direction`.
#[derive(Clone, Copy, Debug)]
struct Constraint {
    dof: usize,
    kind: ConstraintKind,
    /// Reference acceleration, rad/s².
    aref: f64,
    /// Regulariser R, (rad/s²)/(N·m).
    r: f64,
    /// Warm start and result, N·m along the row.
    force_nm: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum ConstraintKind {
    /// |f| ≤ frictionloss.
    Friction(f64),
    /// f ≥ 0, pushing q up (lower limit) or down (upper limit): J = ±e_dof.
    Limit(f64),
}

/// The state and dynamics of a robot whose base is fixed to the world.
#[derive(Clone, Debug)]
pub struct ArmDynamics {
    model: RobotModel,
    masses: Vec<Option<BodyMass>>,
    /// Joint angles, rad.
    q_rad: Vec<f64>,
    /// Joint velocities, rad/s.
    qd_rad_s: Vec<f64>,
    time_s: f64,
    timestep_s: f64,
    /// M⁻¹ diagonal at q = 0 (MuJoCo's `dof_invweight0`), for the constraint regulariser.
    invweight0: Vec<f64>,
    /// Last step's constraint torques (friction and limits), N·m.
    constraint_nm: Vec<f64>,
    /// For each joint, the joints of the same subtree of the world (where M⁻¹ can be nonzero).
    coupled: Vec<Vec<usize>>,
    scratch: Scratch,
}

/// A composite rigid body's inertia about the world origin.
#[derive(Clone, Copy, Debug)]
struct Composite {
    /// Rotational inertia about the origin, kg·m².
    rotational: Matrix3<f64>,
    /// Mass times centre of mass, kg·m.
    first_moment: Vector3<f64>,
    mass_kg: f64,
}

impl Default for Composite {
    fn default() -> Self {
        Self {
            rotational: Matrix3::zeros(),
            first_moment: Vector3::zeros(),
            mass_kg: 0.0,
        }
    }
}

/// Buffers reused by every step, so that stepping does not allocate.
#[derive(Clone, Debug, Default)]
struct Scratch {
    poses: Vec<Isometry3<f64>>,
    axis: Vec<Vector3<f64>>,
    anchor: Vec<Vector3<f64>>,
    com: Vec<Vector3<f64>>,
    inertia: Vec<Matrix3<f64>>,
    omega: Vec<Vector3<f64>>,
    alpha: Vec<Vector3<f64>>,
    accel: Vec<Vector3<f64>>,
    force: Vec<Vector3<f64>>,
    moment: Vec<Vector3<f64>>,
    composite: Vec<Composite>,
    mass: Vec<f64>,
    factor: Vec<f64>,
    minv: Vec<f64>,
    tau: Vec<f64>,
    column: Vec<f64>,
    zeros: Vec<f64>,
    velocity: Vec<f64>,
    accel_rad_s2: Vec<f64>,
    constraints: Vec<Constraint>,
    spare_constraints: Vec<Constraint>,
}

impl ArmDynamics {
    /// The robot at rest with every joint at zero, stepping at the description's time step.
    pub fn new(model: RobotModel) -> Result<Self, DynamicsError> {
        let masses = model
            .bodies
            .iter()
            .map(|b| {
                b.inertial.map(|i| {
                    let r = i.principal_axes.to_rotation_matrix();
                    BodyMass {
                        mass_kg: i.mass_kg,
                        com_m: i.com_m.coords,
                        inertia_kg_m2: r.matrix()
                            * Matrix3::from_diagonal(&i.principal_moments_kg_m2)
                            * r.matrix().transpose(),
                    }
                })
            })
            .collect();
        let n = model.dof();
        let mut arm = Self {
            timestep_s: model.physics.timestep_s,
            masses,
            q_rad: vec![0.0; n],
            qd_rad_s: vec![0.0; n],
            time_s: 0.0,
            invweight0: vec![0.0; n],
            constraint_nm: vec![0.0; n],
            coupled: coupled_joints(&model),
            scratch: Scratch::default(),
            model,
        };
        arm.kinematics();
        arm.mass_matrix_at_current();
        for i in 0..n {
            if arm.scratch.mass[i * n + i] <= 1e-15 {
                return Err(DynamicsError::MasslessJoint(
                    arm.model.hinges[i].name.clone(),
                ));
            }
        }
        if !cholesky(&arm.scratch.mass, &mut arm.scratch.factor, n) {
            let name = arm.model.hinges.first().map_or("?", |h| h.name.as_str());
            return Err(DynamicsError::MasslessJoint(name.to_string()));
        }
        arm.inverse_mass();
        for i in 0..n {
            arm.invweight0[i] = arm.scratch.minv[i * n + i];
        }
        Ok(arm)
    }

    /// The description.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Joint angles, rad, in the description's joint order.
    pub fn positions_rad(&self) -> &[f64] {
        &self.q_rad
    }

    /// Joint velocities, rad/s.
    pub fn velocities_rad_s(&self) -> &[f64] {
        &self.qd_rad_s
    }

    /// Simulated time since the start, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The integration step, s.
    pub fn timestep_s(&self) -> f64 {
        self.timestep_s
    }

    /// Changes the integration step (s; positive and finite, else unchanged).
    pub fn set_timestep_s(&mut self, timestep_s: f64) {
        if timestep_s.is_finite() && timestep_s > 0.0 {
            self.timestep_s = timestep_s;
        }
    }

    /// The last step's friction and joint-limit torques, N·m.
    pub fn constraint_torques_nm(&self) -> &[f64] {
        &self.constraint_nm
    }

    /// Puts the robot at `q_rad` moving at `qd_rad_s`.
    pub fn set_state(&mut self, q_rad: &[f64], qd_rad_s: &[f64]) -> Result<(), DynamicsError> {
        self.check("positions", q_rad)?;
        self.check("velocities", qd_rad_s)?;
        self.q_rad.copy_from_slice(q_rad);
        self.qd_rad_s.copy_from_slice(qd_rad_s);
        for c in &mut self.scratch.constraints {
            c.force_nm = 0.0;
        }
        Ok(())
    }

    fn check(&self, what: &'static str, values: &[f64]) -> Result<(), DynamicsError> {
        if values.len() != self.model.dof() {
            return Err(DynamicsError::Length {
                what,
                got: values.len(),
                dof: self.model.dof(),
            });
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(DynamicsError::NotFinite(what));
        }
        Ok(())
    }

    /// Joint torques (N·m) that give accelerations `qdd_rad_s2` at `q_rad`, `qd_rad_s`, with
    /// gravity: M(q)·q̈ + C(q, q̇)·q̇ + g(q), without damping, friction or armature.
    pub fn inverse_dynamics(
        &mut self,
        q_rad: &[f64],
        qd_rad_s: &[f64],
        qdd_rad_s2: &[f64],
    ) -> Result<Vec<f64>, DynamicsError> {
        self.check("positions", q_rad)?;
        self.check("velocities", qd_rad_s)?;
        self.check("accelerations", qdd_rad_s2)?;
        let saved = std::mem::replace(&mut self.q_rad, q_rad.to_vec());
        self.kinematics();
        let mut tau = vec![0.0; self.model.dof()];
        self.newton_euler(qd_rad_s, qdd_rad_s2, true, &mut tau);
        self.q_rad = saved;
        Ok(tau)
    }

    /// The joint-space mass matrix at `q_rad` (row-major, dof × dof, kg·m²), armature included.
    pub fn mass_matrix(&mut self, q_rad: &[f64]) -> Result<Vec<f64>, DynamicsError> {
        self.check("positions", q_rad)?;
        let saved = std::mem::replace(&mut self.q_rad, q_rad.to_vec());
        self.kinematics();
        self.mass_matrix_at_current();
        self.q_rad = saved;
        Ok(self.scratch.mass.clone())
    }

    /// Advances one time step with joint torques `applied_nm` (N·m, e.g. the servos').
    pub fn step(&mut self, applied_nm: &[f64]) -> Result<(), DynamicsError> {
        self.check("torques", applied_nm)?;
        let n = self.model.dof();
        let h = self.timestep_s;
        self.kinematics();
        self.mass_matrix_at_current();
        // Smooth forces: applied − bias − damping·q̇.
        let mut tau = std::mem::take(&mut self.scratch.tau);
        let zeros = std::mem::take(&mut self.scratch.zeros);
        let mut qd = std::mem::take(&mut self.scratch.velocity);
        qd.clear();
        qd.extend_from_slice(&self.qd_rad_s);
        self.newton_euler(&qd, &zeros, true, &mut tau);
        for (i, t) in tau.iter_mut().enumerate() {
            let d = self.model.hinges[i].dynamics.damping_nm_s_per_rad;
            *t = applied_nm[i] - *t - d * qd[i];
        }
        self.scratch.zeros = zeros;
        self.scratch.velocity = qd;
        // Unconstrained acceleration and the constraint forces.
        if !cholesky(&self.scratch.mass, &mut self.scratch.factor, n) {
            self.scratch.tau = tau;
            return Err(DynamicsError::NotFinite("mass matrix"));
        }
        self.solve_constraints(&tau);
        // (M + hD) q̈ = τ_s + τ_c.
        for (i, (t, hinge)) in tau.iter_mut().zip(&self.model.hinges).enumerate() {
            *t += self.constraint_nm[i];
            self.scratch.mass[i * n + i] += h * hinge.dynamics.damping_nm_s_per_rad;
        }
        if !cholesky(&self.scratch.mass, &mut self.scratch.factor, n) {
            self.scratch.tau = tau;
            return Err(DynamicsError::NotFinite("mass matrix"));
        }
        cholesky_solve(&self.scratch.factor, n, &mut tau);
        for ((q, qd), a) in self.q_rad.iter_mut().zip(&mut self.qd_rad_s).zip(&tau) {
            *qd += h * a;
            *q += h * *qd;
        }
        self.scratch.tau = tau;
        self.time_s += h;
        if self
            .q_rad
            .iter()
            .chain(&self.qd_rad_s)
            .any(|v| !v.is_finite())
        {
            return Err(DynamicsError::NotFinite("state"));
        }
        Ok(())
    }

    /// World frames, axes, anchors, centres of mass and inertias at the present angles.
    fn kinematics(&mut self) {
        let s = &mut self.scratch;
        self.model.forward(&self.q_rad, &mut s.poses);
        let nb = self.model.bodies.len();
        let n = self.model.dof();
        s.axis.resize(n, Vector3::zeros());
        s.anchor.resize(n, Vector3::zeros());
        for (i, hinge) in self.model.hinges.iter().enumerate() {
            let frame = &s.poses[hinge.body];
            s.axis[i] = frame.rotation * hinge.axis.into_inner();
            s.anchor[i] = (frame * hinge.anchor_m).coords;
        }
        s.com.resize(nb, Vector3::zeros());
        s.inertia.resize(nb, Matrix3::zeros());
        for (b, mass) in self.masses.iter().enumerate() {
            let frame = &s.poses[b];
            match mass {
                Some(m) => {
                    s.com[b] = frame.rotation * m.com_m + frame.translation.vector;
                    let r = frame.rotation.to_rotation_matrix();
                    s.inertia[b] = r.matrix() * m.inertia_kg_m2 * r.matrix().transpose();
                }
                None => {
                    s.com[b] = frame.translation.vector;
                    s.inertia[b] = Matrix3::zeros();
                }
            }
        }
        for v in [
            &mut s.omega,
            &mut s.alpha,
            &mut s.accel,
            &mut s.force,
            &mut s.moment,
        ] {
            v.resize(nb, Vector3::zeros());
        }
        s.tau.resize(n, 0.0);
        s.zeros.resize(n, 0.0);
        s.column.resize(n, 0.0);
        s.mass.resize(n * n, 0.0);
        s.factor.resize(n * n, 0.0);
        s.minv.resize(n * n, 0.0);
    }

    /// Recursive Newton–Euler at the angles of the last [`kinematics`](Self::kinematics): the
    /// joint torques for velocities `qd` and accelerations `qdd`, with or without gravity.
    /// Works in the world frame with moments about the world origin.
    fn newton_euler(&mut self, qd: &[f64], qdd: &[f64], gravity: bool, tau: &mut [f64]) {
        let s = &mut self.scratch;
        let base_accel = if gravity {
            -self.model.physics.gravity_m_s2
        } else {
            Vector3::zeros()
        };
        for (b, body) in self.model.bodies.iter().enumerate() {
            let Some(p) = body.parent else {
                s.omega[b] = Vector3::zeros();
                s.alpha[b] = Vector3::zeros();
                // The world's reference point is its origin, accelerating at −g.
                s.accel[b] = base_accel;
                s.force[b] = Vector3::zeros();
                s.moment[b] = Vector3::zeros();
                continue;
            };
            let (wp, ap, xp) = (s.omega[p], s.alpha[p], s.com[p]);
            let accel_at = |point: &Vector3<f64>| {
                let r = point - xp;
                s.accel[p] + ap.cross(&r) + wp.cross(&wp.cross(&r))
            };
            let (w, a, pivot, pivot_accel) = match body.hinge {
                Some(j) => {
                    let z = s.axis[j];
                    let o = s.anchor[j];
                    (
                        wp + z * qd[j],
                        ap + z * qdd[j] + wp.cross(&(z * qd[j])),
                        o,
                        accel_at(&o),
                    )
                }
                None => (wp, ap, xp, s.accel[p]),
            };
            let r = s.com[b] - pivot;
            let accel = pivot_accel + a.cross(&r) + w.cross(&w.cross(&r));
            s.omega[b] = w;
            s.alpha[b] = a;
            s.accel[b] = accel;
            match &self.masses[b] {
                Some(m) => {
                    let f = accel * m.mass_kg;
                    let i = &s.inertia[b];
                    let n = i * a + w.cross(&(i * w));
                    s.force[b] = f;
                    s.moment[b] = n + s.com[b].cross(&f);
                }
                None => {
                    s.force[b] = Vector3::zeros();
                    s.moment[b] = Vector3::zeros();
                }
            }
        }
        for b in (1..self.model.bodies.len()).rev() {
            let body = &self.model.bodies[b];
            if let Some(j) = body.hinge {
                tau[j] = s.axis[j].dot(&(s.moment[b] - s.anchor[j].cross(&s.force[b])));
            }
            if let Some(p) = body.parent {
                let (f, n) = (s.force[b], s.moment[b]);
                s.force[p] += f;
                s.moment[p] += n;
            }
        }
    }

    /// M(q) into `scratch.mass` by composite rigid bodies, plus the armature.
    ///
    /// Spatial quantities are about the world origin: a hinge's motion is (z, o × z) for its
    /// axis z through anchor o; a composite inertia maps a motion (ω, v₀) to the momentum
    /// (L₀, p) with L₀ = J ω + h × v₀ and p = m v₀ − h × ω, h = m·c.
    fn mass_matrix_at_current(&mut self) {
        let n = self.model.dof();
        let s = &mut self.scratch;
        let nb = self.model.bodies.len();
        s.composite.resize(nb, Composite::default());
        for (b, mass) in self.masses.iter().enumerate() {
            s.composite[b] = match mass {
                Some(m) => {
                    let c = s.com[b];
                    let cx = c.cross_matrix();
                    Composite {
                        rotational: s.inertia[b] - cx * cx * m.mass_kg,
                        first_moment: c * m.mass_kg,
                        mass_kg: m.mass_kg,
                    }
                }
                None => Composite::default(),
            };
        }
        for b in (1..nb).rev() {
            if let Some(p) = self.model.bodies[b].parent {
                let child = s.composite[b];
                let parent = &mut s.composite[p];
                parent.rotational += child.rotational;
                parent.first_moment += child.first_moment;
                parent.mass_kg += child.mass_kg;
            }
        }
        s.mass.iter_mut().for_each(|m| *m = 0.0);
        for (i, hinge) in self.model.hinges.iter().enumerate() {
            let c = &s.composite[hinge.body];
            let (z, o) = (s.axis[i], s.anchor[i]);
            let v = o.cross(&z);
            let angular = c.rotational * z + c.first_moment.cross(&v);
            let linear = v * c.mass_kg - c.first_moment.cross(&z);
            // Down the chain from this joint's body to the root: every ancestor joint.
            let mut at = Some(hinge.body);
            while let Some(b) = at {
                if let Some(j) = self.model.bodies[b].hinge {
                    let (zj, oj) = (s.axis[j], s.anchor[j]);
                    let value = zj.dot(&angular) + oj.cross(&zj).dot(&linear);
                    s.mass[i * n + j] = value;
                    s.mass[j * n + i] = value;
                }
                at = self.model.bodies[b].parent;
            }
        }
        for (i, hinge) in self.model.hinges.iter().enumerate() {
            s.mass[i * n + i] += hinge.dynamics.armature_kg_m2;
        }
    }

    /// M⁻¹ into `scratch.minv` from the factor in `scratch.factor`, block by block: the
    /// factor of a block-diagonal M is block-diagonal too, so each column is solved within its
    /// joint's subtree and is zero elsewhere.
    fn inverse_mass(&mut self) {
        let n = self.model.dof();
        let s = &mut self.scratch;
        s.minv.iter_mut().for_each(|m| *m = 0.0);
        for i in 0..n {
            let block = &self.coupled[i];
            for &r in block {
                s.column[r] = 0.0;
            }
            s.column[i] = 1.0;
            solve_within(&s.factor, n, block, &mut s.column);
            for &r in block {
                s.minv[r * n + i] = s.column[r];
            }
        }
    }

    /// Dry friction and joint limits: MuJoCo's soft constraints in their dual,
    /// min ½ fᵀ(A + R)f + fᵀ(J·a₀ − a_ref) over the friction boxes and f ≥ 0 for limits,
    /// with A = J M⁻¹ Jᵀ. Writes the joint torques to `constraint_nm`.
    fn solve_constraints(&mut self, smooth_nm: &[f64]) {
        let n = self.model.dof();
        let h = self.timestep_s;
        // Keep last step's forces as warm starts, keyed by (dof, kind).
        let previous = std::mem::take(&mut self.scratch.constraints);
        let mut rows = std::mem::take(&mut self.scratch.spare_constraints);
        rows.clear();
        let timeconst = SOLREF_TIMECONST_S.max(2.0 * h);
        let dmax = SOLIMP[1];
        let b = 2.0 / (dmax * timeconst);
        let k = 1.0 / (dmax * dmax * timeconst * timeconst * SOLREF_DAMPRATIO * SOLREF_DAMPRATIO);
        for (i, hinge) in self.model.hinges.iter().enumerate() {
            let v = self.qd_rad_s[i];
            let warm = |kind: ConstraintKind| {
                previous
                    .iter()
                    .find(|c| c.dof == i && c.kind.same_row(&kind))
                    .map_or(0.0, |c| c.force_nm)
            };
            let friction = hinge.dynamics.frictionloss_nm;
            if friction > 0.0 {
                let d = impedance(0.0);
                rows.push(Constraint {
                    dof: i,
                    kind: ConstraintKind::Friction(friction),
                    aref: -b * v,
                    r: regulariser(d, self.invweight0[i]),
                    force_nm: warm(ConstraintKind::Friction(friction)),
                });
            }
            if let Some((low, high)) = hinge.range_rad {
                for (dist, sign) in [(self.q_rad[i] - low, 1.0), (high - self.q_rad[i], -1.0)] {
                    if dist < 0.0 {
                        let d = impedance(dist);
                        rows.push(Constraint {
                            dof: i,
                            kind: ConstraintKind::Limit(sign),
                            aref: -b * sign * v - k * d * dist,
                            r: regulariser(d, self.invweight0[i]),
                            force_nm: warm(ConstraintKind::Limit(sign)),
                        });
                    }
                }
            }
        }
        self.scratch.spare_constraints = previous;
        self.constraint_nm.iter_mut().for_each(|c| *c = 0.0);
        if rows.is_empty() {
            self.scratch.constraints = rows;
            return;
        }
        self.inverse_mass();
        let minv = &self.scratch.minv;
        let coupled = &self.coupled;
        // a₀ = M⁻¹ τ_s; the residual of each row is J a − a_ref, with a = a₀ + M⁻¹ Jᵀ f.
        let mut accel = std::mem::take(&mut self.scratch.accel_rad_s2);
        accel.clear();
        accel.extend((0..n).map(|r| (0..n).map(|c| minv[r * n + c] * smooth_nm[c]).sum::<f64>()));
        for c in &rows {
            let s = c.kind.sign();
            for &r in &coupled[c.dof] {
                accel[r] += minv[r * n + c.dof] * s * c.force_nm;
            }
        }
        for _ in 0..PGS_SWEEPS {
            let mut change = 0.0f64;
            for c in &mut rows {
                let s = c.kind.sign();
                let diag = minv[c.dof * n + c.dof] + c.r;
                let residual = s * accel[c.dof] - c.aref + c.r * c.force_nm;
                let unclamped = c.force_nm - residual / diag;
                let next = match c.kind {
                    ConstraintKind::Friction(limit) => unclamped.clamp(-limit, limit),
                    ConstraintKind::Limit(_) => unclamped.max(0.0),
                };
                let delta = next - c.force_nm;
                if delta != 0.0 {
                    for &r in &coupled[c.dof] {
                        accel[r] += minv[r * n + c.dof] * s * delta;
                    }
                    c.force_nm = next;
                }
                change = change.max(delta.abs());
            }
            if change < PGS_TOLERANCE_NM {
                break;
            }
        }
        for c in &rows {
            self.constraint_nm[c.dof] += c.kind.sign() * c.force_nm;
        }
        self.scratch.constraints = rows;
        self.scratch.accel_rad_s2 = accel;
    }
}

/// For each joint, the joints moving in the same subtree of the world (the arms and the head
/// are dynamically independent: their blocks of M and M⁻¹ do not touch).
fn coupled_joints(model: &RobotModel) -> Vec<Vec<usize>> {
    let root_of = |mut body: usize| {
        while let Some(p) = model.bodies[body].parent {
            // The subtree is named by the first body whose chain to the world has a joint:
            // stop below the last welded ancestor.
            if model.chain_to(p).is_empty() {
                break;
            }
            body = p;
        }
        body
    };
    let roots: Vec<usize> = model.hinges.iter().map(|h| root_of(h.body)).collect();
    roots
        .iter()
        .map(|r| (0..roots.len()).filter(|&j| roots[j] == *r).collect())
        .collect()
}

impl ConstraintKind {
    /// Whether two rows are the same constraint (for warm starts).
    fn same_row(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::Friction(_), Self::Friction(_)) => true,
            (Self::Limit(a), Self::Limit(b)) => a == b,
            _ => false,
        }
    }

    /// The row's Jacobian entry on its joint.
    fn sign(&self) -> f64 {
        match self {
            Self::Friction(_) => 1.0,
            Self::Limit(s) => *s,
        }
    }
}

/// MuJoCo's impedance d(r) for a violation `r` (≤ 0 where violated), default `solimp`.
fn impedance(r: f64) -> f64 {
    let [d0, dwidth, width, mid, power] = SOLIMP;
    let x = (r.abs() / width).min(1.0);
    if x >= 1.0 {
        return dwidth;
    }
    let y = if x <= mid {
        (1.0 / mid.powf(power - 1.0)) * x.powf(power)
    } else {
        1.0 - (1.0 / (1.0 - mid).powf(power - 1.0)) * (1.0 - x).powf(power)
    };
    d0 + y * (dwidth - d0)
}

/// MuJoCo's regulariser R = (1 − d)/d · A_ii(q₀).
fn regulariser(d: f64, invweight0: f64) -> f64 {
    ((1.0 - d) / d * invweight0).max(1e-15)
}

/// Solves L Lᵀ x = b in place on the (ascending) indices `within` only, where L has no
/// entries between those indices and the others.
fn solve_within(factor: &[f64], n: usize, within: &[usize], b: &mut [f64]) {
    for (a, &i) in within.iter().enumerate() {
        let mut v = b[i];
        for &k in &within[..a] {
            v -= factor[i * n + k] * b[k];
        }
        b[i] = v / factor[i * n + i];
    }
    for (a, &i) in within.iter().enumerate().rev() {
        let mut v = b[i];
        for &k in &within[a + 1..] {
            v -= factor[k * n + i] * b[k];
        }
        b[i] = v / factor[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// A pendulum: a hinge about y at the origin, a body of `mass` kg with its centre `l` m
    /// below, and the joint attributes given.
    fn pendulum(mass: f64, l: f64, joint: &str) -> ArmDynamics {
        let xml = format!(
            r#"<mujoco><compiler angle="radian"/><option timestep="0.001"/><worldbody>
              <body name="bob"><joint name="swing" axis="0 1 0" {joint}/>
                <inertial pos="0 0 -{l}" mass="{mass}" diaginertia="1e-4 1e-4 1e-4"/>
              </body></worldbody></mujoco>"#
        );
        let model =
            conductor_kinematics::mjcf::parse(&xml, Path::new("pendulum.xml")).expect("valid MJCF");
        ArmDynamics::new(model).expect("simulable")
    }

    fn robot() -> ArmDynamics {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/robots/conductor.xml");
        ArmDynamics::new(conductor_kinematics::load(&path).expect("bundled robot"))
            .expect("simulable")
    }

    #[test]
    fn a_pendulum_swings_with_its_textbook_period() {
        let (m, l) = (0.5, 0.2);
        let mut arm = pendulum(m, l, "");
        arm.set_state(&[0.05], &[0.0]).expect("state");
        let mut crossings = Vec::new();
        let mut previous = 0.05;
        for _ in 0..20_000 {
            arm.step(&[0.0]).expect("steps");
            let q = arm.positions_rad()[0];
            if previous > 0.0 && q <= 0.0 {
                crossings.push(arm.time_s());
            }
            previous = q;
        }
        let measured =
            (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        let expected = std::f64::consts::TAU * ((1e-4 + m * l * l) / (m * 9.81 * l)).sqrt();
        assert!(
            (measured / expected - 1.0).abs() < 2e-3,
            "{measured} s for {expected} s"
        );
    }

    #[test]
    fn the_mass_matrix_is_newton_euler_and_positive_definite() {
        let mut arm = robot();
        let n = arm.model().dof();
        let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
        let m = arm.mass_matrix(&q).expect("q");
        let zeros = vec![0.0; n];
        let bias = arm.inverse_dynamics(&q, &zeros, &zeros).expect("q");
        for i in 0..n {
            let mut unit = zeros.clone();
            unit[i] = 1.0;
            let column = arm.inverse_dynamics(&q, &zeros, &unit).expect("q");
            let armature = arm.model().hinges[i].dynamics.armature_kg_m2;
            for r in 0..n {
                let newton_euler = column[r] - bias[r] + if r == i { armature } else { 0.0 };
                assert!((m[r * n + i] - newton_euler).abs() < 1e-12, "M[{r},{i}]");
                assert!((m[r * n + i] - m[i * n + r]).abs() < 1e-15);
            }
        }
        let mut factor = vec![0.0; n * n];
        assert!(cholesky(&m, &mut factor, n));
    }

    #[test]
    fn gravity_torque_is_mass_times_lever_arm() {
        let (m, l) = (0.5, 0.2);
        let mut arm = pendulum(m, l, "");
        for q in [0.0, 0.4, 1.2, -2.0] {
            let tau = arm.inverse_dynamics(&[q], &[0.0], &[0.0]).expect("q")[0];
            // A rotation q about +y swings the bob toward −x; gravity pulls it back.
            assert!(
                (tau - m * 9.81 * l * f64::sin(q)).abs() < 1e-12,
                "{tau} at {q}"
            );
        }
    }

    #[test]
    fn dry_friction_holds_what_it_can_and_limits_stop_the_rest() {
        // 0.5·9.81·0.2·sin(0.2) = 0.19 N·m of gravity against 0.5 N·m of friction: it stays,
        // but for the slow creep of MuJoCo's soft friction (without friction it would pass
        // through 0 within half a second).
        let mut arm = pendulum(0.5, 0.2, r#"frictionloss="0.5""#);
        arm.set_state(&[0.2], &[0.0]).expect("state");
        for _ in 0..1000 {
            arm.step(&[0.0]).expect("steps");
        }
        assert!(
            (arm.positions_rad()[0] - 0.2).abs() < 0.02,
            "{}",
            arm.positions_rad()[0]
        );
        assert!(arm.velocities_rad_s()[0].abs() < 0.02);
        // Thrown at its 0.5 rad limit at 5 rad/s, it stops there (MuJoCo's soft limit gives a
        // little: about 0.02 rad at this speed).
        let mut arm = pendulum(0.5, 0.2, r#"range="-0.5 0.5" damping="0.01""#);
        arm.set_state(&[0.0], &[5.0]).expect("state");
        let mut highest: f64 = 0.0;
        for _ in 0..3000 {
            arm.step(&[0.0]).expect("steps");
            highest = highest.max(arm.positions_rad()[0]);
        }
        assert!(highest < 0.53, "passed the limit: {highest}");
        assert!(highest > 0.49, "never reached the limit: {highest}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let xml =
            r#"<mujoco><worldbody><body name="b"><joint name="j"/></body></worldbody></mujoco>"#;
        let model = conductor_kinematics::mjcf::parse(xml, Path::new("empty.xml")).expect("MJCF");
        assert_eq!(
            ArmDynamics::new(model).unwrap_err(),
            DynamicsError::MasslessJoint("j".into())
        );
        let mut arm = pendulum(0.5, 0.2, "");
        assert_eq!(
            arm.step(&[f64::NAN]),
            Err(DynamicsError::NotFinite("torques"))
        );
        assert!(matches!(
            arm.step(&[0.0, 1.0]),
            Err(DynamicsError::Length { .. })
        ));
    }
}
