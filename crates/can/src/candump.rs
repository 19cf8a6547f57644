//! candump log files (`candump -L`), read and written as can-utils does:
//!
//! ```text
//! (1436509052.249713) vcan0 123#DEADBEEF
//! (1436509052.250000) vcan0 0CF029E2#0000820000A0FF14
//! (1436509052.250100) vcan0 123#R
//! (1436509052.250200) vcan0 20000040#0000000000000000
//! ```
//!
//! Standard ids have 3 hex digits, extended ids 8; an 8-digit id with bit 29 (`CAN_ERR_FLAG`)
//! set is an error frame. `#R[len]` is a remote frame, `_X` after 8 data bytes a raw DLC of
//! 9..=15, `.` may separate data bytes. CAN FD (`##`) is rejected with a clear error. A
//! trailing ` R`/` T` direction marker (`candump -x`) is accepted.

use std::io::{self, BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crate::error::{CandumpError, CandumpProblem, SinkError, SourceError};
use crate::frame::{CanId, Frame, TimedFrame};
use crate::socketcan::classify_error_frame;
use crate::source::{FrameSink, FrameSource, SourceStats};

/// SocketCAN's error-frame flag, as candump prints it in 8-digit ids.
const CAN_ERR_FLAG: u32 = 0x2000_0000;

/// What one log line holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogEntry {
    /// A data frame.
    Data(Frame),
    /// A remote frame (requested length).
    Remote {
        /// Id.
        id: CanId,
        /// Requested length, 0..=8.
        len: u8,
    },
    /// An error frame: class bits (`can_id` without `CAN_ERR_FLAG`) and data.
    Error {
        /// Error class bits.
        class: u32,
        /// Error details.
        data: [u8; 8],
    },
}

/// One parsed log line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CandumpRecord<'a> {
    /// Time, ns since the Unix epoch.
    pub t_ns: u64,
    /// Interface name as logged.
    pub iface: &'a str,
    /// The frame.
    pub entry: LogEntry,
}

fn hex_digit(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

fn hex_u32(s: &[u8]) -> Option<u32> {
    s.iter()
        .try_fold(0u32, |acc, &b| Some((acc << 4) | u32::from(hex_digit(b)?)))
}

fn parse_timestamp(s: &str) -> Result<u64, CandumpProblem> {
    let inner = s
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or(CandumpProblem::Timestamp)?;
    let (sec, frac) = inner.split_once('.').ok_or(CandumpProblem::Timestamp)?;
    let digits = |t: &str| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
    if !digits(sec) || !digits(frac) || frac.len() > 9 || sec.len() > 11 {
        return Err(CandumpProblem::Timestamp);
    }
    let sec: u64 = sec.parse().map_err(|_| CandumpProblem::Timestamp)?;
    let frac_ns: u64 = frac.parse::<u64>().map_err(|_| CandumpProblem::Timestamp)?
        * 10u64.pow(9 - frac.len() as u32);
    sec.checked_mul(1_000_000_000)
        .and_then(|ns| ns.checked_add(frac_ns))
        .ok_or(CandumpProblem::Timestamp)
}

fn parse_frame(s: &str) -> Result<LogEntry, CandumpProblem> {
    let (id_part, rest) = s.split_once('#').ok_or(CandumpProblem::MissingFrame)?;
    if rest.starts_with('#') {
        return Err(CandumpProblem::CanFd);
    }
    let raw = hex_u32(id_part.as_bytes()).ok_or(CandumpProblem::Id)?;
    let rest = rest.as_bytes();
    let id = match id_part.len() {
        3 => CanId::standard(raw).ok_or(CandumpProblem::Id)?,
        8 if raw & CAN_ERR_FLAG != 0 => {
            if raw > 0x3FFF_FFFF {
                return Err(CandumpProblem::Id);
            }
            let (data, len) = parse_data(rest)?;
            if len != 8 {
                return Err(CandumpProblem::Dlc);
            }
            return Ok(LogEntry::Error {
                class: raw & !CAN_ERR_FLAG,
                data,
            });
        }
        8 => CanId::extended(raw).ok_or(CandumpProblem::Id)?,
        _ => return Err(CandumpProblem::Id),
    };
    if let Some(r) = rest.strip_prefix(b"R") {
        let len = match r {
            [] => 0,
            [d] => hex_digit(*d)
                .filter(|&l| l <= 8)
                .ok_or(CandumpProblem::Dlc)?,
            _ => return Err(CandumpProblem::Dlc),
        };
        return Ok(LogEntry::Remote { id, len });
    }
    let (data, len) = parse_data(rest)?;
    Ok(LogEntry::Data(Frame::from_parts(id, len, data)))
}

fn parse_data(mut rest: &[u8]) -> Result<([u8; 8], u8), CandumpProblem> {
    let mut data = [0u8; 8];
    let mut len = 0usize;
    while let [hi, lo, tail @ ..] = rest {
        if *hi == b'_' {
            break;
        }
        let (Some(h), Some(l)) = (hex_digit(*hi), hex_digit(*lo)) else {
            return Err(CandumpProblem::Data);
        };
        if len == 8 {
            return Err(CandumpProblem::Data);
        }
        data[len] = (h << 4) | l;
        len += 1;
        rest = tail;
        if let [b'.', t @ ..] = rest {
            rest = t;
        }
    }
    match rest {
        [] => {}
        // Raw DLC 9..=15 of an 8-byte classic frame.
        [b'_', d] if len == 8 => {
            hex_digit(*d)
                .filter(|&v| v > 8)
                .ok_or(CandumpProblem::Dlc)?;
        }
        [b'_', ..] => return Err(CandumpProblem::Dlc),
        _ => return Err(CandumpProblem::Data),
    }
    Ok((data, len as u8))
}

/// Parses one `candump -L` line (without its newline).
pub fn parse_line(line: &str) -> Result<CandumpRecord<'_>, CandumpProblem> {
    let mut parts = line.split_ascii_whitespace();
    let t_ns = parse_timestamp(parts.next().ok_or(CandumpProblem::Timestamp)?)?;
    let iface = parts.next().ok_or(CandumpProblem::Interface)?;
    if iface.contains('#') {
        return Err(CandumpProblem::Interface);
    }
    let entry = parse_frame(parts.next().ok_or(CandumpProblem::MissingFrame)?)?;
    match (parts.next(), parts.next()) {
        (None, _) | (Some("R" | "T"), None) => {}
        _ => return Err(CandumpProblem::Trailing),
    }
    Ok(CandumpRecord { t_ns, iface, entry })
}

