//! CAN identifiers and classic CAN data frames, as they travel between sources, the codec and
//! sinks. Time is carried next to the frame (`t_ns`), never read by the codec.

use core::fmt;

/// Flag bit that marks an extended (29-bit) identifier in the DBC convention (`BO_` ids).
pub const EXTENDED_FLAG: u32 = 1 << 31;

/// A CAN identifier: 11-bit standard or 29-bit extended.
///
/// Stored in the DBC convention (bit 31 set for extended ids) so that a DBC `BO_` number and a
/// `CanId` compare directly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CanId(u32);

impl CanId {
    /// Largest standard id.
    pub const MAX_STANDARD: u32 = 0x7FF;
    /// Largest extended id.
    pub const MAX_EXTENDED: u32 = 0x1FFF_FFFF;

    /// A standard id, `None` above 0x7FF.
    pub const fn standard(id: u32) -> Option<CanId> {
        if id <= Self::MAX_STANDARD {
            Some(CanId(id))
        } else {
            None
        }
    }

    /// An extended id, `None` above 0x1FFF_FFFF.
    pub const fn extended(id: u32) -> Option<CanId> {
        if id <= Self::MAX_EXTENDED {
            Some(CanId(id | EXTENDED_FLAG))
        } else {
            None
        }
    }

    /// From the DBC convention: bit 31 marks an extended id. `None` when the remaining bits do
    /// not fit the id kind.
    pub const fn from_dbc(raw: u32) -> Option<CanId> {
        if raw & EXTENDED_FLAG != 0 {
            Self::extended(raw & !EXTENDED_FLAG)
        } else {
            Self::standard(raw)
        }
    }

    /// True for a 29-bit id.
    pub const fn is_extended(self) -> bool {
        self.0 & EXTENDED_FLAG != 0
    }

    /// The id bits alone (11 or 29 bits), without the extended flag.
    pub const fn raw(self) -> u32 {
        self.0 & !EXTENDED_FLAG
    }

    /// The DBC form: id bits, plus bit 31 when extended.
    pub const fn dbc(self) -> u32 {
        self.0
    }
}

impl fmt::Display for CanId {
    /// candump style: 3 hex digits for standard ids, 8 for extended ids.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_extended() {
            write!(f, "{:08X}", self.raw())
        } else {
            write!(f, "{:03X}", self.raw())
        }
    }
}

/// A classic CAN data frame (up to 8 data bytes). Remote and error frames are not data and are
/// reported by sources through their statistics instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Frame {
    /// Identifier.
    pub id: CanId,
    /// Number of valid bytes in `data`, 0..=8.
    len: u8,
    /// Payload; bytes at `len..` are zero.
    data: [u8; 8],
}

impl Frame {
    /// A frame with the given payload; `None` when `data` is longer than 8 bytes.
    pub fn new(id: CanId, data: &[u8]) -> Option<Frame> {
        if data.len() > 8 {
            return None;
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Some(Frame {
            id,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// A frame from a full 8-byte buffer of which the first `len` bytes count (`len` is
    /// clamped to 8; bytes past `len` are zeroed).
    pub fn from_parts(id: CanId, len: u8, data: [u8; 8]) -> Frame {
        let len = len.min(8);
        let mut buf = data;
        buf[usize::from(len)..].fill(0);
        Frame { id, len, data: buf }
    }

    /// Payload length (DLC of a classic frame), 0..=8.
    pub fn len(&self) -> u8 {
        self.len
    }

    /// True for a frame without payload.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The payload bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }
}

/// A frame with its receive (or transmit) time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TimedFrame {
    /// Receive time, ns since the Unix epoch (CLOCK_REALTIME, as the kernel's SO_TIMESTAMPNS
    /// and candump logs give it).
    pub t_ns: u64,
    /// The frame.
    pub frame: Frame,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip_through_the_dbc_convention() {
        let ext = CanId::extended(0x0CF0_29E2).unwrap();
        assert_eq!(ext.dbc(), 2_364_549_602);
        assert_eq!(CanId::from_dbc(2_364_549_602), Some(ext));
        assert!(ext.is_extended());
        assert_eq!(ext.raw(), 0x0CF0_29E2);
        let std = CanId::standard(0x190).unwrap();
        assert_eq!(CanId::from_dbc(400), Some(std));
        assert!(!std.is_extended());
        assert_eq!(CanId::standard(0x800), None);
        assert_eq!(CanId::extended(0x2000_0000), None);
        assert_eq!(CanId::from_dbc(0x800), None);
        assert_eq!(ext.to_string(), "0CF029E2");
        assert_eq!(std.to_string(), "190");
    }

    #[test]
    fn frame_keeps_only_its_length() {
        let id = CanId::standard(1).unwrap();
        let f = Frame::new(id, &[1, 2, 3]).unwrap();
        assert_eq!(f.len(), 3);
        assert_eq!(f.data(), &[1, 2, 3]);
        assert!(Frame::new(id, &[0; 9]).is_none());
        let g = Frame::from_parts(id, 2, [9; 8]);
        assert_eq!(g.data(), &[9, 9]);
        assert_eq!(
            Frame::from_parts(id, 2, [9; 8]),
            Frame::new(id, &[9, 9]).unwrap()
        );
        assert_eq!(Frame::from_parts(id, 12, [1; 8]).len(), 8);
        assert!(Frame::new(id, &[]).unwrap().is_empty());
    }
}
