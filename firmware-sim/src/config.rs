//! The simulator's own `[sim]` table of the machine file: a typed serde struct with defaults
//! (so a file without `[sim]` works), parsed from the same TOML text the machine crate reads,
//! then validated into SI units ([`SimParams`]).
//!
//! ```toml
//! [sim]
//! dt_s = 0.001
//! rear_axle_mass_kg = 300.0
//! liftoff_threshold_n = 50.0
//! anti_slide = "fig9b"            # or "tyre"
//! [sim.platform]
//! tilt_rate_deg_s = 0.5
//! [sim.sensors.inclinometer]
//! rate_hz = 100.0
//! noise_std = 0.0005              # SI unit of the node's inputs (rad here)
//! ```

use serde::Deserialize;

use crate::error::SimError;

/// How the wheels are kept from sliding on the platform.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AntiSlide {
    /// The real rig's chocks, paper Figure 9 case b: lateral (machine y) constraints on the
    /// two wheels of the downhill side and a longitudinal (machine x) constraint on the rear
    /// wheel of that side (see [`crate::plant::chock_layout`] for longitudinal headings).
    /// Constant-stiffness in-plane spring-dampers anchored to the turntable.
    Fig9b,
    /// Tyre in-plane stiffness proportional to the tyre's normal load (sticking tyres whose
    /// cornering stiffness grows with load). In equilibrium every tyre's in-plane force is
    /// then proportional to its normal force: the kernel's "friction used uniformly".
    Tyre,
}

/// Which side's wheels carry the lateral chocks in [`AntiSlide::Fig9b`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ChockSide {
    /// From the heading: case b on the downhill side for lateral headings, its longitudinal
    /// mirror for longitudinal ones ([`crate::plant::chock_layout`]).
    Auto,
    /// Right-hand wheels (FR, RR), longitudinal on RR: the paper's choice.
    Right,
    /// Left-hand wheels (FL, RL), longitudinal on RL.
    Left,
}

/// `[sim]` as written in the file (degrees where the key says `_deg`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawSim {
    /// Fixed time step, s.
    pub dt_s: f64,
    /// Number of rapier solver iterations per step.
    pub solver_iterations: usize,
    /// Mass of the rear axle with its wheels, kg (taken out of the kernel's chassis mass).
    pub rear_axle_mass_kg: f64,
    /// Height of the rear axle's CG above the ground, m; default: the tyre radius.
    pub rear_axle_cg_height_m: Option<f64>,
    /// Radii of gyration of the rear axle about machine x, y, z, m.
    pub rear_axle_gyration_m: [f64; 3],
    /// Radius of gyration of each boom part about the axes normal to the boom, m.
    pub boom_gyration_m: f64,
    /// Radius of gyration of each boom part about its own axis, m.
    pub boom_axial_gyration_m: f64,
    /// Radius of gyration of the payload (isotropic), m.
    pub payload_gyration_m: f64,
    /// A tyre whose normal force falls below this has lifted off, N.
    pub liftoff_threshold_n: f64,
    /// Chassis rotation relative to the platform that counts as overturned, degrees.
    pub overturn_deg: f64,
    /// Anti-slide model.
    pub anti_slide: AntiSlide,
    /// Side of the lateral chocks ([`AntiSlide::Fig9b`]).
    pub chock_side: ChockSide,
    /// In-plane stiffness of a chock ([`AntiSlide::Fig9b`]), N/m; with [`AntiSlide::Tyre`]
    /// the stiffness at a normal load of 10 kN.
    pub anti_slide_stiffness_n_per_m: f64,
    /// Damping ratio of the in-plane constraints (per wheel, on a quarter of the mass).
    pub anti_slide_damping_ratio: f64,
    /// Natural frequency of the boom position servos (elevation, extension, fork levelling),
    /// rad/s.
    pub servo_frequency_rad_s: f64,
    /// Platform ramps.
    pub platform: RawPlatform,
    /// Boom actuator rates.
    pub boom: RawBoomRates,
    /// Sensor nodes.
    pub sensors: RawSensors,
}

impl Default for RawSim {
    fn default() -> RawSim {
        RawSim {
            dt_s: 0.001,
            solver_iterations: 1,
            rear_axle_mass_kg: 300.0,
            rear_axle_cg_height_m: None,
            rear_axle_gyration_m: [0.5, 0.25, 0.5],
            boom_gyration_m: 1.0,
            boom_axial_gyration_m: 0.15,
            payload_gyration_m: 0.4,
            liftoff_threshold_n: 10.0,
            overturn_deg: 20.0,
            anti_slide: AntiSlide::Fig9b,
            chock_side: ChockSide::Auto,
            anti_slide_stiffness_n_per_m: 2.0e6,
            anti_slide_damping_ratio: 0.7,
            servo_frequency_rad_s: 400.0,
            platform: RawPlatform::default(),
            boom: RawBoomRates::default(),
            sensors: RawSensors::default(),
        }
    }
}

