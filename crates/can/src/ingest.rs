//! The monitor's ingest: frames in (with their receive time), per-input latest values with
//! freshness out. Adds to the stateless [`Codec`] the checks that need history: time going
//! backwards and duplicates (per message), rate of change and staleness (per input). Sans-IO
//! and allocation-free per frame.

use telestab_kernel::Input;

use crate::codec::Codec;
use crate::dbc::MessageIdx;
use crate::error::DecodeError;
use crate::frame::{CanId, Frame, TimedFrame};
use crate::freshness::{InputStatus, InputTracker};

/// Counters since start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IngestStats {
    /// Frames fed.
    pub frames: u64,
    /// Frames decoded and applied.
    pub decoded: u64,
    /// Frames with an id no DBC message matches (ignored).
    pub unknown_id: u64,
    /// Frames of a known message with the wrong length.
    pub wrong_dlc: u64,
    /// Frames older than the last accepted frame of their message.
    pub time_backwards: u64,
    /// Repeated frames (same message, time and payload).
    pub duplicates: u64,
    /// Readings that were implausible (any input).
    pub implausible: u64,
}

/// What one accepted frame did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fed {
    /// The message.
    pub message: MessageIdx,
    /// Bit [`Input::index`]: inputs that got a plausible value.
    pub updated: u16,
    /// Bit [`Input::index`]: inputs whose reading was implausible.
    pub implausible: u16,
}

/// Codec plus per-input and per-message state.
#[derive(Clone, Debug)]
pub struct Ingest {
    codec: Codec,
    tracker: InputTracker,
    last: Vec<Option<(u64, Frame)>>,
    stats: IngestStats,
}

impl Ingest {
    /// Starts with every input never seen.
    pub fn new(codec: Codec) -> Ingest {
        let tracker = InputTracker::new(codec.config());
        let last = vec![None; codec.db().messages().len()];
        Ingest {
            codec,
            tracker,
            last,
            stats: IngestStats::default(),
        }
    }

    /// The codec (also the status encoder).
    pub fn codec(&self) -> &Codec {
        &self.codec
    }

    /// Feeds one frame received at `t_ns`. Errors are counted; none changes any input.
    pub fn feed(&mut self, id: CanId, data: &[u8], t_ns: u64) -> Result<Fed, DecodeError> {
        self.stats.frames += 1;
        let decoded = match self.codec.decode(id, data, t_ns) {
            Ok(d) => d,
            Err(e) => {
                match e {
                    DecodeError::UnknownId { .. } => self.stats.unknown_id += 1,
                    DecodeError::WrongDlc { .. } => self.stats.wrong_dlc += 1,
                    _ => {}
                }
                return Err(e);
            }
        };
        // `decode` checked the length against the DBC (at most 8).
        let frame = Frame::new(id, data).unwrap_or(Frame::from_parts(id, 0, [0; 8]));
        let slot = &mut self.last[decoded.message.index()];
        if let Some((last_t, last_frame)) = *slot {
            if t_ns < last_t {
                self.stats.time_backwards += 1;
                return Err(DecodeError::TimeWentBackwards {
                    id,
                    t_ns,
                    last_t_ns: last_t,
                });
            }
            if t_ns == last_t && last_frame == frame {
                self.stats.duplicates += 1;
                return Err(DecodeError::Duplicate { id, t_ns });
            }
        }
        *slot = Some((t_ns, frame));
        self.stats.decoded += 1;
        let mut fed = Fed {
            message: decoded.message,
            updated: 0,
            implausible: 0,
        };
        for r in &decoded.readings {
            let bit = 1u16 << r.input.index();
            match self.tracker.update(r, t_ns) {
                Ok(_) => fed.updated |= bit,
                Err(_) => {
                    fed.implausible |= bit;
                    self.stats.implausible += 1;
                }
            }
        }
        Ok(fed)
    }

    /// [`Ingest::feed`] for a timed frame.
    pub fn feed_frame(&mut self, f: &TimedFrame) -> Result<Fed, DecodeError> {
        self.feed(f.frame.id, f.frame.data(), f.t_ns)
    }

