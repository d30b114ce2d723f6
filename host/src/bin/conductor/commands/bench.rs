//! `conductor bench`: the measured comparisons, one mode a run.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use conductor_host::beats::Tracker;
use conductor_host::inference::{Bundled, ModelFile};
use conductor_host::runtime::ConductConfig;
use conductor_models::beats::{Evidence, TempoRange};

use crate::bench;
use crate::cli::BenchArgs;

/// Runs the mode `args` chose (the generator against onnxruntime without one).
pub fn run(args: BenchArgs) -> Result<()> {
    // clap's `requires = "conduct"` does not stop these beside another mode (`bench --beats
    // --faults F` ran the beats bench), where they would be ignored.
    if !args.conduct {
        let conduct_only = [
            ("--faults", args.faults.is_some()),
            ("--live", args.live),
            ("--config", args.config.is_some()),
            ("--min-bpm", args.min_bpm.is_some()),
            ("--max-bpm", args.max_bpm.is_some()),
        ];
        if let Some((flag, _)) = conduct_only.iter().find(|(_, given)| *given) {
            bail!("{flag} is only for `conductor bench --conduct`");
        }
    }
    if args.ik {
        let work_dir = tempfile::tempdir().context("temporary folder for the benchmark inputs")?;
        let result = bench::ik::run(
            &bench::ik::default_paths(),
            &args.python,
            work_dir.path(),
            args.runs,
        )?;
        say_raw!("{}", bench::ik::report(&result));
        return Ok(());
    }
    if args.beats {
        let pieces = match &args.pieces {
            Some(dir) => bench::conduct::pieces_in(dir)?,
            None => vec![bench::conduct::demo_piece()?],
        };
        let work_dir = tempfile::tempdir().context("temporary folder for the benchmark inputs")?;
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("bench")
            .join("beats_reference.py");
        let result = bench::beats::run(
            &pieces,
            &args.python,
            &script,
            work_dir.path(),
            &Tracker::load(
                Evidence::Network,
                args.beat_network.as_deref(),
                TempoRange::for_evidence(Evidence::Network),
            )?,
        )?;
        say_raw!("{}", bench::beats::report(&result));
        return Ok(());
    }
    if args.conduct {
        let pieces = match &args.pieces {
            Some(dir) => bench::conduct::pieces_in(dir)?,
            None => vec![bench::conduct::demo_piece()?],
        };
        let (mut config, mut origin) = ConductConfig::load_or_default(args.config.as_deref())?;
        if let Some(network) = &args.beat_network {
            config.sync.beat_network = Some(network.clone());
            origin = PathBuf::from(format!(
                "{} with --beat-network {}",
                origin.display(),
                network.display()
            ));
        }
        if args.min_bpm.is_some() || args.max_bpm.is_some() {
            config.sync.min_bpm = args.min_bpm.or(config.sync.min_bpm);
            config.sync.max_bpm = args.max_bpm.or(config.sync.max_bpm);
            origin = PathBuf::from(format!("{} with --min-bpm / --max-bpm", origin.display()));
        }
        config.validate(&origin)?;
        let faults = args
            .faults
            .as_deref()
            .map(super::sim::read_checked_scenario)
            .transpose()?;
        let results = bench::conduct::run(&pieces, &config, &origin, None, false, |name| {
            eprintln!("conducting {name} …");
        })?;
        say_raw!("{}", bench::conduct::report(&results));
        if let Some(scenario) = faults {
            let faulted =
                bench::conduct::run(&pieces, &config, &origin, Some(&scenario), false, |name| {
                    eprintln!("conducting {name} with the faults …");
                })?;
            say_raw!("\n{}", bench::conduct::faults_report(&results, &faulted));
        }
        if args.live {
            let live = bench::conduct::run(&pieces, &config, &origin, None, true, |name| {
                eprintln!("conducting {name} through the live path …");
            })?;
            say_raw!("\n{}", bench::conduct::live_report(&results, &live));
        }
        return Ok(());
    }
    if args.listen {
        let result = bench::listen::run(ModelFile::from_arg(
            args.model.as_deref(),
            Bundled::Streaming,
        ))?;
        say_raw!("{}", bench::listen::report(&result));
        return Ok(());
    }
    if args.sim {
        let result = bench::sim::run(&args.python, args.runs.clamp(1, 5))?;
        say_raw!("{}", bench::sim::report(&result));
        return Ok(());
    }
    if args.servos {
        let results = bench::servos::run(&[1_000_000, 4_000_000], args.runs.max(100))?;
        say_raw!("{}", bench::servos::report(&results));
        return Ok(());
    }
    let work_dir = tempfile::tempdir().context("temporary folder for the benchmark inputs")?;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("bench")
        .join("reference.py");
    let options = bench::generator::BenchOptions {
        model: args.model,
        python: args.python,
        script,
        runs: args.runs,
        work_dir: work_dir.path().to_path_buf(),
    };
    let results = bench::generator::run(&options)?;
    say_raw!("{}", bench::generator::report(&results));
    Ok(())
}
