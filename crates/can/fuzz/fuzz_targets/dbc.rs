//! DBC text from an integrator: any bytes. Compiling must never panic; whatever compiles must
//! decode and encode its own messages, and the reference mapping must either fit or be a
//! clean error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use telestab_can::{BusConfig, BusDb, Codec, Frame};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(db) = BusDb::from_text(&text, Path::new("fuzz.dbc")) else {
        return;
    };
    for m in db.messages() {
        let f = m.default_frame();
        assert_eq!(
            db.lookup(f.id)
                .map(|i| db.message(i).name.as_str())
                .is_some(),
            true
        );
        let p = m.payload(&f).expect("own default frame has the DBC length");
        for (s, _) in m.decode_signals(&p) {
            let mut d = p;
            s.conv.encode(&mut d, s.min);
            let _ = s.conv.decode(&d);
        }
        let _ = Frame::new(m.id, &p[..usize::from(m.size)]);
    }
    let _ = db.rx_filters((0..db.messages().len()).filter_map(|i| db.lookup(db.messages()[i].id)));
    if let Ok(config) = BusConfig::from_machine_toml(common::BUS, common::machine_path()) {
        let _ = Codec::new(config, db);
    }
});