    /// One input's state at `now_ns` (same clock as the frames' receive times).
    pub fn status(&self, input: Input, now_ns: u64) -> InputStatus {
        self.tracker.status(input, now_ns)
    }

    /// Every input's state at `now_ns`, by [`Input::index`].
    pub fn snapshot(&self, now_ns: u64) -> [InputStatus; Input::COUNT] {
        self.tracker.snapshot(now_ns)
    }

    /// Counters since start.
    pub fn stats(&self) -> &IngestStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::tests::reference_codec;
    use crate::freshness::Freshness;

    const MS: u64 = 1_000_000;

    fn speed_frame(kmh: f64) -> Frame {
        let c = reference_codec();
        let mut v = [0.0; Input::COUNT];
        v[Input::VehicleSpeed.index()] = kmh / 3.6;
        let m = c.db().message_by_name("CCVS1").unwrap();
        c.encode_inputs(m, &v).unwrap()
    }

    #[test]
    fn backwards_time_and_duplicates_are_rejected_and_counted() {
        let mut ing = Ingest::new(reference_codec());
        let f = speed_frame(10.0);
        ing.feed(f.id, f.data(), 100 * MS).unwrap();
        assert_eq!(
            ing.feed(f.id, f.data(), 100 * MS),
            Err(DecodeError::Duplicate {
                id: f.id,
                t_ns: 100 * MS
            })
        );
        assert_eq!(
            ing.feed(f.id, f.data(), 99 * MS),
            Err(DecodeError::TimeWentBackwards {
                id: f.id,
                t_ns: 99 * MS,
                last_t_ns: 100 * MS
            })
        );
        // Same time, other payload: not a duplicate, but a change in no time is implausible.
        let g = speed_frame(10.5);
        let fed = ing.feed(g.id, g.data(), 100 * MS).unwrap();
        assert_eq!(fed.implausible, 1 << Input::VehicleSpeed.index());
        let s = ing.stats();
        assert_eq!(
            (s.frames, s.decoded, s.duplicates, s.time_backwards),
            (4, 2, 1, 1)
        );
        // 100 ms later the same value is plausible again.
        let fed = ing.feed(g.id, g.data(), 200 * MS).unwrap();
        assert_eq!(fed.updated, 1 << Input::VehicleSpeed.index());
        let v = ing
            .status(Input::VehicleSpeed, 200 * MS)
            .fresh_value()
            .unwrap();
        assert!((v - 10.5 / 3.6).abs() < 1.0 / 256.0 / 3.6);
    }

    #[test]
    fn unknown_and_wrong_dlc_are_counted_and_change_nothing() {
        let mut ing = Ingest::new(reference_codec());
        let _ = ing.feed(CanId::standard(0x7E0).unwrap(), &[1, 2], 0);
        let f = speed_frame(5.0);
        let _ = ing.feed(f.id, &f.data()[..7], 0);
        assert_eq!((ing.stats().unknown_id, ing.stats().wrong_dlc), (1, 1));
        assert_eq!(
            ing.status(Input::VehicleSpeed, 0).freshness,
            Freshness::NeverSeen
        );
    }

    #[test]
    fn a_full_cycle_of_the_reference_bus_makes_every_input_fresh() {
        let c = reference_codec();
        let mut values = [0.0; Input::COUNT];
        values[Input::RearAxleLoad.index()] = 42_000.0;
        values[Input::BoomAngle.index()] = 0.5;
        let frames = c.encode_all_inputs(&values).unwrap();
        let mut ing = Ingest::new(c);
        for (k, f) in frames.iter().enumerate() {
            let fed = ing.feed(f.id, f.data(), k as u64 * 100_000).unwrap();
            assert_eq!(fed.implausible, 0);
        }
        let snap = ing.snapshot(MS);
        for input in Input::ALL {
            assert_eq!(snap[input.index()].freshness, Freshness::Fresh, "{input}");
        }
        assert_eq!(
            snap[Input::RearAxleLoad.index()].fresh_value(),
            Some(42_000.0)
        );
        // 1 s later with nothing new: all stale.
        let snap = ing.snapshot(1_001 * MS);
        assert!(snap.iter().all(|s| s.freshness == Freshness::Stale));
    }
}
