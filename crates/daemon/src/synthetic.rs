//! A synthetic bus: the reference inputs of a machine standing on a slowly tilting platform,
//! computed quasi-statically with the kernel and encoded with the machine's own codec, each
//! message at its period. For tests, benches and demos of the pipeline; the plant simulator
//! (`telestab-sim`) is the physical reference.

use nalgebra::Vector3;
use telestab_can::{Codec, TimedFrame};
use telestab_kernel::{
    reactions, resultant_load, Attitude, Input, Machine, ReactionModel, Support,
};

/// A platform tilt ramp at a fixed heading with a fixed boom configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    /// Heading β, rad.
    pub heading_rad: f64,
    /// Tilt rate, rad/s (tilt = rate·t, from 0).
    pub tilt_rate_rad_s: f64,
    /// Largest tilt, rad (the ramp holds there).
    pub max_tilt_rad: f64,
    /// Boom angle (sensor), rad.
    pub boom_angle_rad: f64,
    /// Extension, m.
    pub extension_m: f64,
    /// Payload, kg.
    pub payload_kg: f64,
}

/// Generates the frames of a [`Ramp`].
pub struct SyntheticBus {
    codec: Codec,
    machine: Machine,
    ramp: Ramp,
    t0_ns: u64,
    next_ns: Vec<u64>,
    /// Inputs whose messages are no longer sent (a sensor that stopped).
    pub silenced: Vec<Input>,
}

impl SyntheticBus {
    /// A bus starting at `t0_ns`.
    pub fn new(codec: Codec, machine: Machine, ramp: Ramp, t0_ns: u64) -> SyntheticBus {
        let n = codec.input_messages().len();
        SyntheticBus {
            codec,
            machine,
            ramp,
            t0_ns,
            next_ns: vec![t0_ns; n],
            silenced: Vec::new(),
        }
    }

    /// Tilt at `t_ns`, rad.
    pub fn tilt_rad(&self, t_ns: u64) -> f64 {
        (self.ramp.tilt_rate_rad_s * t_ns.saturating_sub(self.t0_ns) as f64 * 1e-9)
            .min(self.ramp.max_tilt_rad)
    }

    /// SI values of every input at `t_ns`.
    pub fn values(&self, t_ns: u64) -> [f64; Input::COUNT] {
        let r = &self.ramp;
        let att = Attitude::from_platform(self.tilt_rad(t_ns), r.heading_rad);
        let mut v = [0.0; Input::COUNT];
        v[Input::Pitch.index()] = att.pitch_rad;
        v[Input::Roll.index()] = att.roll_rad;
        v[Input::BoomAngle.index()] = r.boom_angle_rad;
        v[Input::BoomExtension.index()] = r.extension_m;
        v[Input::Payload.index()] = r.payload_kg;
        if let Ok(state) = self
            .machine
            .mass
            .state(r.boom_angle_rad, r.extension_m, r.payload_kg)
        {
            let load = resultant_load(
                state.mass_kg,
                &state.cg_m,
                &att.down_in_machine(),
                &Vector3::zeros(),
                &[],
            );
            if let Ok(re) = reactions(
                &self.machine.geometry,
                &self.machine.tyres,
                &state.cg_m,
                &load,
                &att.global_from_machine(),
                Support::FreePivot,
                ReactionModel::Platform,
            ) {
                v[Input::RearAxleLoad.index()] =
                    self.machine.load_cell.reading_n(re.rear_axle_n.max(0.0));
            }
        }
        v[Input::AccelZ.index()] = 0.0;
        v
    }

    /// Every frame due up to and including `t_end_ns`, in time order.
    pub fn frames_until(&mut self, t_end_ns: u64) -> Vec<TimedFrame> {
        let mut out = Vec::new();
        while let Some((k, t)) = self
            .next_ns
            .iter()
            .copied()
            .enumerate()
            .min_by_key(|(_, t)| *t)
        {
            if t > t_end_ns {
                break;
            }
            let m = self.codec.input_messages()[k];
            self.next_ns[k] = t + m.period_ns.max(1_000_000);
            let values = self.values(t);
            let carries_silenced = self.silenced.iter().any(|i| {
                self.codec.mapping(*i).is_some_and(|map| {
                    self.codec.db().message_by_name(&map.message) == Some(m.message)
                })
            });
            if carries_silenced {
                continue;
            }
            if let Ok(frame) = self.codec.encode_inputs(m.message, &values) {
                out.push(TimedFrame { t_ns: t, frame });
            }
        }
        out
    }
}
