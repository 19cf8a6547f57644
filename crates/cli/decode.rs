//! `telestab decode --dbc FILE --log CANDUMP.log [--json]`: prints every frame of a candump log
//! decoded with a DBC (message, signals with values and units), like `cantools decode`, for
//! integrators checking a bus. With `--json`, one object per line:
//! `{"t_s":…,"id":"0CF029E2","name":"SSI2","signals":{"PitchAngleExtRange":10.0,…}}`.
//! The logic lives (and is tested) in `telestab_can::decode_log`.

use std::path::PathBuf;

/// Arguments of `telestab decode`.
#[derive(clap::Args, Debug)]
pub struct DecodeArgs {
    /// DBC file describing the bus (e.g. crates/can/dbc/telehandler.dbc).
    #[arg(long, value_name = "FILE")]
    pub dbc: PathBuf,
    /// Log to decode, in `candump -L` format (`-` for standard input).
    #[arg(long, value_name = "CANDUMP.log")]
    pub log: PathBuf,
    /// One JSON object per line instead of human-readable text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `telestab decode`; the error is one line for the binary to print before exiting 2.
pub fn run(args: &DecodeArgs, out: &mut dyn std::io::Write) -> Result<(), String> {
    telestab_can::decode_log::run(&args.dbc, &args.log, args.json, out).map(|_| ())
}
