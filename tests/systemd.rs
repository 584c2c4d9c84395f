//! The shipped unit: systemd's own offline security rating and verifier.

use std::process::Command;

#[test]
fn unit_rates_at_most_1_5_and_verifies_clean() {
    let o = Command::new("systemd-analyze")
        .args(["security", "--offline=true", "systemd/sideslipd.service"])
        .output()
        .expect("systemd-analyze (tests/setup.sh installs systemd)");
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("Overall exposure level"))
        .unwrap_or_else(|| {
            panic!(
                "no rating in:\n{text}{}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
    let score: f64 = line
        .split(':')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("cannot read {line}"));
    eprintln!("{line}");
    assert!(score <= 1.5, "{line}");
    // verify wants ExecStart and WorkingDirectory to exist: point them at this build.
    let dir = tempfile::tempdir().unwrap();
    let unit = std::fs::read_to_string("systemd/sideslipd.service")
        .unwrap()
        .replace("/usr/local/bin/sideslipd", env!("CARGO_BIN_EXE_sideslipd"))
        .replace("/usr/local/share/sideslip", env!("CARGO_MANIFEST_DIR"));
    let path = dir.path().join("sideslipd.service");
    std::fs::write(&path, unit).unwrap();
    let o = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .unwrap();
    let out = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        o.status.success() && out.trim().is_empty(),
        "systemd-analyze verify:\n{out}"
    );
}
