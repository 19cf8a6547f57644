//! Integration tests of telestab-trace: what the daemon and the replay rely on, through the
//! public API only. One binary, one module per area.

/// A recording killed with SIGKILL loses at most its open chunk and reads back as a prefix.
mod crash;
/// Rotated files stay within their size, the oldest go, each one reads on its own.
mod rotation;
/// Frames and JSON come back exactly as written: bits, timestamps, flags.
mod roundtrip;

/// The frame the tests write as message `i`: deterministic, every data length 0..=8, both
/// identifier kinds.
pub fn frame(i: u64) -> (u64, u32, bool, Vec<u8>) {
    let t_ns = 1_000 * i;
    let extended = i.is_multiple_of(5);
    let id = if extended {
        0x18F0_0000 | (i as u32 & 0xFFFF)
    } else {
        i as u32 % 0x800
    };
    let len = (i % 9) as usize;
    let data = (0..len)
        .map(|k| (i as u8).wrapping_add(k as u8 * 31))
        .collect();
    (t_ns, id, extended, data)
}

/// [`frame`] as the reader yields it.
pub fn frame_record(i: u64) -> telestab_trace::Record {
    let (t_ns, id, extended, data) = frame(i);
    telestab_trace::Record::Frame {
        t_ns,
        id,
        extended,
        data,
    }
}
