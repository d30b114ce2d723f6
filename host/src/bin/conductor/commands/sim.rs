//! `conductor sim`: the robot's virtual servos on a pseudo-terminal.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use conductor_host::robot;
use conductor_models::npy;
use conductor_sim::{Observation, PtyServos, Scenario};

use crate::cli::{SimCommand, SimServeArgs};

/// Runs a `conductor sim` subcommand.
pub fn run(command: SimCommand) -> Result<()> {
    match command {
        SimCommand::Serve(args) => serve(&args),
    }
}

/// A fault scenario file, read as written (check it with [`Scenario::validate`]).
fn read_scenario(path: &Path) -> Result<Scenario> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the fault scenario {}", path.display()))?;
    toml::from_str::<Scenario>(&text)
        .with_context(|| format!("{}: not a fault scenario", path.display()))
}

/// Reads a fault scenario and checks its values (rates within 0–1, events with their servo).
pub fn read_checked_scenario(path: &Path) -> Result<Scenario> {
    let scenario = read_scenario(path)?;
    scenario
        .validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(scenario)
}

fn scenario(args: &SimServeArgs) -> Result<Scenario> {
    let mut scenario = match &args.faults {
        Some(path) => read_scenario(path)?,
        None => Scenario::default(),
    };
    let wire = &mut scenario.wire;
    for (flag, field) in [
        (args.crc_error_rate, &mut wire.crc_error_rate),
        (args.corrupt_byte_rate, &mut wire.corrupt_byte_rate),
        (args.drop_rate, &mut wire.drop_rate),
        (args.late_reply_rate, &mut wire.late_reply_rate),
        (args.late_reply_ms, &mut wire.late_reply_ms),
    ] {
        if let Some(value) = flag {
            *field = value;
        }
    }
    if wire.late_reply_rate > 0.0 && wire.late_reply_ms == 0.0 {
        wire.late_reply_ms = 20.0;
    }
    let origin = args.faults.as_deref().map_or_else(
        || "the fault flags".to_string(),
        |p| p.display().to_string(),
    );
    scenario
        .validate()
        .map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
    Ok(scenario)
}

fn serve(args: &SimServeArgs) -> Result<()> {
    if args.baud == 0 {
        bail!("--baud must be positive");
    }
    let robot = robot::find(&args.robot)?;
    let mut sim = robot::simulate(&robot)?;
    sim.set_scenario(&scenario(args)?);
    if args.record.is_some() {
        sim.start_recording();
    }
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .context("installing the Ctrl-C handler")?;
    }
    let servos = PtyServos::serve(sim, Some(args.baud)).context("opening a pseudo-terminal")?;
    say!("{}", servos.path().display());
    use std::io::Write as _;
    std::io::stdout().flush()?;
    eprintln!(
        "{} ({} servos) at {} baud on {}; Ctrl-C to stop",
        robot.origin,
        servos.with_bus(|b| b.servos().len()),
        args.baud,
        servos.path().display()
    );
    let started = Instant::now();
    while !stop.load(Ordering::Relaxed) && servos.is_serving() {
        if args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let failure = servos.failure();
    let closed = servos.with_simulation(|s| s.port_closed());
    let observation = servos.with_simulation(|s| s.take_observation());
    drop(servos);
    if let (Some(dir), Some(observation)) = (&args.record, observation) {
        write_record(dir, &observation)?;
        eprintln!(
            "{} samples of the true joint state → {}",
            observation.len(),
            dir.display()
        );
    }
    if let Some(failure) = failure {
        bail!("the simulation stopped: {failure}");
    }
    if closed {
        eprintln!("the scenario closed the port");
    }
    Ok(())
}

fn write_record(dir: &Path, observation: &Observation) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let n = observation.joint_names.len() as u64;
    let t = observation.len() as u64;
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    npy::write_f32(&dir.join("time_s.npy"), &[t], &f32s(&observation.time_s))?;
    for (name, values) in [
        ("joints_rad.npy", &observation.positions_rad),
        ("velocities_rad_s.npy", &observation.velocities_rad_s),
        ("torques_nm.npy", &observation.torques_nm),
    ] {
        npy::write_f32(&dir.join(name), &[t, n], &f32s(values))?;
    }
    let names = serde_json::json!({ "joints": observation.joint_names });
    std::fs::write(dir.join("joints.json"), names.to_string())
        .with_context(|| format!("writing {}", dir.join("joints.json").display()))?;
    Ok(())
}
