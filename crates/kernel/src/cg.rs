//! Mass and centre of gravity: the component model (chassis, boom, telescope, attachment,
//! payload) and the dual-weighing method of the paper's Annex 2 (corrected).
//!
//! The boom lies in the machine x–z plane at `y = boom.pivot_m.y`. With the effective boom
//! angle `θ = angle_gain·θ_measured + angle_offset` (a linear map from the angle sensor to the
//! boom's geometric axis, fitted per machine), the boom axis is `u = (cos θ, 0, sin θ)` and its
//! normal `n = (−sin θ, 0, cos θ)`. A point given as `(along, normal)` in the boom frame sits
//! at `pivot + along·u + normal·n`.

use nalgebra::{Matrix3, Point3, Vector3};

use crate::error::{check_input, check_param, Field, KernelError};
use crate::frames::GRAVITY_MPS2;
use crate::Input;

/// The boom and what it carries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoomModel {
    /// Boom foot pin, machine frame, m.
    pub pivot_m: Point3<f64>,
    /// Gain of the measured → effective boom angle map (1 for an ideal sensor).
    pub angle_gain: f64,
    /// Offset of the measured → effective boom angle map, rad.
    pub angle_offset_rad: f64,
    /// Mass of the parts that rotate with the boom but do not extend (base section, lift
    /// cylinder share), kg.
    pub base_mass_kg: f64,
    /// Their CG in the boom frame: along the boom axis from the pivot, m.
    pub base_cg_along_m: f64,
    /// Their CG in the boom frame: along the boom normal, m.
    pub base_cg_normal_m: f64,
    /// Mass that moves 1:1 with the telescopic extension (inner sections, carriage,
    /// attachment), kg.
    pub moving_mass_kg: f64,
    /// CG of the moving mass at zero extension, along the boom axis, m.
    pub moving_cg_along_m: f64,
    /// CG of the moving mass, along the boom normal, m.
    pub moving_cg_normal_m: f64,
    /// Boom tip (attachment pin) at zero extension, along the boom axis, m.
    pub tip_along_m: f64,
    /// Boom tip, along the boom normal, m.
    pub tip_normal_m: f64,
    /// Payload CG (the load centre) relative to the boom tip, machine frame with the forks
    /// level, m. Lateral offsets of real payloads go in `.y`.
    pub load_centre_from_tip_m: Vector3<f64>,
    /// Full telescopic extension, m.
    pub max_extension_m: f64,
    /// Lowest boom angle the sensor may report, rad.
    pub min_angle_rad: f64,
    /// Highest boom angle the sensor may report, rad.
    pub max_angle_rad: f64,
}

/// The machine's mass model: a chassis point mass with a radius of gyration, plus the boom.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassModel {
    /// Chassis mass including cab, engine, axles and counterweight, kg.
    pub chassis_mass_kg: f64,
    /// Chassis CG, machine frame, m.
    pub chassis_cg_m: Point3<f64>,
    /// Chassis radius of gyration (isotropic), m: its own inertia is `m·k²` about any axis.
    pub chassis_gyration_m: f64,
    /// The boom.
    pub boom: BoomModel,
    /// Largest payload accepted, kg.
    pub max_payload_kg: f64,
}

/// Mass properties of one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassState {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Global CG, machine frame, m.
    pub cg_m: Point3<f64>,
    /// Inertia tensor about the CG, machine axes, kg·m².
    pub inertia_kgm2: Matrix3<f64>,
    /// Payload CG (load centre), machine frame, m.
    pub payload_cg_m: Point3<f64>,
    /// CG of the extending boom mass, machine frame, m.
    pub moving_cg_m: Point3<f64>,
}

impl MassState {
    /// A mass state from a given CG and mass (a `--cg`/`--mass` override): inertia of a solid
    /// whose radius of gyration is `gyration_m` about every axis.
    pub fn point(
        mass_kg: f64,
        cg_m: Point3<f64>,
        gyration_m: f64,
    ) -> Result<MassState, KernelError> {
        check_param(mass_kg, 1.0, 1.0e6, Field::Mass)?;
        for c in cg_m.coords.iter() {
            check_param(*c, -50.0, 50.0, Field::Cg)?;
        }
        check_param(gyration_m, 0.0, 20.0, Field::Mass)?;
        Ok(MassState {
            mass_kg,
            cg_m,
            inertia_kgm2: Matrix3::identity() * (mass_kg * gyration_m * gyration_m),
            payload_cg_m: cg_m,
            moving_cg_m: cg_m,
        })
    }

