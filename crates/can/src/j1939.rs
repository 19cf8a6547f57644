//! SAE J1939 identifier layout and special values, written once.
//!
//! A 29-bit J1939 id is `priority (3) | EDP (1) | DP (1) | PF (8) | PS (8) | SA (8)`. For PDU2
//! (PF >= 240) the PS byte is the group extension and belongs to the PGN; for PDU1 (PF < 240)
//! it is the destination address and does not. Receivers match on the PGN with priority and
//! source address masked, except for proprietary groups (PropA 0xEF00, PropA2 0x1EF00, PropB
//! 0xFF00..=0xFFFF), whose meaning is defined by the sender, so the source address is kept.

/// Mask of the 18 PGN bits (EDP, DP, PF, PS) once shifted down by 8.
const PGN_MASK: u32 = 0x3_FFFF;

/// The parameter group number of a 29-bit id (destination address removed for PDU1).
pub const fn pgn(id29: u32) -> u32 {
    let pgn = (id29 >> 8) & PGN_MASK;
    let pf = (pgn >> 8) & 0xFF;
    if pf < 240 {
        pgn & !0xFF
    } else {
        pgn
    }
}

/// Source address of a 29-bit id.
pub const fn source_address(id29: u32) -> u8 {
    (id29 & 0xFF) as u8
}

/// Priority (0 highest … 7) of a 29-bit id.
pub const fn priority(id29: u32) -> u8 {
    ((id29 >> 26) & 0x7) as u8
}

/// True for PDU1 groups (PF < 240), whose PS byte is a destination address.
pub const fn is_pdu1(pgn: u32) -> bool {
    ((pgn >> 8) & 0xFF) < 240
}

/// True for proprietary groups, whose content depends on the sender (source address kept when
/// matching).
pub const fn is_proprietary(pgn: u32) -> bool {
    let base = pgn & 0xFF00;
    pgn == 0xEF00 || pgn == 0x1_EF00 || base == 0xFF00
}

/// The key a receiver matches a J1939 id on: the PGN, plus the source address for proprietary
/// groups (bit 28 marks that an address is included; the PGN takes bits 8..=25).
pub const fn match_key(id29: u32) -> u32 {
    let pgn = pgn(id29);
    if is_proprietary(pgn) {
        (1 << 28) | (pgn << 8) | source_address(id29) as u32
    } else {
        pgn << 8
    }
}

/// A kernel (SocketCAN) filter `(id, mask)` on 29-bit ids, flags not included, that accepts
/// exactly the ids with this id's match key.
pub const fn filter(id29: u32) -> (u32, u32) {
    let pgn = pgn(id29);
    let pgn_mask = if is_pdu1(pgn) {
        0x03FF_0000
    } else {
        0x03FF_FF00
    };
    let mask = if is_proprietary(pgn) {
        pgn_mask | 0xFF
    } else {
        pgn_mask
    };
    (id29 & mask, mask)
}

/// The id `id29` with its source address replaced.
pub const fn with_source_address(id29: u32, sa: u8) -> u32 {
    (id29 & !0xFF) | sa as u32
}

/// A raw J1939 parameter value that is not a measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Special {
    /// The sender reports an error for this parameter (0xFE.., or reserved 0xFB..=0xFD..).
    Error,
    /// The sender does not provide this parameter (0xFF..).
    NotAvailable,
}

/// Classifies an unsigned raw value of a J1939 data parameter of `len` bits. Only byte-sized
/// parameters (8, 16, 24, 32 bits) carry the ranges; discrete 2- and 4-bit states are left to
/// the signal's own value table.
pub const fn classify(raw: u64, len: u8) -> Option<Special> {
    if !(len == 8 || len == 16 || len == 24 || len == 32) {
        return None;
    }
    let top = (raw >> (len - 8)) & 0xFF;
    match top {
        0xFF => Some(Special::NotAvailable),
        0xFB..=0xFE => Some(Special::Error),
        _ => None,
    }
}

/// The raw "not available" pattern (all ones) of a byte-sized parameter.
pub const fn not_available(len: u8) -> u64 {
    if len >= 64 {
        u64::MAX
    } else {
        (1u64 << len) - 1
    }
}

