//! Rigid bodies of the plant, built from the kernel's component mass model so that the
//! simulated assembly has exactly the kernel's mass and CG:
//!
//! | body | mass | CG |
//! | --- | --- | --- |
//! | front chassis (+ front wheels, cab, engine, counterweight) | chassis − rear axle | so that front + axle = the kernel's chassis CG |
//! | rear axle (+ rear wheels) | `[sim] rear_axle_mass_kg` | `(0, 0, rear_axle_cg_height_m)` (default: tyre radius) |
//! | boom base | `boom.base_mass_kg` | kernel boom point `(base_cg_along, base_cg_normal)` |
//! | telescope (inner sections, carriage, attachment) | `boom.moving_mass_kg` | `(moving_cg_along + extension, moving_cg_normal)` |
//! | payload (forks kept level) | payload | boom tip + `load_centre_from_tip_m` |
//!
//! Inertias: the kernel gives the chassis an isotropic radius of gyration; the front chassis
//! gets that inertia less the axle's (parallel-axis shifted), the boom parts are slender bars
//! (`[sim] boom_gyration_m` across, `boom_axial_gyration_m` along), the payload a sphere-like
//! `payload_gyration_m`. Inertias only matter for the dynamics, never for the quasi-static
//! reactions.

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

use crate::error::SimError;
use crate::machine::SimMachine;

/// One rigid body in the machine frame of the assembly's build configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodySpec {
    /// Mass, kg.
    pub mass_kg: f64,
    /// CG, machine frame, m.
    pub com_m: Point3<f64>,
    /// Inertia about the CG, machine axes, kg·m².
    pub inertia_kgm2: Matrix3<f64>,
}

/// The plant's bodies for one boom configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Assembly {
    /// Front chassis with the front wheels.
    pub chassis: BodySpec,
    /// Rear axle with the rear wheels.
    pub axle: BodySpec,
    /// Boom base section.
    pub boom_base: BodySpec,
    /// Telescope: everything that moves with the extension.
    pub telescope: BodySpec,
    /// Payload at the load centre (absent when the payload is zero).
    pub payload: Option<BodySpec>,
    /// Effective (geometric) boom angle of this build, rad.
    pub boom_effective_rad: f64,
    /// Telescopic extension of this build, m.
    pub extension_m: f64,
}

fn parallel_axis(m: f64, r: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * m
}

fn bar(m: f64, axis: &Vector3<f64>, across: f64, along: f64) -> Matrix3<f64> {
    // I = m·(across²·(1 − a aᵀ) + along²·a aᵀ)
    let aa = axis * axis.transpose();
    ((Matrix3::identity() - aa) * (across * across) + aa * (along * along)) * m
}

fn is_positive_definite(m: &Matrix3<f64>) -> bool {
    m.symmetric_eigenvalues().iter().all(|e| *e > 1e-6)
}

