//! telestab: the daemon and command line. Each subcommand lives in a file named after it.

pub mod assess;
pub mod calibrate;
pub mod decode;
pub mod monitor;
