//! The crate's error type.

use std::{io, path::PathBuf};

/// Everything that can go wrong while recording or reading a trace.
///
/// Errors from the `mcap` crate, the file system and `serde_json` are wrapped, not flattened
/// into text, so a caller can still match on them.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// A file or directory operation failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done ("create", "open", "read", "remove", "list", "sync").
        op: &'static str,
        /// The file or directory concerned.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// The MCAP layer failed: an I/O error while writing, a bad CRC, a malformed record.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A record could not be serialized to JSON or a JSON payload could not be parsed.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    /// A message's time stamp is earlier than the previous message's in the same file. Files
    /// are kept in log-time order by refusing such writes; nothing was written.
    #[error("trace time went backwards: {t_ns} ns after {last_ns} ns")]
    TimeWentBackwards {
        /// Time of the previous message, ns.
        last_ns: u64,
        /// Time of the refused message, ns.
        t_ns: u64,
    },
    /// A CAN frame that cannot exist: an identifier wider than 11 bits (standard) or 29 bits
    /// (extended), or more than 64 data bytes. Nothing was written.
    #[error("invalid CAN frame: id {id:#x} (extended: {extended}) with {len} data bytes")]
    InvalidFrame {
        /// Identifier as given, without flag bits.
        id: u32,
        /// Whether the frame was given as extended (29-bit).
        extended: bool,
        /// Number of data bytes given.
        len: usize,
    },
    /// A `/can/frames` message whose payload does not decode as a frame.
    #[error("malformed CAN frame payload at {t_ns} ns ({len} bytes)")]
    MalformedFrame {
        /// The message's log time, ns.
        t_ns: u64,
        /// Payload length, bytes.
        len: usize,
    },
    /// A message on a channel that no earlier channel record declared.
    #[error("message at {t_ns} ns on undeclared channel {channel_id}")]
    UnknownChannel {
        /// The channel id in the message header.
        channel_id: u16,
        /// The message's log time, ns.
        t_ns: u64,
    },
    /// In a telestab file, a message whose sequence number is not the one after the previous
    /// message's: messages are missing (a damaged chunk was skipped).
    #[error("messages missing before {t_ns} ns: sequence {found}, expected {expected}")]
    SequenceGap {
        /// The sequence number that should have come.
        expected: u32,
        /// The sequence number found.
        found: u32,
        /// The found message's log time, ns.
        t_ns: u64,
    },
    /// A configuration value out of its range.
    #[error("invalid option {name}: {reason}")]
    InvalidOption {
        /// The option's name.
        name: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl TraceError {
    /// Wraps an I/O error with the operation and path it concerns.
    pub(crate) fn io(op: &'static str, path: impl Into<PathBuf>, source: io::Error) -> Self {
        TraceError::Io {
            op,
            path: path.into(),
            source,
        }
    }
}
