//! Every robot description the project reads, against MuJoCo 3.17.0 reading the same robot
//! (feature `mujoco`; `tools/mujoco-setup.sh`): joint ranges, body masses, body positions and
//! orientations for random joint angles, the joint-space mass matrix M(q), and the primitive
//! geoms (the shapes the recording draws) where MuJoCo places them.
//!
//! The robots: the two bundled ones, and the real ones in `../shared/robots` (ROBOTIS OP3 and
//! Unitree G1 from MuJoCo Menagerie, the G1's URDF from Unitree; `$CONDUCTOR_ROBOTS_DIR`
//! overrides the folder). The project reads each original file, meshes and all; MuJoCo reads
//! the copy without meshes (it cannot load the originals without their mesh files), and the
//! project's reading of that copy must equal its reading of the original. A URDF goes through
//! MuJoCo's own URDF import. A free joint is welded on our side; on MuJoCo's it stays at its
//! initial pose (qpos0), which is where ours is welded, and M(q) is compared on the hinges (the
//! hinge block does not depend on whether the base is free).

#![cfg(feature = "mujoco")]

use std::path::{Path, PathBuf};

use conductor_kinematics::{RobotModel, Shape};
use conductor_sim::ArmDynamics;
use mujoco_rs::prelude::*;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `../shared/robots`, or `None` (and a message) outside CI when it is missing.
fn shared_robots() -> Option<PathBuf> {
    let dir = std::env::var_os("CONDUCTOR_ROBOTS_DIR")
        .map_or_else(|| workspace().join("../shared/robots"), PathBuf::from);
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true and the robot descriptions are not at {}",
        dir.display()
    );
    eprintln!(
        "SKIPPED: the real robot descriptions are not at {} (set CONDUCTOR_ROBOTS_DIR)",
        dir.display()
    );
    None
}

/// A deterministic spread of joint vectors inside the ranges (±π where unlimited).
fn configurations(model: &RobotModel, count: usize) -> Vec<Vec<f64>> {
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    (0..count)
        .map(|_| {
            model
                .hinges
                .iter()
                .map(|h| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    let u = (state >> 11) as f64 / (1u64 << 53) as f64;
                    let (low, high) = h
                        .range_rad
                        .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
                    low + u * (high - low)
                })
                .collect()
        })
        .collect()
}

