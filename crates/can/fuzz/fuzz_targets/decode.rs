//! Frames off the bus: any id, any length, any time. Decode must never panic; the stateful
//! ingest, the status decoder and the generic signal decoder (the CLI's) see the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::cell::RefCell;
use telestab_can::{CanId, Frame, Ingest};
use telestab_kernel::Input;

#[path = "common.rs"]
mod common;

thread_local! {
    static INGEST: RefCell<Ingest> = RefCell::new(Ingest::new(common::codec().clone()));
}

fuzz_target!(|data: &[u8]| {
    let codec = common::codec();
    let mut rest = data;
    let mut frames = Vec::new();
    // Records: 4 bytes id (bit 31 = extended), 1 byte length, 8 bytes time, then payload.
    while rest.len() >= 13 {
        let raw = u32::from_le_bytes(rest[..4].try_into().unwrap());
        let len = usize::from(rest[4] % 16);
        let t = u64::from_le_bytes(rest[5..13].try_into().unwrap());
        rest = &rest[13..];
        let take = len.min(rest.len());
        let (payload, tail) = rest.split_at(take);
        rest = tail;
        let id = if raw & 0x8000_0000 != 0 {
            CanId::extended(raw & 0x1FFF_FFFF)
        } else {
            CanId::standard(raw & 0x7FF)
        }
        .unwrap();
        if let Ok(d) = codec.decode(id, payload, t) {
            for r in &d.readings {
                if let Ok(v) = r.value {
                    assert!(v.is_finite());
                }
            }
        }
        INGEST.with(|i| {
            let mut i = i.borrow_mut();
            let _ = i.feed(id, payload, t);
            let snap = i.snapshot(t);
            assert_eq!(snap.len(), Input::COUNT);
        });
        if let Some(idx) = codec.db().lookup(id) {
            let m = codec.db().message(idx);
            if let Some(f) = Frame::new(id, payload) {
                if let Ok(p) = m.payload(&f) {
                    for _ in m.decode_signals(&p) {}
                }
                frames.push(f);
            }
        }
    }
    for w in frames.windows(2) {
        let _ = codec.decode_status(&w[0], &w[1]);
        let _ = codec.decode_heartbeat(&w[0]);
    }
});
