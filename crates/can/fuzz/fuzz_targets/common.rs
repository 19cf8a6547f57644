#![allow(dead_code)]
// Shared by the fuzz targets: the reference bus, compiled once.
use std::path::Path;
use std::sync::OnceLock;

use telestab_can::{BusConfig, BusDb, Codec};

pub const DBC: &str = include_str!("../../dbc/telehandler.dbc");
pub const BUS: &str = include_str!("../../dbc/reference-bus.toml");

pub fn machine_path() -> &'static Path {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../machines/reference.toml"
    ))
}

pub fn codec() -> &'static Codec {
    static CODEC: OnceLock<Codec> = OnceLock::new();
    CODEC.get_or_init(|| {
        let config = BusConfig::from_machine_toml(BUS, machine_path()).expect("reference bus");
        let db = BusDb::from_text(DBC, Path::new("telehandler.dbc")).expect("reference DBC");
        Codec::new(config, db).expect("reference codec")
    })
}