/// Checks `ours` (read from `our_file`) against MuJoCo's reading of `mujoco_file`.
fn agrees_with_mujoco(label: &str, our_file: &Path, mujoco_file: &Path) {
    let ours = conductor_kinematics::load(our_file).unwrap_or_else(|e| panic!("{label}: {e}"));
    if mujoco_file != our_file {
        let copy = conductor_kinematics::load(mujoco_file).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            ours, copy,
            "{label}: the copy without meshes reads differently"
        );
    }
    let model = MjModel::from_xml(mujoco_file).unwrap_or_else(|e| panic!("{label}: MuJoCo: {e:?}"));
    let joint_id = |name: &str| {
        model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
            .unwrap_or_else(|| panic!("{label}: MuJoCo has no joint {name}"))
    };
    // Joints and ranges.
    let hinges = model
        .jnt_type()
        .iter()
        .filter(|t| **t == MjtJoint::mjJNT_HINGE)
        .count();
    assert_eq!(ours.dof(), hinges, "{label}: hinge count");
    for hinge in &ours.hinges {
        let j = joint_id(&hinge.name);
        let mujoco_range = model.jnt_limited()[j].then(|| {
            let [low, high] = model.jnt_range()[j];
            (low, high)
        });
        assert_eq!(
            hinge.range_rad, mujoco_range,
            "{label}: range of {}",
            hinge.name
        );
    }
    // Bodies: every body of ours that MuJoCo has by name (the massless bodies we add for a
    // second joint in one body, and the URDF's root, which MuJoCo fuses into its world, aside).
    let bodies: Vec<(usize, usize)> = ours
        .bodies
        .iter()
        .enumerate()
        .skip(1)
        .filter_map(|(i, b)| {
            model
                .name_to_id(MjtObjBase::mjOBJ_BODY, &b.name)
                .map(|m| (i, m))
        })
        .collect();
    let expected_bodies = ours
        .bodies
        .iter()
        .skip(1)
        .filter(|b| !b.name.contains('#'))
        .count();
    assert_eq!(
        bodies.len(),
        expected_bodies,
        "{label}: bodies found in MuJoCo"
    );
    let mut total = 0.0;
    for &(i, m) in &bodies {
        let mass = ours.bodies[i].inertial.map_or(0.0, |x| x.mass_kg);
        total += mass;
        assert!(
            (mass - model.body_mass()[m]).abs() <= 1e-12 * mass.max(1.0),
            "{label}: mass of {}: {mass} vs {}",
            ours.bodies[i].name,
            model.body_mass()[m]
        );
    }
    let mut arm = ArmDynamics::new(ours.clone()).unwrap_or_else(|e| panic!("{label}: {e}"));
    let mut data = MjData::new(&model);
    let nv = model.nv() as usize;
    let dofs: Vec<usize> = ours
        .hinges
        .iter()
        .map(|h| model.jnt_dofadr()[joint_id(&h.name)] as usize)
        .collect();
    let qpos: Vec<usize> = ours
        .hinges
        .iter()
        .map(|h| model.jnt_qposadr()[joint_id(&h.name)] as usize)
        .collect();
    let (mut worst_m, mut worst_pose, mut worst_mass_matrix) = (0.0f64, 0.0f64, 0.0f64);
    let mut worst_geom = 0.0f64;
    let mut full = vec![0.0; nv * nv];
    let mut poses = Vec::new();
    for q in configurations(&ours, 20) {
        let start = model.qpos0().to_vec();
        data.qpos_mut().copy_from_slice(&start);
        for (k, &adr) in qpos.iter().enumerate() {
            data.qpos_mut()[adr] = q[k];
        }
        data.forward();
        ours.forward(&q, &mut poses);
        for &(i, m) in &bodies {
            let position = Vector3::from(data.xpos()[m]);
            let [w, x, y, z] = data.xquat()[m];
            let rotation = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            let d = (poses[i].translation.vector - position).norm();
            let a = poses[i].rotation.angle_to(&rotation);
            worst_pose = worst_pose.max(d).max(a);
            assert!(
                d < 1e-9 && a < 1e-9,
                "{label}: {} at {q:?}: {d:e} m, {a:e} rad apart",
                ours.bodies[i].name
            );
        }
        for &(i, m) in &bodies {
            worst_geom = worst_geom.max(geoms_agree(label, &ours, &poses, i, &model, &data, m));
        }
        data.full_m(&mut full).expect("M");
        let m = arm.mass_matrix(&q).expect("M(q)");
        let n = ours.dof();
        let scale = m.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for r in 0..n {
            for c in 0..n {
                let theirs = full[dofs[r] * nv + dofs[c]];
                let d = (m[r * n + c] - theirs).abs();
                worst_mass_matrix = worst_mass_matrix.max(d / scale);
                assert!(
                    d <= 1e-9 * scale,
                    "{label}: M[{}, {}] = {} vs MuJoCo {theirs}",
                    ours.hinges[r].name,
                    ours.hinges[c].name,
                    m[r * n + c]
                );
            }
        }
        worst_m = worst_m.max(scale);
    }
    eprintln!(
        "{label}: {} joints, {} bodies, {total:.3} kg; worst pose difference {worst_pose:.1e} \
         (m or rad), worst M(q) difference {worst_mass_matrix:.1e} of its largest entry \
         ({worst_m:.3} kg·m²); {geoms} primitive geoms, worst difference {worst_geom:.1e} (m or \
         sine)",
        ours.dof(),
        bodies.len(),
        geoms = ours.bodies.iter().map(|b| b.geoms.len()).sum::<usize>(),
    );
}

