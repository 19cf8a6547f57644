//! Guards the kernel's promise that `Monitor::step` never touches the heap: a counting
//! global allocator wraps the system one and the test fails on any allocation during steps.

// A global allocator can only be written with `unsafe`; this test binary is the one place.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{Point3, Vector3};
use telestab_kernel::{
    Attitude, AxleMode, BoomModel, Geometry, LoadCell, Machine, MassModel, Monitor, MonitorConfig,
    ReactionModel, Sample, Tyres,
};

/// Counts the allocations of this thread only: the test harness's own threads allocate
/// whenever they like.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: the slot is gone while the thread is being torn down.
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn machine() -> Machine {
    Machine {
        geometry: Geometry::reference(),
        mass: MassModel {
            chassis_mass_kg: 2100.0,
            chassis_cg_m: Point3::new(0.55, -0.07, 0.62),
            chassis_gyration_m: 0.7,
            boom: BoomModel {
                pivot_m: Point3::new(-0.35, 0.0, 1.25),
                angle_gain: 1.0,
                angle_offset_rad: 0.0,
                base_mass_kg: 150.0,
                base_cg_along_m: 1.3,
                base_cg_normal_m: 0.0,
                moving_mass_kg: 450.0,
                moving_cg_along_m: 2.4,
                moving_cg_normal_m: 0.0,
                tip_along_m: 3.3,
                tip_normal_m: -0.1,
                load_centre_from_tip_m: Vector3::new(0.5, -0.092, -0.3),
                max_extension_m: 1.24,
                min_angle_rad: -0.17,
                max_angle_rad: 1.08,
            },
            max_payload_kg: 1600.0,
        },
        tyres: Tyres::default(),
        load_cell: LoadCell {
            gain: 0.4,
            offset_n: 0.0,
            cutoff_n: 2600.0,
        },
    }
}

#[test]
fn monitor_step_does_not_allocate() {
    // The counter sees this thread's allocations.
    let probe = allocations();
    std::hint::black_box(vec![0u8; 16]);
    assert!(
        allocations() > probe,
        "the counting allocator is not counting"
    );
    let m = machine();
    for axle in [AxleMode::Free, AxleMode::Locked, AxleMode::Stops] {
        let mut mon = Monitor::new(
            m,
            MonitorConfig::for_machine(&m, axle, ReactionModel::Platform).unwrap(),
        )
        .unwrap();
        let before = allocations();
        let mut ok = 0;
        for k in 0..2000u64 {
            let t = k as f64 * 0.001;
            let mut s = Sample::at_rest(
                k * 10_000_000,
                Attitude {
                    pitch_rad: 0.2 * (t * 3.0).sin(),
                    roll_rad: 0.45 * (t * 1.7).cos(),
                },
                0.5 * (1.0 + (t * 2.0).sin()),
                0.6 * (1.0 + (t * 0.7).sin()),
                800.0 * (1.0 + (t * 1.3).cos()),
            );
            s.roll_rate_rad_s = 0.1 * (t * 5.0).sin();
            s.accel_mps2 = Vector3::new(-2.0 * t.sin(), 0.5, 0.0);
            if k % 3 == 0 {
                s.payload_kg = None;
            }
            s.rear_axle_load_n = Some(2000.0 + 500.0 * t.sin());
            if k % 5 == 0 {
                s.axle_angle_rad = Some(0.13 * (t * 4.0).sin());
            }
            if mon.step(&s).is_ok() {
                ok += 1;
            }
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{axle:?}: {} allocations",
            after - before
        );
        assert!(ok > 1500, "{axle:?}: only {ok} steps succeeded");
    }
}