    /// Weight, N.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY_MPS2
    }
}

impl BoomModel {
    /// Effective geometric boom angle for a measured angle, rad.
    pub fn effective_angle_rad(&self, measured_rad: f64) -> f64 {
        self.angle_gain * measured_rad + self.angle_offset_rad
    }

    /// `(u, n)`: boom axis and boom normal for a measured angle.
    pub fn axes(&self, measured_rad: f64) -> (Vector3<f64>, Vector3<f64>) {
        let t = self.effective_angle_rad(measured_rad);
        let (s, c) = crate::trig::sin_cos(t);
        (Vector3::new(c, 0.0, s), Vector3::new(-s, 0.0, c))
    }

    /// Point `(along, normal)` of the boom frame in the machine frame.
    pub fn point(&self, measured_rad: f64, along_m: f64, normal_m: f64) -> Point3<f64> {
        let (u, n) = self.axes(measured_rad);
        self.pivot_m + u * along_m + n * normal_m
    }

    /// Boom tip (attachment pin) at a measured angle and extension.
    pub fn tip(&self, measured_rad: f64, extension_m: f64) -> Point3<f64> {
        self.point(
            measured_rad,
            self.tip_along_m + extension_m,
            self.tip_normal_m,
        )
    }
}

impl MassModel {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), KernelError> {
        let b = &self.boom;
        check_param(self.chassis_mass_kg, 1.0, 1.0e6, Field::Mass)?;
        check_param(b.base_mass_kg, 0.0, 1.0e6, Field::Mass)?;
        check_param(b.moving_mass_kg, 0.0, 1.0e6, Field::Mass)?;
        check_param(self.max_payload_kg, 0.0, 1.0e6, Field::Mass)?;
        check_param(self.chassis_gyration_m, 0.0, 20.0, Field::Mass)?;
        for c in self
            .chassis_cg_m
            .coords
            .iter()
            .chain(b.pivot_m.coords.iter())
        {
            check_param(*c, -50.0, 50.0, Field::Cg)?;
        }
        for v in [
            b.angle_gain,
            b.angle_offset_rad,
            b.base_cg_along_m,
            b.base_cg_normal_m,
            b.moving_cg_along_m,
            b.moving_cg_normal_m,
            b.tip_along_m,
            b.tip_normal_m,
            b.load_centre_from_tip_m.x,
            b.load_centre_from_tip_m.y,
            b.load_centre_from_tip_m.z,
        ] {
            check_param(v, -50.0, 50.0, Field::Boom)?;
        }
        check_param(b.max_extension_m, 0.0, 50.0, Field::Boom)?;
        check_param(b.min_angle_rad, -1.6, 1.6, Field::Boom)?;
        check_param(b.max_angle_rad, b.min_angle_rad, 1.6, Field::Boom)?;
        Ok(())
    }

    /// Unladen mass, kg.
    pub fn unladen_mass_kg(&self) -> f64 {
        self.chassis_mass_kg + self.boom.base_mass_kg + self.boom.moving_mass_kg
    }

    /// Mass, CG and inertia for a boom angle (measured, rad), extension (m) and payload (kg).
    /// Inputs outside the machine's range are errors, never clamped.
    pub fn state(
        &self,
        boom_angle_rad: f64,
        extension_m: f64,
        payload_kg: f64,
    ) -> Result<MassState, KernelError> {
        let mut out = MassState {
            mass_kg: 0.0,
            cg_m: Point3::origin(),
            inertia_kgm2: Matrix3::zeros(),
            payload_cg_m: Point3::origin(),
            moving_cg_m: Point3::origin(),
        };
        self.state_into(boom_angle_rad, extension_m, payload_kg, &mut out)?;
        Ok(out)
    }

    /// [`MassModel::state`] written into `out` (left unspecified on error).
    pub fn state_into(
        &self,
        boom_angle_rad: f64,
        extension_m: f64,
        payload_kg: f64,
        out: &mut MassState,
    ) -> Result<(), KernelError> {
        let b = &self.boom;
        // Small tolerances: sensors report slightly past their end stops.
        let tol_angle = 2f64.to_radians();
        check_input(
            boom_angle_rad,
            b.min_angle_rad - tol_angle,
            b.max_angle_rad + tol_angle,
            Input::BoomAngle,
        )?;
        check_input(
            extension_m,
            -0.05,
            b.max_extension_m + 0.05,
            Input::BoomExtension,
        )?;
        check_input(payload_kg, 0.0, self.max_payload_kg * 1.5, Input::Payload)?;

        let (u, n) = b.axes(boom_angle_rad);
        let at = |along_m: f64, normal_m: f64| b.pivot_m + u * along_m + n * normal_m;
        let base = at(b.base_cg_along_m, b.base_cg_normal_m);
        let moving = at(b.moving_cg_along_m + extension_m, b.moving_cg_normal_m);
        let payload = at(b.tip_along_m + extension_m, b.tip_normal_m) + b.load_centre_from_tip_m;
        // Second moments about the machine origin, `S = Σ m·r·rᵀ` (six entries), then about
        // the CG, `S_G = S − M·c·cᵀ`, and `I_G = tr(S_G)·1 − S_G` plus the chassis' own
        // `m·k²·1`: the products do not wait for the CG.
        let c = self.chassis_cg_m.coords;
        let parts = [
            (self.chassis_mass_kg, c),
            (b.base_mass_kg, base.coords),
            (b.moving_mass_kg, moving.coords),
            (payload_kg, payload.coords),
        ];
        let mut mass = 0.0;
        let mut moment = Vector3::zeros();
        let mut second = [0.0; 6];
        for (m, r) in &parts {
            let mr = r * *m;
            mass += m;
            moment += mr;
            for (s, v) in second.iter_mut().zip([
                mr.x * r.x,
                mr.y * r.y,
                mr.z * r.z,
                mr.x * r.y,
                mr.x * r.z,
                mr.y * r.z,
            ]) {
                *s += v;
            }
        }
        let cg = Point3::from(moment * (1.0 / mass));
        let g = &cg.coords;
        let [xx, yy, zz, xy, xz, yz] = [
            second[0] - g.x * moment.x,
            second[1] - g.y * moment.y,
            second[2] - g.z * moment.z,
            second[3] - g.x * moment.y,
            second[4] - g.x * moment.z,
            second[5] - g.y * moment.z,
        ];
        let own = self.chassis_mass_kg * self.chassis_gyration_m * self.chassis_gyration_m;
        #[rustfmt::skip]
        let inertia = Matrix3::new(
            own + yy + zz, -xy, -xz,
            -xy, own + xx + zz, -yz,
            -xz, -yz, own + xx + yy,
        );
        *out = MassState {
            mass_kg: mass,
            cg_m: cg,
            inertia_kgm2: inertia,
            payload_cg_m: payload,
            moving_cg_m: moving,
        };
        Ok(())
    }
}

