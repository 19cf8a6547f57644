//! The binary payload of a `/can/frames` message (declared in [`crate::topics::CAN_FRAMES`]).
//!
//! ROS 1 serialization of `uint32 id, bool extended, uint8[] data`, little-endian:
//! `id` (4 bytes), `extended` (1 byte, 0 or 1), data length (4 bytes), data bytes.

use crate::TraceError;

/// Largest data field of a CAN frame, bytes (CAN FD).
pub const MAX_DATA_LEN: usize = 64;
/// Largest standard (11-bit) identifier.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;

/// Fixed part of the payload: id, extended flag, data length.
const HEADER_LEN: usize = 4 + 1 + 4;

/// Checks that a frame can exist on a CAN bus.
pub(crate) fn validate(id: u32, extended: bool, data: &[u8]) -> Result<(), TraceError> {
    let max_id = if extended {
        MAX_EXTENDED_ID
    } else {
        MAX_STANDARD_ID
    };
    if id > max_id || data.len() > MAX_DATA_LEN {
        return Err(TraceError::InvalidFrame {
            id,
            extended,
            len: data.len(),
        });
    }
    Ok(())
}

/// Appends the payload of a (validated) frame to `out`.
pub(crate) fn encode(out: &mut Vec<u8>, id: u32, extended: bool, data: &[u8]) {
    out.extend_from_slice(&id.to_le_bytes());
    out.push(u8::from(extended));
    // data.len() <= MAX_DATA_LEN, checked by validate().
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

/// Decodes a payload into `(id, extended, data)`. `None` unless the payload is exactly one
/// well-formed frame that [`validate`] accepts.
pub(crate) fn decode(payload: &[u8]) -> Option<(u32, bool, &[u8])> {
    let (header, data) = payload.split_first_chunk::<HEADER_LEN>()?;
    let id = u32::from_le_bytes([header[0], header[1], header[2], header[3]]);
    let extended = match header[4] {
        0 => false,
        1 => true,
        _ => return None,
    };
    let len = u32::from_le_bytes([header[5], header[6], header[7], header[8]]);
    if usize::try_from(len).ok()? != data.len() {
        return None;
    }
    validate(id, extended, data).ok()?;
    Some((id, extended, data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn payload_layout_is_ros1() {
        let mut out = Vec::new();
        encode(&mut out, 0x18FE_F100, true, &[1, 2, 3]);
        assert_eq!(out, [0x00, 0xF1, 0xFE, 0x18, 1, 3, 0, 0, 0, 1, 2, 3]);
    }

    #[test]
    fn impossible_frames_are_refused() {
        assert!(validate(0x800, false, &[]).is_err());
        assert!(validate(0x7FF, false, &[]).is_ok());
        assert!(validate(0x2000_0000, true, &[]).is_err());
        assert!(validate(0x1FFF_FFFF, true, &[0; 64]).is_ok());
        assert!(validate(1, false, &[0; 65]).is_err());
    }

    #[test]
    fn malformed_payloads_do_not_decode() {
        assert_eq!(decode(&[]), None);
        assert_eq!(decode(&[1, 0, 0, 0, 0, 1, 0, 0]), None, "short header");
        assert_eq!(decode(&[1, 0, 0, 0, 2, 0, 0, 0, 0]), None, "flag not 0/1");
        assert_eq!(
            decode(&[1, 0, 0, 0, 0, 1, 0, 0, 0]),
            None,
            "length past the end"
        );
        assert_eq!(
            decode(&[1, 0, 0, 0, 0, 0, 0, 0, 0, 9]),
            None,
            "trailing byte"
        );
        assert_eq!(
            decode(&[0, 8, 0, 0, 0, 0, 0, 0, 0]),
            None,
            "standard id too wide"
        );
    }

    proptest! {
        #[test]
        fn frames_round_trip(
            extended in any::<bool>(),
            raw_id in any::<u32>(),
            data in proptest::collection::vec(any::<u8>(), 0..=MAX_DATA_LEN),
        ) {
            let id = if extended { raw_id & MAX_EXTENDED_ID } else { raw_id & MAX_STANDARD_ID };
            let mut out = Vec::new();
            encode(&mut out, id, extended, &data);
            prop_assert_eq!(decode(&out), Some((id, extended, &data[..])));
        }
    }
}
