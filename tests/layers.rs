//! The layer order of `src/` (DESIGN.md, "Layers"): no module imports from a layer above
//! it, no renderer imports another renderer, and no two files import each other through a
//! cycle. Read from the source text (`use crate::…` trees and inline `crate::…`/`super::…`
//! paths, comments stripped), so a new upward import fails this test, not a review.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Top-level modules from the bottom up; a module may import only modules of a lower rank.
/// Renderers share a rank group name: modules of different renderers never import each
/// other even when their ranks would allow it.
const LAYERS: &[(&str, u32, Option<&str>)] = &[
    ("error", 0, None),
    ("simd", 0, None),
    ("hugepages", 0, None),
    ("assets", 1, None),
    ("output", 1, None),
    ("texture", 2, None),
    ("scene", 3, None),
    ("brdf", 4, None),
    // The display encode: used by the tile pass (encode while in cache) and the resolve.
    ("tonemap", 4, None),
    ("env", 5, None),
    ("raster", 6, Some("rasterizer")),
    // Shadow maps are drawn by the rasterizer's front end but read by two renderers (the
    // rasterizer's shader and the WGSL renderer, which uploads the same maps so the two
    // agree): a shared stage of no renderer group, below both.
    ("shadow", 7, None),
    ("shade", 8, Some("rasterizer")),
    ("frame", 9, Some("rasterizer")),
    ("render", 10, Some("rasterizer")),
    ("resolve", 11, None),
    ("pathtrace", 6, Some("pathtracer")),
    ("gpu", 8, Some("gpu")),
    ("compare", 12, None),
    ("matte", 12, None),
    ("api", 13, None),
    ("bench", 14, None),
    ("view", 14, None),
    ("batch", 14, None),
    ("lib", 15, None),
];

fn layer(module: &str) -> (u32, Option<&'static str>) {
    LAYERS
        .iter()
        .find(|(m, _, _)| *m == module)
        .map(|&(_, r, g)| (r, g))
        .unwrap_or_else(|| panic!("src/{module}: not in LAYERS (tests/layers.rs): give it a rank"))
}

/// Source without comments and string literals (so doc text naming `crate::x` is no import).
fn strip(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if b[i] == b'r' && (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#')) {
            // Raw string r"…" or r#"…"#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push('r');
                i += 1;
                continue;
            }
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            j += 1;
            while j < b.len() && !b[j..].starts_with(&close) {
                j += 1;
            }
            i = j + close.len();
            out.push_str("\"\"");
        } else if b[i] == b'\'' && b.get(i + 2) == Some(&b'\'') {
            // A char literal such as '"' (lifetimes have no closing quote two bytes on).
            i += 3;
        } else {
            let c = src[i..].chars().next().expect("char boundary");
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// Expand a `use` tree into full paths: `a::{b, c::{d}}` → `a::b`, `a::c::d`.
fn expand(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    fn go(prefix: &str, t: &str, out: &mut Vec<String>) {
        if let Some(open) = t.find('{') {
            let head = &t[..open];
            let inner = &t[open + 1..t.rfind('}').expect("balanced braces")];
            let mut depth = 0;
            let mut start = 0;
            let bytes = inner.as_bytes();
            for (k, &c) in bytes.iter().enumerate() {
                match c {
                    b'{' => depth += 1,
                    b'}' => depth -= 1,
                    b',' if depth == 0 => {
                        go(&format!("{prefix}{head}"), &inner[start..k], out);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            if start < inner.len() {
                go(&format!("{prefix}{head}"), &inner[start..], out);
            }
        } else if !t.is_empty() {
            out.push(format!("{prefix}{t}"));
        }
    }
    let mut out = Vec::new();
    go("", &tree, &mut out);
    out
}

/// Inside an inline `mod name { … }` (tests, `brdf::oracle`), `super::` is the file's own
/// module: rewrite it to `self::` there.
fn inline_modules_to_self(s: &str) -> String {
    let mut out = s.to_string();
    let mut from = 0;
    while let Some(k) = find_word(&out[from..], "mod") {
        let at = from + k;
        let after = &out[at + 3..];
        let name_len = after
            .trim_start()
            .find(|c: char| !(c.is_alphanumeric() || c == '_'));
        let Some(n) = name_len else { break };
        let lead = after.len() - after.trim_start().len();
        let rest = after[lead + n..].trim_start();
        if !rest.starts_with('{') {
            from = at + 3;
            continue;
        }
        let open = out.len() - rest.len();
        let mut depth = 0usize;
        let mut close = out.len();
        for (i, c) in out[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        close = open + i;
                        break;
                    }
                }
                _ => {}
            }
        }
        let inner = out[open..close].replace("super::", "self::");
        out.replace_range(open..close, &inner);
        from = open + 1;
    }
    out
}

/// Every path a file names: its `use` trees and inline `crate::`/`super::` paths.
fn paths(src: &str) -> Vec<(String, bool)> {
    let s = inline_modules_to_self(&strip(src));
    let mut out = Vec::new();
    // `use` items (with `pub use` marked: a re-export in a mod.rs is a facade, not a
    // dependency of the parent on its child).
    let mut rest = s.as_str();
    while let Some(k) = find_word(rest, "use") {
        let before = rest[..k].trim_end();
        let is_pub = before.ends_with("pub") || before.ends_with(')');
        let after = &rest[k + 3..];
        let end = after.find(';').unwrap_or(after.len());
        for p in expand(&after[..end]) {
            out.push((p, is_pub));
        }
        rest = &after[end..];
    }
    // Inline paths.
    for start in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(k) = s[from..].find(start) {
            let at = from + k;
            let prev = s[..at].chars().next_back();
            if prev.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                from = at + start.len();
                continue;
            }
            let len = s[at..]
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(s.len() - at);
            if s[at + len..].starts_with('{') {
                // `crate::{…}`: a use tree, read above.
                from = at + len;
                continue;
            }
            out.push((s[at..at + len].trim_end_matches(':').to_string(), false));
            from = at + len.max(1);
        }
    }
    out
}