/// Body `i`'s primitive geoms (ours at `poses`) are MuJoCo body `m`'s, in order: type, size,
/// position and the axes their symmetry fixes. Returns the worst difference (m, or the sine of an axis' angle).
fn geoms_agree(
    label: &str,
    ours: &RobotModel,
    poses: &[nalgebra::Isometry3<f64>],
    i: usize,
    model: &MjModel,
    data: &MjData<&MjModel>,
    m: usize,
) -> f64 {
    let body = &ours.bodies[i];
    let theirs: Vec<usize> = (0..model.geom_type().len())
        .filter(|&g| model.geom_bodyid()[g] as usize == m)
        .filter(|&g| {
            !matches!(
                model.geom_type()[g],
                MjtGeomBase::mjGEOM_MESH
                    | MjtGeomBase::mjGEOM_PLANE
                    | MjtGeomBase::mjGEOM_HFIELD
                    | MjtGeomBase::mjGEOM_SDF
            )
        })
        .collect();
    assert_eq!(
        body.geoms.len(),
        theirs.len(),
        "{label}: primitive geoms of {}",
        body.name
    );
    let mut worst = 0.0f64;
    for (k, (geom, &g)) in body.geoms.iter().zip(&theirs).enumerate() {
        // MuJoCo's type of each shape, and which of its frame's axes are fixed (none for a
        // ball, z for a round body, all three for a box or an ellipsoid).
        let (kind, axes): (_, &[usize]) = match geom.shape {
            Shape::Sphere { .. } => (MjtGeomBase::mjGEOM_SPHERE, &[]),
            Shape::Capsule { .. } => (MjtGeomBase::mjGEOM_CAPSULE, &[2]),
            Shape::Cylinder { .. } => (MjtGeomBase::mjGEOM_CYLINDER, &[2]),
            Shape::Box { .. } => (MjtGeomBase::mjGEOM_BOX, &[0, 1, 2]),
            Shape::Ellipsoid { .. } => (MjtGeomBase::mjGEOM_ELLIPSOID, &[0, 1, 2]),
        };
        let size = geom.shape.mjcf_size_m();
        let what = format!("{label}: geom {k} of {}", body.name);
        assert_eq!(kind, model.geom_type()[g], "{what}: type");
        for (a, b) in size.iter().zip(model.geom_size()[g]) {
            assert!(
                (a - b).abs() < 1e-12,
                "{what}: size {size:?} vs {:?}",
                model.geom_size()[g]
            );
        }
        let pose = poses[i] * geom.pose_in_body;
        let d = (pose.translation.vector - Vector3::from(data.geom_xpos()[g])).norm();
        assert!(d < 1e-9, "{what}: {d:e} m from MuJoCo's");
        worst = worst.max(d);
        let rotation = pose.rotation.to_rotation_matrix();
        let xmat = data.geom_xmat()[g];
        for &c in axes {
            let theirs = Vector3::new(xmat[c], xmat[3 + c], xmat[6 + c]);
            // The sine of the angle between the axes (either way round).
            let off = rotation.matrix().column(c).cross(&theirs).norm();
            assert!(off < 1e-9, "{what}: axis {c} off MuJoCo's by {off:e}");
            worst = worst.max(off);
        }
    }
    worst
}

#[test]
fn the_bundled_robots_agree_with_mujoco() {
    for name in ["conductor", "conductor-3dof", "robotis-op3"] {
        let file = workspace().join(format!("models/robots/{name}.xml"));
        agrees_with_mujoco(name, &file, &file);
    }
}

#[test]
fn the_real_robots_agree_with_mujoco() {
    let Some(dir) = shared_robots() else { return };
    for (label, original, copy) in [
        (
            "ROBOTIS OP3 (MJCF)",
            "robotis_op3/op3.xml",
            "robotis_op3/op3_nomesh.xml",
        ),
        (
            "Unitree G1 (MJCF)",
            "unitree_g1/g1.xml",
            "unitree_g1/g1_nomesh.xml",
        ),
        (
            "Unitree G1 (URDF)",
            "unitree_g1_urdf/g1_29dof_rev_1_0.urdf",
            "unitree_g1_urdf/g1_29dof_rev_1_0_nomesh.urdf",
        ),
    ] {
        agrees_with_mujoco(label, &dir.join(original), &dir.join(copy));
    }
}

/// Bodies whose mass comes from their geoms alone (MuJoCo's `inertiafromgeom="auto"`): every
/// primitive, `fromto`, orientations, `mass` and `density`, a class default, a geom in a frame.
const GEOMS_ONLY: &str = r#"<mujoco model="geoms">
  <compiler angle="radian"/>
  <default><geom density="800"/><default class="light"><geom density="300"/></default></default>
  <worldbody>
    <body name="base" pos="0 0 1">
      <joint name="turn" axis="0 0 1"/>
      <geom type="box" size="0.05 0.04 0.03" euler="0.3 0.2 0.1"/>
      <geom type="sphere" size="0.02" pos="0.1 0 0" mass="0.5"/>
      <body name="upper" pos="0.1 0 0">
        <joint name="shoulder" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.25 0.05 -0.1" size="0.03"/>
        <frame pos="0 0.02 0" quat="0.9 0.1 0.3 0.2">
          <geom type="cylinder" size="0.02 0.05" pos="0.1 0 0" class="light"/>
        </frame>
        <body name="fore" pos="0.25 0.05 -0.1">
          <joint name="elbow" axis="1 1 0"/>
          <geom type="ellipsoid" size="0.02 0.03 0.08" zaxis="1 0 1"/>
          <geom type="capsule" size="0.01 0.04" pos="0 0 -0.1" density="2000"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"#;

#[test]
fn inertia_from_geoms_agrees_with_mujoco() {
    let dir = std::env::temp_dir().join(format!("geoms-only-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("geoms.xml");
    std::fs::write(&file, GEOMS_ONLY).expect("written");
    agrees_with_mujoco("geoms only", &file, &file);
    std::fs::remove_dir_all(&dir).ok();
}
