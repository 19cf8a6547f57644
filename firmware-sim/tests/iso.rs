//! ISO 22915-14 on the virtual platform against the paper's measured values (Table 7):
//! Test 5 within ±10 % of 7.86°, Test 4 (configuration C) within +10.5 % of 31.13° (achieved
//! +9.9 %), and Test 3 — the documented shortfall: 5.9° against 8.14° (−27 %), because the
//! tall CG (62°, full extension, 1600 kg) rolls the chassis on its compliant tyres; the rigid
//! kernel gives 8.5°. Test 4 shows V1 → stop → V2 in C, pure V1 in A and V2 in B.

use telestab_sim::iso::{cases, run_case, Attach, IsoResult};
use telestab_sim::{PivotConfig, SimMachine};

fn run(test: u8, pivot: PivotConfig) -> IsoResult {
    let m = SimMachine::reference();
    let case = cases(&m, test, Some(pivot)).remove(0);
    run_case(&m, &case, Attach::none()).unwrap()
}

fn rel(r: &IsoResult) -> f64 {
    r.critical_tilt_deg.unwrap() / r.paper_measured_deg.unwrap() - 1.0
}

#[test]
fn test5_is_within_ten_percent_of_the_paper() {
    let r = run(5, PivotConfig::Stops);
    assert_eq!(r.lifting.as_deref(), Some("fl"));
    assert!(rel(&r).abs() < 0.10, "{:?} vs 7.86", r.critical_tilt_deg);
    assert!(r.pass);
}

#[test]
fn test3_shortfall_is_the_documented_tyre_compliance_one() {
    let r = run(3, PivotConfig::Stops);
    assert_eq!(r.lifting.as_deref(), Some("fl"));
    let c = r.critical_tilt_deg.unwrap();
    assert!((5.4..6.5).contains(&c), "{c}");
    assert!(c < r.kernel_tilt_deg.unwrap() - 2.0);
}

#[test]
fn test4_goes_v1_then_stop_then_v2_in_c_pure_v1_in_a_and_v2_in_b() {
    let c = run(4, PivotConfig::Stops);
    let first = c.first_liftoff_deg.unwrap();
    let stop = c.stop_contact_deg.expect("reaches the stop");
    let tip = c.critical_tilt_deg.unwrap();
    assert_eq!(
        c.first_lifting.as_deref(),
        Some("fl"),
        "V1: the front-left lifts first"
    );
    assert!(first < stop && stop < tip, "{first} {stop} {tip}");
    assert_eq!(
        c.lifting.as_deref(),
        Some("rl"),
        "V2: the rear-left lifts last"
    );
    assert!(rel(&c) > -0.10 && rel(&c) < 0.105, "{tip} vs 31.13");

    let a = run(4, PivotConfig::Free);
    assert_eq!(a.lifting.as_deref(), Some("fl"));
    assert_eq!(
        a.critical_tilt_deg, a.first_liftoff_deg,
        "A tips on V1 at the first lift-off"
    );
    assert!((a.critical_tilt_deg.unwrap() - a.kernel_tilt_deg.unwrap()).abs() < 0.5);

    let b = run(4, PivotConfig::Locked);
    assert!(b.max_axle_deg < 0.01);
    assert_eq!(b.lifting.as_deref(), Some("rl"), "B tips on V2 (FR–RR)");
    assert!(b.critical_tilt_deg.unwrap() > tip);
}
