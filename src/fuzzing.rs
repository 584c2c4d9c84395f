//! The bodies of the fuzz targets in `fuzz/`: here, in the library, so that
//! `tests/suite/fuzz_corpora.rs` replays the kept corpora through the very same code under
//! `cargo test`. Each takes arbitrary bytes and must return without panicking; where a
//! result has a property that must hold whatever the input, it is asserted.

use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::can::dbc::Raw;
use crate::can::{CanId, Database, Frame, Timestamp};
use crate::config_file::parse_toml;
use crate::daemon::config::{DaemonConfig, Loaded};
use crate::estimator::model_file::rehash;
use crate::estimator::output_frame::OutputEncoder;
use crate::estimator::pipeline::status;
use crate::estimator::{Model, Pipeline};
use crate::logs::candump::{LogReader, format_line, parse_line};

/// The repository's bench setup: config/sideslipd.toml with its DBC and model.
struct Shipped {
    config: DaemonConfig,
    db: Database,
    model: Model,
}

fn shipped() -> &'static Shipped {
    static SHIPPED: OnceLock<Shipped> = OnceLock::new();
    SHIPPED.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let config =
            DaemonConfig::read(&root.join("config/sideslipd.toml")).expect("shipped config");
        let db = config.database().expect("shipped DBC");
        let model = Model::load(&config.model).expect("shipped model");
        Shipped { config, db, model }
    })
}

/// A candump log: every line either parses or is an error naming its line; a parsed
/// line formats back to a line that parses to the same frame and stamp (to the µs).
pub fn candump_log(data: &[u8]) {
    let reader = LogReader::new(BufReader::new(data), "fuzz.log");
    let mut line = String::new();
    for r in reader {
        let Ok(f) = r else { continue };
        line.clear();
        format_line(f.timestamp, &f.interface, &f.frame, &mut line);
        let again = parse_line(&line)
            .unwrap_or_else(|e| panic!("{line:?} does not parse back: {e}"))
            .expect("a frame line");
        assert_eq!(again.frame, f.frame, "{line:?}");
        // Logs are written in µs, as candump writes them (canplayer reads the fraction
        // as µs), so a finer stamp comes back truncated.
        let t = f.timestamp.0;
        assert_eq!(again.timestamp.0, t - t.rem_euclid(1000), "{line:?}");
    }
}

/// A Vector ASC log: every line either reads or is an error naming its line; a frame
/// read is written back by our ASC writer and reads back as the same frame at the same
/// time (to the µs, the format's resolution).
pub fn asc_log(data: &[u8]) {
    use crate::logs::asc::{AscReader, AscWriter};
    let reader = AscReader::new(BufReader::new(data), "fuzz.asc");
    for r in reader {
        let Ok(f) = r else { continue };
        let mut w = AscWriter::new(Vec::new());
        if w.write(f.timestamp, "can0", &f.frame).is_err() {
            continue;
        }
        let text = w.finish().expect("a Vec takes the log");
        let back: Vec<_> = AscReader::new(&text[..], "again.asc").collect();
        assert_eq!(back.len(), 1, "{}", String::from_utf8_lossy(&text));
        let g = back[0]
            .as_ref()
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&text)));
        let us = |t: i64| (t + 500).div_euclid(1000);
        assert_eq!(
            us(g.timestamp.0),
            us(f.timestamp.0),
            "{}",
            String::from_utf8_lossy(&text)
        );
        if f.frame.kind() == crate::can::FrameKind::Error {
            assert_eq!(g.frame.kind(), f.frame.kind());
        } else {
            assert_eq!(g.frame, f.frame, "{}", String::from_utf8_lossy(&text));
        }
    }
}

/// A Vector BLF file: read to its end or to an error, never a panic, a hang or an
/// allocation beyond the reader's limits; every frame read is a frame (its length fits
/// its kind).
pub fn blf_log(data: &[u8]) {
    let Ok(reader) = crate::logs::blf::read::BlfReader::new(data, "fuzz.blf") else {
        return;
    };
    for r in reader {
        let Ok(f) = r else { break };
        assert!(f.frame.len() <= crate::can::frame::MAX_DATA_LEN);
    }
}

/// An ASAM MDF 4 bus log: read to its end or to an error, never a panic, a hang (a
/// chain that loops is an error) or an allocation beyond the reader's limits; every
/// frame read is a frame.
pub fn mf4_log(data: &[u8]) {
    let Ok(mut reader) = crate::logs::mf4::Mf4Reader::from_bytes(data, "fuzz.mf4") else {
        return;
    };
    while let Ok(Some(f)) = reader.next_frame() {
        assert!(f.frame.len() <= crate::can::frame::MAX_DATA_LEN);
    }
}

