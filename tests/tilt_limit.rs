use crate::util::*;

/// `tilt-limit` for EP-1 (2.7 t) at the ISO lateral heading, then `extra`.
fn ep1_lateral(extra: &[&str]) -> Vec<String> {
    let reference = reference();
    let base = [
        "tilt-limit",
        "--machine",
        &reference,
        "--cg",
        "0.7632,-0.0617,0.7036",
        "--mass",
        "2700",
        "--heading",
        "109.74",
    ];
    base.iter().chain(extra).map(|a| a.to_string()).collect()
}

fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

#[test]
fn lateral_limit_with_stops_lifts_fl_first_and_tips_later() {
    let v = json(&strs(&ep1_lateral(&["--axle", "stops", "--json"])));
    assert_eq!(v["lifting"], "fl");
    let (lift, tip) = (f(&v["tilt_deg"]), f(&v["tip_tilt_deg"]));
    assert!(lift > 20.0 && lift < 30.0, "{lift}");
    assert!(tip > lift + 3.0 && tip < 41.0, "{tip}");
}

#[test]
fn forward_limit_of_a_laden_reach_lifts_the_rear() {
    let v = json(&[
        "tilt-limit",
        "--machine",
        &reference(),
        "--payload",
        "1600",
        "--boom-angle",
        "25",
        "--heading",
        "0",
        "--json",
    ]);
    assert_eq!(v["lifting"], "rear");
    // EP-7 region: the frontal plane margin is ≈ 9.6°.
    let t = f(&v["tilt_deg"]);
    assert!(t > 8.0 && t < 11.0, "{t}");
}

/// The contract: `tilt-limit` prints the JSON object, with or without `--json`
/// (the same object both ways); `--text` gives one human-readable line instead.
#[test]
fn prints_the_json_object_by_default_and_a_line_with_text() {
    let plain = json(&strs(&ep1_lateral(&[])));
    let with_flag = json(&strs(&ep1_lateral(&["--json"])));
    assert_eq!(plain, with_flag);
    assert_eq!(plain["lifting"], "fl");
    // Free pivot, platform model: the README's 26.58° (FL).
    assert!((f(&plain["tilt_deg"]) - 26.58).abs() < 0.01, "{plain}");
    let out = telestab(&strs(&ep1_lateral(&["--text"])));
    assert!(out.status.success());
    let line = String::from_utf8_lossy(&out.stdout);
    assert!(line.starts_with("first lift-off at 26.58° (fl)"), "{line}");
    let both = telestab(&strs(&ep1_lateral(&["--json", "--text"])));
    assert_eq!(both.status.code(), Some(2));
}
