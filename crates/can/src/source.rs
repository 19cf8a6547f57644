//! The edges: where frames come from and go to. Small traits, each with a real
//! implementation (SocketCAN, candump log files) and an in-memory one for tests.

use std::time::Duration;

use crate::error::{SinkError, SourceError};
use crate::frame::{Frame, TimedFrame};

/// Counters and link state of a source, cumulative since it was opened.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SourceStats {
    /// Data frames delivered.
    pub frames: u64,
    /// Frames the kernel dropped because the socket's receive queue was full (SO_RXQ_OVFL).
    pub dropped: u64,
    /// Error frames seen (any class).
    pub error_frames: u64,
    /// Bus-off error frames seen.
    pub bus_off_events: u64,
    /// Controller receive-overflow reports (frames lost in the controller).
    pub controller_overflows: u64,
    /// Remote frames seen (ignored: telestab's inputs are data frames).
    pub remote_frames: u64,
    /// Transitions to link down.
    pub link_down_events: u64,
    /// The link is up now.
    pub link_up: bool,
    /// The controller is bus-off now (set by a bus-off error frame, cleared by a restart
    /// report or the next received data frame).
    pub bus_off: bool,
}

/// Where received frames come from.
pub trait FrameSource {
    /// Waits at most `timeout` for the next data frame. `Ok(None)`: nothing in time.
    /// `Err(SourceError::Ended)`: a finite source (log, closed bus) has nothing more.
    /// Link and bus-off errors are transient: keep calling, the source resumes by itself.
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, SourceError>;

    /// Counters and link state.
    fn stats(&self) -> SourceStats;
}

/// Where frames to transmit go.
pub trait FrameSink {
    /// Queues one frame for transmission.
    fn send(&mut self, frame: &Frame) -> Result<(), SinkError>;
}

impl<T: FrameSource + ?Sized> FrameSource for Box<T> {
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, SourceError> {
        (**self).recv(timeout)
    }
    fn stats(&self) -> SourceStats {
        (**self).stats()
    }
}

impl<T: FrameSink + ?Sized> FrameSink for Box<T> {
    fn send(&mut self, frame: &Frame) -> Result<(), SinkError> {
        (**self).send(frame)
    }
}