/// Formats a data frame as a `candump -L` line (with newline); the time is truncated to µs
/// like candump's.
pub fn format_line(t_ns: u64, iface: &str, frame: &Frame) -> String {
    let mut s = String::with_capacity(48);
    let us = t_ns / 1_000;
    s.push_str(&format!(
        "({:010}.{:06}) {iface} {}#",
        us / 1_000_000,
        us % 1_000_000,
        frame.id
    ));
    for b in frame.data() {
        s.push_str(&format!("{b:02X}"));
    }
    s.push('\n');
    s
}

/// Reads a candump log, line by line.
#[derive(Debug)]
pub struct CandumpReader<R> {
    input: R,
    name: PathBuf,
    line: String,
    line_no: usize,
    stats: SourceStats,
}

impl CandumpReader<io::BufReader<std::fs::File>> {
    /// Opens a log file.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let f = std::fs::File::open(path).map_err(|source| SourceError::Io {
            context: format!("{}: cannot open candump log", path.display()),
            source,
        })?;
        Ok(CandumpReader::new(io::BufReader::new(f), path))
    }
}

/// An owned log record, as the reader yields it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OwnedRecord {
    /// Time, ns since the Unix epoch.
    pub t_ns: u64,
    /// Interface name.
    pub iface: String,
    /// The frame.
    pub entry: LogEntry,
    /// 1-based line number in the log.
    pub line: usize,
}

impl<R: BufRead> CandumpReader<R> {
    /// Reads from `input`; `name` is used in errors.
    pub fn new(input: R, name: &Path) -> Self {
        CandumpReader {
            input,
            name: name.to_path_buf(),
            line: String::new(),
            line_no: 0,
            stats: SourceStats {
                link_up: true,
                ..SourceStats::default()
            },
        }
    }

