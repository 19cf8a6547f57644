//! `telestab decode --dbc FILE --log CANDUMP.log [--json]`: every frame of a candump log
//! decoded with a DBC, like `cantools decode`, for integrators checking a bus. The CLI file is
//! a thin wrapper around [`run`].
//!
//! Human output, one line per frame:
//! `(1436509052.249713) can0 0CF029E2#... :: SSI2(PitchAngleExtRange: 10 deg, ...)`.
//! JSON output (`--json`), one object per decoded or rejected frame:
//! `{"t_s":1436509052.249713,"id":"0CF029E2","name":"SSI2","signals":{"PitchAngleExtRange":10,...}}`;
//! `id` is written as candump does (3 hex digits standard, 8 extended), J1939 special values
//! as the strings `"error"` and `"not_available"`, frames of the wrong length carry `"error"`
//! instead of `"signals"`. Unknown ids are skipped in JSON and listed in human output.

use std::fmt::Write as _;
use std::io::{self, BufRead, Write};
use std::path::Path;

use crate::candump::{CandumpReader, LogEntry, OwnedRecord};
use crate::dbc::BusDb;
use crate::error::SourceError;
use crate::signal::SignalValue;

/// What a decode run saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    /// Log lines with a frame (data, remote or error).
    pub records: u64,
    /// Data frames decoded.
    pub decoded: u64,
    /// Data frames with an id the DBC does not define.
    pub unknown: u64,
    /// Data frames whose length differs from the DBC.
    pub wrong_dlc: u64,
    /// Remote and error frames (listed, not decoded).
    pub other: u64,
}

fn time(t_ns: u64) -> String {
    let (s, ns) = (t_ns / 1_000_000_000, t_ns % 1_000_000_000);
    if ns % 1_000 == 0 {
        format!("{s}.{:06}", ns / 1_000)
    } else {
        format!("{s}.{ns:09}")
    }
}

fn number(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "null".to_string()
    }
}

fn json_str(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".to_string())
}

/// Writes one record; updates the summary.
pub fn write_record(
    db: &BusDb,
    rec: &OwnedRecord,
    json: bool,
    out: &mut dyn Write,
    summary: &mut Summary,
) -> io::Result<()> {
    summary.records += 1;
    let frame = match rec.entry {
        LogEntry::Data(f) => f,
        LogEntry::Remote { id, len } => {
            summary.other += 1;
            if !json {
                writeln!(
                    out,
                    "({}) {} {id}#R :: remote frame, length {len}",
                    time(rec.t_ns),
                    rec.iface
                )?;
            }
            return Ok(());
        }
        LogEntry::Error { class, .. } => {
            summary.other += 1;
            if !json {
                writeln!(
                    out,
                    "({}) {} error frame, class 0x{class:08X}",
                    time(rec.t_ns),
                    rec.iface
                )?;
            }
            return Ok(());
        }
    };
    let mut hex = String::with_capacity(16);
    for b in frame.data() {
        let _ = write!(hex, "{b:02X}");
    }
    let head = format!("({}) {} {}#{hex} ::", time(rec.t_ns), rec.iface, frame.id);
    let Some(idx) = db.lookup(frame.id) else {
        summary.unknown += 1;
        if !json {
            writeln!(out, "{head} unknown id")?;
        }
        return Ok(());
    };
    let m = db.message(idx);
    let data = match m.payload(&frame) {
        Ok(d) => d,
        Err(_) => {
            summary.wrong_dlc += 1;
            let why = format!("{} data bytes, DBC says {}", frame.len(), m.size);
            if json {
                writeln!(
                    out,
                    "{{\"t_s\":{},\"id\":\"{}\",\"name\":{},\"error\":{}}}",
                    time(rec.t_ns),
                    frame.id,
                    json_str(&m.name),
                    json_str(&why)
                )?;
            } else {
                writeln!(out, "{head} {}: {why}", m.name)?;
            }
            return Ok(());
        }
    };
    summary.decoded += 1;
    let mut line = String::with_capacity(256);
    if json {
        let _ = write!(
            line,
            "{{\"t_s\":{},\"id\":\"{}\",\"name\":{},\"signals\":{{",
            time(rec.t_ns),
            frame.id,
            json_str(&m.name)
        );
        for (k, (s, v)) in m.decode_signals(&data).enumerate() {
            let value = match v {
                SignalValue::Value(x) => number(x),
                SignalValue::Error => "\"error\"".into(),
                SignalValue::NotAvailable => "\"not_available\"".into(),
            };
            let sep = if k == 0 { "" } else { "," };
            let _ = write!(line, "{sep}{}:{value}", json_str(&s.name));
        }
        line.push_str("}}");
    } else {
        let _ = write!(line, "{head} {}(", m.name);
        for (k, (s, v)) in m.decode_signals(&data).enumerate() {
            if k > 0 {
                line.push_str(", ");
            }
            let _ = write!(line, "{}: ", s.name);
            match v {
                SignalValue::Value(x) => {
                    let _ = write!(line, "{x}");
                    if !s.unit.is_empty() {
                        let _ = write!(line, " {}", s.unit);
                    }
                    if x.fract() == 0.0 && x.abs() < 9.0e15 {
                        if let Some(c) = s.choice(x as i64) {
                            let _ = write!(line, " ({c})");
                        }
                    }
                }
                SignalValue::Error => line.push_str("error"),
                SignalValue::NotAvailable => line.push_str("not available"),
            }
        }
        line.push(')');
    }
    writeln!(out, "{line}")
}

