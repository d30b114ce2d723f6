//! `conductor bench --sim`: simulated seconds per wall second of the default robot at its 1 kHz
//! physics rate (ten servo models driving the rigid-body dynamics, goals at 100 Hz), beside
//! MuJoCo stepping the same MJCF with its own position actuators (`host/bench/sim_reference.py`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use firmware_shared::dynamixel::control_table::address;

use super::{Comparison, Timing, run_reference, time_runs};
use conductor_host::robot;
use conductor_host::robot::simulated::simulate;

/// Simulated seconds per run.
pub const SIMULATED_S: f64 = 10.0;

/// The beat every joint follows: mid-range plus a 60 BPM swing (rad), as the reference's.
pub fn beat(joint: usize, t_s: f64) -> f64 {
    let mid = [1.0, 0.6, 0.0, 1.0, 1.0, 0.6, 0.0, 1.0, 0.0, 0.1];
    let amplitude = [0.5, 0.25, 0.2, 0.4];
    mid[joint % mid.len()]
        + amplitude[joint % 4] * (std::f64::consts::TAU * t_s + 0.3 * joint as f64).sin()
}

/// Runs the benchmark; `python` runs the MuJoCo reference.
pub fn run(python: &str, runs: usize) -> anyhow::Result<Comparison> {
    let robot = robot::find("conductor")?;
    let map = robot
        .servos
        .clone()
        .context("the bundled robot has a servo map")?;
    let base = simulate(&robot)?;
    let steps_per_control = 10;
    let mut failure = None;
    let ours = time_runs(runs, || {
        let mut sim = base.clone();
        for servo in sim.bus_mut().servos_mut() {
            let _ = servo.write(address::TORQUE_ENABLE, &[1]);
        }
        let h = sim.timestep_s();
        let steps = (SIMULATED_S / h).round() as usize;
        for k in 0..steps {
            if k % steps_per_control == 0 {
                let t = k as f64 * h;
                for (index, joint) in map.joints().iter().enumerate() {
                    let angle = beat(index, t) as f32;
                    let ticks = map.to_ticks(index, angle).0.clamp(0, 4095);
                    if let Some(servo) = sim.bus_mut().servo_mut(joint.id) {
                        let _ = servo.write(address::GOAL_POSITION, &ticks.to_le_bytes());
                    }
                }
            }
            if let Err(e) = sim.step() {
                failure.get_or_insert(e);
                break;
            }
        }
    });
    if let Some(e) = failure {
        return Err(e.into());
    }
    let (mjcf, script) = default_paths();
    let mjcf = mjcf.to_string_lossy();
    let reference = run_reference(&script, python, &[&mjcf, &SIMULATED_S.to_string()])
        .map_err(|e| format!("MuJoCo: {e}"));
    Ok(Comparison {
        task: format!("{SIMULATED_S} s of the default robot at 1 kHz (10 servos + dynamics)"),
        ours,
        reference_name: "MuJoCo 3.17.0 (mj_step, position actuators)".into(),
        reference,
    })
}

/// The bundled MJCF and the reference script, from the source tree.
pub fn default_paths() -> (PathBuf, PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    (
        root.join("../models/robots/conductor.xml"),
        root.join("bench/sim_reference.py"),
    )
}

/// Formats the figures: simulated seconds per wall second, and the ratio.
pub fn report(c: &Comparison) -> String {
    let speed = |t: &Timing| SIMULATED_S / t.best_s;
    let mut out = format!(
        "{}: ours {:.0}× real time (best {:.3} s, median {:.3} s; goal ≥ 100×)\n",
        c.task,
        speed(&c.ours),
        c.ours.best_s,
        c.ours.median_s
    );
    match &c.reference {
        Ok(t) => out.push_str(&format!(
            "  {}: {:.0}× real time ({:.3} s); ours / MuJoCo {:.2}×\n",
            c.reference_name,
            speed(t),
            t.best_s,
            t.best_s / c.ours.best_s
        )),
        Err(e) => out.push_str(&format!("  {}: not measured ({e})\n", c.reference_name)),
    }
    out
}
