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

mod bench;
mod cli;
mod commands;

use clap::Parser;

use cli::{Cli, Command};

fn main() -> std::process::ExitCode {
    // Only speed depends on it: where the allocator refuses, tensors are page-faulted afresh.
    conductor_models::heap::keep_large_allocations();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Conduct(args) => commands::conduct::conduct_command(&args),
        Command::Config(args) => commands::conduct::config(&args.command),
        Command::Render(args) => commands::conduct::render_command(&args),
        Command::Mel(args) => commands::mel::mel(args),
        Command::Generate(args) => commands::generate::generate(args),
        Command::Beats(args) => commands::beats::beats(&args),
        Command::Bench(args) => commands::bench::run(args),
        Command::Servos(args) => commands::servo::run(args.command),
        Command::Retarget(args) => commands::robot::retarget(args),
        Command::Robot(args) => commands::robot::robot(args.command),
        Command::Sim(args) => commands::sim::run(args.command),
        Command::Listen(args) => commands::listen::listen(&args),
        Command::Devices => commands::listen::devices(),
        Command::Eval(args) => commands::eval::eval(&args),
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