    /// The next record; `None` at the end. Blank lines and `#` comments are skipped.
    pub fn next_record(&mut self) -> Option<Result<OwnedRecord, SourceError>> {
        loop {
            self.line.clear();
            match self.input.read_line(&mut self.line) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(source) => {
                    return Some(Err(SourceError::Io {
                        context: format!("{}: read error", self.name.display()),
                        source,
                    }))
                }
            }
            self.line_no += 1;
            let text = self.line.trim();
            if text.is_empty() || text.starts_with('#') {
                continue;
            }
            return Some(
                parse_line(text)
                    .map(|r| OwnedRecord {
                        t_ns: r.t_ns,
                        iface: r.iface.to_string(),
                        entry: r.entry,
                        line: self.line_no,
                    })
                    .map_err(|problem| SourceError::Log {
                        path: self.name.clone(),
                        error: CandumpError {
                            line: self.line_no,
                            problem,
                        },
                    }),
            );
        }
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = Result<OwnedRecord, SourceError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

impl<R: BufRead> FrameSource for CandumpReader<R> {
    /// The next data frame of the log, at once (the timeout is not used: a log has no
    /// waiting). Error frames update the statistics; remote frames are counted and skipped.
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, SourceError> {
        loop {
            let record = self.next_record().ok_or(SourceError::Ended)??;
            match record.entry {
                LogEntry::Data(frame) => {
                    self.stats.frames += 1;
                    self.stats.bus_off = false;
                    return Ok(Some(TimedFrame {
                        t_ns: record.t_ns,
                        frame,
                    }));
                }
                LogEntry::Remote { .. } => self.stats.remote_frames += 1,
                LogEntry::Error { class, data } => {
                    self.stats.error_frames += 1;
                    let event = classify_error_frame(class, &data);
                    if event.controller_rx_overflow {
                        self.stats.controller_overflows += 1;
                    }
                    if event.restarted {
                        self.stats.bus_off = false;
                    }
                    if event.bus_off {
                        self.stats.bus_off_events += 1;
                        self.stats.bus_off = true;
                        return Err(SourceError::BusOff {
                            iface: record.iface,
                        });
                    }
                }
            }
        }
    }

    fn stats(&self) -> SourceStats {
        self.stats
    }
}

/// Writes a candump log. Call [`CandumpWriter::finish`] to flush and see write errors.
#[derive(Debug)]
pub struct CandumpWriter<W: Write> {
    out: W,
    iface: String,
}

impl<W: Write> CandumpWriter<W> {
    /// Writes lines naming `iface`.
    pub fn new(out: W, iface: &str) -> Self {
        CandumpWriter {
            out,
            iface: iface.to_string(),
        }
    }

    /// Writes one data frame with its time.
    pub fn write(&mut self, frame: &TimedFrame) -> io::Result<()> {
        self.out
            .write_all(format_line(frame.t_ns, &self.iface, &frame.frame).as_bytes())
    }

