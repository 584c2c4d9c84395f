//! The gateway packages (packaging/build.sh, run by tests/run.sh before this suite): the
//! three Debian packages and the static arm64 tree, read with Debian's own tools
//! (dpkg-deb, lintian, readelf) and run under qemu-user; the arm64 package booted on an
//! emulated ARM board is tests/vm/main.rs's.

use crate::util::{bin, root, run};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const ARCHES: [&str; 3] = ["amd64", "arm64", "armhf"];

/// readelf's "Machine:" of each architecture's binaries.
fn machine(arch: &str) -> &'static str {
    match arch {
        "amd64" => "Advanced Micro Devices X86-64",
        "arm64" => "AArch64",
        "armhf" => "ARM",
        _ => unreachable!("{arch}"),
    }
}

fn deb(arch: &str) -> PathBuf {
    let v = env!("CARGO_PKG_VERSION");
    root().join(format!("target/debian/sideslip_{v}-1_{arch}.deb"))
}

fn static_tree() -> PathBuf {
    let v = env!("CARGO_PKG_VERSION");
    root().join(format!(
        "target/dist/sideslip-{v}-aarch64-linux-musl.tar.xz"
    ))
}

fn tool(program: &str, args: &[&str], path: &Path) -> String {
    let mut c = Command::new(program);
    c.args(args).arg(path);
    run(c).ok().stdout()
}

fn field(deb: &Path, name: &str) -> String {
    let mut c = Command::new("dpkg-deb");
    c.arg("-f").arg(deb).arg(name);
    run(c).ok().stdout().trim().to_owned()
}

/// The package's files, unpacked as dpkg would install them.
fn unpacked(deb: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut c = Command::new("dpkg-deb");
    c.arg("-x").arg(deb).arg(dir.path());
    run(c).ok();
    dir
}

/// Every file under `dir`, relative to it, with its bytes.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(base: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().to_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// The conffile with its /usr/share/sideslip paths moved into the unpacked tree `at`.
fn conffile_at(at: &Path) -> PathBuf {
    let text = std::fs::read_to_string(at.join("etc/sideslip/sideslipd.toml")).unwrap();
    let share = at.join("usr/share/sideslip/");
    let moved = at.join("etc/sideslip/moved.toml");
    std::fs::write(
        &moved,
        text.replace("/usr/share/sideslip/", share.to_str().unwrap()),
    )
    .unwrap();
    moved
}

/// The newest GLIBC_x.y symbol version a binary needs, as (x, y).
fn newest_glibc(binary: &Path) -> (u32, u32) {
    let syms = tool("readelf", &["-W", "--dyn-syms"], binary);
    syms.split("GLIBC_")
        .skip(1)
        .filter_map(|s| {
            let v: String = s
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == '.')
                .collect();
            let mut it = v.split('.').map(|n| n.parse::<u32>().ok());
            Some((it.next()??, it.next().flatten().unwrap_or(0)))
        })
        .max()
        .unwrap_or_else(|| panic!("{}: no GLIBC_ symbol versions", binary.display()))
}

fn assert_machine(binary: &Path, arch: &str) {
    let header = tool("readelf", &["-h"], binary);
    let m = header
        .lines()
        .find_map(|l| l.trim().strip_prefix("Machine:"))
        .unwrap_or_else(|| panic!("{}: no Machine in readelf -h", binary.display()));
    assert_eq!(m.trim(), machine(arch), "{}", binary.display());
    let sections = tool("readelf", &["-S", "-W"], binary);
    assert!(
        !sections.contains(".debug_info"),
        "{}: not stripped",
        binary.display()
    );
}

