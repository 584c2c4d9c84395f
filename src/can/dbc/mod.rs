//! DBC files loaded at run time, and the signal codec built from them.
//!
//! Parsing is can-dbc's; the codec is ours because no well-kept crate decodes a runtime
//! DBC correctly (Motorola layouts, float signals, multiplexing). Every signal's bit
//! window is computed once at load time ([`BitLayout`](crate::can::bits::BitLayout)), so
//! decoding a frame is a table lookup plus a few shifts.
//!
//! The database types are in `model`, the codec in `codec`, loading and merging DBC
//! files in `load`; everything is re-exported here.

mod codec;
mod load;
mod model;

pub use codec::EncodeError;
pub use load::DbcError;
pub use model::{Database, Message, Mux, Raw, Signal, ValueKind};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::frame::CanId;

    const SAMPLE: &str = r#"VERSION ""
NS_ :
BS_:
BU_: ECU
BO_ 291 TEST: 8 ECU
 SG_ INTEL_U : 0|12@1+ (0.5,10) [10|2000] "km/h" ECU
 SG_ MOTO_S : 23|10@0- (0.1,0) [0|0] "deg" ECU
 SG_ FLT : 32|32@1- (1,0) [0|0] "" ECU
BO_ 2566848766 EXT_FLAGGED: 8 ECU
 SG_ A : 0|8@1+ (1,0) [0|0] "" ECU
BO_ 419361278 WIDE_NO_FLAG: 8 ECU
 SG_ B : 7|8@0+ (1,0) [0|0] "" ECU
BO_ 512 MUXED: 8 ECU
 SG_ SW M : 0|2@1+ (1,0) [0|0] "" ECU
 SG_ S0 m0 : 8|8@1+ (1,0) [0|0] "" ECU
 SG_ S1 m1 : 8|8@1- (1,0) [0|0] "" ECU
 SG_ ALWAYS : 16|8@1+ (1,0) [0|0] "" ECU
SIG_VALTYPE_ 291 FLT : 1;
VAL_ 512 SW 0 "zero" 1 "one" ;
"#;

    fn db() -> Database {
        Database::parse(SAMPLE, "sample.dbc").unwrap()
    }

    #[test]
    fn hand_computed_frame() {
        let db = db();
        let m = db.message(CanId::Standard(291)).unwrap();
        // INTEL_U raw 0x123 = 291 -> 291*0.5+10 = 155.5
        // MOTO_S: start bit 23 (byte 2 bit 7), 10 bits: byte2 all + byte3 bits 7..6.
        //   raw 0b11_1111_1111 - all ones = -1 -> -0.1
        // FLT: bytes 4..8 little-endian f32 1.5
        let f = 1.5f32.to_le_bytes();
        let data = [0x23, 0x01, 0xFF, 0xC0, f[0], f[1], f[2], f[3]];
        let s = |n: &str| m.signal(n).unwrap().decode(&data).unwrap();
        assert_eq!(s("INTEL_U"), 155.5);
        assert!((s("MOTO_S") + 0.1).abs() < 1e-12);
        assert_eq!(s("FLT"), 1.5);
    }

    #[test]
    fn encode_clamps_to_min_max_and_roundtrips() {
        let db = db();
        let m = db.message(CanId::Standard(291)).unwrap();
        let sig = m.signal("INTEL_U").unwrap();
        let mut d = [0u8; 8];
        sig.encode(&mut d, 5000.0).unwrap();
        assert_eq!(sig.decode(&d), Some(2000.0));
        sig.encode(&mut d, 0.0).unwrap();
        assert_eq!(sig.decode(&d), Some(10.0));
        let moto = m.signal("MOTO_S").unwrap();
        moto.encode(&mut d, -12.3).unwrap();
        assert!((moto.decode(&d).unwrap() + 12.3).abs() < 1e-9);
        // Neighbour untouched.
        assert_eq!(sig.decode(&d), Some(10.0));
        assert!(sig.encode(&mut d, f64::NAN).is_err());
    }

    #[test]
    fn extended_ids_flagged_and_wide_unflagged() {
        let db = db();
        assert!(db.message(CanId::Extended(0x18FF_00FE)).is_some());
        // 419361278 = 0x18FEF1FE written without bit 31: must stay 29-bit, never truncated.
        let m = db.message(CanId::Extended(0x18FE_F1FE)).unwrap();
        assert_eq!(m.name, "WIDE_NO_FLAG");
        assert!(
            db.message(CanId::Standard((0x18FE_F1FEu32 & 0xFFFF) as u16))
                .is_none()
        );
    }

    #[test]
    fn multiplexed_signals_follow_switch() {
        let db = db();
        let m = db.message_by_name("MUXED").unwrap();
        let names = |data: &[u8]| {
            let mut v = vec![];
            m.decode_each(data, |_, s, _| v.push(s.name.clone()));
            v
        };
        assert_eq!(names(&[0, 5, 7, 0, 0, 0, 0, 0]), ["SW", "S0", "ALWAYS"]);
        assert_eq!(names(&[1, 5, 7, 0, 0, 0, 0, 0]), ["SW", "S1", "ALWAYS"]);
        assert_eq!(names(&[2, 5, 7, 0, 0, 0, 0, 0]), ["SW", "ALWAYS"]);
        let sw = m.signal("SW").unwrap();
        assert_eq!(sw.choice(Raw::Unsigned(1)), Some("one"));
    }

    #[test]
    fn syntax_error_names_file_and_line() {
        let err = Database::parse("VERSION \"\"\nBO_ x\n", "bad.dbc").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("bad.dbc"), "{msg}");
        assert!(msg.contains('2'), "line number missing: {msg}");
    }

    #[test]
    fn float_signal_size_checked() {
        let text = SAMPLE.replace("FLT : 32|32@1-", "FLT : 32|16@1-");
        let err = Database::parse(&text, "f.dbc").unwrap_err();
        assert!(matches!(err, DbcError::FloatSize { .. }), "{err}");
    }
}
