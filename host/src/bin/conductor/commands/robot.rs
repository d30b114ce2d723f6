//! `conductor retarget` and `conductor robot …`.

use anyhow::{Context, Result, bail};

use conductor_host::robot;
use conductor_host::runtime::timeline::KeypointTimeline;
use conductor_host::servo::{MAX_JOINTS, ServoMap};
use conductor_kinematics::RobotModel;
use conductor_kinematics::retarget::{Retargeter, metrics};
use conductor_models::contract::MOTION_FRAME_HZ;
use conductor_models::npy;
use firmware_shared::safety::{LimiterMode, SafetyLimiter};
use firmware_shared::{KEYPOINT_COUNT, KeypointFrame};

use crate::cli::{RetargetArgs, RobotCommand};

pub fn retarget(args: RetargetArgs) -> Result<()> {
    let robot = robot::find_with_map(&args.robot, args.map.as_deref())?;
    let chosen = robot.retarget_map()?;
    let motion = npy::read_f32(&args.motion)?
        .expect_shape(&args.motion, &[None, Some(KEYPOINT_COUNT as u64), Some(2)])?;
    let frames: Vec<KeypointFrame> = motion
        .values
        .chunks_exact(2 * KEYPOINT_COUNT)
        .filter_map(KeypointFrame::from_flat)
        .collect();
    if frames.is_empty() {
        bail!("{}: no keypoint frames", args.motion.display());
    }
    if !(args.rate_hz.is_finite() && (1.0..=1000.0).contains(&args.rate_hz)) {
        bail!("--rate-hz {}: between 1 and 1000 Hz", args.rate_hz);
    }
    let rate_hz = args.rate_hz;
    if !(args.smoothing_s.is_finite() && (0.0..=0.5).contains(&args.smoothing_s)) {
        bail!("--smoothing-s {}: between 0 and 0.5 s", args.smoothing_s);
    }
    let frames = if rate_hz == f64::from(MOTION_FRAME_HZ) && args.smoothing_s == 0.0 {
        frames
    } else {
        resampled(&frames, rate_hz, args.smoothing_s)
    };
    let method = args.method.method();
    let model = robot.model.clone();
    let servos = robot.servos.as_ref();
    let new_retargeter = || Retargeter::with_map(robot.model.clone(), &chosen.map, method);
    let mut retargeter = new_retargeter()?;
    if args.within_servos {
        let Some(servos) = servos else {
            bail!(
                "{} has no servo map to bound the motion by (write one with `conductor robot servos`)",
                robot.origin
            );
        };
        retargeter.bound_motion(servos.motion_limits(&model));
    }
    let (q, report) = metrics::retarget_and_measure(&mut retargeter, &frames, rate_hz);
    // Beside a bounded motion, the unbounded one it was planned from: what the bounds cost.
    let unbounded = args
        .within_servos
        .then(|| {
            let mut free = new_retargeter()?;
            anyhow::Ok(metrics::retarget_and_measure(&mut free, &frames, rate_hz))
        })
        .transpose()?;
    let limited =
        servos.and_then(|servos| limiter_replay(servos, &model, retargeter.rest(), &q, rate_hz));
    let dof = model.dof();
    // The solver clamps every step; check once more before anything is written.
    for (t, row) in q.chunks_exact(dof).enumerate() {
        for (hinge, v) in model.hinges.iter().zip(row) {
            if !v.is_finite()
                || hinge
                    .range_rad
                    .is_some_and(|(low, high)| *v < low - 1e-9 || *v > high + 1e-9)
            {
                bail!(
                    "frame {t}: joint {} at {v} rad is outside its range; nothing written",
                    hinge.name
                );
            }
        }
    }
    let values: Vec<f32> = q.iter().map(|&v| v as f32).collect();
    npy::write_f32(&args.output, &[frames.len() as u64, dof as u64], &values)?;
    let names_path = args.output.with_extension("json");
    let names = serde_json::json!({
        "robot": robot.origin,
        "method": method.name(),
        "rate_hz": rate_hz,
        "unit": "rad",
        "joints": model.joint_names().collect::<Vec<_>>(),
    });
    std::fs::write(&names_path, serde_json::to_string_pretty(&names)?)
        .with_context(|| format!("writing {}", names_path.display()))?;
    if let Some(path) = &args.report {
        let joints: Vec<_> = report
            .joints
            .iter()
            .map(|(name, speed, limit, accel)| {
                serde_json::json!({
                    "joint": name,
                    "peak_speed_rad_s": speed,
                    "speed_limit_rad_s": if limit.is_finite() { Some(limit) } else { None },
                    "peak_speed_over_limit": if limit.is_finite() { Some(speed / limit) } else { None },
                    "peak_acceleration_rad_s2": accel,
                })
            })
            .collect();
        let json = serde_json::json!({
            "robot": robot.origin,
            "map": chosen.origin,
            "method": method.name(),
            "method_on_arms": method.on_arms(&chosen.map),
            "frames": report.frames,
            "unreachable_frames": report.unreachable_frames,
            "held_frames": report.held_frames,
            "reprojection_error": report.reprojection_error,
            "bone_direction_error_deg": report.bone_direction_error_deg,
            "fraction_at_limit": report.fraction_at_limit,
            "ictus_matched": report.ictus_matched.0,
            "ictus_total": report.ictus_matched.1,
            "ictus_offset_s": report.ictus_offset_s,
            "joints": joints,
            "rate_hz": rate_hz,
            "within_servos": args.within_servos,
            "bounded_frames": report.bounded_frames,
            "servo_limiter": limited.as_ref().map(|l| serde_json::json!({
                "mode": format!("{:?}", l.mode),
                "cycles": l.cycles,
                "limited_cycles": l.limited,
                "limited_fraction": l.limited as f64 / l.cycles.max(1) as f64,
            })),
            "unbounded": unbounded.as_ref().map(|(q_free, free)| {
                let shift =
                    metrics::ictus_shift(&free.wrist_height_m, &report.wrist_height_m, rate_hz);
                serde_json::json!({
                    "reprojection_error": free.reprojection_error,
                    "bone_direction_error_deg": free.bone_direction_error_deg,
                    "limited_cycles": servos
                        .and_then(|s| limiter_replay(s, &model, retargeter.rest(), q_free, rate_hz))
                        .map(|l| l.limited),
                    "ictus_kept": shift.matched,
                    "ictus_total": shift.total,
                    "ictus_shift_median_s": shift.median_s,
                    "ictus_shift_max_s": shift.largest_s,
                    "ictus_moved_beyond_one_frame": shift.beyond_one_frame,
                })
            }),
        });
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(l) = &limited {
        eprintln!(
            "at {rate_hz} Hz the servos' limiter would hold back {} of {} cycles{}",
            l.limited,
            l.cycles,
            if args.within_servos {
                format!(
                    " (the bounds held back some joint in {} frames)",
                    report.bounded_frames
                )
            } else {
                String::new()
            }
        );
    }
    eprintln!(
        "{} frames → {} ({} joints of {}, {}); unreachable in {} frames, reprojection error {:.4}, bone directions {:.1}° off",
        frames.len(),
        args.output.display(),
        dof,
        robot.origin,
        method.name(),
        report.unreachable_frames,
        report.reprojection_error,
        report.bone_direction_error_deg
    );
    Ok(())
}

/// `frames` (30 Hz) sampled at `to_hz` as the control loop samples them: smoothed by a centred
/// Gaussian of `smoothing_s` and interpolated by its keypoint timeline.
fn resampled(frames: &[KeypointFrame], to_hz: f64, smoothing_s: f64) -> Vec<KeypointFrame> {
    let mut timeline = KeypointTimeline::with_smoothing(smoothing_s);
    for (index, frame) in frames.iter().enumerate() {
        let mut values = [0.0f32; 2 * KEYPOINT_COUNT];
        for (v, x) in values.iter_mut().zip(frame.xy.iter().flatten()) {
            *v = *x;
        }
        timeline.push(index, values);
    }
    let duration_s = (frames.len() - 1) as f64 / f64::from(MOTION_FRAME_HZ);
    let count = (duration_s * to_hz + 1e-9).floor() as usize + 1;
    let mut values = [0.0f32; 2 * KEYPOINT_COUNT];
    (0..count)
        .filter_map(|k| {
            timeline.sample(k as f64 / to_hz, &mut values)?;
            KeypointFrame::from_flat(&values)
        })
        .collect()
}

/// The limiter's work on a motion.
struct Replay {
    mode: LimiterMode,
    cycles: usize,
    /// Cycles in which its speed or acceleration bound held some joint back.
    limited: usize,
}

/// `q` (frames × the model's joints, at `rate_hz`) through the servos' own limiter, as
/// `conduct` commands it, from `rest` (the pose the retargeter starts from, still); `None`
/// where the limiter refuses the map or a step.
fn limiter_replay(
    servos: &ServoMap,
    model: &RobotModel,
    rest: &[f64],
    q: &[f64],
    rate_hz: f64,
) -> Option<Replay> {
    let dof = model.dof();
    let hinges: Vec<Option<usize>> = servos
        .joints()
        .iter()
        .map(|j| model.hinge_index(&j.name))
        .collect();
    let mode = servos.config.limiter.mode();
    let mut replay = Replay {
        mode,
        cycles: 0,
        limited: 0,
    };
    let mut limiter = SafetyLimiter::<MAX_JOINTS>::new(&servos.limits, mode).ok()?;
    let targets = |row: &[f64]| -> Vec<f32> {
        hinges
            .iter()
            .zip(&servos.limits)
            .map(|(h, l)| h.map_or(0.5 * (l.min_rad + l.max_rad), |h| row[h] as f32))
            .collect()
    };
    let start: Vec<f32> = targets(rest)
        .iter()
        .zip(&servos.limits)
        .map(|(&t, l)| l.clamp_position(t))
        .collect();
    limiter.start(&start).ok()?;
    let mut commands = vec![0.0f32; start.len()];
    for row in q.chunks_exact(dof) {
        let report = limiter
            .limit(&targets(row), (1.0 / rate_hz) as f32, &mut commands)
            .ok()?;
        replay.cycles += 1;
        replay.limited += usize::from(report.motion_limited > 0);
    }
    Some(replay)
}

/// Writes `text` to `output`, or prints it.
fn write_or_print(output: Option<&std::path::Path>, text: &str) -> Result<()> {
    match output {
        Some(path) => {
            std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
            eprintln!("→ {}", path.display());
        }
        None => say_raw!("{text}"),
    }
    Ok(())
}

pub fn robot(command: RobotCommand) -> Result<()> {
    match command {
        RobotCommand::List => {
            for r in &robot::BUNDLED {
                say!("{:<16} {}", r.name, r.description);
            }
            Ok(())
        }
        RobotCommand::Map { robot, output } => {
            let robot = robot::find_description(&robot)?;
            let chosen = robot.retarget_map()?;
            eprintln!("retarget map of {} ({}):", robot.model.name, chosen.origin);
            for reason in &chosen.reasons {
                eprintln!("  {reason}");
            }
            let method = conductor_kinematics::retarget::Method::BoneDirection.on_arms(&chosen.map);
            eprintln!("  method: {method}");
            let header = format!(
                "Retarget map of {} ({}), {}.\nconductor reads NAME.map.toml beside NAME.xml or NAME.urdf, or --map FILE.\nPoints: a site or body name (`at`) and an offset in its frame (m); joints: what each arm's IK moves.",
                robot.model.name, robot.origin, chosen.origin,
            );
            let text = chosen.map.to_toml(&header);
            write_or_print(output.as_deref(), &text)
        }
        RobotCommand::Servos {
            robot,
            all,
            servo,
            output,
        } => {
            let robot = robot::find_description(&robot)?;
            let model = firmware_shared::dynamixel::control_table::Model::by_name(&servo)
                .with_context(|| {
                    format!(
                        "unknown servo model {servo:?} (known: {})",
                        conductor_host::servo::known_models()
                    )
                })?;
            // The joints conducting moves: the arms' and the head's of the retarget map.
            let (arm_joints, head_joints) = match robot.retarget_map() {
                Ok(chosen) => chosen.map.joint_indices(&robot.model)?,
                Err(e) if all => {
                    eprintln!("note: {e}");
                    (Vec::new(), Vec::new())
                }
                Err(e) => return Err(e).context("give --all to put servos on every joint"),
            };
            let servoed: Vec<usize> = if all {
                (0..robot.model.dof()).collect()
            } else {
                arm_joints.iter().chain(&head_joints).copied().collect()
            };
            let generated = robot::starting_servo_map(&robot.model, &servoed, &arm_joints, model)?;
            for note in &generated.notes {
                eprintln!("check: {note}");
            }
            let header = format!(
                "Starting servo map of {} ({}): {} × {}, IDs in tree order{}.\nFormat: host/src/servo/config.rs. Check IDs, directions, offsets and ranges against the real robot before torque goes on.",
                robot.model.name,
                robot.origin,
                servoed.len(),
                model.name,
                if all {
                    ""
                } else {
                    "; the arms and the head (the simulator locks the other joints)"
                }
            );
            let text = generated.to_toml(&header);
            write_or_print(output.as_deref(), &text)
        }
        RobotCommand::Show { robot } => {
            let robot = robot::find(&robot)?;
            let model = &robot.model;
            say!(
                "{} ({}): {} joints, {:.2} kg",
                model.name,
                robot.origin,
                model.dof(),
                model.mass_kg()
            );
            if let Some(base) = &model.floating_base {
                say!("base: the free joint of {base} is welded where the description puts it");
            }
            match robot.retarget_map() {
                Ok(chosen) => {
                    let map = &chosen.map;
                    say!("retarget map ({}):", chosen.origin);
                    say!("  right arm: {}", map.right.joints.join(", "));
                    say!("  left arm: {}", map.left.joints.join(", "));
                    let head = [&map.head.pan, &map.head.tilt]
                        .into_iter()
                        .flatten()
                        .cloned()
                        .collect::<Vec<_>>();
                    say!(
                        "  head: {}",
                        if head.is_empty() {
                            "none".into()
                        } else {
                            head.join(", ")
                        }
                    );
                }
                Err(e) => say!("retarget map: none ({e})"),
            }
            say!("\nbodies:");
            for (i, body) in model.bodies.iter().enumerate() {
                let depth = std::iter::successors(body.parent, |&p| model.bodies[p].parent).count();
                let joint = body
                    .hinge
                    .map_or_else(String::new, |h| format!("  ← {}", model.hinges[h].name));
                let t = body.pose_in_parent.translation.vector;
                say!(
                    "{:>3} {}{} at ({:.3}, {:.3}, {:.3}){joint}",
                    i,
                    "  ".repeat(depth),
                    body.name,
                    t.x,
                    t.y,
                    t.z
                );
            }
            say!(
                "\njoints:                 axis                  range (deg)        speed (deg/s)  torque (N·m)"
            );
            for h in &model.hinges {
                let a = h.axis;
                let range = h.range_rad.map_or_else(
                    || "unlimited".to_string(),
                    |(l, u)| format!("{:7.1} … {:6.1}", l.to_degrees(), u.to_degrees()),
                );
                let speed = h
                    .max_velocity_rad_s
                    .map_or_else(|| "—".to_string(), |v| format!("{:.0}", v.to_degrees()));
                let torque = h
                    .max_torque_nm
                    .map_or_else(|| "—".to_string(), |t| format!("{t:.1}"));
                say!(
                    "{:<24} ({:5.2}, {:5.2}, {:5.2})   {:<18} {:>8}       {:>6}",
                    h.name,
                    a.x,
                    a.y,
                    a.z,
                    range,
                    speed,
                    torque
                );
            }
            match &robot.servos {
                None => say!(
                    "\nno servo map (put NAME.servos.toml beside the description; \
                     `conductor robot servos FILE` writes a starting one)"
                ),
                Some(map) => {
                    say!(
                        "\nservos ({} baud, limiter {:?}):",
                        map.config.baud,
                        map.config.limiter.mode
                    );
                    for (j, joint) in map.joints().iter().enumerate() {
                        let (low, high) = map.tick_range(j);
                        say!(
                            "{:<24} ID {:>3}  {:<11} offset {:6.1}°  direction {:+}  ticks {}–{}",
                            joint.name,
                            joint.id,
                            joint.model,
                            joint.offset_deg,
                            joint.direction,
                            low.0,
                            high.0
                        );
                    }
                }
            }
            Ok(())
        }
    }
}
