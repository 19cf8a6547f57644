//! The kernel's quasi-static predictions the simulator is compared against: normal reactions
//! in the platform formulation and the tilt limit (`tilt-limit`).

use nalgebra::{Point3, Vector3};
use telestab_kernel::frames::global_from_machine_platform;
use telestab_kernel::{
    reactions, resultant_load, tilt_limit, AxleMode, MassState, ReactionModel, Reactions, Support,
    TiltLimit,
};

use crate::error::SimError;
use crate::machine::SimMachine;
use crate::plant::PivotConfig;

/// The kernel's axle mode for a pivot configuration.
pub fn axle_mode(pivot: PivotConfig) -> AxleMode {
    match pivot {
        PivotConfig::Free => AxleMode::Free,
        PivotConfig::Locked => AxleMode::Locked,
        PivotConfig::Stops => AxleMode::Stops,
    }
}

/// Kernel mass state of a configuration (measured boom angle, rad; extension, m; payload, kg).
pub fn mass_state(
    machine: &SimMachine,
    boom_angle_rad: f64,
    extension_m: f64,
    payload_kg: f64,
) -> Result<MassState, SimError> {
    Ok(machine
        .mass
        .state(boom_angle_rad, extension_m, payload_kg)?)
}

/// Quasi-static normal reactions of a machine at rest on the platform (gravity only,
/// platform formulation). `cg_m` overrides the mass state's CG when given (e.g. the
/// simulated CG).
pub fn platform_reactions(
    machine: &SimMachine,
    mass: &MassState,
    cg_m: Option<Point3<f64>>,
    tilt_rad: f64,
    heading_rad: f64,
    support: Support,
) -> Result<Reactions, SimError> {
    let r = global_from_machine_platform(tilt_rad, heading_rad);
    let down = r.inverse() * -Vector3::z();
    let cg = cg_m.unwrap_or(mass.cg_m);
    let load = resultant_load(mass.mass_kg, &cg, &down, &Vector3::zeros(), &[]);
    Ok(reactions(
        &machine.geometry,
        &machine.tyres,
        &cg,
        &load,
        &r,
        support,
        ReactionModel::Platform,
    )?)
}

/// The kernel's tilt limit at a heading (platform formulation); `None` below 89°.
pub fn kernel_tilt_limit(
    machine: &SimMachine,
    mass: &MassState,
    heading_rad: f64,
    pivot: PivotConfig,
) -> Result<Option<TiltLimit>, SimError> {
    Ok(tilt_limit(
        &machine.geometry,
        &machine.tyres,
        mass,
        heading_rad,
        axle_mode(pivot),
        ReactionModel::Platform,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_reactions_carry_the_weight() {
        let m = SimMachine::reference();
        let s = mass_state(&m, 0.0, 0.0, 0.0).unwrap();
        let r = platform_reactions(&m, &s, None, 0.0, 0.0, Support::FreePivot).unwrap();
        assert!((r.total_n() - s.weight_n()).abs() < 1e-6 * s.weight_n());
    }
}
