//! Writes a short recording on every topic, for looking at in Foxglove and for
//! `tools/check_mcap.py`: `cargo run -p telestab-trace --example demo_recording -- OUT.mcap`.

use std::process::ExitCode;

use serde_json::json;
use telestab_trace::{
    scene_support_polygon, JsonTopic, LogLevel, TraceError, TraceOptions, TraceWriter,
};

fn main() -> ExitCode {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: demo_recording OUT.mcap");
        return ExitCode::from(2);
    };
    match run(path.as_ref()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("demo_recording: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(path: &std::path::Path) -> Result<(), TraceError> {
    let mut w = TraceWriter::create(path, TraceOptions::default())?;
    // 5 s at 100 Hz: the boom rises, the margin shrinks, an alarm fires.
    for step in 0..500u64 {
        let t_ns = step * 10_000_000;
        let s = step as f64 / 500.0;
        w.write_frame(t_ns, 0x0CF0_0A01, true, &(step as u16).to_le_bytes())?;
        w.write_frame(
            t_ns + 1_000,
            0x181,
            false,
            &[0x10, (step % 256) as u8, 0, 0, 0, 0, 0, 0],
        )?;
        let boom_rad = 0.1 + 1.0 * s;
        w.write_json(
            JsonTopic::Sample,
            t_ns + 2_000,
            &json!({ "t_ns": t_ns + 2_000, "pitch_rad": 0.01, "roll_rad": 0.02 * s, "boom_angle_rad": boom_rad, "boom_length_m": 2.0 + 8.0 * s, "load_kg": 1500.0 }),
        )?;
        let margin = 1.0 - 0.9 * s;
        let reactions = [
            30_000.0 * (1.0 - s),
            30_000.0 * (1.0 - s),
            20_000.0 + 30_000.0 * s,
            20_000.0 + 30_000.0 * s,
        ];
        w.write_json(
            JsonTopic::Assessment,
            t_ns + 3_000,
            &json!({ "t_ns": t_ns + 3_000, "margin": margin, "margins": [margin, 0.8, 0.9, 0.7], "reactions_n": reactions, "cg_m": [1.2 + 1.5 * s, 0.05, 1.1] }),
        )?;
        let state = if margin < 0.2 {
            "cutoff"
        } else if margin < 0.4 {
            "warning"
        } else {
            "ok"
        };
        w.write_json(
            JsonTopic::Decision,
            t_ns + 4_000,
            &json!({ "t_ns": t_ns + 4_000, "state": state, "alarm": margin < 0.4, "margin": margin }),
        )?;
        if step == 333 {
            w.write_log(
                t_ns + 5_000,
                LogLevel::Warning,
                "monitor",
                "stability margin below 40 %",
            )?;
        }
        if step == 445 {
            w.write_log(
                t_ns + 5_000,
                LogLevel::Error,
                "monitor",
                "cutoff: boom down only",
            )?;
            w.flush()?;
        }
        if step % 10 == 0 {
            let polygon = [
                [0.0, -1.0, 0.0],
                [3.0, -1.0, 0.0],
                [3.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ];
            let cg = [1.2 + 1.5 * s, 0.05, 1.1];
            let scene =
                scene_support_polygon(t_ns + 6_000, "machine", &polygon, cg, [cg[0], cg[1], 0.0]);
            w.write_json(JsonTopic::Scene, t_ns + 6_000, &scene)?;
            w.write_json(
                JsonTopic::GroundTruth,
                t_ns + 7_000,
                &json!({ "t_ns": t_ns + 7_000, "tyre_normal_n": reactions, "lifted": [false, false, false, false], "axle_roll_rad": 0.0, "tilt_rad": 0.02, "heading_rad": 0.0, "cg_m": cg }),
            )?;
        }
    }
    let summary = w.finish()?;
    println!(
        "{}: {} messages, {} chunks, {} bytes",
        summary.path.display(),
        summary.messages,
        summary.chunks,
        summary.bytes
    );
    Ok(())
}
