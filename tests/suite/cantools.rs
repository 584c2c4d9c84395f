//! Our DBC loader and decoder checked against Python cantools, on our own DBC and
//! simulator frames and on the 115 production DBCs of opendbc 0.3.1. Needs what
//! `tests/setup.sh` installs (run by `.ci/run`); without it these tests fail, they do
//! not skip.

use std::path::PathBuf;
use std::process::Command;

fn opendbc_dir() -> PathBuf {
    crate::util::opendbc().join("opendbc/dbc")
}

fn dbc_files(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            dbc_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "dbc") {
            out.push(p);
        }
    }
}

fn python(args: &[&str]) -> String {
    let out = Command::new("python3")
        .args(args)
        .output()
        .expect("python3 runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "python3 {args:?} failed:\n{text}");
    text
}

#[test]
fn every_opendbc_file_loads() {
    require!(Cantools, Opendbc);
    let mut files = Vec::new();
    dbc_files(&opendbc_dir(), &mut files);
    assert_eq!(files.len(), 115, "opendbc 0.3.1 ships 115 DBC files");
    let (mut messages, mut signals, mut motorola, mut wide) = (0, 0, 0, 0);
    for f in &files {
        let db = sideslip::can::Database::load(f).unwrap_or_else(|e| panic!("{e}"));
        for m in db.messages() {
            messages += 1;
            wide += usize::from(m.id.is_extended());
            for s in &m.signals {
                signals += 1;
                motorola +=
                    usize::from(s.layout.order() == sideslip::can::bits::ByteOrder::BigEndian);
            }
        }
    }
    eprintln!(
        "{} files, {messages} messages, {signals} signals ({motorola} Motorola), {wide} 29-bit IDs",
        files.len()
    );
    assert!(motorola > 20_000, "{motorola} Motorola signals");
}

#[test]
fn opendbc_frames_decode_exactly_as_cantools_does() {
    require!(Cantools, Opendbc);
    let dir = opendbc_dir();
    let text = python(&[
        "tests/cantools/diff_decode.py",
        "--sideslip",
        env!("CARGO_BIN_EXE_sideslip"),
        "--dbc-dir",
        dir.to_str().unwrap(),
        "--frames",
        "20",
    ]);
    eprintln!("{text}");
    assert!(text.contains(" 0 mismatches"), "{text}");
}

#[test]
fn simulator_frames_decode_as_cantools_does() {
    require!(Cantools, Opendbc);
    let tmp = tempfile::tempdir().unwrap();
    for (maneuver, tire) in [("sine-with-dwell", "dugoff"), ("training", "magic-formula")] {
        let log = tmp.path().join(format!("{maneuver}.log"));
        let st = Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
            .args([
                "--maneuver",
                maneuver,
                "--tire",
                tire,
                "--duration",
                "6",
                "--log",
            ])
            .arg(&log)
            .status()
            .unwrap();
        assert!(st.success());
        let text = python(&[
            "tests/cantools/diff_decode.py",
            "--sideslip",
            env!("CARGO_BIN_EXE_sideslip"),
            "--dbc",
            "dbc/sideslip.dbc",
            "--log",
            log.to_str().unwrap(),
        ]);
        eprintln!("{text}");
        // 6 s at 500 frames/s from t = 0, less the 4 still in flight (latency) at the end.
        assert!(text.contains("2997 frames agree, 0 mismatches"), "{text}");
    }
}

#[test]
fn simulator_counters_and_crcs_check_out_in_python() {
    require!(Cantools, Opendbc);
    // An independent CRC-8/SAE-J1850 and counter check, in Python, of what the simulator sends.
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("s.log");
    assert!(
        Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
            .args(["--maneuver", "step-steer", "--duration", "3", "--log"])
            .arg(&log)
            .status()
            .unwrap()
            .success()
    );
    let text = python(&[
        "tests/cantools/check_e2e.py",
        "dbc/sideslip.dbc",
        log.to_str().unwrap(),
    ]);
    eprintln!("{text}");
    assert!(
        text.contains("1497 frames: all CRCs and counters correct"),
        "{text}"
    );
}