/// Wheel-scale readings for the dual-weighing method (N).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelLoads {
    /// Front right, N.
    pub fr_n: f64,
    /// Front left, N.
    pub fl_n: f64,
    /// Rear right, N.
    pub rr_n: f64,
    /// Rear left, N.
    pub rl_n: f64,
}

impl WheelLoads {
    /// Sum of the four, N.
    pub fn total_n(&self) -> f64 {
        self.fr_n + self.fl_n + self.rr_n + self.rl_n
    }
    /// Front axle load, N.
    pub fn front_n(&self) -> f64 {
        self.fr_n + self.fl_n
    }
}

/// How the tilted weighing was measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TiltedWeighing {
    /// The rear axle is lifted by `angle_rad` and the scales read vertical loads (A17).
    VerticalLoads {
        /// Inclination of the machine, rad (front down is positive).
        angle_rad: f64,
        /// Loads read on the tilted machine.
        loads: WheelLoads,
    },
    /// The machine stands on a platform tilted nose-down by `angle_rad` and the scales (on the
    /// platform) read loads normal to it.
    PlatformNormalLoads {
        /// Platform tilt, rad (nose down positive).
        angle_rad: f64,
        /// Loads read on the tilted platform.
        loads: WheelLoads,
    },
}

/// CG from the dual-weighing method (Annex 2 corrected): X from A14, Y from the corrected A15
/// (`Y = [T_f/2·(W_FL − W_FR) + T_r/2·(W_RL − W_RR)]/W` for y to the left), Z from A17 for
/// vertical loads or `Z = b·(N_f,tilt − N_f,level·cos θ)/(W·sin θ)` for normal loads on a
/// tilted platform. Z is the height above the contact plane.
pub fn cg_from_dual_weighing(
    wheelbase_m: f64,
    front_track_m: f64,
    rear_track_m: f64,
    level: &WheelLoads,
    tilted: &TiltedWeighing,
) -> Result<Point3<f64>, KernelError> {
    let w = level.total_n();
    check_param(w, 1.0, 1.0e8, Field::Mass)?;
    let x = wheelbase_m * level.front_n() / w;
    let y = (front_track_m / 2.0 * (level.fl_n - level.fr_n)
        + rear_track_m / 2.0 * (level.rl_n - level.rr_n))
        / w;
    let z = match *tilted {
        TiltedWeighing::VerticalLoads { angle_rad, loads } => {
            check_param(angle_rad, 1e-3, 1.5, Field::Threshold)?;
            wheelbase_m * (loads.front_n() - level.front_n()) / (w * libm::tan(angle_rad))
        }
        TiltedWeighing::PlatformNormalLoads { angle_rad, loads } => {
            check_param(angle_rad, 1e-3, 1.5, Field::Threshold)?;
            wheelbase_m * (loads.front_n() - level.front_n() * libm::cos(angle_rad))
                / (w * libm::sin(angle_rad))
        }
    };
    Ok(Point3::new(x, y, z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn model() -> MassModel {
        MassModel {
            chassis_mass_kg: 2000.0,
            chassis_cg_m: Point3::new(0.7, -0.05, 0.6),
            chassis_gyration_m: 0.8,
            boom: BoomModel {
                pivot_m: Point3::new(-0.2, 0.0, 1.2),
                angle_gain: 1.0,
                angle_offset_rad: 0.0,
                base_mass_kg: 300.0,
                base_cg_along_m: 1.0,
                base_cg_normal_m: 0.0,
                moving_mass_kg: 400.0,
                moving_cg_along_m: 2.0,
                moving_cg_normal_m: 0.0,
                tip_along_m: 3.0,
                tip_normal_m: 0.0,
                load_centre_from_tip_m: Vector3::new(0.5, -0.09, 0.0),
                max_extension_m: 1.24,
                min_angle_rad: -0.3,
                max_angle_rad: 1.1,
            },
            max_payload_kg: 1600.0,
        }
    }

    #[test]
    fn extension_moves_the_cg_by_the_lever_rule() {
        let m = model();
        m.validate().unwrap();
        let a = m.state(0.0, 0.0, 1000.0).unwrap();
        let b = m.state(0.0, 1.0, 1000.0).unwrap();
        // (moving + payload) / total of the 1 m extension, along the horizontal boom.
        let expect = (400.0 + 1000.0) / 3700.0;
        assert_relative_eq!(b.cg_m.x - a.cg_m.x, expect, epsilon = 1e-12);
        assert_relative_eq!(b.cg_m.z, a.cg_m.z, epsilon = 1e-12);
        assert_relative_eq!(a.mass_kg, 3700.0);
    }

    #[test]
    fn inertia_is_symmetric_positive_and_parallel_axis_consistent() {
        let m = model();
        let (angle, extension, payload) = (0.5, 0.6, 800.0);
        let s = m.state(angle, extension, payload).unwrap();
        let i = s.inertia_kgm2;
        assert_relative_eq!(i, i.transpose(), epsilon = 1e-9);
        let eig = i.symmetric_eigenvalues();
        assert!(eig.iter().all(|e| *e > 0.0));
        // Summed directly about the CG, part by part: m·(|d|²·1 − d·dᵀ), d = r − c.
        let b = &m.boom;
        let parts = [
            (m.chassis_mass_kg, m.chassis_cg_m),
            (
                b.base_mass_kg,
                b.point(angle, b.base_cg_along_m, b.base_cg_normal_m),
            ),
            (b.moving_mass_kg, s.moving_cg_m),
            (payload, s.payload_cg_m),
        ];
        let k = m.chassis_gyration_m;
        let mut direct = Matrix3::identity() * (m.chassis_mass_kg * k * k);
        for (mass, r) in parts {
            let d = r - s.cg_m;
            direct += (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mass;
        }
        assert_relative_eq!(i, direct, max_relative = 1e-12);
        // The products of inertia are not all zero here (load centre off the centre line).
        assert!(i[(0, 1)].abs() > 1.0 && i[(0, 2)].abs() > 1.0);
    }

    #[test]
    fn out_of_range_configuration_is_an_error_not_a_clamp() {
        let m = model();
        assert!(matches!(
            m.state(0.0, 2.0, 0.0),
            Err(KernelError::OutOfRange {
                input: Input::BoomExtension,
                ..
            })
        ));
        assert!(matches!(
            m.state(f64::NAN, 0.0, 0.0),
            Err(KernelError::NonFinite {
                input: Input::BoomAngle
            })
        ));
        assert!(m.state(0.0, 0.0, -1.0).is_err());
    }

    /// Dual weighing recovers a known CG from reactions computed by statics, for both the
    /// axle-lift (vertical loads) and the tilted-platform (normal loads) variants.
    #[test]
    fn dual_weighing_recovers_the_cg() {
        let (b, tf, tr) = (1.75, 1.256, 1.30);
        let (x, y, z) = (0.76, -0.06, 0.70);
        let w = 30000.0;
        // Level: statics of a rigid 4-wheel body, lateral split per axle proportional to y.
        let front = w * x / b;
        let rear = w - front;
        // Choose a split that satisfies both moment equations: same lateral ratio per axle.
        let k = y / (tf / 2.0 * front / w + tr / 2.0 * rear / w);
        let level = WheelLoads {
            fl_n: front / 2.0 * (1.0 + k),
            fr_n: front / 2.0 * (1.0 - k),
            rl_n: rear / 2.0 * (1.0 + k),
            rr_n: rear / 2.0 * (1.0 - k),
        };
        let theta: f64 = 0.2;
        // Axle lift (nose down by θ): vertical loads, front share = (x cos θ + z sin θ)/(b cos θ).
        let front_v = w * (x * theta.cos() + z * theta.sin()) / (b * theta.cos());
        let lifted = WheelLoads {
            fl_n: front_v / 2.0,
            fr_n: front_v / 2.0,
            rl_n: (w - front_v) / 2.0,
            rr_n: (w - front_v) / 2.0,
        };
        let g = cg_from_dual_weighing(
            b,
            tf,
            tr,
            &level,
            &TiltedWeighing::VerticalLoads {
                angle_rad: theta,
                loads: lifted,
            },
        )
        .unwrap();
        assert_relative_eq!(g, Point3::new(x, y, z), epsilon = 1e-9);
        // Platform tilted nose-down by θ: normal loads, front = W(x cos θ + z sin θ)/b.
        let front_n = w * (x * theta.cos() + z * theta.sin()) / b;
        let tilted = WheelLoads {
            fl_n: front_n / 2.0,
            fr_n: front_n / 2.0,
            rl_n: (w * theta.cos() - front_n) / 2.0,
            rr_n: (w * theta.cos() - front_n) / 2.0,
        };
        let g = cg_from_dual_weighing(
            b,
            tf,
            tr,
            &level,
            &TiltedWeighing::PlatformNormalLoads {
                angle_rad: theta,
                loads: tilted,
            },
        )
        .unwrap();
        assert_relative_eq!(g, Point3::new(x, y, z), epsilon = 1e-9);
    }
}
