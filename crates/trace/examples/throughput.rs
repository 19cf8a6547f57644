//! Measures recording cost on bus-like traffic (20 identifiers, slowly varying signals, about
//! 2000 frames/s of trace time): bytes per frame and frames per second, with and without
//! message indexes. `cargo run -p telestab-trace --release --example throughput [FRAMES]`.

use std::{process::ExitCode, time::Instant};

use telestab_trace::{TraceError, TraceOptions, TraceReader, TraceWriter};

fn main() -> ExitCode {
    let frames = std::env::args()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or(1_000_000u64);
    match run(frames) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("throughput: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Frame `i` of a deterministic bus: identifier `i % 20`, two 16-bit signals drifting slowly
/// with noise in their low bits, a rolling counter. 500 us apart with a little jitter.
fn bus_frame(i: u64, state: &mut u64) -> (u64, u32, bool, [u8; 8]) {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    let noise = *state;
    let k = i % 20;
    let t_ns = i * 500_000 + noise % 20_000;
    let slow = (i / 20) as f64 * 0.002;
    let a = (10_000.0 + 8_000.0 * (slow + k as f64).sin()) as u16 ^ (noise as u16 & 0x3);
    let b = (30_000.0 + 500.0 * (slow * 0.3).cos()) as u16 ^ ((noise >> 8) as u16 & 0x7);
    let [a0, a1] = a.to_le_bytes();
    let [b0, b1] = b.to_le_bytes();
    let data = [a0, a1, b0, b1, (i / 20) as u8, 0xFF, 0x00, k as u8];
    let id = 0x0CF0_0000 | (k as u32) << 8 | 0x21;
    (t_ns, id, true, data)
}

fn run(frames: u64) -> Result<(), TraceError> {
    let dir = std::env::temp_dir().join(format!("telestab-throughput-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| TraceError::Io {
        op: "create",
        path: dir.clone(),
        source: e,
    })?;
    for message_indexes in [true, false] {
        let path = dir.join("throughput.mcap");
        let options = TraceOptions {
            message_indexes,
            ..TraceOptions::default()
        };
        let mut w = TraceWriter::create(&path, options)?;
        let mut state = 0x9E37_79B9_7F4A_7C15;
        let mut last_t = 0;
        let start = Instant::now();
        for i in 0..frames {
            let (t_ns, id, extended, data) = bus_frame(i, &mut state);
            let t_ns = t_ns.max(last_t);
            last_t = t_ns;
            w.write_frame(t_ns, id, extended, &data)?;
        }
        let summary = w.finish()?;
        let write_s = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let mut read = 0u64;
        for record in TraceReader::open(&path)? {
            record?;
            read += 1;
        }
        let read_s = start.elapsed().as_secs_f64();
        assert_eq!(read, frames);
        println!(
            "message_indexes={message_indexes}: {frames} frames, {} chunks, {:.2} bytes/frame, \
             write {:.2} M frames/s, read {:.2} M frames/s",
            summary.chunks,
            summary.bytes as f64 / frames as f64,
            frames as f64 / write_s / 1e6,
            read as f64 / read_s / 1e6,
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
