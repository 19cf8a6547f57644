//! Sensor nodes: each samples the plant's ground truth at its own rate, adds bias and white
//! Gaussian noise, quantises, and makes the sample available `latency_s` later (sample and
//! hold). Noise comes from a seeded PRNG, so the same seed gives bit-identical values.
//!
//! | node | inputs | truth |
//! | --- | --- | --- |
//! | `load_cell` | `rear_axle_load` | the machine file's calibration of RR + RL normal force |
//! | `inclinometer` | `pitch`, `roll` | chassis attitude |
//! | `boom_angle` | `boom_angle` | boom joint, measured convention |
//! | `boom_extension` | `boom_extension` | telescope joint |
//! | `payload` | `payload` | payload mass |
//! | `imu_accel` | `accel_x/y/z` | chassis CG acceleration, gravity removed |
//! | `imu_gyro` | `roll_rate`, `pitch_rate` | chassis angular velocity |
//! | `axle_angle` | `axle_angle` | rear axle relative to chassis |

use std::collections::VecDeque;

use telestab_kernel::Input;

use crate::config::{RawSensor, RawSensors};
use crate::plant::GroundTruth;

/// A sensor node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// Rear-axle load cell.
    LoadCell,
    /// Chassis inclinometer.
    Inclinometer,
    /// Boom angle sensor.
    BoomAngle,
    /// Boom extension sensor.
    BoomExtension,
    /// Payload estimate.
    Payload,
    /// IMU accelerometer.
    ImuAccel,
    /// IMU gyro.
    ImuGyro,
    /// Rear-axle angle sensor.
    AxleAngle,
}

impl Node {
    /// Every node.
    pub const ALL: [Node; 8] = [
        Node::LoadCell,
        Node::Inclinometer,
        Node::BoomAngle,
        Node::BoomExtension,
        Node::Payload,
        Node::ImuAccel,
        Node::ImuGyro,
        Node::AxleAngle,
    ];

    /// The kernel inputs this node measures.
    pub const fn inputs(self) -> &'static [Input] {
        match self {
            Node::LoadCell => &[Input::RearAxleLoad],
            Node::Inclinometer => &[Input::Pitch, Input::Roll],
            Node::BoomAngle => &[Input::BoomAngle],
            Node::BoomExtension => &[Input::BoomExtension],
            Node::Payload => &[Input::Payload],
            Node::ImuAccel => &[Input::AccelX, Input::AccelY, Input::AccelZ],
            Node::ImuGyro => &[Input::RollRate, Input::PitchRate],
            Node::AxleAngle => &[Input::AxleAngle],
        }
    }

    /// Its `[sim.sensors.*]` table.
    pub fn params(self, s: &RawSensors) -> &RawSensor {
        match self {
            Node::LoadCell => &s.load_cell,
            Node::Inclinometer => &s.inclinometer,
            Node::BoomAngle => &s.boom_angle,
            Node::BoomExtension => &s.boom_extension,
            Node::Payload => &s.payload,
            Node::ImuAccel => &s.imu_accel,
            Node::ImuGyro => &s.imu_gyro,
            Node::AxleAngle => &s.axle_angle,
        }
    }
}

/// The true value of an input in a ground-truth record (SI, kernel conventions).
pub fn true_value(truth: &GroundTruth, input: Input) -> f64 {
    match input {
        Input::Pitch => truth.pitch_rad,
        Input::Roll => truth.roll_rad,
        Input::RollRate => truth.gyro_rad_s[0],
        Input::PitchRate => truth.gyro_rad_s[1],
        Input::AccelX => truth.accel_mps2[0],
        Input::AccelY => truth.accel_mps2[1],
        Input::AccelZ => truth.accel_mps2[2],
        Input::BoomAngle => truth.boom_angle_rad,
        Input::BoomExtension => truth.extension_m,
        Input::Payload => truth.payload_kg,
        Input::RearAxleLoad => truth.load_cell_n,
        Input::AxleAngle => truth.axle_roll_rad,
        Input::VehicleSpeed => 0.0,
    }
}

