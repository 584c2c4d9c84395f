//! Replays the fuzz corpora (fuzz/corpus/<target>/, kept minimised by fuzz/run.sh)
//! and the inputs of past crashes (fuzz/regressions/<target>/) through the fuzz
//! targets' bodies in src/fuzzing.rs, so `cargo test` catches a regression that the
//! fuzzers once reached, without a fuzzer installed.

use std::path::Path;

fn replay(target: &str, body: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut n = 0;
    for dir in ["corpus", "regressions"] {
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
fn dbc_decode() {
    replay("dbc_decode", sideslip::fuzzing::dbc_decode);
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
