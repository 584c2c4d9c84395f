//! Replays the fuzz seeds (fuzz/seeds/<target>/), corpora (fuzz/corpus/<target>/, kept
//! minimised by fuzz/run.sh) and the inputs of past crashes (fuzz/regressions/<target>/)
//! through the fuzz targets' bodies in src/fuzzing.rs, so `cargo test` catches a
//! regression that the fuzzers once reached, without a fuzzer installed.

use std::path::Path;

fn replay(target: &str, body: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut n = 0;
    for dir in ["seeds", "corpus", "regressions"] {
        let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
            continue;
        };
        for entry in entries {
            let path = entry.unwrap().path();
            let data = std::fs::read(&path).unwrap();
            let r = std::panic::catch_unwind(|| body(&data));
            assert!(r.is_ok(), "{target}: {} panics", path.display());
            n += 1;
        }
    }
    assert!(n > 0, "{target}: no corpus found");
    eprintln!("{target}: {n} inputs replayed");
}

#[test]
fn candump_log() {
    replay("candump_log", sideslip::fuzzing::candump_log);
}

#[test]
fn asc_log() {
    replay("asc_log", sideslip::fuzzing::asc_log);
}

#[test]
fn blf_log() {
    replay("blf_log", sideslip::fuzzing::blf_log);
}

#[test]
fn mf4_log() {
    replay("mf4_log", sideslip::fuzzing::mf4_log);
}

#[test]
fn dbc_decode() {
    replay("dbc_decode", sideslip::fuzzing::dbc_decode);
}

/// What the dbc_decode inputs reach, counted (docs/TESTING.md quotes it): DBCs that compile,
/// with float signals, multiplexed signals, extended IDs; and float payloads that decode
/// to NaN, which the target's check must allow.
#[test]
fn dbc_decode_inputs_reach_floats_multiplexing_and_extended_ids() {
    use sideslip::can::dbc::{Mux, ValueKind};
    use sideslip::can::{CanId, Database};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let (mut compiled, mut floats, mut muxed, mut extended, mut nan) = (0, 0, 0, 0, 0);
    for dir in ["seeds", "corpus"] {
        for entry in std::fs::read_dir(root.join(dir).join("dbc_decode")).unwrap() {
            let data = std::fs::read(entry.unwrap().path()).unwrap();
            let Ok(db) = Database::parse(&String::from_utf8_lossy(&data), "x.dbc") else {
                continue;
            };
            compiled += 1;
            let ms = db.messages();
            let sig = |f: &dyn Fn(&sideslip::can::Signal) -> bool| {
                ms.iter().any(|m| m.signals.iter().any(f))
            };
            floats += usize::from(sig(&|s| {
                matches!(s.kind, ValueKind::Float32 | ValueKind::Float64)
            }));
            muxed += usize::from(sig(&|s| matches!(s.mux, Mux::When { .. })));
            extended += usize::from(ms.iter().any(|m| matches!(m.id, CanId::Extended(_))));
            for m in ms {
                m.decode_each(&[0xFF; 64], |_, s, raw| {
                    nan += usize::from(s.scale(raw).is_nan());
                });
            }
        }
    }
    eprintln!(
        "dbc_decode: {compiled} DBCs compile; {floats} with float signals, {muxed} with multiplexed signals, {extended} with extended IDs; {nan} NaN decodes of 0xFF payloads"
    );
    // docs/TESTING.md quotes these counts; a re-minimised corpus may only add to them.
    assert!(floats >= 9 && muxed >= 39 && extended >= 12 && nan >= 27);
}

#[test]
fn pipeline_frames() {
    replay("pipeline_frames", sideslip::fuzzing::pipeline_frames);
}

#[test]
fn daemon_config() {
    replay("daemon_config", sideslip::fuzzing::daemon_config);
}

#[test]
fn model_file() {
    replay("model_file", sideslip::fuzzing::model_file);
}

/// Every single-byte change of the ASC seeds (to a digit, a space, a newline, a letter,
/// or removed) goes through the asc_log body without a panic: a cheap stand-in for the
/// fuzzer on this new reader, until fuzz/run.sh has grown its corpus.
#[test]
fn asc_log_survives_every_one_byte_change_of_its_seeds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/asc_log");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let seed = std::fs::read(entry.unwrap().path()).unwrap();
        for i in 0..seed.len() {
            for b in [b'9', b' ', b'\n', b'x', b'.', 0xFF] {
                let mut d = seed.clone();
                d[i] = b;
                sideslip::fuzzing::asc_log(&d);
                n += 1;
            }
            let mut d = seed.clone();
            d.remove(i);
            sideslip::fuzzing::asc_log(&d);
            n += 1;
        }
    }
    let quoted = crate::util::quoted(
        "docs/LOG_FORMATS.md",
        "every one-byte change of the ASC seeds ({} inputs)",
    );
    assert_eq!(
        n as f64, quoted[0],
        "inputs, as docs/LOG_FORMATS.md quotes them"
    );
}

/// The same for the BLF seeds: every byte set to 0x00, 0xFF or flipped, and the file
/// cut after every byte.
#[test]
fn blf_log_survives_every_one_byte_change_and_cut_of_its_seeds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/blf_log");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let seed = std::fs::read(entry.unwrap().path()).unwrap();
        for i in 0..seed.len() {
            for b in [0x00, 0xFF, !seed[i]] {
                let mut d = seed.clone();
                d[i] = b;
                sideslip::fuzzing::blf_log(&d);
                n += 1;
            }
            sideslip::fuzzing::blf_log(&seed[..i]);
            n += 1;
        }
    }
    assert!(n > 1000, "{n} inputs");
}

/// The same for the MF4 seeds: every byte set to 0x00, 0xFF or flipped, and the file
/// cut after every 7th byte.
#[test]
fn mf4_log_survives_every_one_byte_change_and_cut_of_its_seeds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/mf4_log");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let seed = std::fs::read(entry.unwrap().path()).unwrap();
        for i in 0..seed.len() {
            for b in [0x00, 0xFF, !seed[i]] {
                let mut d = seed.clone();
                d[i] = b;
                sideslip::fuzzing::mf4_log(&d);
                n += 1;
            }
            if i % 7 == 0 {
                sideslip::fuzzing::mf4_log(&seed[..i]);
                n += 1;
            }
        }
    }
    assert!(n > 90_000, "{n} inputs");
}
