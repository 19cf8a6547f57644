//! [`TraceReader`]: every message of a trace file, finished or torn.
//!
//! The file is read front to back (MCAP's linear, sans-io reader), so a file without its
//! summary or footer, as a killed recorder leaves it, reads as far as its last complete chunk;
//! the reader then stops and reports [`ReadStatus::truncated`]. Every chunk's CRC is checked
//! before any of its messages is yielded, and the data and summary section CRCs are checked
//! when reached, and in telestab files the run-wide sequence numbers must have no gap (see
//! [`topics`](crate::topics)): a damaged file gives an error or a shorter read, never wrong or
//! missing records in the middle, and never a panic.

use std::{
    collections::{BTreeMap, HashMap},
    fs::File,
    io::{self, BufReader, Read},
    path::{Path, PathBuf},
};

use mcap::{
    records::{op, MessageHeader, Record as McapRecord},
    sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions},
    McapError,
};

use crate::{
    frame,
    topics::{JsonTopic, CAN_FRAMES, MESSAGE_ENCODING_JSON, WRITER_LIBRARY_PREFIX},
    TraceError,
};

/// Largest record (or chunk, compressed or not) the reader accepts, bytes. Telestab chunks
/// are 64 KiB by default; the limit only stops a corrupt length from allocating gigabytes.
pub const RECORD_LENGTH_LIMIT: usize = 64 << 20;

/// One message of a trace.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// A raw CAN frame from `/can/frames`, exactly as written.
    Frame {
        /// Receive time, ns since the start of the run.
        t_ns: u64,
        /// Identifier without flag bits (11 or 29 bits).
        id: u32,
        /// True for a 29-bit identifier.
        extended: bool,
        /// Data bytes, 0 to 64.
        data: Vec<u8>,
    },
    /// A JSON message on one of the telestab topics.
    Json {
        /// Its topic.
        topic: JsonTopic,
        /// Message time, ns since the start of the run.
        t_ns: u64,
        /// The parsed payload. Floats parse back to the exact bits written.
        value: serde_json::Value,
    },
    /// A message on a topic this crate does not know (or with an unexpected encoding).
    Other {
        /// Its topic.
        topic: String,
        /// Message log time, ns.
        t_ns: u64,
        /// The raw payload.
        data: Vec<u8>,
    },
}

impl Record {
    /// The message time, ns since the start of the run.
    pub fn t_ns(&self) -> u64 {
        match *self {
            Record::Frame { t_ns, .. } | Record::Json { t_ns, .. } | Record::Other { t_ns, .. } => {
                t_ns
            }
        }
    }

    /// The message's topic name.
    pub fn topic(&self) -> &str {
        match self {
            Record::Frame { .. } => CAN_FRAMES.topic,
            Record::Json { topic, .. } => topic.name(),
            Record::Other { topic, .. } => topic,
        }
    }
}

/// How far a [`TraceReader`] got. Final once the iterator has returned `None` or an error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadStatus {
    /// Messages yielded so far.
    pub messages: u64,
    /// The footer and closing magic were read: the file was finished by its writer.
    pub complete: bool,
    /// The file ended mid-way (no footer, or a torn record): everything up to the last
    /// complete chunk was yielded. This is what a killed recorder leaves.
    pub truncated: bool,
    /// Messages whose time is earlier than the one before. Always 0 for telestab files, whose
    /// writer refuses them; a file from another tool may be out of log-time order.
    pub out_of_order: u64,
}

/// What a channel's messages decode as.
#[derive(Clone, Debug)]
enum ChannelKind {
    Frame,
    Json(JsonTopic),
    Other(String),
}

/// Iterates over the messages of a trace in file order, which for telestab files is log-time
/// order (see [`topics`](crate::topics)). Yields `Err` at most once, then `None`.
///
/// The file is read front to back, so a file without its summary or footer, as a killed
/// recorder leaves it, reads up to its last complete chunk, and [`ReadStatus::truncated`]
/// says so. Each chunk's CRC is checked before any of its messages is yielded, the data and
/// summary CRCs when reached, and in telestab files the sequence numbers must have no gap: a
/// damaged file gives an error or a shorter read, never wrong records, never a panic.
pub struct TraceReader<R: Read = BufReader<File>> {
    source: R,
    path: Option<PathBuf>,
    linear: LinearReader,
    /// Schema names by id.
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelKind>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Past the data section: summary records repeat what was declared and are not parsed.
    in_summary: bool,
    /// Written by this crate: the sequence numbers must have no gap.
    check_sequence: bool,
    next_sequence: Option<u32>,
    last_t_ns: Option<u64>,
    status: ReadStatus,
    done: bool,
}

