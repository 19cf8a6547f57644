//! What CG measurements cannot tell, fixed by stated physical assumptions.
//!
//! A CG table identifies only combinations of the component model's parameters (see
//! [`crate::fit`]): the unladen mass and CG moments, the mass that moves with the extension,
//! the payload path and the angle map. It cannot separate the boom foot pin from the fork
//! offset, nor the boom's non-extending mass from the chassis, nor place the base section's
//! CG. These are chosen here; every fitted CG (and the unladen mass) is exactly independent of
//! them, and what they do change (the split of the unladen mass, the chassis CG, inertia) is
//! reported by [`crate::FitReport`]'s sensitivity section.

use nalgebra::Point3;
use serde::Serialize;
use telestab_kernel::MassModel;

use crate::cg_table::CgTable;

/// Values the fit cannot identify, fixed by assumption.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FitAssumptions {
    /// Boom foot pin (rotation centre), machine frame, m.
    pub pivot_m: [f64; 3],
    /// Boom mass that rotates but does not extend (base section, lift-cylinder share), kg.
    pub base_mass_kg: f64,
    /// Its CG along the boom axis from the pivot, m.
    pub base_cg_along_m: f64,
    /// Its CG along the boom normal, m.
    pub base_cg_normal_m: f64,
    /// Chassis radius of gyration, m (not in CG data at all).
    pub chassis_gyration_m: f64,
    /// Largest payload, kg.
    pub max_payload_kg: f64,
    /// Full extension, m.
    pub max_extension_m: f64,
    /// Lowest sensor boom angle, rad.
    pub min_angle_rad: f64,
    /// Highest sensor boom angle, rad.
    pub max_angle_rad: f64,
}

impl FitAssumptions {
    /// The reference machine's assumptions (a 2.7 t, 4 m, 1.6 t compact telehandler):
    ///
    /// - boom foot pin on the centre line, 0.15 m behind the rear axle and 1.40 m up (the boom
    ///   foot sits on the rear chassis above the rear axle on this class of machine); with the
    ///   fitted payload path this puts the load centre 0.79 m ahead of and 0.21 m above the
    ///   attachment pin, which is a pallet fork's 0.5 m load centre plus the carriage;
    /// - base section and lift-cylinder share 300 kg, CG on the boom axis 1.10 m from the pin
    ///   (mid-length of a ~2.2 m base section);
    /// - chassis radius of gyration 0.9 m (a 3.5 × 1.6 × 1.9 m body);
    /// - given by the paper: 1600 kg rated load, 1.24 m extension, −10°…62° (Tables 4 and 6).
    pub fn reference() -> FitAssumptions {
        FitAssumptions {
            pivot_m: [-0.15, 0.0, 1.40],
            base_mass_kg: 300.0,
            base_cg_along_m: 1.10,
            base_cg_normal_m: 0.0,
            chassis_gyration_m: 0.9,
            max_payload_kg: 1600.0,
            max_extension_m: 1.24,
            min_angle_rad: (-10.0f64).to_radians(),
            max_angle_rad: 62.0f64.to_radians(),
        }
    }

    /// The reference assumptions with the machine's range taken from a CG table (its largest
    /// payload, extension and angle span), for a machine file without a mass model.
    pub fn reference_for_table(table: &CgTable) -> FitAssumptions {
        let mut a = FitAssumptions::reference();
        if table.rows.is_empty() {
            return a;
        }
        let max =
            |f: fn(&crate::CgObservation) -> f64| table.rows.iter().map(f).fold(f64::MIN, f64::max);
        let min =
            |f: fn(&crate::CgObservation) -> f64| table.rows.iter().map(f).fold(f64::MAX, f64::min);
        a.max_payload_kg = max(|r| r.payload_kg).max(1.0);
        a.max_extension_m = max(|r| r.extension_m).max(0.0);
        a.min_angle_rad = min(|r| r.boom_angle_rad);
        a.max_angle_rad = max(|r| r.boom_angle_rad);
        a
    }

    /// The assumptions embodied in an existing mass model (a refit keeps them).
    pub fn from_mass_model(m: &MassModel) -> FitAssumptions {
        FitAssumptions {
            pivot_m: m.boom.pivot_m.coords.into(),
            base_mass_kg: m.boom.base_mass_kg,
            base_cg_along_m: m.boom.base_cg_along_m,
            base_cg_normal_m: m.boom.base_cg_normal_m,
            chassis_gyration_m: m.chassis_gyration_m,
            max_payload_kg: m.max_payload_kg,
            max_extension_m: m.boom.max_extension_m,
            min_angle_rad: m.boom.min_angle_rad,
            max_angle_rad: m.boom.max_angle_rad,
        }
    }

    /// The pivot as a point.
    pub fn pivot(&self) -> Point3<f64> {
        Point3::from(self.pivot_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_range_overrides_only_the_range() {
        let a = FitAssumptions::reference_for_table(&CgTable::reference_table4());
        let r = FitAssumptions::reference();
        assert_eq!(a.pivot_m, r.pivot_m);
        assert_eq!(a.max_payload_kg, 1600.0);
        assert_eq!(a.max_extension_m, 1.24);
        assert!((a.min_angle_rad - r.min_angle_rad).abs() < 1e-12);
        assert!((a.max_angle_rad - r.max_angle_rad).abs() < 1e-12);
    }
}
