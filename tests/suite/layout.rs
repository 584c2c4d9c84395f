//! The house's shape: no import circle between the library's files, and the layout map in
//! docs/DESIGN.md names only paths that exist.
//!
//! Edges are read from `crate::`, `super::` and `self::` paths outside comments and test
//! modules; a path that names an item a `mod.rs` re-exports (`pub use child::Item`) is
//! followed to the child that defines it, so a module's facade is not a circle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Module path (`["logs", "blf", "read"]`) of each file under src/ (binaries excluded).
fn modules() -> BTreeMap<Vec<String>, PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(Path::new("src"), &mut files);
    let mut out = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix("src").unwrap();
        if rel.starts_with("bin") {
            continue;
        }
        let mut parts: Vec<String> = rel
            .with_extension("")
            .iter()
            .map(|s| s.to_string_lossy().into_owned())
            .collect();
        if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
            parts.pop();
        }
        out.insert(parts, f);
    }
    out
}

/// The code of a file: comment lines and `#[cfg(test)]` modules left out.
fn code(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = Vec::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]") {
            break;
        }
        if !t.starts_with("//") {
            lines.push(line.to_owned());
        }
    }
    lines
}

/// Every `a::b::c` path that starts with `crate`, `super` or `self`, split.
fn paths(line: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes: Vec<char> = line.chars().collect();
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut i = 0;
    while i < bytes.len() {
        if ident(bytes[i]) && (i == 0 || !ident(bytes[i - 1])) {
            let mut parts = Vec::new();
            let mut j = i;
            loop {
                let start = j;
                while j < bytes.len() && ident(bytes[j]) {
                    j += 1;
                }
                parts.push(bytes[start..j].iter().collect::<String>());
                if bytes.get(j) == Some(&':')
                    && bytes.get(j + 1) == Some(&':')
                    && bytes.get(j + 2).is_some_and(|&c| ident(c))
                {
                    j += 2;
                } else {
                    break;
                }
            }
            // `use x::{a, b}`: each braced name continues the path.
            let braced = bytes.get(j) == Some(&':') && bytes.get(j + 2) == Some(&'{');
            if ["crate", "super", "self"].contains(&parts[0].as_str()) {
                if braced {
                    let end = bytes[j + 3..].iter().position(|&c| c == '}');
                    let inner: String = bytes[j + 3..end.map_or(bytes.len(), |e| j + 3 + e)]
                        .iter()
                        .collect();
                    for name in inner.split(',') {
                        let mut p = parts.clone();
                        p.extend(name.trim().split("::").map(|s| s.trim().to_owned()));
                        out.push(p);
                    }
                } else {
                    out.push(parts);
                }
            }
            i = j.max(i + 1);
        } else {
            i += 1;
        }
    }
    out
}

/// `pub use child::{A, B}` of a module file: item name → the path it re-exports.
fn reexports(module: &[String], file: &Path) -> BTreeMap<String, Vec<String>> {
    let mut out = BTreeMap::new();
    for line in code(file) {
        let Some(rest) = line.trim().strip_prefix("pub use ") else {
            continue;
        };
        let rest = rest.trim_end_matches(';');
        let (head, names) = match rest.split_once("::{") {
            Some((h, n)) => (h.to_owned(), n.trim_end_matches('}').to_owned()),
            None => match rest.rsplit_once("::") {
                Some((h, n)) => (h.to_owned(), n.to_owned()),
                None => continue,
            },
        };
        for name in names.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            let mut full: Vec<String> = if let Some(abs) = head.strip_prefix("crate::") {
                abs.split("::").map(str::to_owned).collect()
            } else {
                let mut m = module.to_vec();
                m.extend(head.split("::").map(str::to_owned));
                m
            };
            full.push(name.to_owned());
            out.insert(name.to_owned(), full);
        }
    }
    out
}

/// The file an absolute path lands in: its longest module prefix, through re-exports.
fn resolve(
    path: &[String],
    mods: &BTreeMap<Vec<String>, PathBuf>,
    reexp: &BTreeMap<Vec<String>, BTreeMap<String, Vec<String>>>,
    depth: usize,
) -> Option<Vec<String>> {
    let n = (0..=path.len())
        .rev()
        .find(|&n| mods.contains_key(&path[..n]))?;
    let module = path[..n].to_vec();
    if depth < 8
        && let Some(next) = path.get(n)
        && let Some(target) = reexp.get(&module).and_then(|r| r.get(next))
        && target.len() > module.len()
    {
        let mut t = target.clone();
        t.extend_from_slice(&path[n + 1..]);
        return resolve(&t, mods, reexp, depth + 1).or(Some(module));
    }
    Some(module)
}

