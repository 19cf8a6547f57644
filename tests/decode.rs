use crate::util::*;

#[test]
fn decode_prints_one_json_object_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path(), 1.0, None);
    let dbc = root().join("crates/can/dbc/telehandler.dbc");
    let out = telestab(&[
        "decode",
        "--dbc",
        dbc.to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let frames = std::fs::read_to_string(&log).unwrap().lines().count();
    assert_eq!(lines.len(), frames);
    let ssi2 = lines
        .iter()
        .find(|l| l["name"] == "SSI2")
        .expect("an SSI2 frame");
    for k in ["t_s", "id", "name", "signals"] {
        assert!(ssi2.get(k).is_some(), "{k}");
    }
    assert!(ssi2["signals"]["PitchAngleExtRange"].is_number());
}
