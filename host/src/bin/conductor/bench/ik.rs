//! `conductor bench --ik`: our inverse kinematics against ikpy and the `k` crate on the same
//! chain and targets, and the retargeting throughput per arm.
//!
//! The chain is the right arm of the bundled 3-joint robot, read from its URDF by all three
//! sides. Targets are the wrist positions of deterministic random poses
//! inside the joint ranges; each solve starts 0.15 rad from the pose that produced its target,
//! as retargeting starts each frame from the previous one. Success: the wrist within 1 mm.

use std::path::{Path, PathBuf};
use std::process::Command;

use conductor_host::servo::ServoMap;
use conductor_kinematics::retarget::{Method, Retargeter};
use conductor_kinematics::{IkOptions, PositionIk, RobotModel};
use conductor_models::npy;
use firmware_shared::{Joint, KeypointFrame};

use super::{Comparison, Timing, time_runs};

/// Solves per benchmark run.
pub const SOLVES: usize = 1000;
/// Distance within which a solve counts as a success, m.
pub const SUCCESS_M: f64 = 1e-3;
/// Frames of the retargeting throughput run.
pub const FRAMES: usize = 3000;

/// What `conductor bench --ik` measured.
pub struct IkBench {
    /// Per-solve timing against each reference (ikpy, then `k`).
    pub solves: Vec<Comparison>,
    /// Our success rate.
    pub success: f64,
    /// Each reference's success rate, when it ran (same order as `solves`).
    pub reference_success: Vec<Option<f64>>,
    /// Retargeted frames per second and per arm (bone-direction, both arms and the head).
    pub frames_per_s_per_arm: f64,
    /// The same within the bundled robot's servo bounds, as `conduct` retargets.
    pub within_servos: f64,
    /// The same for other robots: (robot, arm joints, frames/s per arm); the real ones from
    /// `../shared/robots` where it is.
    pub other_robots: Vec<(String, usize, f64)>,
}

fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

/// Where the two references are.
pub struct IkReferences {
    /// The 3-joint robot's URDF.
    pub urdf: PathBuf,
    /// `host/bench/ik_reference.py` (ikpy).
    pub ikpy_script: PathBuf,
    /// `host/bench/k_reference/Cargo.toml` (the `k` crate, built by cargo in release).
    pub k_manifest: PathBuf,
    /// Cargo's target folder for the `k` side.
    pub k_target_dir: PathBuf,
}