fn graph() -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mods = modules();
    let reexp: BTreeMap<_, _> = mods
        .iter()
        .map(|(m, f)| (m.clone(), reexports(m, f)))
        .collect();
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (m, f) in &mods {
        // `self` is the file's own module; each `super` goes up one from it.
        let here: Vec<String> = m.clone();
        let set = edges.entry(m.clone()).or_default();
        for line in code(f) {
            if line.trim_start().starts_with("pub mod ") || line.trim_start().starts_with("mod ") {
                continue;
            }
            for p in paths(&line) {
                let mut abs: Vec<String> = match p[0].as_str() {
                    "crate" => Vec::new(),
                    "self" => here.clone(),
                    _ => {
                        let mut base = here.clone();
                        let mut k = 0;
                        while p.get(k).is_some_and(|s| s == "super") {
                            base.pop();
                            k += 1;
                        }
                        base.extend_from_slice(&p[k..]);
                        if let Some(t) = resolve(&base, &mods, &reexp, 0)
                            && &t != m
                        {
                            set.insert(t);
                        }
                        continue;
                    }
                };
                abs.extend(p[1..].iter().filter(|s| *s != "self").cloned());
                if let Some(t) = resolve(&abs, &mods, &reexp, 0)
                    && &t != m
                {
                    set.insert(t);
                }
            }
        }
    }
    edges
}

fn name(m: &[String]) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

#[test]
fn the_library_has_no_import_circle() {
    let edges = graph();
    assert!(
        edges.len() > 80,
        "only {} modules found: is this run from the crate root?",
        edges.len()
    );
    // Depth-first search; a back edge is a circle, printed as its path.
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    let mut mark: BTreeMap<&Vec<String>, Mark> = edges.keys().map(|k| (k, Mark::New)).collect();
    let mut circles = Vec::new();
    fn visit<'a>(
        m: &'a Vec<String>,
        edges: &'a BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        mark: &mut BTreeMap<&'a Vec<String>, Mark>,
        stack: &mut Vec<&'a Vec<String>>,
        circles: &mut Vec<String>,
    ) {
        mark.insert(m, Mark::Open);
        stack.push(m);
        for t in edges.get(m).into_iter().flatten() {
            match mark.get(t).copied().unwrap_or(Mark::Done) {
                Mark::New => visit(t, edges, mark, stack, circles),
                Mark::Open => {
                    let from = stack.iter().position(|s| *s == t).unwrap();
                    let mut c: Vec<String> = stack[from..].iter().map(|s| name(s)).collect();
                    c.push(name(t));
                    circles.push(c.join(" -> "));
                }
                Mark::Done => {}
            }
        }
        stack.pop();
        mark.insert(m, Mark::Done);
    }
    for m in edges.keys() {
        if mark[m] == Mark::New {
            visit(m, &edges, &mut mark, &mut Vec::new(), &mut circles);
        }
    }
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles.join("\n")
    );
}

#[test]
fn the_circle_finder_sees_a_circle() {
    // The finder itself can fail: a path into a sibling and back is an edge each way.
    let p = paths("use super::field::{BusField, lookup}; let x = crate::logs::any::detect(b);");
    assert_eq!(
        p,
        vec![
            vec!["super", "field", "BusField"],
            vec!["super", "field", "lookup"],
            vec!["crate", "logs", "any", "detect"],
        ]
    );
    let edges = graph();
    let blf_write = vec!["logs".to_owned(), "blf".to_owned(), "write".to_owned()];
    let blf_read = vec!["logs".to_owned(), "blf".to_owned(), "read".to_owned()];
    assert!(
        edges[&blf_write].contains(&blf_read),
        "logs::blf::write uses the reader's constants: {:?}",
        edges[&blf_write]
    );
}

