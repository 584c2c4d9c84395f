//! Bus log formats checked against python-can (Vector ASC and BLF) and asammdf (ASAM MDF
//! 4 bus logging), both installed by tests/setup.sh: logs they write from our candump
//! logs are read by us frame for frame, ours are read by them frame for frame, and
//! candump → BLF → ASC → MF4 → candump is lossless. Without python-can or asammdf these
//! tests fail; they do not skip.

use std::path::{Path, PathBuf};
use std::process::Command;

use sideslip::can::{CanId, Frame, FrameKind, TimedFrame, Timestamp};
use sideslip::logs::any::LogFileReader;
use sideslip::logs::candump::{LogReader, LogWriter};
use sideslip::sim::{MemorySink, Scenario};

fn python(args: &[&std::ffi::OsStr]) -> String {
    script("tests/log_formats/pycan.py", args)
}

fn asammdf(args: &[&std::ffi::OsStr]) -> String {
    script("tests/log_formats/asam.py", args)
}

fn script(path: &str, args: &[&std::ffi::OsStr]) -> String {
    let o = crate::util::python3()
        .arg(path)
        .args(args)
        .env("TZ", "UTC")
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "{path} {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

fn sideslip(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(args)
        .output()
        .unwrap()
}

/// 2 s of the simulator's frames on vcan0 and, on can1, every kind of frame a log holds
/// (extended IDs, remote frames, CAN FD with and without BRS/ESI, empty payloads, a raw
/// DLC), the first on a whole millisecond (an ASC date has milliseconds), all on whole
/// microseconds (candump's resolution).
fn frames(with_error_frames: bool) -> Vec<TimedFrame> {
    let mut sc = Scenario::named("step-steer");
    sc.duration_s = Some(2.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    // python-can writes the date's milliseconds without leading zeros (`.10` for 10 ms,
    // which it and we read as 100 ms): the first frame is at .123 s.
    let shift = sink.frames[0].0.0.rem_euclid(1_000_000_000) - 123_000_000;
    let mut out: Vec<TimedFrame> = sink
        .frames
        .iter()
        .map(|(t, f)| TimedFrame {
            timestamp: Timestamp(t.0 - shift),
            interface: "vcan0".into(),
            frame: *f,
        })
        .collect();
    let t0 = out[0].timestamp.0;
    let std = |i| CanId::standard(i).unwrap();
    let ext = |i| CanId::extended(i).unwrap();
    let mut extra = vec![
        Frame::new(ext(0x18FE_F100), &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
        Frame::new(std(0x7FF), &[]).unwrap(),
        Frame::new_remote(std(0x7DF), 8).unwrap(),
        Frame::new_remote(ext(0x1234), 0).unwrap(),
        Frame::new_fd(std(0x1A0), 0, &[0xAA; 64]).unwrap(),
        Frame::new_fd(ext(0x1_0000), 1, &[7; 12]).unwrap(),
        Frame::new_fd(std(0x100), 3, &[1, 2, 3]).unwrap(),
        Frame::new_fd(std(0x101), 1, &[]).unwrap(),
    ];
    if with_error_frames {
        // A bus error (python-can's candump reader takes only those as error frames).
        extra.push(Frame::new_error(0x80, &[0, 0x10, 0, 0, 0, 0, 0, 0]).unwrap());
    }
    for (k, f) in extra.into_iter().enumerate() {
        out.push(TimedFrame {
            timestamp: Timestamp(t0 + 123_457_000 + k as i64 * 1_001_000),
            interface: "can1".into(),
            frame: f,
        });
    }
    out.sort_by_key(|f| f.timestamp.0);
    out
}

fn write_candump(path: &Path, frames: &[TimedFrame]) {
    let mut w = LogWriter::new(std::fs::File::create(path).unwrap());
    for f in frames {
        w.write(f.timestamp, &f.interface, &f.frame).unwrap();
    }
    w.finish().unwrap();
}

fn read_any(path: &Path) -> Vec<TimedFrame> {
    LogFileReader::open(path)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

/// python-can numbers `vcanN`/`canN` as channel N (ASC channel N + 1).
fn python_channel(interface: &str) -> u64 {
    interface
        .trim_start_matches(|c: char| !c.is_ascii_digit())
        .parse()
        .unwrap()
}

/// What python-can wrote from `want` (as `cmd`: to-asc or to-blf) reads back as `want`,
/// frame for frame and to the µs. python-can stores a BLF's ns computed in floating
/// point (up to ~0.1 µs off), hence the µs; and it writes an error frame without its
/// SocketCAN class or channel (on channel 1): ASC has no place for the class either.
fn python_written_reads_back(cmd: &str, name: &str) {
    let d = tempfile::tempdir().unwrap();
    let (log, out) = (d.path().join("in.log"), d.path().join(name));
    let want = frames(true);
    write_candump(&log, &want);
    python(&[cmd.as_ref(), log.as_os_str(), out.as_os_str()]);
    let got = read_any(&out);
    assert_eq!(got.len(), want.len());
    let us = |t: i64| (t + 500).div_euclid(1000);
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(us(g.timestamp.0), us(w.timestamp.0), "{w:?}");
        if w.frame.kind() == FrameKind::Error {
            assert_eq!(g.frame.kind(), FrameKind::Error);
            assert_eq!(g.interface, "can0");
        } else {
            let iface = format!("can{}", python_channel(&w.interface));
            assert_eq!(g.interface, iface, "{w:?}");
            assert_eq!(g.frame, w.frame, "at {:?}", w.timestamp);
        }
    }
}

#[test]
fn asc_written_by_python_can_reads_frame_for_frame() {
    require!(PythonCan, Asammdf);
    python_written_reads_back("to-asc", "py.asc");
}

#[test]
fn blf_written_by_python_can_reads_frame_for_frame() {
    require!(PythonCan, Asammdf);
    python_written_reads_back("to-blf", "py.blf");
}

/// Reads `cut` (a log cut short) to its error: the frames before it are `want`'s first
/// (as `same` checks), the error names the file's byte and says it ends inside
/// something, and `convert` counts the frames and writes nothing. Returns the count.
fn cut_file_keeps_its_first_frames(
    cut: &Path,
    want: &[TimedFrame],
    same: impl Fn(&TimedFrame, &TimedFrame),
) -> usize {
    let mut r = LogFileReader::open(cut).unwrap();
    let mut n = 0;
    let e = loop {
        match r.next_frame() {
            Ok(Some(f)) => {
                same(&f, &want[n]);
                n += 1;
            }
            Ok(None) => panic!("a cut file ends without an error"),
            Err(e) => break e.to_string(),
        }
    };
    assert!(n < want.len());
    let name = cut.file_name().unwrap().to_string_lossy();
    assert!(
        e.contains(&format!("{name}: byte ")) && e.contains("ends inside"),
        "{e}"
    );
    let out = cut.with_extension("out.log");
    let o = sideslip(&["convert".as_ref(), cut.as_os_str(), out.as_os_str()]);
    assert!(!o.status.success());
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        msg.contains(&format!("{n} frames read before the error")),
        "{msg}"
    );
    assert!(!out.exists());
    n
}

/// A BLF cut short, or with a damaged compressed block: an error naming the byte, the
/// frames of the containers before it kept and counted, nothing written.
#[test]
fn a_damaged_blf_is_named_and_the_frames_before_it_are_counted() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| -> PathBuf { d.path().join(n) };
    let frames = frames(false);
    write_candump(&p("in.log"), &frames);
    python(&[
        "to-blf".as_ref(),
        p("in.log").as_os_str(),
        p("py.blf").as_os_str(),
    ]);
    let bytes = std::fs::read(p("py.blf")).unwrap();
    // Cut in the middle: the frames of the whole containers before the cut are read.
    std::fs::write(p("cut.blf"), &bytes[..bytes.len() / 2]).unwrap();
    let n = cut_file_keeps_its_first_frames(&p("cut.blf"), &frames, |f, w| {
        assert_eq!(f.frame, w.frame)
    });
    assert!(n > 100, "{n} of {} frames before the cut", frames.len());
    // A damaged compressed block: the first container's zlib stream, bytes flipped.
    let mut bad = bytes.clone();
    let first = 144 + 32; // file header, container object and container header
    for b in &mut bad[first + 2..first + 40] {
        *b ^= 0x5A;
    }
    std::fs::write(p("bad.blf"), &bad).unwrap();
    let e = LogFileReader::open(p("bad.blf"))
        .unwrap()
        .find_map(Result::err)
        .expect("an error")
        .to_string();
    assert!(e.contains("bad.blf: byte 144: bad compressed block"), "{e}");
}

#[test]
fn asc_we_write_reads_frame_for_frame_in_python_can() {
    require!(PythonCan, Asammdf);
    ours_reads_in_python_can("ours.asc");
}

#[test]
fn blf_we_write_reads_frame_for_frame_in_python_can() {
    require!(PythonCan, Asammdf);
    ours_reads_in_python_can("ours.blf");
}

/// A log we write (`name`'s extension picks the format) read by python-can: the same
/// frames, times to the µs, channels numbered by first appearance.
fn ours_reads_in_python_can(name: &str) {
    let blf = name.ends_with(".blf");
    let d = tempfile::tempdir().unwrap();
    let (log, asc) = (d.path().join("in.log"), d.path().join(name));
    let want = frames(true);
    write_candump(&log, &want);
    let o = sideslip(&["convert".as_ref(), log.as_os_str(), asc.as_os_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<serde_json::Value> = python(&["dump".as_ref(), asc.as_os_str()])
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), want.len());
    // Our channel numbers follow first appearance: vcan0 is 1 (python-can's 0).
    for (p, w) in lines.iter().zip(&want) {
        let f = &w.frame;
        let at = format!("{w:?}");
        assert_eq!(p["t_us"].as_i64().unwrap() * 1000, w.timestamp.0, "{at}");
        assert_eq!(p["channel"], u64::from(w.interface != "vcan0"), "{at}");
        assert_eq!(p["error"], f.kind() == FrameKind::Error, "{at}");
        if f.kind() == FrameKind::Error {
            if blf {
                // BLF keeps an error frame's data bytes (not its SocketCAN class).
                let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
                assert_eq!(p["data"], hex, "{at}");
            }
            continue;
        }
        assert_eq!(p["id"], u64::from(f.id().raw()), "{at}");
        assert_eq!(p["ext"], f.id().is_extended(), "{at}");
        // python-can's ASC reader takes a CAN FD frame of length 0 for a remote frame.
        let fd_empty = !blf && f.fd_flags().is_some() && f.is_empty();
        assert_eq!(
            p["remote"],
            f.kind() == FrameKind::Remote || fd_empty,
            "{at}"
        );
        assert_eq!(p["fd"], f.fd_flags().is_some(), "{at}");
        let flags = f.fd_flags().unwrap_or(0);
        assert_eq!(p["brs"], flags & 1 != 0, "{at}");
        assert_eq!(p["esi"], flags & 2 != 0, "{at}");
        assert_eq!(p["dlc"], f.len() as u64, "{at}");
        let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(p["data"], hex, "{at}");
    }
}

/// candump → BLF → ASC → MF4 → candump gives the same bytes: IDs, flags, data, the µs
/// and the interface names. An error frame is in, with class 0 and no data: what all
/// four formats can hold (neither ASC nor BLF has a place for SocketCAN's class).
#[test]
fn candump_to_blf_to_asc_to_mf4_and_back_is_lossless() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| -> PathBuf { d.path().join(n) };
    let mut all = frames(false);
    let last = all.last().unwrap().timestamp;
    all.push(TimedFrame {
        timestamp: last.add_nanos(1000),
        interface: "can1".into(),
        frame: Frame::new_error(0, &[]).unwrap(),
    });
    write_candump(&p("a.log"), &all);
    let steps = [
        ("a.log", "b.blf"),
        ("b.blf", "c.asc"),
        ("c.asc", "d.mf4"),
        ("d.mf4", "e.log"),
    ];
    for (from, to) in steps {
        let o = sideslip(&["convert".as_ref(), p(from).as_os_str(), p(to).as_os_str()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let a = std::fs::read_to_string(p("a.log")).unwrap();
    assert_eq!(std::fs::read_to_string(p("e.log")).unwrap(), a);
    assert!(a.lines().count() > 1000);
}

#[test]
fn replay_and_decode_read_asc_as_they_read_candump() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| -> PathBuf { d.path().join(n) };
    let sim: Vec<TimedFrame> = frames(false)
        .into_iter()
        .filter(|f| f.interface == "vcan0")
        .collect();
    write_candump(&p("in.log"), &sim);
    let o = sideslip(&[
        "convert".as_ref(),
        p("in.log").as_os_str(),
        p("in.asc").as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for input in ["in.log", "in.asc"] {
        let out = p(&format!("{input}.out.log"));
        let o = sideslip(&[
            "replay".as_ref(),
            "--log".as_ref(),
            p(input).as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let a = std::fs::read_to_string(p("in.log.out.log")).unwrap();
    assert_eq!(std::fs::read_to_string(p("in.asc.out.log")).unwrap(), a);
    assert!(a.lines().count() > 150, "{} estimates", a.lines().count());
    // replay --out x.asc writes ASC; read back, the same frames.
    let o = sideslip(&[
        "replay".as_ref(),
        "--log".as_ref(),
        p("in.asc").as_os_str(),
        "--out".as_ref(),
        p("out.asc").as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let back = read_any(&p("out.asc"));
    let want: Vec<TimedFrame> = LogReader::new(a.as_bytes(), "x")
        .map(Result::unwrap)
        .collect();
    assert_eq!(back, want);
    let decode = |input: &str| {
        let o = sideslip(&[
            "decode".as_ref(),
            "--dbc".as_ref(),
            "dbc/sideslip.dbc".as_ref(),
            "--log".as_ref(),
            p(input).as_os_str(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        o.stdout
    };
    assert_eq!(decode("in.asc"), decode("in.log"));
}

#[test]
fn a_corrupt_asc_line_is_named_and_nothing_is_written() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| -> PathBuf { d.path().join(n) };
    write_candump(&p("a.log"), &frames(false)[..50]);
    let o = sideslip(&[
        "convert".as_ref(),
        p("a.log").as_os_str(),
        p("b.asc").as_os_str(),
    ]);
    assert!(o.status.success());
    let text = std::fs::read_to_string(p("b.asc")).unwrap();
    // Line 30 loses its last data byte.
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let k = 29;
    let cut = lines[k].rfind(' ').unwrap();
    lines[k].truncate(cut);
    std::fs::write(p("bad.asc"), lines.join("\n")).unwrap();
    let before = read_any(&p("b.asc"))
        .len()
        .min(lines[..k].iter().filter(|l| l.contains(" Rx ")).count());
    let o = sideslip(&[
        "convert".as_ref(),
        p("bad.asc").as_os_str(),
        p("c.log").as_os_str(),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.asc: line 30: data byte"), "{e}");
    assert!(
        e.contains(&format!("{before} frames read before the error")),
        "{e}"
    );
    assert!(!p("c.log").exists(), "a failed convert leaves no output");
}

/// What asammdf wrote from our candump log (sorted: one data group per frame kind,
/// merged by time when we read it; stored, deflated or transposed and deflated) reads
/// back frame for frame. asammdf stores the header's start in ns through a float (a few
/// hundred ns off) and python-can's candump reader keeps no channel for an error frame,
/// hence the µs and `can0`; an error frame from another tool has no SocketCAN class.
#[test]
fn mf4_written_by_asammdf_reads_frame_for_frame() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let log = d.path().join("in.log");
    let want = frames(true);
    write_candump(&log, &want);
    let us = |t: i64| (t + 500).div_euclid(1000);
    for compression in ["none", "deflate", "transpose"] {
        let out = d.path().join(format!("py-{compression}.mf4"));
        asammdf(&[
            "to-mf4".as_ref(),
            log.as_os_str(),
            out.as_os_str(),
            compression.as_ref(),
        ]);
        let got = read_any(&out);
        assert_eq!(got.len(), want.len(), "{compression}");
        for (g, w) in got.iter().zip(&want) {
            let at = format!("{compression}: {w:?}");
            assert_eq!(us(g.timestamp.0), us(w.timestamp.0), "{at}");
            if w.frame.kind() == FrameKind::Error {
                assert_eq!(g.frame, Frame::new_error(0, &[]).unwrap(), "{at}");
                assert_eq!(g.interface, "can0");
            } else {
                assert_eq!(g.interface, format!("can{}", python_channel(&w.interface)));
                assert_eq!(g.frame, w.frame, "{at}");
            }
        }
    }
}

/// An MF4 we write, read by asammdf: every frame with its time to the ns after the
/// header's start, channel (first appearance: vcan0 is 1), ID, DLC, length, flags, data.
#[test]
fn mf4_we_write_reads_frame_for_frame_in_asammdf() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let (log, mf4) = (d.path().join("in.log"), d.path().join("ours.mf4"));
    let want = frames(true);
    write_candump(&log, &want);
    let o = sideslip(&["convert".as_ref(), log.as_os_str(), mf4.as_os_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<serde_json::Value> = asammdf(&["dump".as_ref(), mf4.as_os_str()])
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), want.len());
    let t0 = want[0].timestamp.0;
    for (p, w) in lines.iter().zip(&want) {
        let f = &w.frame;
        let at = format!("{w:?}");
        assert_eq!(p["start_us"].as_i64().unwrap() * 1000, t0);
        assert_eq!(
            p["t_ns_after_start"].as_i64().unwrap(),
            w.timestamp.0 - t0,
            "{at}"
        );
        assert_eq!(p["channel"], 1 + u64::from(w.interface != "vcan0"), "{at}");
        let kind = match f.kind() {
            FrameKind::Data => "CAN_DataFrame",
            FrameKind::Remote => "CAN_RemoteFrame",
            FrameKind::Error => "CAN_ErrorFrame",
        };
        assert_eq!(p["kind"], kind, "{at}");
        let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(p["data"], hex, "{at}");
        assert_eq!(p["len"], f.len() as u64, "{at}");
        if f.kind() == FrameKind::Error {
            continue;
        }
        assert_eq!(p["id"], u64::from(f.id().raw()), "{at}");
        assert_eq!(p["ext"], u64::from(f.id().is_extended()), "{at}");
        if f.kind() == FrameKind::Data {
            let flags = f.fd_flags();
            assert_eq!(p["edl"], u64::from(flags.is_some()), "{at}");
            assert_eq!(p["brs"], u64::from(flags.unwrap_or(0) & 1), "{at}");
            assert_eq!(p["esi"], u64::from(flags.unwrap_or(0) >> 1), "{at}");
            let dlc = match flags {
                Some(_) => sideslip::can::frame::FD_LENGTHS
                    .iter()
                    .position(|n| *n == f.len())
                    .unwrap() as u64,
                None => f.len() as u64,
            };
            assert_eq!(p["dlc"], dlc, "{at}");
        }
    }
}

/// An MF4 cut short keeps the frames before the cut (counted by `convert`); a damaged
/// compressed block is named by its byte; a file of measured signals is not a bus log.
#[test]
fn a_damaged_mf4_is_named_and_the_frames_before_it_are_counted() {
    require!(PythonCan, Asammdf);
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| -> PathBuf { d.path().join(n) };
    let frames = frames(false);
    write_candump(&p("in.log"), &frames);
    let o = sideslip(&[
        "convert".as_ref(),
        p("in.log").as_os_str(),
        p("ours.mf4").as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(p("ours.mf4")).unwrap();
    std::fs::write(p("cut.mf4"), &bytes[..bytes.len() / 2]).unwrap();
    let n = cut_file_keeps_its_first_frames(&p("cut.mf4"), &frames, |f, w| {
        // The interface names are written at the end: cut off with it.
        assert_eq!(f.frame, w.frame);
        let numbered = if w.interface == "vcan0" {
            "can0"
        } else {
            "can1"
        };
        assert_eq!(f.interface, numbered);
    });
    assert!(n > 400, "{n} of {} frames before the cut", frames.len());
    // asammdf's deflated file, the first DZ block's stream damaged.
    asammdf(&[
        "to-mf4".as_ref(),
        p("in.log").as_os_str(),
        p("z.mf4").as_os_str(),
        "deflate".as_ref(),
    ]);
    let mut z = std::fs::read(p("z.mf4")).unwrap();
    let dz = z.windows(4).position(|w| w == b"##DZ").expect("a DZ block");
    for b in &mut z[dz + 24 + 24 + 4..dz + 24 + 24 + 40] {
        *b ^= 0x5A;
    }
    std::fs::write(p("bad.mf4"), &z).unwrap();
    let e = LogFileReader::open(p("bad.mf4"))
        .unwrap()
        .find_map(Result::err)
        .expect("an error")
        .to_string();
    assert!(
        e.contains(&format!("bad.mf4: byte {dz}: bad compressed DZ block")),
        "{e}"
    );
}

/// Files other tools made: python-can 4.6.1's own test logs (tests/setup.sh fetches its
/// sdist; LGPL-3.0), ASC and BLF from Vector tools and from Vector's structures by hand.
/// Each reads as python-can reads it, frame for frame (time to the µs, ID, flags, DLC,
/// data, channel), except the five that hold frames CAN does not have, which we refuse
/// with the reason: a classic ASC frame of 64 bytes, and BLF frames whose 29-bit IDs lack
/// the extended flag (python-can takes them as standard IDs above 0x7FF).
#[test]
fn python_cans_own_test_logs_read_as_python_can_reads_them() {
    require!(PythonCan, PythonCanLogs);
    let dir = crate::util::cache().join("python-can-4.6.1/test/data");
    let refused = [
        ("single_frame.asc", "line 6: DLC `40` is not 0-F"),
        ("test_CanMessage.blf", "ID 4444444 is not a standard ID"),
        ("test_CanMessage2.blf", "ID 4444444 is not a standard ID"),
        ("test_CanFdMessage.blf", "ID 4444444 is not a standard ID"),
        (
            "test_CanFdMessage64.blf",
            "ID 15555555 is not a standard ID",
        ),
    ];
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e} (run tests/setup.sh)", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("asc" | "blf")))
        .collect();
    files.sort();
    let quoted = crate::util::quoted("docs/LOG_FORMATS.md", "own test logs ({} ASC and BLF files");
    assert_eq!(
        files.len() as f64,
        quoted[0],
        "files, as docs/LOG_FORMATS.md counts them"
    );
    let (mut read, mut frames_read) = (0, 0);
    let mut refusals_met = Vec::new();
    for path in &files {
        let name = path.file_name().unwrap().to_str().unwrap();
        let ours: Result<Vec<TimedFrame>, _> = LogFileReader::open(path).unwrap().collect();
        if let Some((_, why)) = refused.iter().find(|(f, _)| *f == name) {
            let e = ours.expect_err(name).to_string();
            assert!(e.contains(why), "{name}: {e}");
            refusals_met.push(name.to_owned());
            continue;
        }
        let ours = ours.unwrap_or_else(|e| panic!("{name}: {e}"));
        let theirs: Vec<serde_json::Value> = python(&["dump".as_ref(), path.as_os_str()])
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(ours.len(), theirs.len(), "{name}");
        for (o, p) in ours.iter().zip(&theirs) {
            let f = &o.frame;
            let at = format!("{name}: {o:?} vs {p}");
            let us = (o.timestamp.0 + 500).div_euclid(1000);
            assert!((p["t_us"].as_i64().unwrap() - us).abs() <= 1, "{at}");
            assert_eq!(o.interface, format!("can{}", p["channel"]), "{at}");
            assert_eq!(p["error"], f.kind() == FrameKind::Error, "{at}");
            if f.kind() == FrameKind::Error {
                continue;
            }
            assert_eq!(p["id"], u64::from(f.id().raw()), "{at}");
            assert_eq!(p["ext"], f.id().is_extended(), "{at}");
            assert_eq!(p["remote"], f.kind() == FrameKind::Remote, "{at}");
            // A remote frame logged on a CANFD line (the flags say: no EDL, RTR) is
            // classic CAN, which has remote frames; python-can calls it FD.
            if f.kind() != FrameKind::Remote {
                assert_eq!(p["fd"], f.fd_flags().is_some(), "{at}");
                let flags = f.fd_flags().unwrap_or(0);
                assert_eq!(p["brs"], flags & 1 != 0, "{at}");
                assert_eq!(p["esi"], flags & 2 != 0, "{at}");
            }
            // python-can gives a classic frame's raw DLC above 8 as the CAN FD length of
            // that code (D: 32); we keep 8 bytes and the raw DLC.
            let dlc = match f.raw_dlc() {
                Some(d) => sideslip::can::frame::FD_LENGTHS[usize::from(d)],
                None => f.len(),
            };
            assert_eq!(p["dlc"], dlc as u64, "{at}");
            let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
            assert_eq!(p["data"], hex, "{at}");
        }
        read += 1;
        frames_read += ours.len();
    }
    eprintln!("{read} files, {frames_read} frames read as python-can reads them");
    // Every refusal was met: a file renamed or gone would otherwise pass unseen.
    let mut expected: Vec<&str> = refused.iter().map(|(f, _)| *f).collect();
    expected.sort_unstable();
    refusals_met.sort();
    assert_eq!(refusals_met, expected, "the refused files");
    // The figures of docs/LOG_FORMATS.md for python-can 4.6.1's sdist.
    let q = crate::util::quoted(
        "docs/LOG_FORMATS.md",
        "{} of them read as python-can reads them, {} frames",
    );
    assert_eq!(
        (read as f64, frames_read as f64),
        (q[0], q[1]),
        "files, frames"
    );
    let q = crate::util::quoted(
        "docs/LOG_FORMATS.md",
        "The other {} hold frames CAN does not have",
    );
    assert_eq!(refusals_met.len() as f64, q[0], "refused files");
}
