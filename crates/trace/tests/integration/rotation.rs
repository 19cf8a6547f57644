use std::fs;

use telestab_trace::{
    rotated_files, JsonTopic, Record, RotatingWriter, RotationOptions, TraceError, TraceOptions,
    TraceReader,
};

use crate::{frame, frame_record};

const MAX_FILE_BYTES: u64 = 16 * 1024;
const CHUNK_BYTES: usize = 2048;

fn options() -> (TraceOptions, RotationOptions) {
    (
        TraceOptions {
            chunk_bytes: CHUNK_BYTES,
            ..TraceOptions::default()
        },
        RotationOptions {
            max_file_bytes: MAX_FILE_BYTES,
            max_files: 3,
        },
    )
}

/// Reads a whole file, which must be complete.
fn read_complete(path: &std::path::Path) -> Vec<Record> {
    let mut reader = TraceReader::open(path).unwrap();
    let records = reader.by_ref().map(Result::unwrap).collect();
    assert!(reader.status().complete, "{}", path.display());
    records
}

#[test]
fn files_stay_bounded_the_oldest_go_and_each_reads_alone() {
    let dir = tempfile::tempdir().unwrap();
    let (trace, rotation) = options();
    let mut writer = RotatingWriter::create(dir.path(), "run", trace, rotation).unwrap();
    let total = 20_000;
    for i in 0..total {
        let (t_ns, id, extended, data) = frame(i);
        writer.write_frame(t_ns, id, extended, &data).unwrap();
    }
    let last = writer.finish().unwrap().unwrap();

    let files = rotated_files(dir.path(), "run").unwrap();
    assert_eq!(files.len(), 3, "{files:?}");
    assert_eq!(files[2], last.path);
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let first_kept: u64 = names[0]["run-".len()..names[0].len() - ".mcap".len()]
        .parse()
        .unwrap();
    assert!(first_kept > 1, "nothing rotated: {names:?}");
    for (k, name) in names.iter().enumerate() {
        assert_eq!(*name, format!("run-{:04}.mcap", first_kept + k as u64));
    }
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 3, "stray files");

    // Each file is complete on its own, within its bound, and the kept files hold the last
    // messages written, without a gap.
    let mut next = None;
    for path in &files {
        let size = fs::metadata(path).unwrap().len();
        // One chunk past the bound (compressed, so less than CHUNK_BYTES) plus the summary.
        assert!(
            size <= MAX_FILE_BYTES + CHUNK_BYTES as u64 + 4096,
            "{}: {size}",
            path.display()
        );
        let records = read_complete(path);
        let Some(Record::Frame { t_ns, .. }) = records.first() else {
            panic!("empty file")
        };
        let first = t_ns / 1_000;
        if let Some(next) = next {
            assert_eq!(first, next, "gap before {}", path.display());
        }
        for (k, record) in records.iter().enumerate() {
            assert_eq!(*record, frame_record(first + k as u64));
        }
        next = Some(first + records.len() as u64);
    }
    assert_eq!(next, Some(total));
}

#[test]
fn a_restart_continues_the_numbering_and_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let (trace, rotation) = options();
    for run in 0..2 {
        let mut writer =
            RotatingWriter::create(dir.path(), "run", trace.clone(), rotation).unwrap();
        writer
            .write_log(
                0,
                telestab_trace::LogLevel::Info,
                "test",
                &format!("run {run}"),
            )
            .unwrap();
        for i in 0..4_000 {
            let (t_ns, id, extended, data) = frame(i);
            writer.write_frame(t_ns, id, extended, &data).unwrap();
        }
        writer.finish().unwrap();
    }
    let files = rotated_files(dir.path(), "run").unwrap();
    assert_eq!(files.len(), 3);
    // The second run's first file comes after all of the first run's.
    let logs: Vec<String> = files
        .iter()
        .flat_map(|p| read_complete(p))
        .filter_map(|r| match r {
            Record::Json {
                topic: JsonTopic::Events,
                value,
                ..
            } => Some(value["message"].as_str().unwrap().to_owned()),
            _ => None,
        })
        .collect();
    assert!(logs.iter().all(|m| m == "run 1"), "{logs:?}");
    // Another series in the same directory is left alone.
    fs::write(dir.path().join("other-0001.mcap"), b"x").unwrap();
    let writer = RotatingWriter::create(dir.path(), "run", trace, rotation).unwrap();
    writer.finish().unwrap();
    assert!(dir.path().join("other-0001.mcap").exists());
}

#[test]
fn time_order_holds_across_files() {
    let dir = tempfile::tempdir().unwrap();
    let (trace, rotation) = options();
    let mut writer = RotatingWriter::create(dir.path(), "run", trace, rotation).unwrap();
    for i in 0..4_000 {
        let (t_ns, id, extended, data) = frame(i);
        writer.write_frame(t_ns, id, extended, &data).unwrap();
    }
    assert!(writer.files().len() > 1);
    let err = writer.write_frame(0, 1, false, &[]).unwrap_err();
    assert!(
        matches!(err, TraceError::TimeWentBackwards { t_ns: 0, .. }),
        "{err}"
    );
    writer.finish().unwrap();
}