/// `[sim.platform]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawPlatform {
    /// Tilt ramp rate of the ISO tests (slow, quasi-static), deg/s.
    pub tilt_rate_deg_s: f64,
    /// Fast tilt rate used to reach a sweep's fixed tilt, deg/s.
    pub fast_tilt_rate_deg_s: f64,
    /// Turntable rate, deg/s.
    pub heading_rate_deg_s: f64,
    /// Settling time on the level platform before a test, s.
    pub settle_s: f64,
    /// Factor on the tyre damping while settling (level platform, sweep points), to damp the
    /// start transient of the lightly damped roll mode; 1 during every measured phase.
    pub settle_damping_factor: f64,
    /// Settling time at a sweep point before averaging, s.
    pub sweep_settle_s: f64,
    /// Averaging window at a sweep point, s.
    pub sweep_average_s: f64,
}

impl Default for RawPlatform {
    fn default() -> RawPlatform {
        RawPlatform {
            tilt_rate_deg_s: 0.5,
            fast_tilt_rate_deg_s: 3.0,
            heading_rate_deg_s: 10.0,
            settle_s: 3.0,
            settle_damping_factor: 10.0,
            sweep_settle_s: 1.5,
            sweep_average_s: 0.25,
        }
    }
}

/// `[sim.boom]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawBoomRates {
    /// Boom elevation rate, deg/s.
    pub angle_rate_deg_s: f64,
    /// Telescope rate, m/s.
    pub extension_rate_m_s: f64,
}

impl Default for RawBoomRates {
    fn default() -> RawBoomRates {
        RawBoomRates {
            angle_rate_deg_s: 5.0,
            extension_rate_m_s: 0.1,
        }
    }
}

/// One sensor node as written: SI units of the node's inputs for `noise_std`, `bias`,
/// `quantum` (rad for angles, m/s² for accelerations, N for the load cell…).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawSensor {
    /// Transmission rate, Hz.
    pub rate_hz: f64,
    /// Measurement-to-bus latency, s (the frame carries a sample this old).
    #[serde(default)]
    pub latency_s: f64,
    /// Standard deviation of white Gaussian noise.
    #[serde(default)]
    pub noise_std: f64,
    /// Constant bias.
    #[serde(default)]
    pub bias: f64,
    /// Quantisation step (0: none; the DBC's own resolution applies on top).
    #[serde(default)]
    pub quantum: f64,
}

impl RawSensor {
    fn new(rate_hz: f64, latency_s: f64, noise_std: f64) -> RawSensor {
        RawSensor {
            rate_hz,
            latency_s,
            noise_std,
            bias: 0.0,
            quantum: 0.0,
        }
    }
}

/// `[sim.sensors]`: one table per node.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawSensors {
    /// Rear-axle load cell (`rear_axle_load`, N).
    pub load_cell: RawSensor,
    /// Chassis inclinometer (`pitch`, `roll`, rad).
    pub inclinometer: RawSensor,
    /// Boom angle sensor (`boom_angle`, rad).
    pub boom_angle: RawSensor,
    /// Boom extension sensor (`boom_extension`, m).
    pub boom_extension: RawSensor,
    /// Payload (LMI) mass estimate (`payload`, kg).
    pub payload: RawSensor,
    /// IMU accelerometer (`accel_x/y/z`, m/s², gravity removed).
    pub imu_accel: RawSensor,
    /// IMU gyro (`roll_rate`, `pitch_rate`, rad/s).
    pub imu_gyro: RawSensor,
    /// Rear-axle oscillation angle sensor (`axle_angle`, rad).
    pub axle_angle: RawSensor,
}

impl Default for RawSensors {
    fn default() -> RawSensors {
        RawSensors {
            load_cell: RawSensor::new(100.0, 0.002, 20.0),
            inclinometer: RawSensor::new(100.0, 0.005, 0.0005),
            boom_angle: RawSensor::new(50.0, 0.002, 0.001),
            boom_extension: RawSensor::new(50.0, 0.002, 0.001),
            payload: RawSensor::new(10.0, 0.01, 5.0),
            imu_accel: RawSensor::new(100.0, 0.002, 0.02),
            imu_gyro: RawSensor::new(100.0, 0.002, 0.002),
            axle_angle: RawSensor::new(50.0, 0.002, 0.0005),
        }
    }
}

#[derive(Deserialize)]
struct FileWithSim {
    #[serde(default)]
    sim: RawSim,
}

