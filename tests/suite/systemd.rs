//! The shipped unit, alone and with the metrics drop-in: systemd's own offline
//! security rating and verifier.

use std::path::Path;
use std::process::Command;

/// The unit (and, if asked, the metrics drop-in) in a unit folder of their own, with
/// ExecStart and WorkingDirectory pointed at this build (verify wants them to exist).
fn unit_dir(with_metrics: bool) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let unit = std::fs::read_to_string("systemd/sideslipd.service")
        .unwrap()
        .replace("/usr/bin/sideslipd", env!("CARGO_BIN_EXE_sideslipd"))
        .replace("/usr/share/sideslip", env!("CARGO_MANIFEST_DIR"));
    std::fs::write(dir.path().join("sideslipd.service"), unit).unwrap();
    if with_metrics {
        let d = dir.path().join("sideslipd.service.d");
        std::fs::create_dir(&d).unwrap();
        std::fs::copy("systemd/sideslipd-metrics.conf", d.join("metrics.conf")).unwrap();
    }
    dir
}

fn analyze(dir: &Path, args: &[&str]) -> (bool, String) {
    // The trailing colon keeps systemd's own unit path after ours.
    let o = Command::new("systemd-analyze")
        .args(args)
        .arg("sideslipd.service")
        .env("SYSTEMD_UNIT_PATH", format!("{}:", dir.display()))
        .output()
        .expect("systemd-analyze (tests/setup.sh installs systemd)");
    let out = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), out)
}

fn rating(dir: &Path) -> f64 {
    let (_, text) = analyze(dir, &["security", "--offline=true"]);
    let line = text
        .lines()
        .find(|l| l.contains("Overall exposure level"))
        .unwrap_or_else(|| panic!("no rating in:\n{text}"));
    eprintln!("{line}");
    line.split(':')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("cannot read {line}"))
}

fn assert_verifies_clean(dir: &Path) {
    let (ok, out) = analyze(dir, &["verify"]);
    assert!(
        ok && out.trim().is_empty(),
        "systemd-analyze verify:\n{out}"
    );
}

#[test]
fn unit_rates_0_9_safe_and_verifies_clean() {
    require!(SystemdAnalyze);
    let dir = unit_dir(false);
    let score = rating(dir.path());
    assert_eq!(
        score,
        crate::util::quoted("docs/sideslipd.md", "**{} SAFE**")[0],
        "docs/sideslipd.md quotes it"
    );
    assert_verifies_clean(dir.path());
}

#[test]
fn metrics_drop_in_opens_loopback_only_and_keeps_the_rating() {
    require!(SystemdAnalyze);
    let dir = unit_dir(true);
    let score = rating(dir.path());
    assert_eq!(
        score,
        crate::util::quoted("docs/sideslipd.md", "**{} OK**")[0],
        "docs/sideslipd.md quotes it with the metrics drop-in"
    );
    let (_, text) = analyze(dir.path(), &["security", "--offline=true"]);
    assert!(
        text.contains("allow list with only localhost entries"),
        "the drop-in did not apply:\n{text}"
    );
    assert_verifies_clean(dir.path());
}
