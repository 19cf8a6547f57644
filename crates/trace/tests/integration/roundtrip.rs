use proptest::prelude::*;
use serde::Serialize;
use telestab_trace::{JsonTopic, Record, TraceOptions, TraceReader, TraceWriter, MAX_DATA_LEN};

fn write_and_read(
    chunk_bytes: usize,
    write: impl FnOnce(&mut TraceWriter),
) -> (Vec<Record>, telestab_trace::ReadStatus) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rt.mcap");
    let options = TraceOptions {
        chunk_bytes,
        ..TraceOptions::default()
    };
    let mut writer = TraceWriter::create(&path, options).unwrap();
    write(&mut writer);
    writer.finish().unwrap();
    let mut reader = TraceReader::open(&path).unwrap();
    let records = reader.by_ref().map(Result::unwrap).collect();
    (records, reader.status())
}

#[test]
fn ten_thousand_frames_come_back_in_order() {
    let (records, status) = write_and_read(64 * 1024, |w| {
        for i in 0..10_000 {
            let (t_ns, id, extended, data) = crate::frame(i);
            w.write_frame(t_ns, id, extended, &data).unwrap();
        }
    });
    assert!(status.complete && !status.truncated);
    assert_eq!(records.len(), 10_000);
    for (i, record) in records.iter().enumerate() {
        assert_eq!(*record, crate::frame_record(i as u64));
    }
}

#[derive(Serialize)]
struct Assessment {
    t_ns: u64,
    margins: Vec<f64>,
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Arbitrary frames (including equal time stamps) survive bit for bit.
    #[test]
    fn frames_survive_exactly(
        frames in proptest::collection::vec(
            (0u64..1_000, any::<bool>(), any::<u32>(), proptest::collection::vec(any::<u8>(), 0..=MAX_DATA_LEN)),
            0..300,
        ),
        chunk_bytes in 1usize..8192,
    ) {
        let mut t_ns = 0;
        let expected: Vec<Record> = frames
            .into_iter()
            .map(|(dt, extended, id, data)| {
                t_ns += dt;
                let id = if extended { id & 0x1FFF_FFFF } else { id & 0x7FF };
                Record::Frame { t_ns, id, extended, data }
            })
            .collect();
        let (records, status) = write_and_read(chunk_bytes, |w| {
            for record in &expected {
                let Record::Frame { t_ns, id, extended, data } = record else { unreachable!() };
                w.write_frame(*t_ns, *id, *extended, data).unwrap();
            }
        });
        prop_assert!(status.complete);
        prop_assert_eq!(records, expected);
    }

    /// Finite floats written as JSON parse back to the same bits, so a replay can compare
    /// assessments with `to_bits()`.
    #[test]
    fn json_floats_survive_bit_for_bit(
        margins in proptest::collection::vec(
            any::<f64>().prop_filter("finite", |x| x.is_finite()),
            1..50,
        ),
    ) {
        let (records, _) = write_and_read(1024, |w| {
            let a = Assessment { t_ns: 7, margins: margins.clone() };
            w.write_json(JsonTopic::Assessment, 7, &a).unwrap();
        });
        let [Record::Json { topic: JsonTopic::Assessment, t_ns: 7, value }] = &records[..] else {
            panic!("unexpected records");
        };
        let read: Vec<f64> = serde_json::from_value(value["margins"].clone()).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&read), bits(&margins));
    }
}
