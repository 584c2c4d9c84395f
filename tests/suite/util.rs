//! What the suite's tests share, in the style of ripgrep's tests/util.rs: running our
//! binaries and Python scripts with every output printed on failure, the cache that
//! tests/setup.sh fills, and the check that what a test needs from it is there.
//!
//! A test that needs tests/setup.sh's tools calls [`ready`] first: without them it
//! prints `skipped: run tests/setup.sh (...)` on its own line and passes, so a plain
//! `cargo test` on a fresh clone is green; with `SIDESLIP_REQUIRE_SETUP=1` (set by
//! tests/run.sh, so CI) a missing tool fails the test instead.

#![allow(dead_code)] // each test module uses a part

use std::collections::HashMap;
use std::ffi::{OsStr, OsString};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;

/// The crate root: tests run there, and every path in them is relative to it.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Where tests/setup.sh caches what it downloads (`$SIDESLIP_CACHE`, else
/// ~/.cache/sideslip).
pub fn cache() -> PathBuf {
    match std::env::var_os("SIDESLIP_CACHE") {
        Some(d) => PathBuf::from(d),
        None => {
            PathBuf::from(std::env::var_os("HOME").expect("HOME is set")).join(".cache/sideslip")
        }
    }
}

/// The unpacked opendbc 0.3.1 wheel (with its generated DBC files).
pub fn opendbc() -> PathBuf {
    cache().join("opendbc-0.3.1")
}

/// The DBC file tests/setup.sh installed for `name` (plain or generated).
pub fn installed(name: &str) -> PathBuf {
    let plain = opendbc().join("opendbc/dbc").join(format!("{name}.dbc"));
    if plain.is_file() {
        plain
    } else {
        opendbc().join("generated").join(format!("{name}.dbc"))
    }
}

/// Something a test needs that tests/setup.sh installs.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum Need {
    /// Python cantools.
    Cantools,
    /// python-can.
    PythonCan,
    /// asammdf.
    Asammdf,
    /// opendbc's wheel and generated DBC files in the cache.
    Opendbc,
    /// opendbc's Python side (its CANPacker: pycapnp and numpy).
    OpendbcPython,
    /// numpy (data/race-car/bus/to_candump.py).
    Numpy,
    /// python-can 4.6.1's own test logs in the cache.
    PythonCanLogs,
    /// systemd-analyze.
    SystemdAnalyze,
    /// The gateway packages of this version (packaging/build.sh, run by tests/run.sh).
    Packages,
    /// lintian (packaging/toolchain.sh).
    Lintian,
    /// qemu-user for arm64 and armhf, and the armhf C library (packaging/toolchain.sh).
    QemuUser,
    /// Root, with dpkg and systemctl: a package installed on this host (CI runs as root).
    Root,
}

impl Need {
    fn present(self) -> bool {
        match self {
            Need::Cantools => python_imports("cantools"),
            Need::PythonCan => python_imports("can"),
            Need::Asammdf => python_imports("asammdf"),
            Need::Opendbc => opendbc().join(".complete").is_file(),
            Need::OpendbcPython => {
                Need::Opendbc.present() && python_imports("capnp") && python_imports("numpy")
            }
            Need::Numpy => python_imports("numpy"),
            Need::PythonCanLogs => cache().join("python-can-4.6.1/.complete").is_file(),
            Need::SystemdAnalyze => runs("systemd-analyze"),
            Need::Packages => {
                let v = env!("CARGO_PKG_VERSION");
                ["amd64", "arm64", "armhf"]
                    .iter()
                    .map(|a| format!("target/debian/sideslip_{v}-1_{a}.deb"))
                    .chain([format!(
                        "target/dist/sideslip-{v}-aarch64-linux-musl.tar.xz"
                    )])
                    .all(|p| root().join(p).is_file())
            }
            Need::Lintian => runs("lintian"),
            Need::Root => {
                // SAFETY: geteuid has no preconditions and cannot fail.
                let root = unsafe { libc::geteuid() } == 0;
                root && runs("dpkg") && runs("systemctl")
            }
            Need::QemuUser => {
                runs("qemu-aarch64-static")
                    && runs("qemu-arm-static")
                    && Path::new("/usr/arm-linux-gnueabihf/lib/ld-linux-armhf.so.3").exists()
            }
        }
    }
}

