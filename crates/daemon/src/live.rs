//! The live loop of `telestab monitor`: a frame source, the pipeline on a fixed cycle driven by
//! a clock, a frame sink, the recorder, signals and the systemd watchdog. Single-threaded.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde::Serialize;
use telestab_can::{FrameSink, FrameSource, SourceStats};

use crate::decision::Event;
use crate::notify::Notifier;
use crate::pipeline::Pipeline;
use crate::recorder::{describe, Recorder};
use crate::records::{fault_names, level_name};

/// Where the time comes from: CLOCK_REALTIME ns, the same base as SocketCAN receive
/// timestamps and candump logs.
pub trait Clock {
    /// Now, ns since the Unix epoch.
    fn now_ns(&self) -> u64;
}

/// The system's real-time clock.
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_ns(&self) -> u64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64)
    }
}

/// Fixed-size latency histogram: 1 µs bins up to 100 ms, no allocation per sample.
pub struct LatencyHistogram {
    bins: Vec<u32>,
    count: u64,
    max_ns: u64,
}

impl LatencyHistogram {
    const BIN_NS: u64 = 1_000;
    const BINS: usize = 100_000;

    /// Empty.
    pub fn new() -> LatencyHistogram {
        LatencyHistogram {
            bins: vec![0; Self::BINS],
            count: 0,
            max_ns: 0,
        }
    }

