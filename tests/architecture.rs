//! The source tree's layering: no import cycle between source files.
//!
//! Every `crate::…` and `super::…` path in a file's non-test code (everything before its first `#[cfg(test)]`) is
//! an edge to the file of the longest module prefix it names; `pub use` re-exports and `mod` declarations are not
//! edges. The graph must be acyclic, so that reading the tree bottom-up (data types, then stages, then the driver,
//! then the service) never meets a file that needs one above it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `src/a/b.rs` → `a::b`, `src/a/mod.rs` → `a`, `src/lib.rs` → `` (the crate root).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap_or(file);
    let mut parts: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
        parts.pop();
    }
    parts.join("::")
}

/// Code before the first `#[cfg(test)]`, without line comments and `pub use` / `mod` lines.
fn production_code(text: &str) -> String {
    let body = text.split("#[cfg(test)]").next().unwrap_or("");
    body.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .filter(|l| {
            let t = l.trim_start();
            !(t.starts_with("pub use ")
                || t.starts_with("pub(crate) use ")
                || t.starts_with("mod ")
                || t.starts_with("pub mod ")
                || t.starts_with("pub(crate) mod "))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn ident_end(s: &[u8], mut i: usize) -> usize {
    while i < s.len() && (s[i].is_ascii_alphanumeric() || s[i] == b'_') {
        i += 1;
    }
    i
}

/// The module paths a `use`-tree or expression path starting at `s[i..]` names (after `crate::`), `{a, b::c}`
/// groups expanded one level deep at each `::{`.
fn paths_at(s: &[u8], i: usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    let mut i = i;
    let mut path = prefix;
    loop {
        if s.get(i) == Some(&b'{') {
            // a group: split its items at top-level commas
            let mut depth = 0;
            let mut start = i + 1;
            let mut j = i;
            while j < s.len() {
                match s[j] {
                    b'{' => depth += 1,
                    b'}' => {
                        depth -= 1;
                        if depth == 0 {
                            paths_at(s, skip_ws(s, start), path.clone(), out);
                            return;
                        }
                    }
                    b',' if depth == 1 => {
                        paths_at(s, skip_ws(s, start), path.clone(), out);
                        start = j + 1;
                    }
                    _ => {}
                }
                j += 1;
            }
            return;
        }
        let e = ident_end(s, i);
        if e == i {
            break;
        }
        path.push(String::from_utf8_lossy(&s[i..e]).into_owned());
        if s.get(e..e + 2) == Some(b"::") {
            i = e + 2;
        } else {
            break;
        }
    }
    out.push(path);
}

fn skip_ws(s: &[u8], mut i: usize) -> usize {
    while i < s.len() && s[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

/// The child modules a file declares (`mod x;`, `pub mod x;`).
fn children(text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t.strip_prefix("pub ").unwrap_or(t);
            let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
            let name = t.strip_prefix("mod ")?.strip_suffix(';')?;
            Some(name.trim().to_string())
        })
        .collect()
}

fn references(code: &str, module: &str, kids: &[String]) -> Vec<Vec<String>> {
    let s = code.as_bytes();
    let mut out = Vec::new();
    let here: Vec<String> = module
        .split("::")
        .filter(|p| !p.is_empty())
        .map(String::from)
        .collect();
    let mut i = 0;
    while i < s.len() {
        let boundary =
            i == 0 || !(s[i - 1].is_ascii_alphanumeric() || s[i - 1] == b'_' || s[i - 1] == b':');
        // a path through a child module the file declares (`use child::…`, `child::f()`)
        let kid = kids
            .iter()
            .find(|k| boundary && s[i..].starts_with(format!("{k}::").as_bytes()));
        if let Some(k) = kid {
            paths_at(s, i, here.clone(), &mut out);
            i += k.len() + 2;
            continue;
        }
        if boundary && s[i..].starts_with(b"crate::") {
            paths_at(s, i + 7, Vec::new(), &mut out);
            i += 7;
        } else if boundary && s[i..].starts_with(b"super::") {
            // `super` of module a::b (a/b.rs or a/b/mod.rs) is a
            let mut base: Vec<String> = module
                .split("::")
                .filter(|p| !p.is_empty())
                .map(String::from)
                .collect();
            base.pop();
            paths_at(s, i + 7, base, &mut out);
            i += 7;
        } else {
            i += 1;
        }
    }
    out
}

#[test]
fn no_import_cycle_between_source_files() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.retain(|f| !f.ends_with("main.rs"));
    let modules: BTreeMap<String, PathBuf> = files
        .iter()
        .map(|f| (module_of(&src, f), f.clone()))
        .collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, f) in &modules {
        let text = std::fs::read_to_string(f).expect("read source");
        for path in references(&production_code(&text), m, &children(&text)) {
            // the longest prefix that is a module file
            let target = (0..=path.len())
                .rev()
                .map(|k| path[..k].join("::"))
                .find(|p| modules.contains_key(p));
            if let Some(t) = target {
                // a file naming its own ancestors' module (crate root included) through a path is not a cycle
                // of code: the root and mod.rs files only declare and re-export
                if &t != m && !t.is_empty() {
                    edges.entry(m.clone()).or_default().insert(t);
                }
            }
        }
    }
    let cycles = strongly_connected(&modules.keys().cloned().collect::<Vec<_>>(), &edges);
    let shown: Vec<String> = cycles
        .iter()
        .map(|c| {
            c.iter()
                .map(|m| {
                    modules[m]
                        .strip_prefix(&src)
                        .unwrap_or(&modules[m])
                        .display()
                        .to_string()
                })
                .collect::<Vec<_>>()
                .join(" <-> ")
        })
        .collect();
    assert!(
        shown.is_empty(),
        "import cycles between source files:\n{}",
        shown.join("\n")
    );
    assert!(
        edges.len() > 10,
        "the scan found almost no imports: {edges:?}"
    );
}

/// Tarjan's strongly connected components with more than one member.
fn strongly_connected(
    nodes: &[String],
    edges: &BTreeMap<String, BTreeSet<String>>,
) -> Vec<Vec<String>> {
    struct S<'a> {
        edges: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<String, usize>,
        low: BTreeMap<String, usize>,
        stack: Vec<String>,
        on: BTreeSet<String>,
        next: usize,
        out: Vec<Vec<String>>,
    }
    fn visit(s: &mut S, v: &str) {
        s.index.insert(v.to_string(), s.next);
        s.low.insert(v.to_string(), s.next);
        s.next += 1;
        s.stack.push(v.to_string());
        s.on.insert(v.to_string());
        let succ: Vec<String> = s
            .edges
            .get(v)
            .map(|e| e.iter().cloned().collect())
            .unwrap_or_default();
        for w in succ {
            if !s.index.contains_key(&w) {
                visit(s, &w);
                let lw = s.low[&w];
                let lv = s.low[v];
                s.low.insert(v.to_string(), lv.min(lw));
            } else if s.on.contains(&w) {
                let iw = s.index[&w];
                let lv = s.low[v];
                s.low.insert(v.to_string(), lv.min(iw));
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on.remove(&w);
                let done = w == v;
                comp.push(w);
                if done {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = S {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for n in nodes {
        if !s.index.contains_key(n) {
            visit(&mut s, n);
        }
    }
    s.out
}