/// `program --version` runs and succeeds.
fn runs(program: &str) -> bool {
    Command::new(program)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A command for the Python of tests/setup.sh's virtual environment (the cache's
/// `venv/`, where the independent checks are installed), else `python3` on PATH.
pub fn python3() -> Command {
    let venv = cache().join("venv/bin/python3");
    Command::new(if venv.is_file() {
        venv.into_os_string()
    } else {
        "python3".into()
    })
}

fn python_imports(module: &str) -> bool {
    static SEEN: Mutex<Option<HashMap<String, bool>>> = Mutex::new(None);
    let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
    *seen
        .get_or_insert_with(HashMap::new)
        .entry(module.to_owned())
        .or_insert_with(|| {
            python3()
                .args(["-c", &format!("import {module}")])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        })
}

/// True when tests/setup.sh's `needs` are all here. Otherwise: with
/// `SIDESLIP_REQUIRE_SETUP=1` the test fails naming them; without, it prints
/// `skipped: run tests/setup.sh` and the caller returns.
pub fn ready(test: &str, needs: &[Need]) -> bool {
    let missing: Vec<Need> = needs.iter().copied().filter(|n| !n.present()).collect();
    if missing.is_empty() {
        return true;
    }
    assert!(
        std::env::var_os("SIDESLIP_REQUIRE_SETUP").is_none_or(|v| v != "1"),
        "{test}: missing {missing:?}, which tests/setup.sh installs (SIDESLIP_REQUIRE_SETUP=1 makes this a failure)"
    );
    // Straight to stderr, past the test harness's capture, so the skip shows in the run.
    let _ = writeln!(
        std::io::stderr(),
        "\nskipped: run tests/setup.sh ({test} needs {missing:?})"
    );
    false
}

/// Returns from the test unless tests/setup.sh's tools are here (see [`ready`]).
#[macro_export]
macro_rules! require {
    ($($need:ident),+) => {
        if !$crate::util::ready(module_path!(), &[$($crate::util::Need::$need),+]) {
            return;
        }
    };
}

/// A finished command: its output and how it was called, printed whole on any failed
/// check.
pub struct Run {
    what: String,
    /// What it printed and how it ended.
    pub out: Output,
}

impl Run {
    /// Standard output, lossily.
    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.out.stdout).into_owned()
    }

    /// Standard error, lossily.
    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.out.stderr).into_owned()
    }

    /// Both, stdout first.
    pub fn text(&self) -> String {
        format!("{}{}", self.stdout(), self.stderr())
    }

    fn report(&self) -> String {
        format!(
            "{}\nexit: {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.what,
            self.out.status.code(),
            self.stdout(),
            self.stderr()
        )
    }

    /// Asserts exit status 0; returns self.
    pub fn ok(self) -> Run {
        assert!(self.out.status.success(), "failed:\n{}", self.report());
        self
    }

    /// Asserts the exit code; returns self.
    pub fn code(self, code: i32) -> Run {
        assert_eq!(
            self.out.status.code(),
            Some(code),
            "wrong exit code:\n{}",
            self.report()
        );
        self
    }

    /// Asserts that stderr holds `want`; returns self.
    pub fn stderr_has(self, want: &str) -> Run {
        assert!(
            self.stderr().contains(want),
            "no `{want}` in stderr:\n{}",
            self.report()
        );
        self
    }

    /// Asserts that stdout holds `want`; returns self.
    pub fn stdout_has(self, want: &str) -> Run {
        assert!(
            self.stdout().contains(want),
            "no `{want}` in stdout:\n{}",
            self.report()
        );
        self
    }
}

/// Runs `cmd` to its end.
pub fn run(mut cmd: Command) -> Run {
    let what = format!("{cmd:?}");
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    Run { what, out }
}

/// One of our binaries (`sideslip`, `sideslip-sim`, `sideslipd`), ready for args.
pub fn bin(name: &str) -> Command {
    let path = match name {
        "sideslip" => env!("CARGO_BIN_EXE_sideslip"),
        "sideslip-sim" => env!("CARGO_BIN_EXE_sideslip-sim"),
        "sideslipd" => env!("CARGO_BIN_EXE_sideslipd"),
        other => panic!("no binary {other}"),
    };
    Command::new(path)
}

