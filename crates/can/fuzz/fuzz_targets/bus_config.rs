//! A machine file: any bytes. Parsing the [bus] section and compiling it against the
//! reference DBC must never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use telestab_can::{BusConfig, BusDb, Codec};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(config) = BusConfig::from_machine_toml(&text, Path::new("machines/fuzz.toml")) {
        let db = BusDb::from_text(common::DBC, Path::new("telehandler.dbc")).expect("reference");
        let _ = Codec::new(config, db);
    }
});
