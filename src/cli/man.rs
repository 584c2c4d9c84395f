//! The man pages, made from the clap types by clap_mangen (so they cannot drift from
//! `--help`): `sideslip(1)` with a page per subcommand (`sideslip-eval(1)`, …, as git
//! does it), `sideslip-sim(1)` and `sideslipd(8)`. `sideslip man --out DIR` writes them;
//! packaging/build.sh runs it at package build time.

use std::path::{Path, PathBuf};

use clap::CommandFactory;

/// The source line every page carries: the package and its version.
const SOURCE: &str = concat!("sideslip ", env!("CARGO_PKG_VERSION"));

/// Writes every page into `dir` (made if missing); returns their paths, sorted.
pub fn write_pages(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    let mut sideslip = super::sideslip::Args::command().name("sideslip");
    // Built first, so each subcommand's synopsis reads `sideslip eval [OPTIONS]`.
    sideslip.build();
    // (clap's implicit `help` subcommand is `--help`: no page.)
    for sub in sideslip
        .get_subcommands()
        .filter(|s| !s.is_hide_set() && s.get_name() != "help")
    {
        let page = sub
            .clone()
            .display_name(format!("sideslip-{}", sub.get_name()));
        written.push(page_to(dir, page, "1", "User Commands")?);
    }
    written.push(page_to(dir, sideslip, "1", "User Commands")?);
    let sim = super::sim::Args::command().name("sideslip-sim");
    written.push(page_to(dir, sim, "1", "User Commands")?);
    let daemon = super::sideslipd::Args::command().name("sideslipd");
    written.push(page_to(dir, daemon, "8", "System Administration")?);
    written.sort();
    Ok(written)
}

fn page_to(
    dir: &Path,
    cmd: clap::Command,
    section: &str,
    manual: &str,
) -> std::io::Result<PathBuf> {
    clap_mangen::Man::new(cmd)
        .section(section)
        .source(SOURCE)
        .manual(manual)
        .generate_to(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_binary_and_subcommand_gets_a_page_with_its_options() {
        let dir = tempfile::tempdir().unwrap();
        let pages = write_pages(dir.path()).unwrap();
        let names: Vec<String> = pages
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        for want in [
            "sideslip.1",
            "sideslip-eval.1",
            "sideslip-sim.1",
            "sideslipd.8",
        ] {
            assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
        }
        assert!(!names.iter().any(|n| n == "sideslip-help.1"), "{names:?}");
        let daemon = std::fs::read_to_string(dir.path().join("sideslipd.8")).unwrap();
        assert!(daemon.starts_with(".ie"), "troff: {daemon:.80}");
        assert!(daemon.contains(".TH sideslipd 8"), "{daemon:.300}");
        assert!(daemon.contains("check\\-config"), "the daemon's options");
        assert!(daemon.contains("SIGHUP"), "the daemon's signals");
        let eval = std::fs::read_to_string(dir.path().join("sideslip-eval.1")).unwrap();
        assert!(eval.contains("generalization"), "eval's options");
    }
}