    /// Adds one latency.
    pub fn add(&mut self, ns: u64) {
        let i = ((ns / Self::BIN_NS) as usize).min(Self::BINS - 1);
        self.bins[i] = self.bins[i].saturating_add(1);
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The `q` quantile, µs (upper edge of its bin); `None` when empty.
    pub fn quantile_us(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let target = ((self.count as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, n) in self.bins.iter().enumerate() {
            seen += u64::from(*n);
            if seen >= target {
                return Some(((i as u64 + 1) * Self::BIN_NS) as f64 / 1e3);
            }
        }
        Some(self.max_ns as f64 / 1e3)
    }

    /// Largest, µs.
    pub fn max_us(&self) -> Option<f64> {
        (self.count > 0).then(|| self.max_ns as f64 / 1e3)
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// What a live run did (printed at exit with `--summary-json`).
#[derive(Clone, Debug, Serialize)]
pub struct LiveSummary {
    /// Frames received.
    pub frames: u64,
    /// Frames the codec rejected.
    pub decode_errors: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles skipped because the loop was late by more than a cycle.
    pub missed_cycles: u64,
    /// Frames the sink refused.
    pub send_errors: u64,
    /// Receive errors (interface down, …).
    pub receive_errors: u64,
    /// Frame source statistics at the end.
    pub dropped_frames: u64,
    /// Interface down events seen.
    pub link_down_events: u64,
    /// First cut-off from the margins, Unix seconds.
    pub first_cutoff_unix_s: Option<f64>,
    /// First warning from the margins, Unix seconds.
    pub first_warning_unix_s: Option<f64>,
    /// Critical margin at the first cut-off, degrees.
    pub margin_at_cutoff_deg: Option<f64>,
    /// First fail-safe, Unix seconds.
    pub first_fail_safe_unix_s: Option<f64>,
    /// Every fault seen.
    pub faults: Vec<String>,
    /// Cycle lateness (send time − cycle deadline), µs: p50, p99, max.
    pub cycle_latency_us: [Option<f64>; 3],
    /// Newest input frame's receive timestamp → status frame sent, µs: p50, p99, max.
    pub input_to_status_us: [Option<f64>; 3],
    /// Peak resident set size, kB (VmHWM).
    pub peak_rss_kb: Option<u64>,
}

/// Peak resident set size from `/proc/self/status`, kB.
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Most frames read before a cycle runs (a saturated 1 Mbit/s bus delivers ≈ 200 per 10 ms).
pub const MAX_DRAIN_PER_CYCLE: usize = 2_000;

/// Signals the loop listens to.
pub struct Controls<'a> {
    /// Set on SIGTERM/SIGINT: stop after finishing the recording.
    pub stop: &'a AtomicBool,
    /// Set on SIGUSR1: request an override.
    pub override_request: &'a AtomicBool,
}

fn log_event(t_ns: u64, e: &Event) {
    let (level, text) = describe(e);
    let t_s = t_ns as f64 * 1e-9;
    match level {
        telestab_trace::LogLevel::Error | telestab_trace::LogLevel::Fatal => {
            tracing::error!(t_s, "{text}")
        }
        telestab_trace::LogLevel::Warning => tracing::warn!(t_s, "{text}"),
        _ => tracing::info!(t_s, "{text}"),
    }
}

/// Feeds one received frame and records it as processed.
fn take_frame(
    pipeline: &mut Pipeline,
    recorder: Option<&mut Recorder>,
    summary: &mut LiveSummary,
    record_error: &mut Option<String>,
    f: &telestab_can::TimedFrame,
) {
    summary.frames += 1;
    let (t, r) = pipeline.feed(f);
    if r.is_err() {
        summary.decode_errors += 1;
    }
    if let Some(rec) = recorder {
        if let Err(e) = rec.frame(
            t,
            f.frame.id.raw(),
            f.frame.id.is_extended(),
            f.frame.data(),
        ) {
            record_error.get_or_insert(e.to_string());
        }
    }
}

/// Runs the live loop until `controls.stop` is set or `duration_ns` has passed.
pub fn run(
    pipeline: &mut Pipeline,
    source: &mut dyn FrameSource,
    sink: &mut dyn FrameSink,
    mut recorder: Option<&mut Recorder>,
    clock: &dyn Clock,
    controls: Controls<'_>,
    duration_ns: Option<u64>,
) -> Result<LiveSummary, String> {
    let cycle = pipeline.options().cycle_ns;
    let notifier = Notifier::from_env();
    let start = clock.now_ns();
    let end = duration_ns.map(|d| start.saturating_add(d));
    let mut next = start.div_ceil(cycle) * cycle;
    let mut summary = LiveSummary {
        frames: 0,
        decode_errors: 0,
        cycles: 0,
        missed_cycles: 0,
        send_errors: 0,
        receive_errors: 0,
        dropped_frames: 0,
        link_down_events: 0,
        first_cutoff_unix_s: None,
        first_warning_unix_s: None,
        margin_at_cutoff_deg: None,
        first_fail_safe_unix_s: None,
        faults: Vec::new(),
        cycle_latency_us: [None; 3],
        input_to_status_us: [None; 3],
        peak_rss_kb: None,
    };
    let mut faults_seen = std::collections::BTreeSet::new();
    let mut cycle_lat = LatencyHistogram::new();
    let mut input_lat = LatencyHistogram::new();
    let mut last_stats: SourceStats = source.stats();
    let mut newest_frame_ns: Option<u64> = None;
    let mut last_watchdog = 0u64;
    let mut recv_error_logged = false;
    let mut record_error: Option<String> = None;
    notifier.notify("READY=1");
    tracing::info!(cycle_ms = cycle as f64 * 1e-6, "monitor running");
    loop {
        if controls.stop.load(Ordering::Relaxed) {
            break;
        }
        let now = clock.now_ns();
        if end.is_some_and(|e| now >= e) {
            break;
        }
        if now >= next {
            // Frames already queued belong to this cycle: drain them first (bounded, so a
            // flood cannot starve the cycle), or a late loop would see fresh inputs as stale.
            for _ in 0..MAX_DRAIN_PER_CYCLE {
                match source.recv(Duration::ZERO) {
                    Ok(Some(f)) => {
                        newest_frame_ns = Some(f.t_ns);
                        take_frame(
                            pipeline,
                            recorder.as_deref_mut(),
                            &mut summary,
                            &mut record_error,
                            &f,
                        );
                    }
                    Ok(None) => break,
                    Err(_) => {
                        summary.receive_errors += 1;
                        break;
                    }
                }
            }
            let t = next.max(pipeline.now_ns());
            let stats = source.stats();
            if stats != last_stats {
                if stats.link_up != last_stats.link_up || stats.bus_off != last_stats.bus_off {
                    tracing::warn!(
                        link_up = stats.link_up,
                        bus_off = stats.bus_off,
                        dropped = stats.dropped,
                        "bus health changed"
                    );
                }
                pipeline.bus_health(&stats, t);
                if let Some(r) = recorder.as_deref_mut() {
                    if let Err(e) = r.control_bus(t, &stats) {
                        record_error.get_or_insert(e.to_string());
                    }
                }
                last_stats = stats;
            }
            let mut events = Vec::new();
            if controls.override_request.swap(false, Ordering::Relaxed) {
                if let Some(r) = recorder.as_deref_mut() {
                    if let Err(e) = r.control_override(t) {
                        record_error.get_or_insert(e.to_string());
                    }
                }
                pipeline.request_override(t, &mut |e| events.push(e));
            }
            let out = pipeline.tick(t, &mut |e| events.push(e));
            for f in out.frames() {
                if sink.send(f).is_err() {
                    pipeline.send_failed();
                    summary.send_errors += 1;
                }
            }
            let sent = clock.now_ns();
            cycle_lat.add(sent.saturating_sub(next));
            if let (Some(f), true) = (newest_frame_ns, out.frames[1].is_some()) {
                input_lat.add(sent.saturating_sub(f));
            }
            for e in &events {
                log_event(out.t_ns, e);
            }
            let d = &out.decision;
            let run_state = d.state == telestab_can::NodeState::Run;
            if run_state && d.cutoffs.0 != 0 && summary.first_cutoff_unix_s.is_none() {
                summary.first_cutoff_unix_s = Some(out.t_ns as f64 * 1e-9);
                summary.margin_at_cutoff_deg =
                    out.assessment.map(|a| a.min_margin_rad.to_degrees());
            }
            if run_state
                && d.level != telestab_can::AlarmLevel::Green
                && summary.first_warning_unix_s.is_none()
            {
                summary.first_warning_unix_s = Some(out.t_ns as f64 * 1e-9);
            }
            if d.state == telestab_can::NodeState::FailSafe
                && summary.first_fail_safe_unix_s.is_none()
                && out.state != telestab_can::NodeState::SelfTest
            {
                summary.first_fail_safe_unix_s = Some(out.t_ns as f64 * 1e-9);
            }
            faults_seen.extend(fault_names(&d.faults));
            if let Some(r) = recorder.as_deref_mut() {
                for e in &events {
                    if let Err(err) = r.event(out.t_ns, e) {
                        record_error.get_or_insert(err.to_string());
                    }
                }
                if let Err(e) = r.cycle(&out) {
                    record_error.get_or_insert(e.to_string());
                }
            }
            if let Some(e) = record_error.take() {
                // Recording is not safety-relevant: report and stop recording, keep monitoring.
                tracing::error!("recording failed, continuing without it: {e}");
                recorder = None;
            }
            summary.cycles += 1;
            if sent.saturating_sub(last_watchdog) >= 1_000_000_000 {
                notifier.notify("WATCHDOG=1");
                notifier.notify(&format!("STATUS=level {}", level_name(d.level)));
                last_watchdog = sent;
            }
            next += cycle;
            let now = clock.now_ns();
            if now > next + cycle {
                let skipped = (now - next) / cycle;
                summary.missed_cycles += skipped;
                next += skipped * cycle;
            }
            continue;
        }
        let wait = Duration::from_nanos((next - now).min(50_000_000));
        match source.recv(wait) {
            Ok(Some(f)) => {
                recv_error_logged = false;
                newest_frame_ns = Some(f.t_ns);
                take_frame(
                    pipeline,
                    recorder.as_deref_mut(),
                    &mut summary,
                    &mut record_error,
                    &f,
                );
            }
            Ok(None) => {}
            Err(e) => {
                summary.receive_errors += 1;
                if !recv_error_logged {
                    tracing::error!("receive: {e}");
                    recv_error_logged = true;
                }
                // The source reopens itself; do not spin.
                std::thread::sleep(wait.min(Duration::from_millis(5)));
            }
        }
    }
    notifier.notify("STOPPING=1");
    let stats = source.stats();
    summary.dropped_frames = stats.dropped;
    summary.link_down_events = stats.link_down_events;
    summary.faults = faults_seen.into_iter().collect();
    summary.cycle_latency_us = [
        cycle_lat.quantile_us(0.5),
        cycle_lat.quantile_us(0.99),
        cycle_lat.max_us(),
    ];
    summary.input_to_status_us = [
        input_lat.quantile_us(0.5),
        input_lat.quantile_us(0.99),
        input_lat.max_us(),
    ];
    summary.peak_rss_kb = peak_rss_kb();
    Ok(summary)
}