/// The validated `[sim]` parameters, SI (radians).
#[derive(Clone, Debug)]
pub struct SimParams {
    /// Fixed time step, s.
    pub dt_s: f64,
    /// rapier solver iterations.
    pub solver_iterations: usize,
    /// Rear axle mass, kg.
    pub rear_axle_mass_kg: f64,
    /// Rear axle CG height, m (None: tyre radius).
    pub rear_axle_cg_height_m: Option<f64>,
    /// Rear axle radii of gyration (x, y, z), m.
    pub rear_axle_gyration_m: [f64; 3],
    /// Boom parts' transverse radius of gyration, m.
    pub boom_gyration_m: f64,
    /// Boom parts' axial radius of gyration, m.
    pub boom_axial_gyration_m: f64,
    /// Payload radius of gyration, m.
    pub payload_gyration_m: f64,
    /// Lift-off threshold on a tyre's normal force, N.
    pub liftoff_threshold_n: f64,
    /// Overturn detection angle (chassis relative to platform), rad.
    pub overturn_rad: f64,
    /// Anti-slide model.
    pub anti_slide: AntiSlide,
    /// Chock side.
    pub chock_side: ChockSide,
    /// Anti-slide stiffness, N/m.
    pub anti_slide_stiffness_n_per_m: f64,
    /// Anti-slide damping ratio.
    pub anti_slide_damping_ratio: f64,
    /// Servo natural frequency, rad/s.
    pub servo_frequency_rad_s: f64,
    /// Slow ISO tilt rate, rad/s.
    pub tilt_rate_rad_s: f64,
    /// Fast tilt rate, rad/s.
    pub fast_tilt_rate_rad_s: f64,
    /// Turntable rate, rad/s.
    pub heading_rate_rad_s: f64,
    /// Level settling time, s.
    pub settle_s: f64,
    /// Tyre damping factor while settling.
    pub settle_damping_factor: f64,
    /// Sweep settling time, s.
    pub sweep_settle_s: f64,
    /// Sweep averaging window, s.
    pub sweep_average_s: f64,
    /// Boom elevation rate, rad/s.
    pub boom_rate_rad_s: f64,
    /// Telescope rate, m/s.
    pub extension_rate_m_s: f64,
    /// Sensor nodes.
    pub sensors: RawSensors,
}

fn check(value: f64, min: f64, max: f64, key: &'static str) -> Result<f64, SimError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(value)
    } else {
        Err(SimError::Config {
            key,
            value,
            min,
            max,
        })
    }
}

impl RawSim {
    /// Reads `[sim]` from a machine file's TOML text (absent: all defaults).
    pub fn from_toml_str(text: &str) -> Result<RawSim, SimError> {
        let f: FileWithSim = toml::from_str(text).map_err(|e| SimError::Toml(e.to_string()))?;
        Ok(f.sim)
    }

