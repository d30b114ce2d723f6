//! The simulator's physics against MuJoCo 3.17.0 on the same MJCF (feature `mujoco`; run
//! `tools/mujoco-setup.sh` once). MuJoCo's contacts and its own actuators are switched off: the
//! simulator models neither; the joint torques come from outside, the same on both sides.

#![cfg(feature = "mujoco")]

use std::path::{Path, PathBuf};

use conductor_sim::{ArmDynamics, Mount, Simulation, VirtualBus, VirtualServo};
use firmware_shared::dynamixel::control_table::{Model, address};
use firmware_shared::dynamixel::units::Ticks;
use mujoco_rs::prelude::*;

fn robot_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/robots/conductor.xml")
}

/// MuJoCo's model of `xml`, with contacts and MJCF actuators off.
fn mujoco(xml: &str) -> MjModel {
    let mut model = MjModel::from_xml_string(xml).expect("MuJoCo loads it");
    model.opt_mut().disableflags |=
        MjtDisableBit::mjDSBL_CONTACT as i32 | MjtDisableBit::mjDSBL_ACTUATION as i32;
    model
}

fn ours(xml: &str) -> ArmDynamics {
    let model = conductor_kinematics::mjcf::parse(xml, Path::new("test.xml")).expect("parses");
    ArmDynamics::new(model).expect("simulable")
}

/// Runs both from `q0` at rest for `steps` steps with joint torques `torque(t, joint)`;
/// returns both joint trajectories, one row per step.
fn torque_driven(
    xml: &str,
    q0: &[f64],
    steps: usize,
    torque: impl Fn(f64, usize) -> f64,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut arm = ours(xml);
    let n = arm.model().dof();
    arm.set_state(q0, &vec![0.0; n]).expect("state");
    let model = mujoco(xml);
    let mut data = MjData::new(&model);
    data.qpos_mut().copy_from_slice(q0);
    let h = arm.timestep_s();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut tau = vec![0.0; n];
    for k in 0..steps {
        let t = k as f64 * h;
        for (i, v) in tau.iter_mut().enumerate() {
            *v = torque(t, i);
        }
        arm.step(&tau).expect("finite");
        data.qfrc_applied_mut().copy_from_slice(&tau);
        data.step();
        a.push(arm.positions_rad().to_vec());
        b.push(data.qpos().to_vec());
    }
    (a, b)
}

/// Root mean square and largest joint-angle difference, degrees (printed under `label`).
fn difference_deg(label: &str, a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, f64) {
    let (mut sum, mut count, mut worst) = (0.0, 0usize, 0.0f64);
    for (ra, rb) in a.iter().zip(b) {
        for (x, y) in ra.iter().zip(rb) {
            let d = (x - y).to_degrees();
            sum += d * d;
            count += 1;
            worst = worst.max(d.abs());
        }
    }
    let rms = (sum / count as f64).sqrt();
    eprintln!(
        "{label}: rms {rms:.1e}°, worst {worst:.1e}° over {} steps",
        a.len()
    );
    (rms, worst)
}

const PENDULUM: &str = r#"<mujoco><compiler angle="radian"/><option timestep="0.001"/>
  <worldbody><body name="bob" pos="0 0 1">
    <joint name="swing" axis="0 1 0"/>
    <inertial pos="0 0 -0.3" mass="0.7" diaginertia="2e-3 2e-3 1e-4"/>
  </body></worldbody></mujoco>"#;

const DOUBLE_PENDULUM: &str = r#"<mujoco><compiler angle="radian"/><option timestep="0.001"/>
  <worldbody><body name="upper" pos="0 0 1">
    <joint name="shoulder" axis="0 1 0" damping="0.01"/>
    <inertial pos="0 0 -0.15" mass="0.4" diaginertia="8e-4 8e-4 5e-5"/>
    <body name="lower" pos="0 0 -0.3">
      <joint name="elbow" axis="1 0 1" armature="0.001"/>
      <inertial pos="0.02 0 -0.12" mass="0.25" diaginertia="4e-4 3.8e-4 4e-5"/>
    </body>
  </body></worldbody></mujoco>"#;

#[test]
fn a_pendulum_swings_as_in_mujoco() {
    let (a, b) = torque_driven(PENDULUM, &[1.2], 5000, |_, _| 0.0);
    let (_, worst) = difference_deg("pendulum", &a, &b);
    assert!(worst < 1e-6, "{worst}°");
}

#[test]
fn a_double_pendulum_falls_as_in_mujoco() {
    // Released from horizontal with a skewed elbow axis: free fall of a chain, 3 s.
    let (a, b) = torque_driven(
        DOUBLE_PENDULUM,
        &[std::f64::consts::FRAC_PI_2, 0.4],
        3000,
        |_, _| 0.0,
    );
    let (rms, worst) = difference_deg("double pendulum", &a, &b);
    assert!(worst < 1e-3, "rms {rms}°, worst {worst}°");
}

#[test]
fn the_robot_falls_limp_onto_its_limits_as_in_mujoco() {
    // Torque off: gravity, damping, dry friction and the joint limits, 3 s.
    let xml = std::fs::read_to_string(robot_path()).expect("bundled robot");
    let q0 = [1.2, 0.8, 0.3, 1.0, 1.2, 0.8, -0.3, 1.0, 0.5, -0.4];
    let (a, b) = torque_driven(&xml, &q0, 3000, |_, _| 0.0);
    let (rms, worst) = difference_deg("limp robot", &a, &b);
    assert!(rms < 0.01 && worst < 0.05, "rms {rms}°, worst {worst}°");
}