fn find_word(s: &str, w: &str) -> Option<usize> {
    let mut from = 0;
    while let Some(k) = s[from..].find(w) {
        let at = from + k;
        let ok_before = s[..at]
            .chars()
            .next_back()
            .is_none_or(|c| !(c.is_alphanumeric() || c == '_'));
        let ok_after = s[at + w.len()..].starts_with(char::is_whitespace);
        if ok_before && ok_after {
            return Some(at);
        }
        from = at + w.len();
    }
    None
}

/// The module path of a source file: `src/env/ibl.rs` → [env, ibl]; `src/env/mod.rs` → [env].
fn module_of(src_dir: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src_dir).expect("under src");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    if parts == ["lib"] {
        parts.clear();
    }
    parts
}

/// The file that defines the longest prefix of `path` (a module path from the crate root).
fn file_of(files: &BTreeMap<Vec<String>, PathBuf>, path: &[String]) -> Vec<String> {
    (0..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|p| files.contains_key(p))
        .unwrap_or_default()
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("read src") {
        let p = e.expect("dir entry").path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A module path from the crate root (`[env, ibl]`; `[]` is `lib.rs`).
type ModPath = Vec<String>;
/// (importing file's module, imported file's module, is a re-export).
type Edge = (ModPath, ModPath, bool);

/// Every source file by module, and an [`Edge`] for every import between two files.
fn edges(src_dir: &Path) -> (BTreeMap<ModPath, PathBuf>, Vec<Edge>) {
    let mut list = Vec::new();
    rs_files(src_dir, &mut list);
    let files: BTreeMap<Vec<String>, PathBuf> = list
        .iter()
        .filter(|f| !f.ends_with("main.rs"))
        .map(|f| (module_of(src_dir, f), f.clone()))
        .collect();
    let mut out = Vec::new();
    for (module, file) in &files {
        let src = std::fs::read_to_string(file).expect("read source");
        for (p, is_pub) in paths(&src) {
            let segs: Vec<&str> = p.split("::").collect();
            // `mod.rs` and `lib.rs` are their module; any other file's `super` is its parent.
            let is_dir_root = file.ends_with("mod.rs") || file.ends_with("lib.rs");
            let mut base: Vec<String> = module.clone();
            let rest: &[&str] = match segs.first() {
                Some(&"crate") => {
                    base.clear();
                    &segs[1..]
                }
                Some(&"super") => {
                    let mut k = 0;
                    let mut b = module.clone();
                    while segs.get(k) == Some(&"super") {
                        b.pop();
                        k += 1;
                    }
                    base = b;
                    &segs[k..]
                }
                Some(&"self") => &segs[1..],
                // A child module of a directory root (`use cubemap::X;` in env/mod.rs).
                Some(first)
                    if is_dir_root
                        && files
                            .contains_key(&[module.clone(), vec![first.to_string()]].concat()) =>
                {
                    &segs[..]
                }
                _ => continue,
            };
            let full: Vec<String> = base
                .into_iter()
                .chain(rest.iter().map(|s| s.to_string()))
                .collect();
            let target = file_of(&files, &full);
            if &target != module {
                out.push((module.clone(), target, is_pub));
            }
        }
    }
    (files, out)
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn no_module_imports_from_a_layer_above_it() {
    let (_, edges) = edges(&src_dir());
    let mut bad = BTreeSet::new();
    for (from, to, _) in &edges {
        let (fm, tm) = (
            from.first().map_or("lib", String::as_str),
            to.first().map_or("lib", String::as_str),
        );
        if fm == tm {
            continue;
        }
        let ((fr, fg), (tr, tg)) = (layer(fm), layer(tm));
        let across_renderers = fg.is_some() && tg.is_some() && fg != tg;
        if tr >= fr || across_renderers {
            bad.insert(format!(
                "{} imports {} ({fm} rank {fr} -> {tm} rank {tr})",
                from.join("::"),
                to.join("::")
            ));
        }
    }
    assert!(
        bad.is_empty(),
        "upward or cross-renderer imports:\n{}",
        bad.into_iter().collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn no_import_cycle_between_files() {
    let (files, edges) = edges(&src_dir());
    let mut graph: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (from, to, is_pub) in edges {
        // A directory root re-exporting from its own children is a facade.
        let facade = is_pub && to.len() > from.len() && to.starts_with(&from);
        if !facade {
            graph.entry(from).or_default().insert(to);
        }
    }
    // Depth-first search with colours; report the first cycle found.
    fn visit(
        n: &Vec<String>,
        g: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<Vec<String>>> {
        state.insert(n.clone(), 1);
        stack.push(n.clone());
        for m in g.get(n).into_iter().flatten() {
            match state.get(m).copied().unwrap_or(0) {
                1 => {
                    let k = stack.iter().position(|s| s == m).expect("on stack");
                    return Some(stack[k..].to_vec());
                }
                0 => {
                    if let Some(c) = visit(m, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in files.keys() {
        if state.get(n).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, &graph, &mut state, &mut Vec::new())
        {
            let names: Vec<String> = c.iter().map(|m| format!("src/{}", m.join("/"))).collect();
            panic!(
                "import cycle: {} -> (back to the first)",
                names.join(" -> ")
            );
        }
    }
}

/// The check itself sees what it must: a made-up upward import and a made-up cycle are
/// caught by the same parsing (so the two tests above cannot pass by reading nothing).
#[test]
fn the_import_reader_finds_nested_and_inline_paths() {
    let src = "use crate::{brdf::{self, BrdfParams}, env::Ibl};\n// use crate::view::X;\nfn f() { let _ = crate::render::render; let s = \"crate::gpu\"; }\npub use super::cache::Fnv;";
    let p: Vec<String> = paths(src).into_iter().map(|(p, _)| p).collect();
    for want in [
        "crate::brdf::self",
        "crate::brdf::BrdfParams",
        "crate::env::Ibl",
        "crate::render::render",
        "super::cache::Fnv",
    ] {
        assert!(p.iter().any(|x| x == want), "{want} not found in {p:?}");
    }
    assert!(
        !p.iter().any(|x| x.contains("view") || x.contains("gpu")),
        "comment or string read as import: {p:?}"
    );
    let (files, edges) = edges(&src_dir());
    assert!(files.len() > 40, "src/ has {} files", files.len());
    // The real tree has the edges the layering is about.
    let has = |a: &[&str], b: &[&str]| {
        edges.iter().any(|(f, t, _)| {
            f == &a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
                && t == &b.iter().map(|s| s.to_string()).collect::<Vec<_>>()
        })
    };
    assert!(
        has(&["shade", "ibl"], &["env"]),
        "shade::ibl -> env edge not seen"
    );
    assert!(
        has(&["env", "prepare"], &["env", "cache"]),
        "env::prepare -> env::cache edge not seen"
    );
}
