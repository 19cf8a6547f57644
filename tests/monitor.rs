use crate::util::*;

#[test]
fn replay_summary_json_contract_on_a_candump_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path(), 12.0, None);
    let v = json(&[
        "monitor",
        "--replay",
        log.to_str().unwrap(),
        "--summary-json",
    ]);
    for key in [
        "frames",
        "assessments",
        "first_warning_s",
        "first_cutoff_s",
        "first_liftoff_s",
        "margin_at_cutoff_deg",
        "faults",
        "digest",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert!(f(&v["frames"]) > 1000.0);
    assert!(f(&v["assessments"]) > 1000.0);
    assert!(
        v["first_liftoff_s"].is_null(),
        "a candump log has no ground truth"
    );
    let (warn, cut) = (f(&v["first_warning_s"]), f(&v["first_cutoff_s"]));
    assert!(warn <= cut, "warning {warn} s, cut-off {cut} s");
    // 1°/s from level: the cut-off comes before the quasi-static V1 limit (≈ 7–8° here).
    assert!(cut < 7.5, "cut-off at {cut} s");
    assert!(f(&v["margin_at_cutoff_deg"]) > 0.0);
    assert_eq!(v["digest"].as_str().unwrap().len(), 64);
    // The start-up (self-test, sensors not yet seen) is reported as faults, not hidden.
    assert!(v["faults"].as_array().is_some());
}

#[test]
fn a_recording_of_a_replay_replays_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path(), 8.0, Some(4.0));
    let rec = dir.path().join("run.mcap");
    let first = json(&[
        "monitor",
        "--replay",
        log.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
        "--summary-json",
    ]);
    let second = json(&[
        "monitor",
        "--replay",
        rec.to_str().unwrap(),
        "--summary-json",
    ]);
    assert_eq!(second["schedule"], "recorded");
    assert_eq!(second["matches_recording"], true);
    assert_eq!(first["digest"], second["digest"]);
    assert_eq!(first["assessments"], second["assessments"]);
    // The inclinometer gap shows up as a stale-pitch fault in both.
    for v in [&first, &second] {
        let faults: Vec<&str> = v["faults"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|x| x.as_str())
            .collect();
        assert!(faults.contains(&"stale:pitch"), "{faults:?}");
    }
}

#[test]
fn replay_prints_a_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path(), 6.0, None);
    let out = telestab(&["monitor", "--replay", log.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.lines().next().unwrap().contains("tilt_deg"));
    assert!(
        text.contains("red") && text.contains("boom_raise"),
        "{text}"
    );
    assert!(text.contains("digest"));
}

#[test]
fn a_missing_replay_file_is_a_clear_error() {
    let out = telestab(&["monitor", "--replay", "/nonexistent.mcap"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.mcap"));
}