#[test]
fn each_package_holds_the_binaries_the_data_and_the_unit() {
    require!(Packages);
    for arch in ARCHES {
        let deb = deb(arch);
        assert_eq!(field(&deb, "Package"), "sideslip");
        assert_eq!(field(&deb, "Architecture"), arch);
        assert_eq!(
            field(&deb, "Version"),
            format!("{}-1", env!("CARGO_PKG_VERSION"))
        );
        assert_eq!(field(&deb, "Recommends"), "can-utils");
        let tree = unpacked(&deb);
        let t = tree.path();
        let got = files(t);
        for b in ["sideslipd", "sideslip", "sideslip-sim"] {
            let p = t.join("usr/bin").join(b);
            let mode =
                std::os::unix::fs::PermissionsExt::mode(&p.metadata().unwrap().permissions());
            assert_eq!(mode & 0o777, 0o755, "{arch}: {b}");
            assert_machine(&p, arch);
            // Depends states the newest glibc any binary needs, or more.
            let (x, y) = newest_glibc(&p);
            let depends = field(&deb, "Depends");
            let stated = depends
                .split("libc6 (>= ")
                .nth(1)
                .and_then(|s| s.split(')').next())
                .unwrap_or_else(|| panic!("{arch}: Depends {depends} states no libc6 version"));
            let mut it = stated.split('.').map(|n| n.parse::<u32>().unwrap());
            let stated = (it.next().unwrap(), it.next().unwrap());
            assert!(
                stated >= (x, y),
                "{arch}: {b} needs GLIBC_{x}.{y}, Depends says {depends}"
            );
        }
        // The DBCs, models and car profiles: the source tree's, byte for byte, nothing more.
        let share: BTreeMap<_, _> = got
            .iter()
            .filter_map(|(p, b)| Some((p.strip_prefix("usr/share/sideslip").ok()?.to_owned(), b)))
            .collect();
        let mut want = BTreeMap::new();
        for d in ["dbc", "models", "config"] {
            for (p, b) in files(&root().join(d)) {
                want.insert(Path::new(d).join(p), b);
            }
        }
        assert_eq!(
            share.keys().collect::<Vec<_>>(),
            want.keys().collect::<Vec<_>>(),
            "{arch}: /usr/share/sideslip"
        );
        for (p, b) in &want {
            assert!(
                share[p] == b,
                "{arch}: /usr/share/sideslip/{} differs",
                p.display()
            );
        }
        let same = |packaged: &str, source: &str| {
            assert!(
                got[Path::new(packaged)] == std::fs::read(root().join(source)).unwrap(),
                "{arch}: {packaged} is not {source}"
            );
        };
        same(
            "usr/lib/systemd/system/sideslipd.service",
            "systemd/sideslipd.service",
        );
        same(
            "usr/share/doc/sideslip/examples/80-can0.network",
            "systemd/80-can0.network.example",
        );
        same(
            "usr/share/doc/sideslip/examples/sideslipd-metrics.conf",
            "systemd/sideslipd-metrics.conf",
        );
        // Installed, never enabled: no wants/ link in the package and no maintainer
        // script that enables or starts it (re-enabling what the user had enabled, on
        // upgrade, is deb-systemd-helper's was-enabled branch).
        assert!(!got.keys().any(|p| p.starts_with("etc/systemd")), "{arch}");
        let control = tempfile::tempdir().unwrap();
        let mut c = Command::new("dpkg-deb");
        c.arg("-e").arg(&deb).arg(control.path());
        run(c).ok();
        let conffiles = std::fs::read_to_string(control.path().join("conffiles")).unwrap();
        assert_eq!(conffiles.trim(), "/etc/sideslip/sideslipd.toml", "{arch}");
        let postinst = std::fs::read_to_string(control.path().join("postinst")).unwrap();
        for risky in [
            "systemctl enable",
            "systemctl start",
            "deb-systemd-invoke start",
            "systemctl restart",
        ] {
            assert!(
                !postinst.contains(risky),
                "{arch}: postinst runs {risky}:\n{postinst}"
            );
        }
        assert_eq!(
            postinst.matches("deb-systemd-helper enable").count(),
            postinst.matches("was-enabled").count(),
            "{arch}: postinst enables the unit other than where it was enabled:\n{postinst}"
        );
    }
}

/// Each package installs the man pages `sideslip man` writes from this build's clap
/// definitions, gzipped: sideslipd(8), sideslip(1) and a page per subcommand,
/// sideslip-sim(1). (`man sideslipd` on the installed package: tests/vm/main.rs.)
#[test]
fn each_package_installs_the_man_pages_of_its_clap_definitions() {
    require!(Packages);
    let pages = tempfile::tempdir().unwrap();
    let mut c = bin("sideslip");
    c.arg("man").arg("--out").arg(pages.path());
    run(c).ok();
    let want = files(pages.path());
    for page in [
        "sideslipd.8",
        "sideslip.1",
        "sideslip-sim.1",
        "sideslip-eval.1",
    ] {
        assert!(
            want.contains_key(Path::new(page)),
            "sideslip man wrote no {page}"
        );
    }
    for arch in ARCHES {
        let tree = unpacked(&deb(arch));
        let got: BTreeMap<PathBuf, Vec<u8>> = files(tree.path())
            .into_iter()
            .filter(|(p, _)| p.starts_with("usr/share/man"))
            .collect();
        assert_eq!(got.len(), want.len(), "{arch}: {:?}", got.keys());
        for (name, text) in &want {
            let section = name.extension().unwrap().to_str().unwrap();
            let at = Path::new("usr/share/man")
                .join(format!("man{section}"))
                .join(format!("{}.gz", name.display()));
            let gz = got
                .get(&at)
                .unwrap_or_else(|| panic!("{arch}: no {}", at.display()));
            let mut page = Vec::new();
            std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&gz[..]), &mut page)
                .unwrap();
            assert!(
                &page == text,
                "{arch}: {} is not this build's page",
                at.display()
            );
        }
    }
}

