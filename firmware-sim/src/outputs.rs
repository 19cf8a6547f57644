//! Where the simulator's frames and ground truth go: a candump log, an MCAP trace (raw frames
//! on `/can/frames` plus `/sim/ground_truth`, so a replay can be scored), any
//! `telestab_can::FrameSink` (SocketCAN `vcan0`, …) and the in-process `MemoryBus`.
//!
//! The CAN side: [`CanTx`] sends every input message of the machine's `[bus]` contract at the
//! fastest rate of the sensor nodes feeding it, encoded by `telestab-can`'s `Codec` from the
//! sensors' latest SI values. Frame times are simulated time, ns since the start of the run
//! (the trace convention of `telestab_trace::topics`).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use telestab_can::{CandumpWriter, Codec, Frame, FrameSink, MemoryBus, MemoryEndpoint, TimedFrame};
use telestab_kernel::Input;
use telestab_trace::{JsonTopic, TraceOptions, TraceWriter};

use crate::error::SimError;
use crate::plant::GroundTruth;
use crate::sensors::Node;

/// A consumer of the simulation's frames and ground truth.
pub trait SimOutput {
    /// Frames sent at `t_ns` (simulated time).
    fn frames(&mut self, t_ns: u64, frames: &[Frame]) -> Result<(), SimError>;
    /// One ground-truth record (called at the output's own decimation).
    fn truth(&mut self, _truth: &GroundTruth) -> Result<(), SimError> {
        Ok(())
    }
    /// Ground truth is offered every `truth_every` steps (1: every step).
    fn truth_every(&self) -> u64 {
        10
    }
    /// Flushes and closes; errors are reported, never dropped.
    fn finish(self: Box<Self>) -> Result<(), SimError>;
}

/// Sends the input messages of the `[bus]` contract.
pub struct CanTx {
    codec: Codec,
    schedule: Vec<(telestab_can::InputMessage, u64, u64)>,
}

impl CanTx {
    /// Loads the codec from the machine file and schedules each input message at the fastest
    /// `[sim.sensors]` rate among the nodes feeding it (its DBC/`[bus]` period if none).
    pub fn new(
        machine_file: &Path,
        sensors: &crate::config::RawSensors,
    ) -> Result<CanTx, SimError> {
        let codec = Codec::load(machine_file).map_err(|e| SimError::Output(e.to_string()))?;
        let mut schedule = Vec::new();
        for m in codec.input_messages() {
            let mut period = m.period_ns.max(1);
            for input in Input::ALL {
                let feeds = codec
                    .mapping(input)
                    .is_some_and(|map| codec.db().message_by_name(&map.message) == Some(m.message));
                if !feeds {
                    continue;
                }
                if let Some(node) = Node::ALL.iter().find(|n| n.inputs().contains(&input)) {
                    let p = (1e9 / node.params(sensors).rate_hz).round() as u64;
                    period = period.min(p.max(1));
                }
            }
            schedule.push((*m, period, 0));
        }
        Ok(CanTx { codec, schedule })
    }

    /// The codec.
    pub fn codec(&self) -> &Codec {
        &self.codec
    }

    /// Frames due at `t_ns`, encoded from `values` (SI, by [`Input::index`]). Messages whose
    /// inputs have no sample yet (NaN) are skipped.
    pub fn poll(&mut self, t_ns: u64, values: &[f64; Input::COUNT]) -> Vec<Frame> {
        let mut out = Vec::new();
        for (m, period, next) in &mut self.schedule {
            if t_ns >= *next {
                *next = (*next).max(t_ns) + *period;
                if let Ok(f) = self.codec.encode_inputs(m.message, values) {
                    out.push(f);
                }
            }
        }
        out
    }
}

/// A candump (`-L` format) log of the frames.
pub struct CandumpOutput {
    w: CandumpWriter<BufWriter<File>>,
    path: String,
}

impl CandumpOutput {
    /// Creates `path`; frames are logged as sent on `iface`.
    pub fn create(path: &Path, iface: &str) -> Result<CandumpOutput, SimError> {
        let f = File::create(path).map_err(|e| SimError::io(path.display().to_string(), e))?;
        Ok(CandumpOutput {
            w: CandumpWriter::new(BufWriter::new(f), iface),
            path: path.display().to_string(),
        })
    }
}