    /// Flushes and returns the output; the error of a failed flush is returned, not dropped.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write> FrameSink for CandumpWriter<W> {
    /// Logs the frame with the current wall-clock time.
    fn send(&mut self, frame: &Frame) -> Result<(), SinkError> {
        let t_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        self.write(&TimedFrame {
            t_ns,
            frame: *frame,
        })
        .map_err(|source| SinkError::Io {
            context: "candump log write".into(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn data(line: &str) -> (u64, Frame) {
        match parse_line(line).unwrap() {
            CandumpRecord {
                t_ns,
                entry: LogEntry::Data(f),
                ..
            } => (t_ns, f),
            other => panic!("not data: {other:?}"),
        }
    }

    #[test]
    fn reads_the_can_utils_example() {
        let (t, f) = data("(1436509052.249713) vcan0 123#DEADBEEF");
        assert_eq!(t, 1_436_509_052_249_713_000);
        assert_eq!(f.id, CanId::standard(0x123).unwrap());
        assert_eq!(f.data(), &[0xDE, 0xAD, 0xBE, 0xEF]);
        let (_, f) = data("(0.5) can0 0CF029E2#00.00.82.00");
        assert_eq!(f.id, CanId::extended(0x0CF0_29E2).unwrap());
        assert_eq!(f.data(), &[0, 0, 0x82, 0]);
        let (_, f) = data("(1.000000) can0 7FF#");
        assert!(f.is_empty());
        let (_, f) = data("(1.000000) can0 001#1122334455667788_C");
        assert_eq!(f.len(), 8);
        let (_, f) = data("(1.000000) can0 001#11 T");
        assert_eq!(f.data(), &[0x11]);
    }

    #[test]
    fn remote_and_error_frames() {
        assert_eq!(
            parse_line("(1.0) vcan0 123#R").unwrap().entry,
            LogEntry::Remote {
                id: CanId::standard(0x123).unwrap(),
                len: 0
            }
        );
        assert_eq!(
            parse_line("(1.0) vcan0 123#R3").unwrap().entry,
            LogEntry::Remote {
                id: CanId::standard(0x123).unwrap(),
                len: 3
            }
        );
        assert_eq!(
            parse_line("(1.0) can0 20000040#0000000000000000")
                .unwrap()
                .entry,
            LogEntry::Error {
                class: 0x40,
                data: [0; 8]
            }
        );
    }

    #[test]
    fn malformed_lines_say_what_is_wrong() {
        let p = |l| parse_line(l).unwrap_err();
        assert_eq!(
            p("1436509052.249713 vcan0 123#00"),
            CandumpProblem::Timestamp
        );
        assert_eq!(p("(1436509052) vcan0 123#00"), CandumpProblem::Timestamp);
        assert_eq!(
            p("(99999999999999999.0) vcan0 123#00"),
            CandumpProblem::Timestamp
        );
        assert_eq!(p("(1.0)"), CandumpProblem::Interface);
        assert_eq!(p("(1.0) vcan0"), CandumpProblem::MissingFrame);
        assert_eq!(p("(1.0) vcan0 1234#00"), CandumpProblem::Id);
        assert_eq!(p("(1.0) vcan0 800#00"), CandumpProblem::Id);
        assert_eq!(p("(1.0) vcan0 12G#00"), CandumpProblem::Id);
        assert_eq!(p("(1.0) vcan0 123#0"), CandumpProblem::Data);
        assert_eq!(
            p("(1.0) vcan0 123#001122334455667788"),
            CandumpProblem::Data
        );
        assert_eq!(p("(1.0) vcan0 123##1DEADBEEF"), CandumpProblem::CanFd);
        assert_eq!(p("(1.0) vcan0 123#R9"), CandumpProblem::Dlc);
        assert_eq!(p("(1.0) vcan0 123#0011_9"), CandumpProblem::Dlc);
        assert_eq!(p("(1.0) vcan0 123#00 extra"), CandumpProblem::Trailing);
        assert_eq!(p("(1.0) vcan0 FFFFFFFF#00"), CandumpProblem::Id);
    }

    #[test]
    fn writer_output_matches_candump_and_reads_back() {
        let frames = [
            TimedFrame {
                t_ns: 1_436_509_052_249_713_999,
                frame: Frame::new(CanId::standard(0x123).unwrap(), &[0xDE, 0xAD, 0xBE, 0xEF])
                    .unwrap(),
            },
            TimedFrame {
                t_ns: 5_000,
                frame: Frame::new(CanId::extended(0x18FF_022A).unwrap(), &[0x2D, 0xFF]).unwrap(),
            },
        ];
        let mut w = CandumpWriter::new(Vec::new(), "vcan0");
        for f in &frames {
            w.write(f).unwrap();
        }
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        assert_eq!(
            text,
            "(1436509052.249713) vcan0 123#DEADBEEF\n(0000000000.000005) vcan0 18FF022A#2DFF\n"
        );
        let mut r = CandumpReader::new(text.as_bytes(), Path::new("mem.log"));
        let a = r.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!(a.frame, frames[0].frame);
        assert_eq!(a.t_ns, 1_436_509_052_249_713_000);
        assert_eq!(
            r.recv(Duration::ZERO).unwrap().unwrap().frame,
            frames[1].frame
        );
        assert!(matches!(r.recv(Duration::ZERO), Err(SourceError::Ended)));
    }

    #[test]
    fn reader_reports_line_numbers_and_bus_off() {
        let text = "# comment\n\n(1.0) can0 123#R\n(2.0) can0 20000040#0000000000000000\n(3.0) can0 123#01\n(x) can0 1#\n";
        let mut r = CandumpReader::new(text.as_bytes(), Path::new("t.log"));
        assert!(matches!(
            r.recv(Duration::ZERO),
            Err(SourceError::BusOff { .. })
        ));
        assert!(r.stats().bus_off);
        assert_eq!(r.recv(Duration::ZERO).unwrap().unwrap().t_ns, 3_000_000_000);
        assert!(!r.stats().bus_off);
        let err = r.recv(Duration::ZERO).unwrap_err();
        assert_eq!(
            err.to_string(),
            "t.log: line 6: expected a timestamp like (1436509052.249713)"
        );
        let s = r.stats();
        assert_eq!(
            (s.frames, s.remote_frames, s.error_frames, s.bus_off_events),
            (1, 1, 1, 1)
        );
    }

    proptest! {
        #[test]
        fn format_then_parse_is_identity(
            t_us in 0u64..(1u64 << 52), ext in any::<bool>(), id in any::<u32>(),
            data in proptest::collection::vec(any::<u8>(), 0..=8)
        ) {
            let id = if ext { CanId::extended(id & 0x1FFF_FFFF) } else { CanId::standard(id & 0x7FF) }.unwrap();
            let f = Frame::new(id, &data).unwrap();
            let line = format_line(t_us * 1000, "can0", &f);
            let r = parse_line(line.trim_end()).unwrap();
            prop_assert_eq!(r.t_ns, t_us * 1000);
            prop_assert_eq!(r.entry, LogEntry::Data(f));
        }

        #[test]
        fn parse_never_panics(line in "\\PC{0,60}") {
            let _ = parse_line(&line);
        }
    }
}