#[test]
fn the_conffile_is_the_bench_config_on_can0_with_the_packaged_paths() {
    require!(Packages);
    let tree = unpacked(&deb("amd64"));
    let packaged = std::fs::read(tree.path().join("etc/sideslip/sideslipd.toml")).unwrap();
    for arch in ["arm64", "armhf"] {
        let other = unpacked(&deb(arch));
        assert!(
            std::fs::read(other.path().join("etc/sideslip/sideslipd.toml")).unwrap() == packaged,
            "{arch}: another conffile"
        );
    }
    // Read as TOML: the bench config's values, with interface can0, each relative
    // path resolved against config/ into /usr/share/sideslip, and the state file in the
    // unit's StateDirectory.
    let conf: toml::Value = toml::from_slice(&packaged).unwrap();
    let mut bench: toml::Value =
        toml::from_str(&std::fs::read_to_string(root().join("config/sideslipd.toml")).unwrap())
            .unwrap();
    let t = bench.as_table_mut().unwrap();
    t.insert("interface".into(), "can0".into());
    assert!(
        !t.contains_key("state_file"),
        "the bench config keeps no state"
    );
    t.insert("state_file".into(), "/var/lib/sideslip/state.json".into());
    let absolute = |v: &toml::Value| -> toml::Value {
        let rel = v.as_str().unwrap().strip_prefix("../").unwrap();
        format!("/usr/share/sideslip/{rel}").into()
    };
    for key in ["dbc", "model"] {
        let v = t[key].clone();
        let moved = match v {
            toml::Value::Array(a) => toml::Value::Array(a.iter().map(absolute).collect()),
            v => absolute(&v),
        };
        t.insert(key.into(), moved);
    }
    assert_eq!(conf, bench);
    // And every file it names is in the package: the daemon's own check passes.
    let check = |config: &Path| {
        let mut c = bin("sideslipd");
        c.arg("--check-config").arg(config);
        run(c).ok().stdout_has("interface can0");
    };
    check(&conffile_at(tree.path()));
    // A packaged car profile made the config as docs/sideslipd.md says (its relative
    // paths made absolute) passes too.
    let share = tree.path().join("usr/share/sideslip");
    // (Not the race car's: it has no bus, only a measurement file.)
    for car in ["hyundai-egmp", "vw-meb", "toyota-tss2"] {
        let profile = share.join("config/cars").join(car).join("profile.toml");
        let text = std::fs::read_to_string(&profile).unwrap();
        assert!(text.contains("\"../../../"), "{car}: no ../../../ path");
        let made = tree.path().join(format!("etc/sideslip/{car}.toml"));
        let absolute = format!("\"{}/", share.display());
        std::fs::write(&made, text.replace("\"../../../", &absolute)).unwrap();
        check(&made);
    }
}

#[test]
fn lintian_passes_with_each_remaining_tag_explained() {
    require!(Packages, Lintian);
    for arch in ARCHES {
        // The overrides ship in the package (/usr/share/lintian/overrides/sideslip); an
        // override no longer needed is itself a tag (unused-override, info), so fails.
        let mut c = Command::new("lintian");
        c.args([
            "--fail-on",
            "error,warning,info",
            "--display-level",
            ">=info",
        ])
        .arg(deb(arch));
        run(c).ok();
    }
}

