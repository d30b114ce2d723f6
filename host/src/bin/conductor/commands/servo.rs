//! `conductor servos …`: thin commands over [`conductor_host::servo`].

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use conductor_host::robot;
use conductor_host::servo::{DynamixelBus, ServoChain, ServoMap, ServoState, scan};
use firmware_shared::safety::LimiterMode;

use crate::cli::{RobotArgs, ServosCommand, TorqueState};

/// Control period of `servos move`, s.
const MOVE_PERIOD_S: f32 = 0.01;

pub fn run(command: ServosCommand) -> Result<()> {
    match command {
        ServosCommand::Ports => ports(),
        ServosCommand::Scan { port, baud } => {
            let mut bus = DynamixelBus::open(&port, baud.first().copied().unwrap_or(57_600))?;
            let found = scan::scan(&mut bus, &baud)?;
            if found.is_empty() {
                say!("no servo answered on {}", port.display());
            }
            for servo in found {
                say!(
                    "{:>8} baud  ID {:>3}  {:<12} firmware {}{}",
                    servo.baud,
                    servo.id,
                    servo.model_name(),
                    servo.reply.firmware,
                    if servo.reply.alert {
                        "  (hardware error)"
                    } else {
                        ""
                    }
                );
            }
            Ok(())
        }
        ServosCommand::Info(robot) => info(&robot),
        ServosCommand::Move {
            robot,
            joint,
            angle_deg,
            timeout_s,
            keep_torque,
        } => move_joint(&robot, &joint, angle_deg, timeout_s, keep_torque),
        ServosCommand::Torque { robot, state } => {
            let mut chain = connect(&robot)?;
            match state {
                TorqueState::On => {
                    chain.enable_torque()?;
                    chain.keep_torque_on_drop();
                    say!("torque on, holding the present pose");
                }
                TorqueState::Off => {
                    chain.disable_torque()?;
                    say!("torque off");
                }
            }
            Ok(())
        }
        ServosCommand::WriteLimits(robot) => {
            let mut chain = connect(&robot)?;
            chain.write_position_limits()?;
            for (index, joint) in chain.map().joints().iter().enumerate() {
                let (low, high) = chain.map().tick_range(index);
                say!(
                    "{:<20} servo {:>3}: position limits {}–{} ticks",
                    joint.name,
                    joint.id,
                    low.0,
                    high.0
                );
            }
            Ok(())
        }
        ServosCommand::ReturnDelay { robot, us } => {
            let mut chain = connect(&robot)?;
            let written = chain.write_return_delay(us)?;
            for (joint, delay_us) in chain.map().joints().iter().zip(written) {
                say!(
                    "{:<20} servo {:>3}: return delay {delay_us} µs",
                    joint.name,
                    joint.id
                );
            }
            Ok(())
        }
        ServosCommand::Reboot { robot, joint } => {
            let mut chain = connect(&robot)?;
            let index = joint_index(chain.map(), &joint)?;
            chain.reboot(index)?;
            say!("rebooted {joint}");
            Ok(())
        }
    }
}

fn ports() -> Result<()> {
    let ports = scan::serial_ports()?;
    if ports.is_empty() {
        say!("no serial ports found");
    }
    for port in ports {
        let usb = port
            .usb_id
            .map_or_else(String::new, |(v, p)| format!("  [{v:04x}:{p:04x}]"));
        say!("{:<20} {}{usb}", port.path, port.description);
    }
    Ok(())
}

/// The servo map of `--robot`: a servo map file, or a robot (bundled or a description) with one.
fn servo_map(robot: &str) -> Result<ServoMap> {
    let path = std::path::Path::new(robot);
    if path.extension().is_some_and(|e| e == "toml") {
        return Ok(ServoMap::load(path)?);
    }
    robot::find(robot)?.servos.with_context(|| {
        format!("robot {robot} has no servo map (put NAME.servos.toml beside its description)")
    })
}

fn connect(robot: &RobotArgs) -> Result<ServoChain<DynamixelBus>> {
    let map = servo_map(&robot.robot)?;
    let baud = robot.baud.unwrap_or(map.config.baud);
    let bus = DynamixelBus::open(&robot.port, baud)?;
    ServoChain::connect(bus, map).with_context(|| {
        format!(
            "checking the servos of {} on {}",
            robot.robot,
            robot.port.display()
        )
    })
}