impl TraceReader<BufReader<File>> {
    /// Opens a trace file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, TraceError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|e| TraceError::io("open", path, e))?;
        let mut reader = TraceReader::new(BufReader::with_capacity(64 * 1024, file));
        reader.path = Some(path.to_owned());
        Ok(reader)
    }
}

impl<R: Read> TraceReader<R> {
    /// Reads a trace from any byte source (a file, a slice, a pipe).
    pub fn new(source: R) -> Self {
        let options = LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT);
        TraceReader {
            source,
            path: None,
            linear: LinearReader::new_with_options(options),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            metadata: Vec::new(),
            in_summary: false,
            check_sequence: false,
            next_sequence: None,
            last_t_ns: None,
            status: ReadStatus::default(),
            done: false,
        }
    }

    /// How far the reader got.
    pub fn status(&self) -> ReadStatus {
        self.status
    }

    /// Metadata records read so far, as `(name, entries)`, in file order. A telestab file has
    /// at most one, named [`METADATA_NAME`](crate::topics::METADATA_NAME), at its start.
    pub fn metadata(&self) -> &[(String, BTreeMap<String, String>)] {
        &self.metadata
    }

    fn read_more(&mut self, want: usize) -> Result<(), TraceError> {
        let buf = self.linear.insert(want);
        loop {
            match self.source.read(buf) {
                Ok(n) => {
                    self.linear.notify_read(n);
                    return Ok(());
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    let path = self.path.clone().unwrap_or_default();
                    return Err(TraceError::io("read", path, e));
                }
            }
        }
    }

    fn next_record(&mut self) -> Result<Option<Record>, TraceError> {
        loop {
            let want = match self.linear.next_event() {
                None => {
                    self.status.complete = true;
                    return Ok(None);
                }
                Some(Err(McapError::UnexpectedEof)) => {
                    self.status.truncated = true;
                    return Ok(None);
                }
                Some(Err(e)) => return Err(e.into()),
                Some(Ok(LinearReadEvent::ReadRequest(want))) => want,
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    match opcode {
                        op::MESSAGE => {
                            let McapRecord::Message { header, data } =
                                mcap::parse_record(op::MESSAGE, data)?
                            else {
                                unreachable!("parse_record(MESSAGE) gives a message or an error");
                            };
                            if self.check_sequence {
                                check_sequence(&mut self.next_sequence, &header)?;
                            }
                            let record = decode_message(&self.channels, &header, &data)?;
                            self.count(&record);
                            return Ok(Some(record));
                        }
                        op::HEADER | op::SCHEMA | op::CHANNEL | op::METADATA
                            if !self.in_summary =>
                        {
                            match mcap::parse_record(opcode, data)? {
                                McapRecord::Header(header) => {
                                    self.check_sequence =
                                        header.library.starts_with(WRITER_LIBRARY_PREFIX);
                                }
                                McapRecord::Schema { header, .. } => {
                                    self.schemas.insert(header.id, header.name);
                                }
                                McapRecord::Channel(channel) => {
                                    let kind = classify(&self.schemas, &channel);
                                    self.channels.insert(channel.id, kind);
                                }
                                McapRecord::Metadata(m) => self.metadata.push((m.name, m.metadata)),
                                _ => {}
                            }
                        }
                        op::DATA_END => self.in_summary = true,
                        _ => {}
                    }
                    continue;
                }
            };
            self.read_more(want)?;
        }
    }

    fn count(&mut self, record: &Record) {
        let t_ns = record.t_ns();
        if self.last_t_ns.is_some_and(|last| t_ns < last) {
            self.status.out_of_order += 1;
        }
        self.last_t_ns = Some(t_ns);
        self.status.messages += 1;
    }
}