/// `sideslip ARGS`, run to its end.
pub fn sideslip<S: AsRef<OsStr>>(args: &[S]) -> Run {
    let mut c = bin("sideslip");
    c.args(args);
    run(c)
}

/// `sideslip-sim ARGS`, run to its end.
pub fn sim<S: AsRef<OsStr>>(args: &[S]) -> Run {
    let mut c = bin("sideslip-sim");
    c.args(args);
    run(c)
}

/// `sideslipd ARGS`, run to its end.
pub fn daemon<S: AsRef<OsStr>>(args: &[S]) -> Run {
    let mut c = bin("sideslipd");
    c.args(args);
    run(c)
}

/// `python3 SCRIPT ARGS` (script relative to the crate root) with `env`; its stdout,
/// after asserting it succeeded.
pub fn python<S: AsRef<OsStr>>(script: &str, args: &[S], env: &[(&str, OsString)]) -> String {
    let mut c = python3();
    c.arg(root().join(script)).args(args).env("TZ", "UTC");
    for (k, v) in env {
        c.env(k, v);
    }
    run(c).ok().stdout()
}

/// The numbers a doc quotes where `pattern` matches: each `{}` in it stands for one
/// number (digits, `,` thousands separators, `.`, a leading `-` or `−`), the rest is
/// literal text. The first match in `doc` (relative to the crate root) counts; a doc
/// without one fails the test, so a figure a test holds cannot silently leave its doc.
pub fn quoted(doc: &str, pattern: &str) -> Vec<f64> {
    // Line breaks and indentation are layout, not text: every run of white space is one.
    let squash = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let text =
        squash(&std::fs::read_to_string(root().join(doc)).unwrap_or_else(|e| panic!("{doc}: {e}")));
    let pattern = squash(pattern);
    let pieces: Vec<&str> = pattern.split("{}").collect();
    let number = |s: &str| -> Option<(f64, usize)> {
        let len: usize = s
            .char_indices()
            .take_while(|&(i, c)| {
                c.is_ascii_digit() || c == ',' || c == '.' || (i == 0 && (c == '-' || c == '−'))
            })
            .map(|(_, c)| c.len_utf8())
            .sum();
        let t = s[..len].trim_end_matches(['.', ',']);
        let v = t.replace(',', "").replace('−', "-").parse().ok()?;
        Some((v, t.len()))
    };
    let mut from = 0;
    while let Some(at) = text[from..].find(pieces[0]) {
        let start = from + at;
        let mut i = start + pieces[0].len();
        let mut values = Vec::new();
        let matched = pieces[1..].iter().all(|lit| {
            let Some((v, n)) = number(&text[i..]) else {
                return false;
            };
            values.push(v);
            i += n;
            if text[i..].starts_with(lit) {
                i += lit.len();
                true
            } else {
                false
            }
        });
        if matched {
            return values;
        }
        // Past this match's first character (a pattern may start with a number).
        from = start + text[start..].chars().next().map_or(1, char::len_utf8);
    }
    panic!("{doc} quotes nothing like `{pattern}`")
}

#[test]
fn quoted_finds_the_numbers_of_a_pattern() {
    let dir = tempfile::tempdir().unwrap();
    let doc = dir.path().join("d.md");
    std::fs::write(
        &doc,
        "x → 1 files; read 13 files / 1,533\nframes, and −0.25°.",
    )
    .unwrap();
    let doc = doc.to_str().unwrap();
    assert_eq!(quoted(doc, "read {} files / {} frames"), [13.0, 1533.0]);
    assert_eq!(quoted(doc, "and {}°"), [-0.25]);
    assert_eq!(quoted(doc, "{} files /"), [13.0]);
    let missing = std::panic::catch_unwind(|| quoted(doc, "{} cars"));
    assert!(missing.is_err());
}

/// Car-profile text `text` with `grip_message = "NAME"` as its first key, whatever
/// `grip_message` line it had (commented out or not) dropped.
pub fn with_grip_message(text: &str, name: &str) -> String {
    let rest: String = text
        .lines()
        .filter(|l| !l.contains("grip_message"))
        .map(|l| format!("{l}\n"))
        .collect();
    format!("grip_message = {name:?}\n{rest}")
}