#[test]
fn the_same_joint_torques_give_the_same_motion_for_ten_seconds() {
    let xml = std::fs::read_to_string(robot_path()).expect("bundled robot");
    let q0 = [0.8, 0.4, 0.0, 0.9, 0.8, 0.4, 0.0, 0.9, 0.0, 0.0];
    // Conducting-like torques: gravity support plus beats at 1–2 Hz.
    let (a, b) = torque_driven(&xml, &q0, 10_000, |t, i| {
        let beat = (std::f64::consts::TAU * (1.0 + 0.1 * i as f64) * t).sin();
        [0.35, 0.1, 0.02, 0.12][i % 4] * 0.6 + 0.25 * beat
    });
    let (rms, worst) = difference_deg("joint torques", &a, &b);
    assert!(rms <= 0.5, "rms {rms}° (worst {worst}°)");
    assert!(rms < 1e-3, "agreement lost: rms {rms}°, worst {worst}°");
}

/// The bundled robot's ten servos, one per joint, servo angle = joint angle.
fn servos_and_mounts(arm: &ArmDynamics) -> (Vec<VirtualServo>, Vec<Mount>) {
    let model = Model::by_name("XM430-W210").expect("known");
    (0..arm.model().dof())
        .map(|joint| {
            let id = joint as u8 + 1;
            let mut servo = VirtualServo::new(model, id, Ticks(2048));
            servo.place(arm.positions_rad()[joint]);
            servo
                .write(address::PROFILE_VELOCITY, &200u32.to_le_bytes())
                .expect("ok");
            servo
                .write(address::PROFILE_ACCELERATION, &100u32.to_le_bytes())
                .expect("ok");
            servo.write(address::TORQUE_ENABLE, &[1]).expect("ok");
            let mount = Mount {
                servo_id: id,
                joint,
                offset_rad: 0.0,
                direction: 1.0,
            };
            (servo, mount)
        })
        .unzip()
}

/// A conductor's beat on every joint at 60 BPM, within the ranges, as goal ticks.
fn goals(t: f64, q_mid: &[f64]) -> Vec<i32> {
    q_mid
        .iter()
        .enumerate()
        .map(|(i, mid)| {
            let swing =
                [0.5, 0.25, 0.2, 0.4][i % 4] * (std::f64::consts::TAU * t + 0.3 * i as f64).sin();
            Ticks::from_rad((mid + swing) as f32).0
        })
        .collect()
}

#[test]
fn the_same_servo_commands_give_the_same_motion_for_ten_seconds() {
    let xml = std::fs::read_to_string(robot_path()).expect("bundled robot");
    let q_mid = [1.0, 0.6, 0.0, 1.0, 1.0, 0.6, 0.0, 1.0, 0.0, 0.1];
    let mut arm = ours(&xml);
    let n = arm.model().dof();
    arm.set_state(&q_mid, &vec![0.0; n]).expect("state");
    let (servos, mounts) = servos_and_mounts(&arm);
    let mut twin = servos.clone();
    let mut sim = Simulation::with_arm(VirtualBus::new(servos), arm, &mounts).expect("mounted");
    let model = mujoco(&xml);
    let mut data = MjData::new(&model);
    data.qpos_mut().copy_from_slice(&q_mid);
    let h = sim.timestep_s();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut tau = vec![0.0; n];
    for k in 0..10_000 {
        let t = k as f64 * h;
        // The host's 100 Hz control loop: one goal per joint every 10 ms, to both.
        if k % 10 == 0 {
            for (joint, goal) in goals(t, &q_mid).into_iter().enumerate() {
                let bytes = goal.to_le_bytes();
                let id = joint as u8 + 1;
                sim.bus_mut()
                    .servo_mut(id)
                    .expect("present")
                    .write(address::GOAL_POSITION, &bytes)
                    .expect("within limits");
                twin[joint]
                    .write(address::GOAL_POSITION, &bytes)
                    .expect("within limits");
            }
        }
        sim.step().expect("finite");
        let (q, qd) = (data.qpos().to_vec(), data.qvel().to_vec());
        for (joint, servo) in twin.iter_mut().enumerate() {
            tau[joint] = servo.actuate(q[joint], qd[joint], h);
        }
        data.qfrc_applied_mut().copy_from_slice(&tau);
        data.step();
        a.push(sim.arm().expect("arm").positions_rad().to_vec());
        b.push(data.qpos().to_vec());
    }
    let (rms, worst) = difference_deg("servo commands", &a, &b);
    assert!(rms <= 0.5, "rms {rms}° (worst {worst}°)");
    // Measured 1e-3° here: far inside the goal, so a regression shows long before it fails it.
    assert!(rms < 0.05, "agreement lost: rms {rms}°, worst {worst}°");
    // The arm did conduct: the right elbow swung through most of its beat.
    let elbow: Vec<f64> = a.iter().map(|row| row[3]).collect();
    let swing = elbow.iter().fold(f64::MIN, |m, &v| m.max(v))
        - elbow.iter().fold(f64::MAX, |m, &v| m.min(v));
    assert!(swing > 0.5, "elbow swing {swing} rad");
}