/// Functions longer than `limit` lines (comments not counted), as `file:fn (lines)`.
/// rustfmt closes a function with `}` at the indentation of its `fn` line.
fn long_functions(limit: usize) -> Vec<String> {
    let mut long = Vec::new();
    let mut files: Vec<PathBuf> = modules().into_values().collect();
    for e in std::fs::read_dir("src/bin").unwrap() {
        files.push(e.unwrap().path());
    }
    for f in files {
        let lines = code(&f);
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            let indent = line.len() - t.len();
            let sig = [
                "pub fn ",
                "pub(crate) fn ",
                "fn ",
                "pub async fn ",
                "async fn ",
                "pub const fn ",
                "const fn ",
            ];
            let Some(rest) = sig.iter().find_map(|s| t.strip_prefix(s)) else {
                continue;
            };
            if line.trim_end().ends_with(';') {
                continue; // a trait's declaration
            }
            let close = format!("{}}}", " ".repeat(indent));
            let Some(n) = lines[i..].iter().position(|l| l.trim_end() == close) else {
                continue;
            };
            if n + 1 > limit {
                let name = rest.split(['(', '<']).next().unwrap_or(rest);
                long.push(format!("{}:{name} ({} lines)", f.display(), n + 1));
            }
        }
    }
    long
}

/// Issue 22's rule: no function over ~100 lines outside tests (generated tables are
/// consts, not functions).
#[test]
fn no_function_is_over_100_lines() {
    let long = long_functions(100);
    assert!(
        long.is_empty(),
        "functions to split into named steps:\n{}",
        long.join("\n")
    );
    // The measure itself can fail: some functions are over 40 lines.
    assert!(!long_functions(40).is_empty());
}

/// docs/DESIGN.md's layout map: the fenced block under its `Layout` heading, one path
/// at the start of each entry. Every path it names exists, and every folder of src/
/// (and every file directly in it) is named, so the map cannot drift from the tree.
#[test]
fn the_layout_map_names_the_tree() {
    let text = std::fs::read_to_string("docs/DESIGN.md").unwrap();
    let after = text
        .split("\n## ")
        .find(|s| s.starts_with("Layout"))
        .expect("docs/DESIGN.md has a `## Layout` section");
    let block = after
        .split("```")
        .nth(1)
        .expect("the Layout section holds a fenced block");
    let mut named = Vec::new();
    for line in block
        .lines()
        .filter(|l| !l.starts_with(' ') && !l.trim().is_empty())
    {
        let path = line.split_whitespace().next().unwrap();
        if path == "text" {
            continue; // the fence's language tag
        }
        assert!(
            Path::new(path).exists(),
            "docs/DESIGN.md's layout map names {path}, which does not exist"
        );
        named.push(path.trim_end_matches('/').to_owned());
    }
    for e in std::fs::read_dir("src").unwrap() {
        let p = e.unwrap().path();
        let p = p.to_str().unwrap().to_owned();
        if p.ends_with("lib.rs") {
            continue;
        }
        assert!(
            named.contains(&p),
            "docs/DESIGN.md's layout map does not name {p}"
        );
    }
}

/// Issue 22's budgets: binaries that only parse, call, print and map exit codes, and a
/// README that is an entry point, not the manual.
#[test]
fn binaries_and_readme_stay_small() {
    for e in std::fs::read_dir("src/bin").unwrap() {
        let p = e.unwrap().path();
        let n = std::fs::read_to_string(&p).unwrap().lines().count();
        assert!(
            n <= 90,
            "{}: {n} lines; move the work into the library",
            p.display()
        );
    }
    let n = std::fs::read_to_string("README.md")
        .unwrap()
        .lines()
        .count();
    assert!(n <= 250, "README.md: {n} lines; the rest belongs in docs/");
}

/// The README's race-car table repeats docs/RESULTS.md's race-car row, which
/// `recorded::race_car_test_part_meets_its_targets_and_is_what_the_readme_says` holds
/// against the eval: the copy must say the same, cell for cell.
#[test]
fn the_readmes_race_car_table_is_the_results_row() {
    let results = std::fs::read_to_string("docs/RESULTS.md").unwrap();
    let row: Vec<String> = results
        .lines()
        .find(|l| l.starts_with("| race car, test part"))
        .expect("docs/RESULTS.md has the race-car row")
        .trim_matches('|')
        .split('|')
        .map(|c| c.trim().to_owned())
        .collect();
    let readme = std::fs::read_to_string("README.md").unwrap();
    let cell = |label: &str| -> String {
        let line = readme
            .lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap_or_else(|| panic!("README has no row `{label}`"));
        line.trim_matches('|')
            .split('|')
            .nth(1)
            .unwrap()
            .trim()
            .to_owned()
    };
    assert_eq!(cell("fused estimate (published)"), row[2]);
    assert_eq!(cell("NNLI alone"), row[3]);
    assert_eq!(cell("best classic observer (linear KF)"), row[5]);
    assert_eq!(cell("truth within ±2σ of the fused estimate"), row[7]);
    assert_eq!(cell("VALID"), row[8]);
}
