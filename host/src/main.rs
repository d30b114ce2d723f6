//! `conductor`: the command line of the runtime.

/// `println!` that returns an error instead of panicking when stdout is closed
/// (`conductor robot show conductor | head`).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*)?
    }};
}

/// `print!` that returns an error instead of panicking when stdout is closed.
macro_rules! say_raw {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout(), $($arg)*)?
    }};
}

mod beats_command;
mod cli;
mod conduct_command;
mod eval_command;
mod listen_command;
mod robot_commands;
mod servo_commands;
mod sim_commands;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Parser;

use conductor_host::audio::load_for_features;
use conductor_host::conduct::config::SyncMode;
use conductor_host::generate::{draw_noise, generate_motion, noise_seconds_for};
use conductor_host::inference::GeneratorModel;
use conductor_host::model_file::{Bundled, ModelFile};
use conductor_host::{audio, bench};
use conductor_models::beats::{lock_to_beats, track_offline};
use conductor_models::contract::{N_MELS, NOISE_DIM};
use conductor_models::npy;
use conductor_models::{MelExtractor, MelSpectrogram};

use cli::{BenchArgs, Cli, Command, GenerateArgs, MelArgs};

fn main() -> std::process::ExitCode {
    // Only speed depends on it: where the allocator refuses, tensors are page-faulted afresh.
    conductor_host::inference::heap::keep_large_allocations();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Conduct(args) => conduct_command::conduct_command(&args),
        Command::Config(args) => conduct_command::config(&args.command),
        Command::Render(args) => conduct_command::render_command(&args),
        Command::Mel(args) => mel(args),
        Command::Generate(args) => generate(args),
        Command::Beats(args) => beats_command::beats(&args),
        Command::Bench(args) => run_bench(args),
        Command::Servos(args) => servo_commands::run(args.command),
        Command::Retarget(args) => robot_commands::retarget(args),
        Command::Robot(args) => robot_commands::robot(args.command),
        Command::Sim(args) => sim_commands::run(args.command),
        Command::Listen(args) => listen_command::listen(&args),
        Command::Devices => listen_command::devices(),
        Command::Eval(args) => eval_command::eval(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A reader that stopped reading (`| head`) is not an error of ours.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn features_of(path: &Path) -> Result<MelSpectrogram> {
    let samples = load_for_features(path)?;
    MelExtractor::new().extract(&samples).map_err(|source| {
        audio::AudioError::TooShort {
            path: path.to_path_buf(),
            source,
        }
        .into()
    })
}

fn mel(args: MelArgs) -> Result<()> {
    let mel = features_of(&args.audio)?;
    npy::write_f32(
        &args.output,
        &[mel.frames() as u64, N_MELS as u64],
        mel.as_flat(),
    )?;
    eprintln!(
        "{}: {} mel frames at 90 Hz → {}",
        args.audio.display(),
        mel.frames(),
        args.output.display()
    );
    Ok(())
}

/// Reads a `(T, C)` or `(1, T, C)` array of finite values.
fn read_sequence(path: &Path, columns: u64) -> Result<Vec<f32>> {
    let array = npy::read_f32(path)?;
    let shape = if array.shape.len() == 3 {
        [Some(1), None, Some(columns)].to_vec()
    } else {
        vec![None, Some(columns)]
    };
    let values = array.expect_shape(path, &shape)?.values;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let columns = columns as usize;
        bail!(
            "{}: row {}, column {} is {} (the network needs finite values)",
            path.display(),
            i / columns,
            i % columns,
            values[i]
        );
    }
    Ok(values)
}

fn generate(args: GenerateArgs) -> Result<()> {
    let model_file = ModelFile::from_arg(args.model.as_deref(), Bundled::Offline);
    let mel = match (&args.mel, &args.audio) {
        // read_sequence checked the 128 columns.
        (Some(path), _) => MelSpectrogram::from_flat(read_sequence(path, N_MELS as u64)?)
            .context("mel features of 128 bands")?,
        (None, Some(path)) => features_of(path)?,
        (None, None) => bail!("give an audio file or --mel"),
    };
    let track = (args.sync == SyncMode::Beats).then(|| track_offline(&mel));
    let frames = mel.frames();
    let noise = match &args.noise {
        Some(path) => read_sequence(path, NOISE_DIM as u64)?,
        None => {
            let seed = args.seed.unwrap_or_else(rand::random);
            if args.seed.is_none() {
                eprintln!("noise seed {seed} (pass --seed {seed} to repeat this motion)");
            }
            draw_noise(noise_seconds_for(frames), seed)
        }
    };
    let mut model = GeneratorModel::load(model_file)?;
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} windows")
            .context("progress bar template")?,
    );
    bar.set_message("generating");
    let motion = generate_motion(&mut model, mel.as_flat(), &noise, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let motion = match &track {
        Some(track) => {
            eprintln!(
                "beats tracked: {}; strokes locked to them (--sync none keeps the network's timing)",
                track.summary()
            );
            lock_to_beats(&motion, &track.beats, &track.beats_in_bar)
        }
        None => motion,
    };
    let shape = motion.shape().map(|d| d as u64);
    npy::write_f32(&args.output, &shape, motion.as_flat())?;
    eprintln!(
        "{} keypoint frames at 30 Hz ({:.2} s) → {}",
        motion.frames(),
        motion.duration_s(),
        args.output.display()
    );
    Ok(())
}