/// Decodes a whole log. `log` may be `-` for standard input. Errors are one line.
pub fn run(dbc: &Path, log: &Path, json: bool, out: &mut dyn Write) -> Result<Summary, String> {
    let db = BusDb::load(dbc).map_err(|e| e.to_string())?;
    let input: Box<dyn BufRead> = if log == Path::new("-") {
        Box::new(io::BufReader::new(io::stdin()))
    } else {
        let f = std::fs::File::open(log)
            .map_err(|e| format!("{}: cannot open candump log: {e}", log.display()))?;
        Box::new(io::BufReader::new(f))
    };
    let mut reader = CandumpReader::new(input, log);
    let mut summary = Summary::default();
    let write_err = |e: io::Error| format!("writing output: {e}");
    while let Some(rec) = reader.next_record() {
        let rec = rec.map_err(|e: SourceError| e.to_string())?;
        write_record(&db, &rec, json, out, &mut summary).map_err(write_err)?;
    }
    if !json {
        writeln!(
            out,
            "{} frames: {} decoded, {} unknown id, {} wrong length, {} remote/error",
            summary.records, summary.decoded, summary.unknown, summary.wrong_dlc, summary.other
        )
        .map_err(write_err)?;
    }
    out.flush().map_err(write_err)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dbc() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/telehandler.dbc")
    }

    const LOG: &str = "(1436509052.249713) can0 0CF029E2#0000820000A00014\n\
                       (1436509052.250000) can0 18FEF100#FF0024FFFFFFFFFF\n\
                       (1436509052.250100) can0 18FEF100#FF00FEFFFFFFFFFF\n\
                       (1436509052.250200) can0 7E0#0102\n\
                       (1436509052.250300) can0 190#0102\n\
                       (1436509052.250400) can0 123#R\n";

    fn decode(json: bool) -> (String, Summary) {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("bus.log");
        std::fs::write(&log, LOG).unwrap();
        let mut out = Vec::new();
        let summary = run(&dbc(), &log, json, &mut out).unwrap();
        (String::from_utf8(out).unwrap(), summary)
    }

    #[test]
    fn json_lines_have_time_id_name_and_signal_values() {
        let (text, summary) = decode(true);
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert_eq!(lines[0]["t_s"].as_f64().unwrap(), 1436509052.249713);
        assert_eq!(lines[0]["id"], "0CF029E2");
        assert_eq!(lines[0]["name"], "SSI2");
        assert_eq!(lines[0]["signals"]["PitchAngleExtRange"], 10.0);
        // Roll raw 0xA00000 -> 10485760 / 32768 - 250 = 70 deg.
        assert_eq!(lines[0]["signals"]["RollAngleExtRange"], 70.0);
        assert_eq!(lines[0]["signals"]["PitchAngleExtRangeFom"], 0.0);
        assert_eq!(lines[0]["signals"]["PitchRollExtRangeLatency"], 10.0);
        assert_eq!(lines[1]["signals"]["WheelBasedVehicleSpeed"], 36.0);
        assert_eq!(lines[1]["signals"]["CruiseCtrlSetSpeed"], "not_available");
        assert_eq!(lines[2]["signals"]["WheelBasedVehicleSpeed"], "error");
        assert_eq!(lines[3]["name"], "RAL_TPDO1");
        assert_eq!(lines[3]["error"], "2 data bytes, DBC says 5");
        assert_eq!(
            summary,
            Summary {
                records: 6,
                decoded: 3,
                unknown: 1,
                wrong_dlc: 1,
                other: 1
            }
        );
    }

    #[test]
    fn human_output_names_units_and_choices() {
        let (text, _) = decode(false);
        let first = text.lines().next().unwrap();
        assert!(first.starts_with("(1436509052.249713) can0 0CF029E2#0000820000A00014 :: SSI2(PitchAngleExtRange: 10 deg, "), "{first}");
        assert!(
            first.contains("PitchAngleExtRangeFom: 0 (fully functional)"),
            "{first}"
        );
        assert!(text.contains("7E0#0102 :: unknown id"));
        assert!(text.contains("RAL_TPDO1: 2 data bytes, DBC says 5"));
        assert!(
            text.ends_with("6 frames: 3 decoded, 1 unknown id, 1 wrong length, 1 remote/error\n")
        );
    }

    #[test]
    fn errors_are_one_line_with_the_file() {
        let mut out = Vec::new();
        let err = run(
            Path::new("/nonexistent.dbc"),
            Path::new("x.log"),
            false,
            &mut out,
        )
        .unwrap_err();
        assert!(
            err.starts_with("/nonexistent.dbc: cannot read DBC file"),
            "{err}"
        );
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("bad.log");
        std::fs::write(&log, "(1.0) can0 123#00\nnot a line\n").unwrap();
        let err = run(&dbc(), &log, true, &mut out).unwrap_err();
        assert_eq!(
            err,
            format!(
                "{}: line 2: expected a timestamp like (1436509052.249713)",
                log.display()
            )
        );
        assert!(!err.contains('\n'));
    }
}
