//! The `telestab` binary.

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use telestab::assess::{self, AssessArgs, TiltLimitArgs};
use telestab::calibrate::{self, CalibrateArgs};

/// telestab: real-time onboard stability monitor for telehandlers.
#[derive(Parser, Debug)]
#[command(name = "telestab", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Evaluate one configuration: pyramid planes, margins, reactions, indices.
    Assess(AssessArgs),
    /// The lowest platform tilt at which a reaction reaches zero, for a heading.
    TiltLimit(TiltLimitArgs),
    /// Refit the mass model (and load cell) from measured CGs; write a new machine file.
    Calibrate(CalibrateArgs),
}

fn run(cli: Cli) -> Result<(), String> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let result = match cli.command {
        Command::Assess(a) => assess::run_assess(&a, &mut out),
        Command::TiltLimit(a) => assess::run_tilt_limit(&a, &mut out),
        Command::Calibrate(a) => calibrate::run(&a, &mut out),
    };
    let _ = out.flush();
    result
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("telestab: {e}");
            ExitCode::from(2)
        }
    }
}