fn run_bench(args: BenchArgs) -> Result<()> {
    if args.ik {
        let work_dir = tempfile::tempdir().context("temporary folder for the benchmark inputs")?;
        let bench = conductor_host::bench_ik::run(
            &conductor_host::bench_ik::default_paths(),
            &args.python,
            work_dir.path(),
            args.runs,
        )?;
        say_raw!("{}", conductor_host::bench_ik::report(&bench));
        return Ok(());
    }
    if args.beats {
        let pieces = match &args.pieces {
            Some(dir) => conductor_host::bench_conduct::pieces_in(dir)?,
            None => vec![conductor_host::bench_conduct::demo_piece()?],
        };
        let work_dir = tempfile::tempdir().context("temporary folder for the benchmark inputs")?;
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("bench")
            .join("beats_reference.py");
        let bench =
            conductor_host::bench_beats::run(&pieces, &args.python, &script, work_dir.path())?;
        say_raw!("{}", conductor_host::bench_beats::report(&bench));
        return Ok(());
    }
    if args.conduct {
        let pieces = match &args.pieces {
            Some(dir) => conductor_host::bench_conduct::pieces_in(dir)?,
            None => vec![conductor_host::bench_conduct::demo_piece()?],
        };
        let config = conductor_host::conduct::ConductConfig::default();
        let results = conductor_host::bench_conduct::run(&pieces, &config, |name| {
            eprintln!("conducting {name} …");
        })?;
        say_raw!("{}", conductor_host::bench_conduct::report(&results));
        return Ok(());
    }
    if args.listen {
        let result = conductor_host::bench_listen::run(ModelFile::from_arg(
            args.model.as_deref(),
            Bundled::Streaming,
        ))?;
        say_raw!("{}", conductor_host::bench_listen::report(&result));
        return Ok(());
    }
    if args.sim {
        let result = conductor_host::bench_sim::run(&args.python, args.runs.clamp(1, 5))?;
        say_raw!("{}", conductor_host::bench_sim::report(&result));
        return Ok(());
    }
    if args.servos {
        let results =
            conductor_host::bench_servos::run(&[1_000_000, 4_000_000], args.runs.max(100))?;
        say_raw!("{}", conductor_host::bench_servos::report(&results));
        return Ok(());
    }
    let work_dir = tempfile::tempdir().context("temporary folder for the benchmark inputs")?;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("bench")
        .join("reference.py");
    let options = bench::BenchOptions {
        model: args.model,
        python: args.python,
        script,
        runs: args.runs,
        work_dir: work_dir.path().to_path_buf(),
    };
    let results = bench::run(&options)?;
    say_raw!("{}", bench::report(&results));
    Ok(())
}
