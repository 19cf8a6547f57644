//! The test re-executes its own binary as a child (selected by an environment variable) that
//! records frames as fast as it can, reporting its progress in a side file. The parent kills
//! it with SIGKILL mid-recording and reads what is on disk.

use std::{
    fs::{self, File},
    os::unix::{fs::FileExt, process::ExitStatusExt},
    path::Path,
    process::Command,
    thread,
    time::{Duration, Instant},
};

use telestab_trace::{Record, TraceOptions, TraceReader, TraceWriter};

use crate::{frame, frame_record};

const CHILD_ENV: &str = "TELESTAB_TRACE_CRASH_CHILD";
const CHUNK_BYTES: usize = 4096;
/// A frame record is 40 to 48 bytes uncompressed, so a chunk holds at most this many.
const MAX_MESSAGES_PER_CHUNK: u64 = CHUNK_BYTES as u64 / 40 + 1;

/// Child: records frames until killed (or 60 s, if the parent is gone). After each frame the
/// side file holds (messages handed to the writer, messages in closed chunks).
fn record_until_killed(dir: &Path) -> ! {
    let options = TraceOptions {
        chunk_bytes: CHUNK_BYTES,
        ..TraceOptions::default()
    };
    let mut writer = TraceWriter::create(dir.join("crash.mcap"), options).unwrap();
    let progress = File::create(dir.join("progress")).unwrap();
    let started = Instant::now();
    for i in 0.. {
        let (t_ns, id, extended, data) = frame(i);
        writer.write_frame(t_ns, id, extended, &data).unwrap();
        let mut report = [0u8; 16];
        report[..8].copy_from_slice(&writer.messages().to_le_bytes());
        report[8..].copy_from_slice(&writer.committed_messages().to_le_bytes());
        progress.write_all_at(&report, 0).unwrap();
        if i.is_multiple_of(256) {
            thread::sleep(Duration::from_micros(200));
            if started.elapsed() > Duration::from_secs(60) {
                std::process::exit(3);
            }
        }
    }
    unreachable!()
}

fn read_progress(dir: &Path) -> (u64, u64) {
    let bytes = fs::read(dir.join("progress")).unwrap_or_default();
    if bytes.len() < 16 {
        return (0, 0);
    }
    let handed = u64::from_le_bytes(bytes[..8].try_into().unwrap());
    let committed = u64::from_le_bytes(bytes[8..16].try_into().unwrap());
    (handed, committed)
}

#[test]
fn sigkill_loses_at_most_the_open_chunk() {
    if let Some(dir) = std::env::var_os(CHILD_ENV) {
        record_until_killed(Path::new(&dir));
    }
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "crash::sigkill_loses_at_most_the_open_chunk",
            "--exact",
            "--nocapture",
        ])
        .env(CHILD_ENV, dir.path())
        .spawn()
        .unwrap();

    // Let it close a good number of chunks, then kill it wherever it is.
    let deadline = Instant::now() + Duration::from_secs(30);
    while read_progress(dir.path()).1 < 20 * MAX_MESSAGES_PER_CHUNK {
        assert!(Instant::now() < deadline, "child made no progress");
        assert!(child.try_wait().unwrap().is_none(), "child exited early");
        thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "{status:?}");

    let (handed, committed) = read_progress(dir.path());
    let mut reader = TraceReader::open(dir.path().join("crash.mcap")).unwrap();
    let records: Vec<Record> = reader.by_ref().map(Result::unwrap).collect();
    let read = records.len() as u64;
    let read_status = reader.status();
    assert!(
        read_status.truncated && !read_status.complete,
        "{read_status:?}"
    );
    for (i, record) in records.iter().enumerate() {
        assert_eq!(*record, frame_record(i as u64), "message {i}");
    }
    // Everything reported as in a closed chunk is there. The child may have written one more
    // frame than it reported before dying, and the open chunk is lost.
    assert!(read >= committed, "read {read} < committed {committed}");
    assert!(read <= handed + 1, "read {read} > written {handed} + 1");
    let lost = (handed + 1).saturating_sub(read);
    assert!(
        lost <= MAX_MESSAGES_PER_CHUNK + 1,
        "lost {lost} messages, a chunk holds at most {MAX_MESSAGES_PER_CHUNK}"
    );
    eprintln!(
        "sigkill: {handed} frames written ({committed} in closed chunks), {read} read back, \
         at most {lost} lost (a chunk holds <= {MAX_MESSAGES_PER_CHUNK})"
    );
}