#[test]
fn the_static_arm64_build_is_static_and_runs() {
    require!(Packages, QemuUser);
    let dir = tempfile::tempdir().unwrap();
    let mut c = Command::new("tar");
    c.arg("-C").arg(dir.path()).arg("-xJf").arg(static_tree());
    run(c).ok();
    let arm64 = unpacked(&deb("arm64"));
    assert_eq!(
        files(dir.path()).keys().collect::<Vec<_>>(),
        files(arm64.path()).keys().collect::<Vec<_>>(),
        "the static tree and the arm64 package hold other files"
    );
    for b in ["sideslipd", "sideslip", "sideslip-sim"] {
        let p = dir.path().join("usr/bin").join(b);
        assert_machine(&p, "arm64");
        let segments = tool("readelf", &["-l", "-W"], &p);
        assert!(
            !segments.contains("INTERP"),
            "{b}: has a program interpreter"
        );
        let dynamic = tool("readelf", &["-d"], &p);
        assert!(
            !dynamic.contains("NEEDED"),
            "{b}: needs shared libraries:\n{dynamic}"
        );
    }
    // Run on an (emulated) arm64 CPU with no arm64 libraries at all.
    let moved = conffile_at(dir.path());
    let mut c = Command::new("qemu-aarch64-static");
    c.arg(dir.path().join("usr/bin/sideslipd"))
        .arg("--check-config")
        .arg(&moved);
    run(c).ok().stdout_has("interface can0");
}

/// The static tree unpacked as a root would unpack it at / (`tar -C / -xJf`, no
/// --no-overwrite-dir): into an empty root of mode 0755, every folder it makes or
/// touches, the root among them, is 0755 afterwards.
#[test]
fn the_static_tree_unpacks_without_changing_a_folders_mode() {
    require!(Packages);
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut c = Command::new("tar");
    c.arg("-C").arg(dir.path()).arg("-xJf").arg(static_tree());
    run(c).ok();
    fn walk(d: &Path, bad: &mut Vec<String>) {
        let mode = d.metadata().unwrap().permissions().mode() & 0o7777;
        if mode != 0o755 {
            bad.push(format!("{} {mode:o}", d.display()));
        }
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() && !p.is_symlink() {
                walk(&p, bad);
            }
        }
    }
    let mut bad = Vec::new();
    walk(dir.path(), &mut bad);
    assert!(bad.is_empty(), "folders not 0755 after unpacking: {bad:?}");
}

/// `a` and `b` the same JSON but for the "model" paths, numbers within `rel` of each
/// other (relative, for |x| > 1): the maximum difference and how many differ.
fn json_close(a: &serde_json::Value, b: &serde_json::Value, at: &str, rel: f64) -> (f64, usize) {
    use serde_json::Value as V;
    match (a, b) {
        (V::Object(x), V::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}"
            );
            x.iter()
                .filter(|(k, _)| k.as_str() != "model")
                .map(|(k, v)| json_close(v, &y[k], &format!("{at}.{k}"), rel))
                .fold((0.0, 0), |s, d| (s.0.max(d.0), s.1 + d.1))
        }
        (V::Array(x), V::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            x.iter()
                .zip(y)
                .enumerate()
                .map(|(i, (p, q))| json_close(p, q, &format!("{at}[{i}]"), rel))
                .fold((0.0, 0), |s, d| (s.0.max(d.0), s.1 + d.1))
        }
        (V::Number(x), V::Number(y)) if x.is_f64() || y.is_f64() => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let d = (x - y).abs();
            assert!(d <= rel * x.abs().max(1.0), "{at}: x86 {x}, other {y}");
            (d, usize::from(d > 0.0))
        }
        _ => {
            assert_eq!(a, b, "{at}");
            (0.0, 0)
        }
    }
}

#[test]
fn the_armhf_package_evaluates_the_paper_maneuvers_as_x86_does() {
    require!(Packages, QemuUser);
    let tree = unpacked(&deb("armhf"));
    let plots = tempfile::tempdir().unwrap();
    let eval = |mut c: Command, model: &Path| -> serde_json::Value {
        c.args(["eval", "--paper", "--json", "--model"])
            .arg(model)
            .arg("--plots")
            .arg(plots.path());
        serde_json::from_str(&run(c).ok().stdout()).unwrap()
    };
    let x86 = eval(bin("sideslip"), &root().join("models/default.json"));
    // armhf code on an emulated ARMv7 CPU, with Debian's armhf C library (the cross
    // toolchain's, /usr/arm-linux-gnueabihf).
    let mut c = Command::new("qemu-arm-static");
    c.args(["-L", "/usr/arm-linux-gnueabihf"])
        .arg(tree.path().join("usr/bin/sideslip"));
    let armhf = eval(
        c,
        &tree.path().join("usr/share/sideslip/models/default.json"),
    );
    // The simulation and the estimate are the same code and the same IEEE arithmetic;
    // libm's last bits may differ (sin, tanh, exp). Measured: 465 of 2,982 numbers
    // differ, by 1.8e-15 at most.
    let (max, differing) = json_close(&x86, &armhf, "", 1e-12);
    eprintln!("armhf eval --paper against x86: {differing} numbers differ, by {max:e} at most");
}