impl<R: Read> Iterator for TraceReader<R> {
    type Item = Result<Record, TraceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.next_record() {
            Ok(Some(record)) => Some(Ok(record)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

fn classify(schemas: &HashMap<u16, String>, channel: &mcap::records::Channel) -> ChannelKind {
    let schema_name = schemas.get(&channel.schema_id).map(String::as_str);
    if channel.topic == CAN_FRAMES.topic
        && channel.message_encoding == CAN_FRAMES.message_encoding
        && schema_name == Some(CAN_FRAMES.schema_name)
    {
        return ChannelKind::Frame;
    }
    match JsonTopic::from_name(&channel.topic) {
        Some(topic) if channel.message_encoding == MESSAGE_ENCODING_JSON => {
            ChannelKind::Json(topic)
        }
        _ => ChannelKind::Other(channel.topic.clone()),
    }
}

/// Checks that `header` carries the sequence number after the previous message's.
fn check_sequence(next: &mut Option<u32>, header: &MessageHeader) -> Result<(), TraceError> {
    if let Some(expected) = *next {
        if header.sequence != expected {
            return Err(TraceError::SequenceGap {
                expected,
                found: header.sequence,
                t_ns: header.log_time,
            });
        }
    }
    *next = Some(header.sequence.wrapping_add(1));
    Ok(())
}

fn decode_message(
    channels: &HashMap<u16, ChannelKind>,
    header: &MessageHeader,
    data: &[u8],
) -> Result<Record, TraceError> {
    let t_ns = header.log_time;
    let Some(kind) = channels.get(&header.channel_id) else {
        return Err(TraceError::UnknownChannel {
            channel_id: header.channel_id,
            t_ns,
        });
    };
    Ok(match kind {
        ChannelKind::Frame => {
            let Some((id, extended, payload)) = frame::decode(data) else {
                return Err(TraceError::MalformedFrame {
                    t_ns,
                    len: data.len(),
                });
            };
            Record::Frame {
                t_ns,
                id,
                extended,
                data: payload.to_vec(),
            }
        }
        ChannelKind::Json(topic) => Record::Json {
            topic: *topic,
            t_ns,
            value: serde_json::from_slice(data)?,
        },
        ChannelKind::Other(topic) => Record::Other {
            topic: topic.clone(),
            t_ns,
            data: data.to_vec(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{scene_support_polygon, LogLevel, TraceOptions, TraceWriter};
    use proptest::prelude::*;
    use serde::Serialize;

    #[derive(Serialize)]
    struct Assessment {
        t_ns: u64,
        margin: f64,
        reactions_n: [f64; 4],
    }

    /// A small recording on every topic: frames of every length and both id kinds, JSON on
    /// every topic. Returns the file's bytes and what a reader must yield.
    fn small_recording(chunk_bytes: usize) -> (Vec<u8>, Vec<Record>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("small.mcap");
        let options = TraceOptions {
            chunk_bytes,
            ..TraceOptions::default()
        };
        let mut w = TraceWriter::create(&path, options).unwrap();
        let mut expected = Vec::new();
        for i in 0..40u64 {
            let t_ns = i * 10_000_000;
            let extended = i.is_multiple_of(3);
            let id = if extended {
                0x18FE_F100 + i as u32
            } else {
                0x100 + i as u32
            };
            let data: Vec<u8> = (0..(i % 9) as u8)
                .map(|b| b.wrapping_mul(37) ^ i as u8)
                .collect();
            w.write_frame(t_ns, id, extended, &data).unwrap();
            expected.push(Record::Frame {
                t_ns,
                id,
                extended,
                data,
            });
            if i.is_multiple_of(4) {
                let a = Assessment {
                    t_ns,
                    margin: 0.1 + i as f64 / 3.0,
                    reactions_n: [1.0e4 / (i + 1) as f64, -0.0, 3.3, f64::MIN_POSITIVE],
                };
                w.write_json(JsonTopic::Assessment, t_ns, &a).unwrap();
                expected.push(Record::Json {
                    topic: JsonTopic::Assessment,
                    t_ns,
                    value: serde_json::to_value(&a).unwrap(),
                });
            }
            if i % 10 == 5 {
                w.write_log(t_ns, LogLevel::Warning, "monitor", "margin low")
                    .unwrap();
                expected.push(Record::Json {
                    topic: JsonTopic::Events,
                    t_ns,
                    value: crate::foxglove_log(t_ns, LogLevel::Warning, "monitor", "margin low"),
                });
                let scene = scene_support_polygon(
                    t_ns,
                    "machine",
                    &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                    [0.3, 0.3, 1.0],
                    [0.3, 0.3, 0.0],
                );
                w.write_json(JsonTopic::Scene, t_ns, &scene).unwrap();
                expected.push(Record::Json {
                    topic: JsonTopic::Scene,
                    t_ns,
                    value: scene,
                });
            }
        }
        for topic in [
            JsonTopic::Sample,
            JsonTopic::Decision,
            JsonTopic::GroundTruth,
        ] {
            let value = serde_json::json!({ "t_ns": 400_000_000u64, "x": 1.5 });
            w.write_json(topic, 400_000_000, &value).unwrap();
            expected.push(Record::Json {
                topic,
                t_ns: 400_000_000,
                value,
            });
        }
        w.finish().unwrap();
        (std::fs::read(&path).unwrap(), expected)
    }

    /// Index of the first record of `records` that differs from `expected`, or that is
    /// beyond its end. Keeps failure messages short.
    fn first_difference(records: &[Record], expected: &[Record]) -> Option<usize> {
        records
            .iter()
            .enumerate()
            .position(|(i, r)| expected.get(i) != Some(r))
    }

    /// Reads `bytes` to the end: the records yielded, the error that stopped it if any, and
    /// the final status.
    fn read_bytes(bytes: &[u8]) -> (Vec<Record>, Option<TraceError>, ReadStatus) {
        let mut reader = TraceReader::new(bytes);
        let mut records = Vec::new();
        let mut error = None;
        for item in reader.by_ref() {
            match item {
                Ok(r) => records.push(r),
                Err(e) => error = Some(e),
            }
        }
        (records, error, reader.status())
    }

    #[test]
    fn every_topic_round_trips_exactly() {
        let (bytes, expected) = small_recording(512);
        let (records, error, status) = read_bytes(&bytes);
        assert!(error.is_none(), "{error:?}");
        assert_eq!(records, expected);
        assert!(status.complete && !status.truncated);
        assert_eq!(status.messages, expected.len() as u64);
        assert_eq!(status.out_of_order, 0);
    }

    #[test]
    fn open_reads_a_file_and_reports_a_missing_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.mcap");
        let mut w = TraceWriter::create(&path, TraceOptions::default()).unwrap();
        w.write_frame(1, 0x7FF, false, &[0xFF; 8]).unwrap();
        w.write_frame(2, 0x1FFF_FFFF, true, &[0; 64]).unwrap();
        w.finish().unwrap();
        let records: Vec<Record> = TraceReader::open(&path)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(
            records,
            [
                Record::Frame {
                    t_ns: 1,
                    id: 0x7FF,
                    extended: false,
                    data: vec![0xFF; 8]
                },
                Record::Frame {
                    t_ns: 2,
                    id: 0x1FFF_FFFF,
                    extended: true,
                    data: vec![0; 64]
                },
            ]
        );
        assert_eq!(records[1].topic(), "/can/frames");
        let err = TraceReader::open(dir.path().join("missing.mcap"))
            .err()
            .unwrap();
        assert!(err.to_string().contains("missing.mcap"), "{err}");
    }

    #[test]
    fn every_truncation_reads_a_prefix_and_says_so() {
        let (bytes, expected) = small_recording(512);
        let mut last_len = 0;
        for len in 0..bytes.len() {
            let (records, error, status) = read_bytes(&bytes[..len]);
            assert!(error.is_none(), "cut at {len}: {error:?}");
            assert!(status.truncated && !status.complete, "cut at {len}");
            assert_eq!(first_difference(&records, &expected), None, "cut at {len}");
            assert!(
                records.len() >= last_len,
                "cut at {len}: a longer prefix read less"
            );
            last_len = records.len();
        }
        assert_eq!(last_len, expected.len(), "the summary holds no messages");
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for bytes in [
            &b"not an mcap file at all"[..],
            &[
                0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n', 0xFF, 0, 0, 0, 0, 0, 0, 0, 0xFF,
            ],
        ] {
            let (records, error, _) = read_bytes(bytes);
            assert!(records.is_empty());
            assert!(error.is_some());
        }
    }

    #[test]
    fn finite_floats_read_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("floats.mcap");
        let values: Vec<f64> = [
            0.1,
            1.0 / 3.0,
            -0.0,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 3.0,
            f64::MAX,
            f64::EPSILON,
            // Largest subnormal; its decimal form once hung float parsers.
            f64::from_bits(0x000F_FFFF_FFFF_FFFF),
            // 2^53 + 2: integers past 2^53 are where naive parsers round wrongly.
            9_007_199_254_740_994.0,
            std::f64::consts::PI,
        ]
        .to_vec();
        let mut w = TraceWriter::create(&path, TraceOptions::default()).unwrap();
        w.write_json(JsonTopic::Assessment, 0, &values).unwrap();
        w.finish().unwrap();
        let record = TraceReader::open(&path).unwrap().next().unwrap().unwrap();
        let Record::Json { value, .. } = record else {
            panic!("{record:?}")
        };
        let read: Vec<f64> = serde_json::from_value(value).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&read), bits(&values));
    }

    #[test]
    fn unknown_topics_come_back_raw() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("foreign.mcap");
        let mut w =
            mcap::Writer::new(std::io::BufWriter::new(File::create(&path).unwrap())).unwrap();
        let channel = w
            .add_channel(0, "/other", "cbor", &BTreeMap::new())
            .unwrap();
        // A telestab topic name with another encoding is not taken for JSON.
        let sample = w
            .add_channel(0, "/telestab/sample", "cbor", &BTreeMap::new())
            .unwrap();
        for (id, t) in [(channel, 5u64), (sample, 3)] {
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: 0,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &[1, 2, 3]).unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let mut reader = TraceReader::open(&path).unwrap();
        let records: Vec<Record> = reader.by_ref().collect::<Result<_, _>>().unwrap();
        assert_eq!(
            records,
            [
                Record::Other {
                    topic: "/other".into(),
                    t_ns: 5,
                    data: vec![1, 2, 3]
                },
                Record::Other {
                    topic: "/telestab/sample".into(),
                    t_ns: 3,
                    data: vec![1, 2, 3]
                },
            ]
        );
        assert_eq!(reader.status().out_of_order, 1);
    }

    /// Three flip masks at every position in release builds; every 13th position in debug
    /// builds (the full sweep takes minutes unoptimised).
    #[test]
    fn every_single_byte_flip_gives_a_prefix() {
        let (bytes, expected) = &*SMALL;
        let stride = if cfg!(debug_assertions) { 13 } else { 1 };
        for i in (0..bytes.len()).step_by(stride) {
            for mask in [0x01, 0x80, 0xFF] {
                let mut damaged = bytes.clone();
                damaged[i] ^= mask;
                let (records, error, status) = read_bytes(&damaged);
                assert_eq!(
                    first_difference(&records, expected),
                    None,
                    "byte {i} ^ {mask:#x}: {error:?}"
                );
                if error.is_none() && !status.truncated {
                    assert_eq!(records.len(), expected.len(), "byte {i} ^ {mask:#x}");
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// Any single damaged byte: the reader yields a prefix of the true records, then an
        /// error, a truncation, or (if the damage hit nothing that matters) everything.
        #[test]
        fn damaged_files_never_give_wrong_records(
            pos in any::<proptest::sample::Index>(),
            flip in 1u8..=255,
        ) {
            let (mut bytes, expected) = SMALL.clone();
            let i = pos.index(bytes.len());
            bytes[i] ^= flip;
            let (records, error, status) = read_bytes(&bytes);
            prop_assert_eq!(first_difference(&records, &expected), None, "byte {}: {:?}", i, error);
            if error.is_none() && !status.truncated {
                prop_assert!(status.complete);
                prop_assert_eq!(records.len(), expected.len(), "byte {} silently dropped records", i);
            }
        }

        /// Several damaged bytes and a cut: never a panic, never a record that was not written
        /// (a damaged header can turn off the sequence check, so a lost chunk may go unnoticed
        /// when another byte is damaged too: membership, not prefix).
        #[test]
        fn damaged_and_cut_files_never_panic(
            flips in proptest::collection::vec((any::<proptest::sample::Index>(), any::<u8>()), 1..8),
            cut in any::<proptest::sample::Index>(),
        ) {
            let (mut bytes, expected) = SMALL.clone();
            for (pos, b) in flips {
                let i = pos.index(bytes.len());
                bytes[i] = b;
            }
            bytes.truncate(cut.index(bytes.len() + 1));
            let (records, _, _) = read_bytes(&bytes);
            for (i, record) in records.iter().enumerate() {
                prop_assert!(expected.contains(record), "record {} was never written", i);
            }
        }
    }

    static SMALL: std::sync::LazyLock<(Vec<u8>, Vec<Record>)> =
        std::sync::LazyLock::new(|| small_recording(512));
}
