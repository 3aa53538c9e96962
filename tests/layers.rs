//! Imports run one way: no crate of the workspace has an import circle between its modules,
//! and tactus-core's rooms use only the rooms below them (support, `robot`, `control`,
//! `wire`, `task`, `config`). Read from the sources: every `crate::path` outside comments
//! is an edge from the module that writes it to the longest module that path names.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use tactus_system_tests::root;

/// Module name (`a::b`, `crate` for the root) → the modules it uses.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// The module a source file is (`src/a/b.rs` and `src/a/b/mod.rs` are `a::b`).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().trim_end_matches(".rs").to_owned()).collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib" || p == "main") {
        parts.pop();
    }
    if parts.is_empty() {
        "crate".to_owned()
    } else {
        parts.join("::")
    }
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read a source directory").flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The `crate::…` paths a source text names outside comments (`use crate::{a, b::c}` too).
fn crate_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or_default();
        let mut rest = code;
        while let Some(at) = rest.find("crate::") {
            let after = &rest[at + "crate::".len()..];
            if let Some(group) = after.strip_prefix('{') {
                let inner = group.split('}').next().unwrap_or_default();
                out.extend(inner.split(',').map(|p| p.trim().to_owned()).filter(|p| !p.is_empty()));
            } else {
                let path: String =
                    after.chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
                out.push(path.trim_end_matches(':').to_owned());
            }
            rest = after;
        }
    }
    out
}

/// The module graph of the crate whose sources are in `src`.
fn graph_of(src: &Path) -> Graph {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let texts: Vec<(String, String)> =
        files.iter().map(|f| (module_of(src, f), std::fs::read_to_string(f).expect("read a source"))).collect();
    let modules: BTreeSet<String> = texts.iter().map(|(m, _)| m.clone()).collect();
    graph_from(&modules, &texts)
}

/// Edges from each module's text: each path to the longest module it names; a module using
/// its own ancestors (`super`'s items) is no edge.
fn graph_from(modules: &BTreeSet<String>, texts: &[(String, String)]) -> Graph {
    let mut graph = Graph::new();
    for (module, text) in texts {
        let deps = graph.entry(module.clone()).or_default();
        for path in crate_paths(text) {
            let segments: Vec<&str> = path.split("::").collect();
            let named = (1..=segments.len()).rev().map(|k| segments[..k].join("::")).find(|m| modules.contains(m));
            if let Some(named) = named {
                let ancestor = module.starts_with(&format!("{named}::"));
                if named != *module && !ancestor {
                    deps.insert(named);
                }
            }
        }
    }
    graph
}

/// Each import circle of `graph` (a strongly connected set of two or more modules).
fn circles(graph: &Graph) -> Vec<BTreeSet<String>> {
    // Reachability by depth-first search: small graphs, clarity over speed.
    let reach = |from: &str| {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.to_owned()];
        while let Some(m) = stack.pop() {
            for d in graph.get(&m).into_iter().flatten() {
                if seen.insert(d.clone()) {
                    stack.push(d.clone());
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&String, BTreeSet<String>> = graph.keys().map(|m| (m, reach(m))).collect();
    let mut found: Vec<BTreeSet<String>> = Vec::new();
    for (m, r) in &reaches {
        if !r.contains(*m) {
            continue;
        }
        let circle: BTreeSet<String> =
            r.iter().filter(|o| reaches.get(o).is_some_and(|back| back.contains(*m))).cloned().collect();
        if !found.contains(&circle) {
            found.push(circle);
        }
    }
    found
}

/// The crates of the workspace, by their source directories.
const CRATES: [&str; 9] = [
    "core/src",
    "bus/src",
    "daemon/src",
    "plant-sim/src",
    "fri/src",
    "client/src",
    "scope/src",
    "bridge/src",
    "bridge/wire/src",
];

#[test]
fn no_crate_of_the_workspace_has_an_import_circle() {
    let mut all = Vec::new();
    for src in CRATES {
        let graph = graph_of(&root().join(src));
        assert!(graph.len() > 1 || src.contains("bridge"), "{src}: read no modules");
        for circle in circles(&graph) {
            let edges: Vec<String> = circle
                .iter()
                .map(|m| format!("{m} → {:?}", graph[m].intersection(&circle).collect::<Vec<_>>()))
                .collect();
            all.push(format!("{src}: {}", edges.join("; ")));
        }
    }
    assert!(all.is_empty(), "import circles:\n{}", all.join("\n"));
}

#[test]
fn tactus_cores_rooms_use_only_the_rooms_below_them() {
    // Bottom to top; support modules may be used by all.
    let rooms = ["robot", "control", "wire", "task", "config"];
    let room_of = |m: &str| rooms.iter().position(|r| m == *r || m.starts_with(&format!("{r}::")));
    let graph = graph_of(&root().join("core/src"));
    let mut upward = Vec::new();
    for (module, deps) in &graph {
        let Some(level) = room_of(module) else { continue };
        for d in deps {
            if room_of(d).is_some_and(|l| l > level) {
                upward.push(format!("{module} uses {d}"));
            }
        }
    }
    assert!(upward.is_empty(), "imports against the rooms' order {rooms:?}:\n{}", upward.join("\n"));
    assert!(graph.contains_key("control::controller") && graph.contains_key("config::controller"), "{graph:?}");
}

#[test]
fn the_reader_finds_a_circle_and_an_upward_import() {
    let modules: BTreeSet<String> = ["a", "b", "b::c", "d"].into_iter().map(String::from).collect();
    let texts = vec![
        ("a".to_owned(), "use crate::b::c::Thing; // crate::d in a comment".to_owned()),
        ("b".to_owned(), "pub mod c;".to_owned()),
        ("b::c".to_owned(), "use crate::{a, d::X};\nfn f() { crate::b::g() }".to_owned()),
        ("d".to_owned(), "/// crate::a in a doc\nfn h() {}".to_owned()),
    ];
    let graph = graph_from(&modules, &texts);
    assert_eq!(graph["a"], ["b::c".to_owned()].into());
    assert_eq!(graph["b::c"], ["a".to_owned(), "d".to_owned()].into(), "its ancestor b is no edge");
    assert!(graph["d"].is_empty(), "comments are no imports");
    assert_eq!(circles(&graph), vec![BTreeSet::from(["a".to_owned(), "b::c".to_owned()])]);
}