fn joint_index(map: &ServoMap, name: &str) -> Result<usize> {
    map.joint_index(name).with_context(|| {
        let names: Vec<&str> = map.joints().iter().map(|j| j.name.as_str()).collect();
        format!(
            "no joint {name:?} in the servo map (joints: {})",
            names.join(", ")
        )
    })
}

fn info(robot: &RobotArgs) -> Result<()> {
    let mut chain = connect(robot)?;
    let mut states = vec![ServoState::default(); chain.map().joints().len()];
    let result = chain.read_state(&mut states);
    say!(
        "{:<20} {:>3} {:<11} {:>9} {:>9} {:>8} {:>6} {:>6}  errors",
        "joint",
        "id",
        "model",
        "pos deg",
        "deg/s",
        "mA",
        "V",
        "°C"
    );
    for ((joint, model), state) in chain
        .map()
        .joints()
        .iter()
        .zip(&chain.map().models)
        .zip(&states)
    {
        let faults: Vec<&str> = state.hardware_error.faults().collect();
        say!(
            "{:<20} {:>3} {:<11} {:>9.2} {:>9.2} {:>8.1} {:>6.1} {:>6.0}  {}",
            joint.name,
            joint.id,
            model.name,
            state.position_rad.to_degrees(),
            state.velocity_rad_s.to_degrees(),
            state.current_ma,
            state.voltage_v,
            state.temperature_c,
            if faults.is_empty() {
                "none".to_string()
            } else {
                faults.join(", ")
            }
        );
    }
    Ok(result?)
}

fn move_joint(
    robot: &RobotArgs,
    joint: &str,
    angle_deg: f32,
    timeout_s: f32,
    keep_torque: bool,
) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .context("installing the Ctrl-C handler")?;
    }
    let mut chain = connect(robot)?;
    let index = joint_index(chain.map(), joint)?;
    let limits = chain.map().limits[index];
    let target = angle_deg.to_radians();
    let reachable = limits.clamp_position(target);
    if reachable != target {
        eprintln!(
            "{joint}: {angle_deg} deg is outside its range [{:.1}, {:.1}] deg; stopping at {:.1}",
            limits.min_rad.to_degrees(),
            limits.max_rad.to_degrees(),
            reachable.to_degrees()
        );
    }
    // Point to point: keep the amplitude, arrive when the bounds allow.
    chain.set_limiter_mode(LimiterMode::Delay);
    let mut targets = chain.enable_torque()?;
    targets[index] = reachable;
    let mut commands = vec![0.0; targets.len()];
    let mut states = vec![ServoState::default(); targets.len()];
    let mut positions = vec![0.0; targets.len()];
    let start = Instant::now();
    let period = Duration::from_secs_f32(MOVE_PERIOD_S);
    let mut next = start;
    let mut step = 0u64;
    loop {
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted: torque off");
        }
        chain.command(&targets, MOVE_PERIOD_S, &mut commands)?;
        // Positions (and, through the alert bit, hardware errors) every cycle; the full state
        // (current, voltage, temperature) at 2 Hz.
        // A servo that missed this read has NaN, which has not arrived: the next read decides.
        chain.read_positions(&mut positions)?;
        if step.is_multiple_of(50) {
            chain.read_state(&mut states)?;
        }
        let arrived = (commands[index] - reachable).abs() < 1e-4
            && (positions[index] - reachable).abs() < 1f32.to_radians();
        if arrived {
            break;
        }
        if start.elapsed().as_secs_f32() > timeout_s {
            bail!(
                "{joint} did not reach {:.1} deg in {timeout_s} s (it is at {:.1} deg); torque off",
                reachable.to_degrees(),
                positions[index].to_degrees()
            );
        }
        step += 1;
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    say!(
        "{joint} at {:.1} deg after {:.2} s",
        positions[index].to_degrees(),
        start.elapsed().as_secs_f32()
    );
    if keep_torque {
        chain.keep_torque_on_drop();
    } else {
        chain.disable_torque()?;
    }
    Ok(())
}