/// A small deterministic PRNG (SplitMix64) with Gaussian samples (Box–Muller).
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

struct NodeState {
    node: Node,
    period_ns: u64,
    latency_ns: u64,
    next_ns: u64,
    params: RawSensor,
}

/// One node sample, as measured (noise, bias, quantisation applied).
#[derive(Clone, Debug, PartialEq)]
pub struct NodeSample {
    /// Measurement time, ns.
    pub t_ns: u64,
    /// When it is available on the bus, ns.
    pub available_ns: u64,
    /// Which node.
    pub node: Node,
    /// `(input, value)` pairs, SI.
    pub values: Vec<(Input, f64)>,
}

/// All sensor nodes of the machine.
pub struct Sensors {
    nodes: Vec<NodeState>,
    rng: Rng,
    pending: VecDeque<NodeSample>,
    latest: [f64; Input::COUNT],
    fresh: [bool; Input::COUNT],
}

impl Sensors {
    /// Nodes configured by `[sim.sensors]`, noise seeded by `seed`.
    pub fn new(params: &RawSensors, seed: u64) -> Sensors {
        let nodes = Node::ALL
            .iter()
            .map(|&node| {
                let p = node.params(params).clone();
                NodeState {
                    node,
                    period_ns: (1e9 / p.rate_hz).round() as u64,
                    latency_ns: (p.latency_s * 1e9).round() as u64,
                    next_ns: 0,
                    params: p,
                }
            })
            .collect();
        let mut latest = [f64::NAN; Input::COUNT];
        latest[Input::VehicleSpeed.index()] = 0.0;
        Sensors {
            nodes,
            rng: Rng::new(seed),
            pending: VecDeque::new(),
            latest,
            fresh: [false; Input::COUNT],
        }
    }

    /// Samples every node that is due at `truth.t_ns` and releases every sample whose latency
    /// has elapsed. Returns the samples released now.
    pub fn update(&mut self, truth: &GroundTruth) -> Vec<NodeSample> {
        let t = truth.t_ns;
        for n in &mut self.nodes {
            if t >= n.next_ns {
                let p = &n.params;
                let values = n
                    .node
                    .inputs()
                    .iter()
                    .map(|&input| {
                        let mut v = true_value(truth, input) + p.bias;
                        if p.noise_std > 0.0 {
                            v += p.noise_std * self.rng.normal();
                        }
                        if p.quantum > 0.0 {
                            v = (v / p.quantum).round() * p.quantum;
                        }
                        (input, v)
                    })
                    .collect();
                self.pending.push_back(NodeSample {
                    t_ns: t,
                    available_ns: t + n.latency_ns,
                    node: n.node,
                    values,
                });
                n.next_ns = n.next_ns.max(t) + n.period_ns;
            }
        }
        let mut out = Vec::new();
        // Latencies differ per node: release in availability order.
        let mut i = 0;
        while i < self.pending.len() {
            if self.pending[i].available_ns <= t {
                if let Some(s) = self.pending.remove(i) {
                    for (input, v) in &s.values {
                        self.latest[input.index()] = *v;
                        self.fresh[input.index()] = true;
                    }
                    out.push(s);
                }
            } else {
                i += 1;
            }
        }
        out
    }

    /// The latest available value of every input (NaN before the first sample).
    pub fn values(&self) -> &[f64; Input::COUNT] {
        &self.latest
    }

    /// True once every node has delivered at least one sample.
    pub fn all_fresh(&self) -> bool {
        Input::ALL
            .iter()
            .filter(|i| **i != Input::VehicleSpeed)
            .all(|i| self.fresh[i.index()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_seeded_and_roughly_normal() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
        let ys: Vec<f64> = (0..20000).map(|_| b.normal()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        assert_ne!(Rng::new(8).next_u64(), Rng::new(7).next_u64());
    }
}
