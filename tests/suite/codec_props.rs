//! Property tests of the signal codec and the candump format.

use proptest::prelude::*;
use sideslip::can::bits::{BitLayout, ByteOrder};
use sideslip::can::{CanId, Database, Frame, Timestamp};
use sideslip::logs::candump::{format_line, parse_line};

fn order() -> impl Strategy<Value = ByteOrder> {
    prop_oneof![Just(ByteOrder::LittleEndian), Just(ByteOrder::BigEndian)]
}

proptest! {
    /// Any raw value written into any valid window reads back, and no other bit changes.
    #[test]
    fn insert_then_extract_roundtrips(start in 0u64..512, size in 1u64..=64, order in order(), raw in any::<u64>(), fill in any::<u8>()) {
        let Ok(layout) = BitLayout::new(start, size, order) else { return Ok(()) };
        let mut data = [fill; 64];
        let before = data;
        let value = if size == 64 { raw } else { raw & ((1 << size) - 1) };
        layout.insert(&mut data, value).unwrap();
        prop_assert_eq!(layout.extract(&data), Some(value));
        // Writing the old bits back restores the buffer exactly: nothing else was touched.
        let old = layout.extract(&before).unwrap();
        layout.insert(&mut data, old).unwrap();
        prop_assert_eq!(data, before);
    }

    /// Physical values survive encode→decode to within half a resolution step, with
    /// clamping to the DBC range.
    #[test]
    fn encode_decode_physical(start in 0u64..48, size in 2u64..=16, motorola in any::<bool>(), signed in any::<bool>(),
                              factor in prop_oneof![Just(0.1), Just(0.005), Just(1.0), Just(0.03), Just(2.5)],
                              offset in prop_oneof![Just(0.0), Just(-40.0), Just(12.5)], x in -1e4f64..1e4) {
        let (order, sb) = if motorola { ("0", (start / 8) * 8 + 7) } else { ("1", start) };
        let sign = if signed { "-" } else { "+" };
        let text = format!("VERSION \"\"\nNS_ :\nBS_:\nBU_: A\nBO_ 100 M: 8 A\n SG_ S : {sb}|{size}@{order}{sign} ({factor},{offset}) [0|0] \"\" A\n");
        let db = Database::parse(&text, "p.dbc").unwrap();
        let m = db.message(CanId::Standard(100)).unwrap();
        let s = &m.signals[0];
        if s.layout.bytes_needed() > 8 { return Ok(()); }
        let (lo_raw, hi_raw) = if signed { (-(1i64 << (size - 1)), (1i64 << (size - 1)) - 1) } else { (0, (1i64 << size) - 1) };
        let lo = lo_raw as f64 * factor + offset;
        let hi = hi_raw as f64 * factor + offset;
        let mut data = [0u8; 8];
        s.encode(&mut data, x).unwrap();
        let back = s.decode(&data).unwrap();
        let want = x.clamp(lo, hi);
        prop_assert!((back - want).abs() <= factor / 2.0 + 1e-9, "x {} back {} want {}", x, back, want);
    }

    /// Every frame we write, candump's parser reads back identically.
    #[test]
    fn candump_roundtrip(id in 0u32..0x1FFF_FFFF, ext in any::<bool>(), data in proptest::collection::vec(any::<u8>(), 0..=8),
                         fd in any::<bool>(), fdlen in 0usize..16, ts in 0i64..4_000_000_000_000_000) {
        let cid = if ext { CanId::Extended(id) } else { CanId::Standard((id & 0x7FF) as u16) };
        let frame = if fd {
            let n = sideslip::can::frame::FD_LENGTHS[fdlen];
            Frame::new_fd(cid, 1, &vec![0x5A; n]).unwrap()
        } else {
            Frame::new(cid, &data).unwrap()
        };
        let ts = Timestamp(ts / 1000 * 1000); // candump -l keeps microseconds
        let mut line = String::new();
        format_line(ts, "can0", &frame, &mut line);
        let back = parse_line(&line).unwrap().unwrap();
        prop_assert_eq!(back.frame, frame);
        prop_assert_eq!(back.timestamp, ts);
        prop_assert_eq!(back.interface, "can0");
    }

    /// Arbitrary text never panics the parser.
    #[test]
    fn candump_parser_never_panics(line in "\\PC{0,80}", tail in "[0-9A-Fa-f#R_.]{0,40}") {
        let _ = parse_line(&line);
        let _ = parse_line(&format!("(1.000000) vcan0 {tail}"));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// A DBC with bytes flipped, cut or duplicated loads or fails with an error; it never panics.
    #[test]
    fn mangled_dbc_never_panics(pos in 0usize..4000, len in 0usize..40, byte in any::<u8>()) {
        let text = sideslip::assets::SIDESLIP_DBC;
        let mut b = text.as_bytes().to_vec();
        let p = pos % b.len();
        let e = (p + len).min(b.len());
        b.splice(p..e, std::iter::repeat_n(byte, len % 3));
        let t = String::from_utf8_lossy(&b);
        let _ = Database::parse(&t, "mangled.dbc");
    }
}