/// Largest valid raw value of a byte-sized J1939 parameter of `len` bits (0xFA, 0xFAFF, …), or
/// `None` for other lengths.
pub const fn max_valid(len: u8) -> Option<u64> {
    if !(len == 8 || len == 16 || len == 24 || len == 32) {
        return None;
    }
    let below = len - 8;
    Some((0xFA << below) | ((1u64 << below) - 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pdu2_pgn_keeps_group_extension_and_masks_priority_and_source() {
        // SSI2 from 0xE2 at priority 3, and the same PGN at priority 6 from 0x80.
        assert_eq!(pgn(0x0CF0_29E2), 61481);
        assert_eq!(pgn(0x18F0_2980), 61481);
        assert_eq!(match_key(0x0CF0_29E2), match_key(0x18F0_2980));
        assert_eq!(source_address(0x0CF0_29E2), 0xE2);
        assert_eq!(priority(0x0CF0_29E2), 3);
        assert_eq!(pgn(0x18FE_F100), 65265);
    }

    #[test]
    fn pdu1_pgn_drops_the_destination_address() {
        // TSC1 (PGN 0) to engine 0x00 and to retarder 0x0F: the same group.
        assert_eq!(pgn(0x0C00_0003), 0);
        assert_eq!(pgn(0x0C00_0F03), 0);
        assert!(is_pdu1(0));
        // Request (0xEA00) to global 0xFF from 0x2A.
        assert_eq!(pgn(0x18EA_FF2A), 0xEA00);
        // Data page bit set: PGN 0x1EA00 is not 0xEA00.
        assert_eq!(pgn(0x19EA_FF2A), 0x1_EA00);
    }

    #[test]
    fn proprietary_groups_are_matched_with_their_source() {
        assert!(is_proprietary(0xFF10));
        assert!(is_proprietary(0xEF00));
        assert!(!is_proprietary(61481));
        assert_ne!(match_key(0x18FF_10A3), match_key(0x18FF_10A4));
        assert_eq!(match_key(0x18FF_10A3), match_key(0x0CFF_10A3));
        // PropA to two different destinations from the same source: same key.
        assert_eq!(match_key(0x18EF_00A3), match_key(0x18EF_05A3));
    }

    #[test]
    fn filters_accept_what_match_key_accepts() {
        let ids = [
            0x0CF0_29E2u32,
            0x18F0_2980,
            0x18FF_10A3,
            0x18FF_10A4,
            0x18EF_05A3,
            0x0C00_0F03,
        ];
        for &a in &ids {
            let (fid, mask) = filter(a);
            for &b in &ids {
                assert_eq!(
                    b & mask == fid,
                    match_key(a) == match_key(b),
                    "{a:08X} vs {b:08X}"
                );
            }
        }
    }

    #[test]
    fn special_value_ranges_follow_j1939_71() {
        assert_eq!(classify(0xFA, 8), None);
        assert_eq!(classify(0xFB, 8), Some(Special::Error));
        assert_eq!(classify(0xFE, 8), Some(Special::Error));
        assert_eq!(classify(0xFF, 8), Some(Special::NotAvailable));
        assert_eq!(classify(0xFAFF, 16), None);
        assert_eq!(classify(0xFE00, 16), Some(Special::Error));
        assert_eq!(classify(0xFF12, 16), Some(Special::NotAvailable));
        assert_eq!(classify(0xFA_FFFF, 24), None);
        assert_eq!(classify(0xFE_0000, 24), Some(Special::Error));
        assert_eq!(classify(0xFF_FFFF, 24), Some(Special::NotAvailable));
        assert_eq!(classify(0xFFFF_FFFF, 32), Some(Special::NotAvailable));
        // Discrete states are not data parameters.
        assert_eq!(classify(3, 2), None);
        assert_eq!(classify(0xFFF, 12), None);
        assert_eq!(max_valid(16), Some(0xFAFF));
        assert_eq!(max_valid(24), Some(0xFA_FFFF));
        assert_eq!(max_valid(8), Some(0xFA));
        assert_eq!(max_valid(5), None);
        assert_eq!(not_available(16), 0xFFFF);
        assert_eq!(with_source_address(0x0CFF_002A, 0x31), 0x0CFF_0031);
    }
}