impl Assembly {
    /// Bodies for a measured boom angle (rad, the kernel's input), extension (m) and payload
    /// (kg).
    pub fn new(
        machine: &SimMachine,
        boom_angle_rad: f64,
        extension_m: f64,
        payload_kg: f64,
    ) -> Result<Assembly, SimError> {
        let mm = &machine.mass;
        let b = &mm.boom;
        let sim = &machine.sim;
        // Same range checks as the kernel.
        let state = mm.state(boom_angle_rad, extension_m, payload_kg)?;
        let m_axle = sim.rear_axle_mass_kg;
        if m_axle >= 0.9 * mm.chassis_mass_kg {
            return Err(SimError::Scenario(format!(
                "rear axle mass {m_axle} kg is not a small part of the chassis mass {} kg",
                mm.chassis_mass_kg
            )));
        }
        let axle_com = Point3::new(
            0.0,
            0.0,
            sim.rear_axle_cg_height_m.unwrap_or(machine.tyre_radius_m),
        );
        let [kx, ky, kz] = sim.rear_axle_gyration_m;
        let axle_inertia =
            Matrix3::from_diagonal(&Vector3::new(kx * kx, ky * ky, kz * kz)) * m_axle;
        let m_front = mm.chassis_mass_kg - m_axle;
        let front_com = Point3::from(
            (mm.chassis_cg_m.coords * mm.chassis_mass_kg - axle_com.coords * m_axle) / m_front,
        );
        let k = mm.chassis_gyration_m;
        let chassis_inertia = Matrix3::identity() * (mm.chassis_mass_kg * k * k);
        // Front = chassis − axle, about the chassis CG, then moved to the front CG.
        let mut front_inertia = chassis_inertia
            - axle_inertia
            - parallel_axis(m_axle, &(axle_com - mm.chassis_cg_m))
            - parallel_axis(m_front, &(front_com - mm.chassis_cg_m));
        if !is_positive_definite(&front_inertia) {
            front_inertia = Matrix3::identity() * (m_front * k * k);
        }

        let theta = b.effective_angle_rad(boom_angle_rad);
        let (u, _) = b.axes(boom_angle_rad);
        let base_com = b.point(boom_angle_rad, b.base_cg_along_m, b.base_cg_normal_m);
        let g = sim.boom_gyration_m;
        let ga = sim.boom_axial_gyration_m;
        let boom_base = BodySpec {
            mass_kg: b.base_mass_kg.max(1.0),
            com_m: base_com,
            inertia_kgm2: bar(b.base_mass_kg.max(1.0), &u, g, ga),
        };
        let telescope = BodySpec {
            mass_kg: b.moving_mass_kg.max(1.0),
            com_m: state.moving_cg_m,
            inertia_kgm2: bar(b.moving_mass_kg.max(1.0), &u, g, ga),
        };
        let payload = (payload_kg > 0.0).then(|| {
            let gp = sim.payload_gyration_m;
            BodySpec {
                mass_kg: payload_kg,
                com_m: state.payload_cg_m,
                inertia_kgm2: Matrix3::identity() * (payload_kg * gp * gp),
            }
        });
        Ok(Assembly {
            chassis: BodySpec {
                mass_kg: m_front,
                com_m: front_com,
                inertia_kgm2: front_inertia,
            },
            axle: BodySpec {
                mass_kg: m_axle,
                com_m: axle_com,
                inertia_kgm2: axle_inertia,
            },
            boom_base,
            telescope,
            payload,
            boom_effective_rad: theta,
            extension_m,
        })
    }

    /// All bodies.
    pub fn bodies(&self) -> impl Iterator<Item = &BodySpec> {
        [&self.chassis, &self.axle, &self.boom_base, &self.telescope]
            .into_iter()
            .chain(self.payload.as_ref())
    }

    /// Total mass (kg) and CG (machine frame, m).
    pub fn mass_and_cg(&self) -> (f64, Point3<f64>) {
        let m: f64 = self.bodies().map(|b| b.mass_kg).sum();
        let mut s = Vector3::zeros();
        for b in self.bodies() {
            s += b.com_m.coords * b.mass_kg;
        }
        (m, Point3::from(s / m))
    }

    /// The rotation taking boom-frame directions at this build to another effective angle.
    pub fn boom_rotation_to(&self, effective_rad: f64) -> Rotation3<f64> {
        // Raising the boom is a rotation about −y.
        Rotation3::from_axis_angle(&-Vector3::y_axis(), effective_rad - self.boom_effective_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn assembly_mass_and_cg_are_the_kernels() {
        let m = SimMachine::reference();
        for &(a, e, p) in &[(-0.1, 0.0, 0.0), (0.5, 1.0, 1600.0), (1.08, 1.24, 800.0)] {
            let asm = Assembly::new(&m, a, e, p).unwrap();
            let k = m.mass.state(a, e, p).unwrap();
            let (mass, cg) = asm.mass_and_cg();
            assert_relative_eq!(mass, k.mass_kg, epsilon = 1e-9);
            assert_relative_eq!(cg, k.cg_m, epsilon = 1e-9);
            for b in asm.bodies() {
                assert!(is_positive_definite(&b.inertia_kgm2));
            }
        }
    }
}
