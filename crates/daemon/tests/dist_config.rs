//! Guards the shipped daemon configuration: `dist/telestab.toml` parses and validates.

use std::path::Path;

use telestab_daemon::DaemonConfig;

#[test]
fn the_shipped_config_is_valid() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../dist/telestab.toml"
    ));
    let c = DaemonConfig::load(path).unwrap();
    assert_eq!(c.machine, Path::new("/etc/telestab/machine.toml"));
    assert_eq!(c.cycle_ns, 10_000_000);
    assert_eq!(c.interface.as_deref(), Some("can0"));
    assert_eq!(c.recording.unwrap().max_files, 16);
}