    /// Validates and converts to SI.
    pub fn validate(&self) -> Result<SimParams, SimError> {
        let p = &self.platform;
        let s = &self.sensors;
        for (node, key) in [
            (&s.load_cell, "sim.sensors.load_cell.rate_hz"),
            (&s.inclinometer, "sim.sensors.inclinometer.rate_hz"),
            (&s.boom_angle, "sim.sensors.boom_angle.rate_hz"),
            (&s.boom_extension, "sim.sensors.boom_extension.rate_hz"),
            (&s.payload, "sim.sensors.payload.rate_hz"),
            (&s.imu_accel, "sim.sensors.imu_accel.rate_hz"),
            (&s.imu_gyro, "sim.sensors.imu_gyro.rate_hz"),
            (&s.axle_angle, "sim.sensors.axle_angle.rate_hz"),
        ] {
            check(node.rate_hz, 0.1, 1000.0, key)?;
            check(node.latency_s, 0.0, 1.0, "sim.sensors.*.latency_s")?;
            check(node.noise_std, 0.0, 1.0e5, "sim.sensors.*.noise_std")?;
            check(node.bias, -1.0e5, 1.0e5, "sim.sensors.*.bias")?;
            check(node.quantum, 0.0, 1.0e5, "sim.sensors.*.quantum")?;
        }
        if !(1..=64).contains(&self.solver_iterations) {
            return Err(SimError::Config {
                key: "sim.solver_iterations",
                value: self.solver_iterations as f64,
                min: 1.0,
                max: 64.0,
            });
        }
        if let Some(h) = self.rear_axle_cg_height_m {
            check(h, 0.0, 3.0, "sim.rear_axle_cg_height_m")?;
        }
        for g in self.rear_axle_gyration_m {
            check(g, 0.01, 5.0, "sim.rear_axle_gyration_m")?;
        }
        Ok(SimParams {
            dt_s: check(self.dt_s, 1.0e-4, 0.01, "sim.dt_s")?,
            solver_iterations: self.solver_iterations,
            rear_axle_mass_kg: check(self.rear_axle_mass_kg, 1.0, 1.0e5, "sim.rear_axle_mass_kg")?,
            rear_axle_cg_height_m: self.rear_axle_cg_height_m,
            rear_axle_gyration_m: self.rear_axle_gyration_m,
            boom_gyration_m: check(self.boom_gyration_m, 0.01, 10.0, "sim.boom_gyration_m")?,
            boom_axial_gyration_m: check(
                self.boom_axial_gyration_m,
                0.01,
                10.0,
                "sim.boom_axial_gyration_m",
            )?,
            payload_gyration_m: check(
                self.payload_gyration_m,
                0.01,
                10.0,
                "sim.payload_gyration_m",
            )?,
            liftoff_threshold_n: check(
                self.liftoff_threshold_n,
                0.0,
                1.0e5,
                "sim.liftoff_threshold_n",
            )?,
            overturn_rad: check(self.overturn_deg, 1.0, 80.0, "sim.overturn_deg")?.to_radians(),
            anti_slide: self.anti_slide,
            chock_side: self.chock_side,
            anti_slide_stiffness_n_per_m: check(
                self.anti_slide_stiffness_n_per_m,
                1.0e3,
                1.0e9,
                "sim.anti_slide_stiffness_n_per_m",
            )?,
            anti_slide_damping_ratio: check(
                self.anti_slide_damping_ratio,
                0.0,
                10.0,
                "sim.anti_slide_damping_ratio",
            )?,
            servo_frequency_rad_s: check(
                self.servo_frequency_rad_s,
                1.0,
                1.0e4,
                "sim.servo_frequency_rad_s",
            )?,
            tilt_rate_rad_s: check(
                p.tilt_rate_deg_s,
                1.0e-3,
                90.0,
                "sim.platform.tilt_rate_deg_s",
            )?
            .to_radians(),
            fast_tilt_rate_rad_s: check(
                p.fast_tilt_rate_deg_s,
                1.0e-3,
                90.0,
                "sim.platform.fast_tilt_rate_deg_s",
            )?
            .to_radians(),
            heading_rate_rad_s: check(
                p.heading_rate_deg_s,
                1.0e-3,
                360.0,
                "sim.platform.heading_rate_deg_s",
            )?
            .to_radians(),
            settle_s: check(p.settle_s, 0.0, 60.0, "sim.platform.settle_s")?,
            settle_damping_factor: check(
                p.settle_damping_factor,
                1.0,
                100.0,
                "sim.platform.settle_damping_factor",
            )?,
            sweep_settle_s: check(p.sweep_settle_s, 0.0, 60.0, "sim.platform.sweep_settle_s")?,
            sweep_average_s: check(p.sweep_average_s, 0.0, 10.0, "sim.platform.sweep_average_s")?,
            boom_rate_rad_s: check(
                self.boom.angle_rate_deg_s,
                1.0e-3,
                90.0,
                "sim.boom.angle_rate_deg_s",
            )?
            .to_radians(),
            extension_rate_m_s: check(
                self.boom.extension_rate_m_s,
                1.0e-4,
                10.0,
                "sim.boom.extension_rate_m_s",
            )?,
            sensors: self.sensors.clone(),
        })
    }
}

impl Default for SimParams {
    fn default() -> SimParams {
        // The defaults are valid by construction (tested).
        RawSim::default()
            .validate()
            .expect("default [sim] is valid")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_without_sim_gets_the_defaults() {
        let raw = RawSim::from_toml_str("[machine]\nname = \"x\"\n").unwrap();
        let p = raw.validate().unwrap();
        assert_eq!(p.dt_s, 0.001);
        assert_eq!(p.anti_slide, AntiSlide::Fig9b);
    }

    #[test]
    fn sim_keys_are_read_and_checked() {
        let text =
            "[sim]\ndt_s = 0.002\nanti_slide = \"tyre\"\n[sim.platform]\ntilt_rate_deg_s = 1.0\n\
                    [sim.sensors.load_cell]\nrate_hz = 50.0\nnoise_std = 5.0\n";
        let p = RawSim::from_toml_str(text).unwrap().validate().unwrap();
        assert_eq!(p.dt_s, 0.002);
        assert_eq!(p.anti_slide, AntiSlide::Tyre);
        assert!((p.tilt_rate_rad_s - 1f64.to_radians()).abs() < 1e-15);
        assert_eq!(p.sensors.load_cell.rate_hz, 50.0);
        let bad = RawSim::from_toml_str("[sim]\ndt_s = 1.0\n")
            .unwrap()
            .validate();
        assert!(matches!(
            bad,
            Err(SimError::Config {
                key: "sim.dt_s",
                ..
            })
        ));
        assert!(RawSim::from_toml_str("[sim]\nbogus = 1\n").is_err());
    }
}
