//! candump log text: any bytes. Parsing must never panic, and every data frame it accepts
//! must survive a format → parse round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::time::Duration;
use telestab_can::{format_line, parse_line, CandumpReader, FrameSource, LogEntry, SourceError};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    for line in text.lines() {
        if let Ok(r) = parse_line(line) {
            if let LogEntry::Data(f) = r.entry {
                let again = format_line(r.t_ns, r.iface, &f);
                let back = parse_line(again.trim_end()).expect("formatted line parses");
                assert_eq!(back.entry, LogEntry::Data(f));
                assert_eq!(back.t_ns, r.t_ns / 1_000 * 1_000);
            }
        }
    }
    let mut reader = CandumpReader::new(data, Path::new("fuzz.log"));
    for _ in 0..10_000 {
        match reader.recv(Duration::ZERO) {
            Err(SourceError::Ended) => break,
            _ => {}
        }
    }
});