/// Runs the benchmark with `python` for the ikpy side.
pub fn run(
    paths: &IkReferences,
    python: &str,
    work_dir: &Path,
    runs: usize,
) -> anyhow::Result<IkBench> {
    let urdf = paths.urdf.as_path();
    use anyhow::Context;
    let model = conductor_kinematics::load(urdf)?;
    // A fixed link is merged into its parent: the wrist is a point of the forearm.
    let (wrist_body, wrist_point) = model
        .point("right_wrist")
        .context("the URDF has no right_wrist link")?;
    let mut ik = PositionIk::new(&model, wrist_body, wrist_point, IkOptions::default());
    let joints = ik.joints().to_vec();
    let rest = vec![0.0; model.dof()];
    let mut state = 0x5eed_u64;
    let mut targets = Vec::with_capacity(SOLVES);
    let mut starts = Vec::with_capacity(SOLVES);
    for k in 0..SOLVES {
        let q: Vec<f64> = model
            .hinges
            .iter()
            .map(|h| {
                let (low, high) = h.range_rad.unwrap_or((-3.0, 3.0));
                low + lcg(&mut state) * (high - low)
            })
            .collect();
        let target = ik.point(&model, &q, 0);
        let mut start = q.clone();
        for (i, &h) in joints.iter().enumerate() {
            let (low, high) = model.hinges[h].range_rad.unwrap_or((-3.0, 3.0));
            let sign = if (i + k) % 2 == 0 { 1.0 } else { -1.0 };
            start[h] = (q[h] + sign * 0.15).clamp(low, high);
        }
        targets.push(target);
        starts.push(start);
    }
    let mut successes = 0;
    let ours = time_runs(runs, || {
        successes = 0;
        for (target, start) in targets.iter().zip(&starts) {
            let mut q = start.clone();
            let outcome = ik.solve(&model, std::slice::from_ref(target), &rest, &mut q);
            successes += usize::from(outcome.error_m < SUCCESS_M);
        }
    });
    let per_solve = |t: Timing| Timing {
        best_s: t.best_s / SOLVES as f64,
        median_s: t.median_s / SOLVES as f64,
        runs: t.runs,
    };

    let targets_path = work_dir.join("ik_targets.npy");
    let starts_path = work_dir.join("ik_starts.npy");
    let flat_targets: Vec<f32> = targets
        .iter()
        .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let flat_starts: Vec<f32> = starts
        .iter()
        .flat_map(|q| joints.iter().map(|&h| q[h] as f32))
        .collect();
    npy::write_f32(&targets_path, &[SOLVES as u64, 3], &flat_targets)?;
    npy::write_f32(
        &starts_path,
        &[SOLVES as u64, joints.len() as u64],
        &flat_starts,
    )?;
    let mut ikpy = Command::new(python);
    ikpy.arg(&paths.ikpy_script)
        .args([urdf, &targets_path, &starts_path]);
    let mut k = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    k.args(["run", "--release", "--quiet", "--manifest-path"])
        .arg(&paths.k_manifest)
        .arg("--target-dir")
        .arg(&paths.k_target_dir)
        .arg("--")
        .args([urdf, &targets_path, &starts_path]);
    let (ikpy_timing, ikpy_success) = run_reference(ikpy, "ikpy");
    let (k_timing, k_success) = run_reference(k, "k");

    let conductor = conductor_host::robot::bundled::find("conductor")?;
    let frames_per_s_per_arm = retarget_throughput(conductor.model.clone(), None, runs)?;
    let within_servos = retarget_throughput(conductor.model, conductor.servos.as_ref(), runs)?;
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/robots");
    let mut other_robots = Vec::new();
    for (label, robot) in [
        ("robotis-op3 (bundled)", "robotis-op3".to_string()),
        (
            "Unitree G1 (MJCF)",
            shared.join("unitree_g1/g1.xml").display().to_string(),
        ),
        (
            "Unitree G1 (URDF)",
            shared
                .join("unitree_g1_urdf/g1_29dof_rev_1_0.urdf")
                .display()
                .to_string(),
        ),
    ] {
        match conductor_host::robot::find(&robot) {
            Ok(found) => {
                let joints = found
                    .retarget_map()
                    .map_or(0, |m| m.map.fewest_arm_joints());
                other_robots.push((
                    label.to_string(),
                    joints,
                    retarget_throughput(found.model, None, runs)?,
                ));
            }
            Err(e) => eprintln!("{label}: not measured ({e})"),
        }
    }
    Ok(IkBench {
        solves: vec![
            Comparison {
                task: format!("IK solve, 3-joint arm ({SOLVES} targets)"),
                ours: per_solve(ours),
                reference_name: "ikpy 4.2.1".into(),
                reference: ikpy_timing,
            },
            Comparison {
                task: format!("IK solve, 3-joint arm ({SOLVES} targets)"),
                ours: per_solve(ours),
                reference_name: "k 0.32.0".into(),
                reference: k_timing,
            },
        ],
        success: successes as f64 / SOLVES as f64,
        reference_success: vec![ikpy_success, k_success],
        frames_per_s_per_arm,
        within_servos,
        other_robots,
    })
}

/// Runs one reference side; it prints its timing and success rate as JSON on stdout.
fn run_reference(mut command: Command, name: &str) -> (Result<Timing, String>, Option<f64>) {
    let result = command
        .output()
        .map_err(|e| format!("cannot run {:?}: {e}", command.get_program()))
        .and_then(|out| {
            if out.status.success() {
                serde_json::from_slice::<serde_json::Value>(&out.stdout).map_err(|e| e.to_string())
            } else {
                let stderr = String::from_utf8_lossy(&out.stderr);
                Err(format!(
                    "{name}: {}",
                    stderr.lines().last().unwrap_or("failed")
                ))
            }
        });
    match result {
        Ok(v) => (
            Ok(Timing {
                best_s: v["best_s"].as_f64().unwrap_or(f64::NAN),
                median_s: v["median_s"].as_f64().unwrap_or(f64::NAN),
                runs: 1,
            }),
            v["success"].as_f64(),
        ),
        Err(e) => (Err(e), None),
    }
}