/// A `dpkg` call on the host.
fn dpkg(args: &[&str]) {
    let mut c = Command::new("dpkg");
    c.args(args);
    run(c).ok();
}

fn enabled_state() -> String {
    let o = Command::new("systemctl")
        .args(["is-enabled", "sideslipd.service"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).trim().to_owned()
}

/// Purges the package when the test ends, passed or not.
struct Purge;
impl Drop for Purge {
    fn drop(&mut self) {
        let _ = Command::new("dpkg").args(["--purge", "sideslip"]).output();
    }
}

/// The amd64 package as a later version, `revision` in place of the Debian revision
/// (unpacked with its control files and built again by dpkg-deb: the same files and
/// maintainer scripts, a higher version), so that dpkg takes its upgrade path.
fn later_version(dir: &Path, revision: u32) -> PathBuf {
    let tree = dir.join("tree");
    let mut c = Command::new("dpkg-deb");
    c.arg("-R").arg(deb("amd64")).arg(&tree);
    run(c).ok();
    let control = tree.join("DEBIAN/control");
    let v = env!("CARGO_PKG_VERSION");
    let text = std::fs::read_to_string(&control).unwrap();
    assert!(text.contains(&format!("\nVersion: {v}-1\n")), "{text}");
    std::fs::write(
        &control,
        text.replace(
            &format!("\nVersion: {v}-1\n"),
            &format!("\nVersion: {v}-{revision}\n"),
        ),
    )
    .unwrap();
    let out = dir.join(format!("sideslip_{v}-{revision}_amd64.deb"));
    let mut c = Command::new("dpkg-deb");
    c.args(["--root-owner-group", "-b"]).arg(&tree).arg(&out);
    run(c).ok();
    out
}

fn installed_version() -> String {
    let o = Command::new("dpkg-query")
        .args(["-W", "-f=${Version}", "sideslip"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// What docs/sideslipd.md says of install, upgrade and uninstall, on this host with
/// dpkg and systemctl (offline: no systemd runs here): installed disabled, an upgrade
/// to a later version keeps the edited conffile and the enabled state, remove keeps
/// the conffile, purge removes it. The host must not have the package already: the
/// test purges it.
#[test]
fn install_upgrade_remove_and_purge_on_this_host() {
    require!(Packages, Root);
    let status = Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", "sideslip"])
        .output()
        .unwrap();
    assert!(
        !String::from_utf8_lossy(&status.stdout).contains("installed"),
        "the package sideslip is installed on this host; this test installs and purges it: remove it first"
    );
    let _purge = Purge;
    let v = env!("CARGO_PKG_VERSION");
    let later_dir = tempfile::tempdir().unwrap();
    let later = later_version(later_dir.path(), 2);
    let deb = deb("amd64");
    let deb = deb.to_str().unwrap();
    let conf = Path::new("/etc/sideslip/sideslipd.toml");
    dpkg(&["--install", deb]);
    let mut c = Command::new("/usr/bin/sideslipd");
    c.arg("--version");
    run(c).ok().stdout_has(env!("CARGO_PKG_VERSION"));
    assert_eq!(enabled_state(), "disabled", "installing enabled the unit");
    let mut text = std::fs::read_to_string(conf).unwrap();
    text.push_str("# edited on this gateway\n");
    std::fs::write(conf, &text).unwrap();
    let mut c = Command::new("systemctl");
    c.args(["enable", "sideslipd.service"]);
    run(c).ok();
    assert_eq!(installed_version(), format!("{v}-1"));
    dpkg(&["--install", later.to_str().unwrap()]);
    assert_eq!(installed_version(), format!("{v}-2"), "no upgrade");
    assert_eq!(
        std::fs::read_to_string(conf).unwrap(),
        text,
        "the upgrade replaced the edited conffile"
    );
    assert_eq!(
        enabled_state(),
        "enabled",
        "the upgrade lost the enabled state"
    );
    dpkg(&["--remove", "sideslip"]);
    assert!(
        !Path::new("/usr/bin/sideslipd").exists(),
        "remove left the daemon"
    );
    assert_eq!(
        std::fs::read_to_string(conf).unwrap(),
        text,
        "remove took the conffile"
    );
    dpkg(&["--purge", "sideslip"]);
    assert!(!conf.exists(), "purge left the conffile");
}
