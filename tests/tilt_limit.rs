use crate::util::*;

#[test]
fn lateral_limit_with_stops_lifts_fl_first_and_tips_later() {
    let v = json(&[
        "tilt-limit",
        "--machine",
        &reference(),
        "--cg",
        "0.7632,-0.0617,0.7036",
        "--mass",
        "2700",
        "--heading",
        "109.74",
        "--axle",
        "stops",
        "--json",
    ]);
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