/// DBC text: compiles or is refused; a compiled database decodes any payload of any
/// length. A decoded value is NaN only where it may be: a float signal whose bits are
/// NaN (0xFF bytes are), or a factor or offset that is not finite; an integer signal or
/// a float that is a number, scaled by finite factor and offset, is never NaN (it may
/// overflow to ±inf).
pub fn dbc_decode(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let Ok(db) = Database::parse(&text, "fuzz.dbc") else {
        return;
    };
    let payloads: [&[u8]; 4] = [&[], &[0; 8], &[0xFF; 64], &data[..data.len().min(64)]];
    for m in db.messages() {
        for p in payloads {
            m.decode_each(p, |i, s, raw| {
                let _ = m.is_active(i, p);
                let _ = s.choice(raw);
                let v = s.scale(raw);
                let scaling_finite = s.factor.is_finite() && s.offset.is_finite();
                let raw_is_number = match raw {
                    Raw::Float(x) => !x.is_nan(),
                    Raw::Unsigned(_) | Raw::Signed(_) => true,
                };
                // inf · 0 is the one NaN left: a float raw of ±inf with factor 0.
                let inf_times_zero =
                    matches!(raw, Raw::Float(x) if x.is_infinite()) && s.factor == 0.0;
                if scaling_finite && raw_is_number && !inf_times_zero {
                    assert!(!v.is_nan(), "{}: raw {raw:?} scaled to NaN", s.name);
                }
            });
        }
        let _ = m.zeroed();
    }
}

/// Frames for the shipped pipeline, as records of 4 + n bytes: a signed time step in
/// 0.1 ms (negative: the clock went back), an 11-bit ID (big-endian), the payload
/// length (any, right or wrong for the ID) and the payload. Every estimate has only
/// defined status bits, VALID exactly without an invalidating bit, a finite β when
/// VALID, and encodes to a SIDESLIP frame.
pub fn pipeline_frames(data: &[u8]) {
    let s = shipped();
    let mut pipeline = Pipeline::new(s.model.clone(), &s.config.signals, &s.db).expect("shipped");
    let mut encoder = OutputEncoder::new(&s.db, "SIDESLIP").expect("shipped");
    let sideslip = s.db.message_by_name("SIDESLIP").expect("shipped").id;
    let mut t_ns: i64 = 1_000_000_000;
    let mut rest = data;
    while let [dt, id_hi, id_lo, len, tail @ ..] = rest {
        let n = usize::from(*len % 9).min(tail.len());
        let (payload, next) = tail.split_at(n);
        rest = next;
        t_ns = t_ns.saturating_add(i64::from(*dt as i8) * 100_000);
        let id = CanId::standard(u32::from(u16::from_be_bytes([*id_hi, *id_lo]) & 0x7FF))
            .expect("11 bits");
        let frame = Frame::new(id, payload).expect("at most 8 bytes");
        if let Some(e) = pipeline.push(Timestamp(t_ns), &frame) {
            assert_eq!(e.status & !status::ALL, 0, "{e:?}");
            assert_eq!(e.valid, e.status & status::INVALIDATING == 0, "{e:?}");
            assert!(!e.valid || e.beta_deg.is_finite(), "{e:?}");
            assert_eq!(encoder.encode(&e).id(), sideslip);
        }
    }
}

/// sideslipd.toml text, checked against the shipped DBC and model: refused with
/// problems, or accepted, and then its pipeline and encoders build (the daemon relies on
/// that).
pub fn daemon_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = parse_toml::<DaemonConfig>(text, Path::new("fuzz.toml")) else {
        return;
    };
    let s = shipped();
    match Loaded::check(
        config,
        &PathBuf::from("fuzz.toml"),
        Ok(s.db.clone()),
        Ok(s.model.clone()),
    ) {
        Ok(loaded) => {
            let _ = loaded.pipeline();
            let _ = loaded.grip_encoder();
        }
        Err(problems) => assert!(!problems.is_empty()),
    }
}

/// Model file text: refused with a reason, or accepted, and then it writes back to
/// text that reads as the same model, and a pipeline either builds on the shipped
/// signal map or is refused. A first byte of `#` means "fix the hash up first", so
/// that edits reach the checks behind the hash.
pub fn model_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let owned;
    let text = match text.strip_prefix('#') {
        Some(rest) => match rehash(rest) {
            Some(t) => {
                owned = t;
                owned.as_str()
            }
            None => return,
        },
        None => text,
    };
    let Ok(model) = Model::parse(text, Path::new("fuzz.json")) else {
        return;
    };
    let again = Model::parse(&model.to_json(), Path::new("again.json")).expect("round trip");
    assert_eq!(again, model);
    let s = shipped();
    if let Ok(mut p) = Pipeline::new(model, &s.config.signals, &s.db) {
        let imu = s.db.message_by_name("IMU").expect("shipped");
        let _ = p.push(
            Timestamp(1_000_000_000),
            &Frame::new(imu.id, &[0; 8]).expect("8 bytes"),
        );
    }
}