/// A conductor beating 2 Hz strokes with both arms, for the throughput run.
fn strokes(frames: usize) -> Vec<KeypointFrame> {
    (0..frames)
        .map(|t| {
            let phase = t as f32 / 30.0 * std::f32::consts::TAU * 2.0;
            let mut f = KeypointFrame {
                xy: [[0.5, 0.4]; 13],
            };
            f.xy[Joint::Nose.index()] = [0.5, 0.38];
            f.xy[Joint::LeftEar.index()] = [0.55, 0.36];
            f.xy[Joint::RightEar.index()] = [0.45, 0.36];
            f.xy[Joint::RightShoulder.index()] = [0.4, 0.5];
            f.xy[Joint::LeftShoulder.index()] = [0.6, 0.5];
            f.xy[Joint::RightElbow.index()] = [0.33, 0.6 + 0.03 * phase.sin()];
            f.xy[Joint::LeftElbow.index()] = [0.67, 0.6 + 0.03 * phase.sin()];
            f.xy[Joint::RightWrist.index()] = [0.3, 0.55 + 0.08 * phase.sin()];
            f.xy[Joint::LeftWrist.index()] = [0.7, 0.55 + 0.08 * phase.sin()];
            f
        })
        .collect()
}

/// Frames per second and per arm; within the servos' bounds where `servos` is given (as
/// `conduct` retargets).
fn retarget_throughput(
    model: RobotModel,
    servos: Option<&ServoMap>,
    runs: usize,
) -> anyhow::Result<f64> {
    let frames = strokes(FRAMES);
    let bounds = servos.map(|s| s.motion_limits(&model));
    let mut retargeter = Retargeter::new(model, Method::BoneDirection)?;
    let mut q = vec![0.0; retargeter.model().dof()];
    let timing = time_runs(runs, || {
        if let Some(bounds) = &bounds {
            retargeter.bound_motion(bounds.clone());
        }
        for frame in &frames {
            retargeter.retarget_within(frame, 1.0 / 30.0, &mut q);
        }
    });
    Ok(2.0 * FRAMES as f64 / timing.best_s)
}

/// The URDF and the references, from the source tree.
pub fn default_paths() -> IkReferences {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    IkReferences {
        urdf: root.join("../models/robots/conductor-3dof.urdf"),
        ikpy_script: root.join("bench").join("ik_reference.py"),
        k_manifest: root.join("bench").join("k_reference").join("Cargo.toml"),
        k_target_dir: root.join("../target/k_reference"),
    }
}

/// Formats the figures.
pub fn report(bench: &IkBench) -> String {
    let us = |t: &Timing| format!("{:.1} µs", t.best_s * 1e6);
    let mut out = String::new();
    if let Some(first) = bench.solves.first() {
        out.push_str(&format!(
            "{} (mean per solve): ours {}, success within 1 mm {:.1} %\n",
            first.task,
            us(&first.ours),
            bench.success * 100.0
        ));
    }
    for (solve, success) in bench.solves.iter().zip(&bench.reference_success) {
        let line = match &solve.reference {
            Ok(t) => format!(
                "{}, success {}, speed-up {:.1}×",
                us(t),
                success.map_or_else(|| "—".to_string(), |s| format!("{:.1} %", s * 100.0)),
                solve.speedup().unwrap_or(f64::NAN)
            ),
            Err(e) => format!("not measured ({e})"),
        };
        out.push_str(&format!("  {}: {line}\n", solve.reference_name));
    }
    out.push_str(&format!(
        "retargeting (bone-direction, both arms and the head): {:.0} frames/s per arm (goal ≥ 100 000)\n",
        bench.frames_per_s_per_arm
    ));
    out.push_str(&format!(
        "  within the servos' bounds (as conduct): {:.0} frames/s per arm\n",
        bench.within_servos
    ));
    for (robot, joints, rate) in &bench.other_robots {
        out.push_str(&format!(
            "  {robot}, arms of {joints} joints: {rate:.0} frames/s per arm\n"
        ));
    }
    out
}