impl SimOutput for CandumpOutput {
    fn frames(&mut self, t_ns: u64, frames: &[Frame]) -> Result<(), SimError> {
        for f in frames {
            self.w
                .write(&TimedFrame { t_ns, frame: *f })
                .map_err(|e| SimError::io(self.path.clone(), e))?;
        }
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<(), SimError> {
        let path = self.path.clone();
        self.w
            .finish()
            .map(|_| ())
            .map_err(|e| SimError::io(path, e))
    }
}

/// An MCAP trace: raw frames and ground truth.
pub struct McapOutput {
    w: TraceWriter,
    every: u64,
}

impl McapOutput {
    /// Creates `path`; ground truth is recorded every `truth_every` steps.
    pub fn create(
        path: &Path,
        truth_every: u64,
        metadata: std::collections::BTreeMap<String, String>,
    ) -> Result<McapOutput, SimError> {
        let opts = TraceOptions {
            metadata,
            ..TraceOptions::default()
        };
        let w = TraceWriter::create(path, opts).map_err(|e| SimError::Output(e.to_string()))?;
        Ok(McapOutput {
            w,
            every: truth_every.max(1),
        })
    }
}

impl SimOutput for McapOutput {
    fn frames(&mut self, t_ns: u64, frames: &[Frame]) -> Result<(), SimError> {
        for f in frames {
            self.w
                .write_frame(t_ns, f.id.raw(), f.id.is_extended(), f.data())
                .map_err(|e| SimError::Output(e.to_string()))?;
        }
        Ok(())
    }
    fn truth(&mut self, truth: &GroundTruth) -> Result<(), SimError> {
        self.w
            .write_json(JsonTopic::GroundTruth, truth.t_ns, truth)
            .map_err(|e| SimError::Output(e.to_string()))
    }
    fn truth_every(&self) -> u64 {
        self.every
    }
    fn finish(self: Box<Self>) -> Result<(), SimError> {
        self.w
            .finish()
            .map(|_| ())
            .map_err(|e| SimError::Output(e.to_string()))
    }
}

/// Any frame sink (SocketCAN, a test double). Pace the run in real time for a live bus.
pub struct SinkOutput<S: FrameSink> {
    sink: S,
    /// Frames the sink refused (queue full, link down): counted, not fatal.
    pub dropped: u64,
}

impl<S: FrameSink> SinkOutput<S> {
    /// Wraps a sink.
    pub fn new(sink: S) -> SinkOutput<S> {
        SinkOutput { sink, dropped: 0 }
    }
}

impl<S: FrameSink> SimOutput for SinkOutput<S> {
    fn frames(&mut self, _t_ns: u64, frames: &[Frame]) -> Result<(), SimError> {
        for f in frames {
            if self.sink.send(f).is_err() {
                self.dropped += 1;
            }
        }
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<(), SimError> {
        Ok(())
    }
}

/// The in-process bus: frames are stamped with simulated time.
pub struct MemoryBusOutput {
    bus: MemoryBus,
    endpoint: MemoryEndpoint,
}

impl MemoryBusOutput {
    /// Sends on a new endpoint of `bus`.
    pub fn new(bus: &MemoryBus) -> MemoryBusOutput {
        MemoryBusOutput {
            bus: bus.clone(),
            endpoint: bus.endpoint(),
        }
    }
}

impl SimOutput for MemoryBusOutput {
    fn frames(&mut self, t_ns: u64, frames: &[Frame]) -> Result<(), SimError> {
        self.bus.set_now_ns(t_ns);
        for f in frames {
            self.endpoint
                .send(f)
                .map_err(|e| SimError::Output(e.to_string()))?;
        }
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<(), SimError> {
        Ok(())
    }
}

/// Collects everything in memory (tests, determinism checks).
#[derive(Default)]
pub struct Recorder {
    /// `(t_ns, frame)` in send order.
    pub frames: Vec<(u64, Frame)>,
    /// Ground truth records.
    pub truth: Vec<GroundTruth>,
}

impl SimOutput for &mut Recorder {
    fn frames(&mut self, t_ns: u64, frames: &[Frame]) -> Result<(), SimError> {
        self.frames.extend(frames.iter().map(|f| (t_ns, *f)));
        Ok(())
    }
    fn truth(&mut self, truth: &GroundTruth) -> Result<(), SimError> {
        self.truth.push(*truth);
        Ok(())
    }
    fn truth_every(&self) -> u64 {
        1
    }
    fn finish(self: Box<Self>) -> Result<(), SimError> {
        Ok(())
    }
}
