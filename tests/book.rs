//! The book under `docs/`: its reference pages are generated from the code and fail here when
//! stale (`TACTUS_BLESS=1 cargo test -p tactus-system-tests --test book` writes them), every
//! page is in its summary, and every link of the book and of the README resolves to a file
//! and, with a `#`, to a heading of that file. (`scripts/book` builds the book with mdBook.)

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};
use std::process::Command;
use tactus_system_tests::{bin_dir, root};

fn book_src() -> PathBuf {
    root().join("docs/src")
}

// ---------------------------------------------------------------------------------------
// Links

/// The links of a Markdown text, with their line numbers, outside fenced code and inline
/// code spans (`[text](target)` and `![alt](target)`).
fn links(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut fenced = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Inline code spans hold no links.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut rest = prose.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            out.push((i + 1, after[..end].trim().to_owned()));
            rest = &after[end..];
        }
    }
    out
}

/// mdBook's id of a heading: its text without markup, lower-cased, spaces to `-`, only
/// alphanumerics, `-` and `_` kept.
fn heading_id(heading: &str) -> String {
    let mut text = String::new();
    let mut chars = heading.chars().peekable();
    // `[text](target)` in a heading counts as its text.
    while let Some(c) = chars.next() {
        match c {
            '`' | '*' | '[' => {}
            ']' if chars.peek() == Some(&'(') => {
                for c in chars.by_ref() {
                    if c == ')' {
                        break;
                    }
                }
            }
            c => text.push(c),
        }
    }
    text.trim()
        .chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '_' || c == '-' {
                Some(c.to_ascii_lowercase())
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

/// The ids of a Markdown text's headings (outside fenced code), repeated ones numbered as
/// mdBook does (`-1`, `-2`, ...).
fn heading_ids(text: &str) -> BTreeSet<String> {
    let mut ids = BTreeSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced || !line.starts_with('#') {
            continue;
        }
        let heading = line.trim_start_matches('#');
        if !heading.starts_with(' ') {
            continue;
        }
        let id = heading_id(heading);
        let mut unique = id.clone();
        let mut k = 1;
        while ids.contains(&unique) {
            unique = format!("{id}-{k}");
            k += 1;
        }
        ids.insert(unique);
    }
    ids
}

/// Resolves `target` (a path relative to `dir`) lexically.
fn resolve(dir: &Path, target: &str) -> PathBuf {
    let mut out = dir.to_path_buf();
    for c in Path::new(target).components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// Every broken link of `page` (text `text`), each named with its line. `inside`: the
/// directory the page's links must stay in (the book's source: mdBook publishes nothing
/// else), or `None` (the README: any file of the repository).
fn broken_links(page: &Path, text: &str, inside: Option<&Path>) -> Vec<String> {
    let mut broken = Vec::new();
    let dir = page.parent().expect("a page in a directory");
    for (line, target) in links(text) {
        let here = format!("{}:{line}: `{target}`", page.display());
        if target.starts_with("http://") || target.starts_with("https://") || target.starts_with("mailto:") {
            continue;
        }
        let (path, anchor) = match target.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (target.as_str(), None),
        };
        if path.is_empty() {
            if !anchor.is_some_and(|a| heading_ids(text).contains(a)) {
                broken.push(format!("{here}: no such heading on this page"));
            }
            continue;
        }
        let file = resolve(dir, path);
        if let Some(inside) = inside {
            if !file.starts_with(inside) {
                broken.push(format!("{here}: leaves the book's source (mdBook publishes only docs/src)"));
                continue;
            }
        }
        if !file.exists() {
            broken.push(format!("{here}: no such file"));
            continue;
        }
        if let Some(anchor) = anchor {
            if !heading_ids(&std::fs::read_to_string(&file).unwrap_or_default()).contains(anchor) {
                broken.push(format!("{here}: no heading `#{anchor}` in {}", file.display()));
            }
        }
    }
    broken
}

/// Every Markdown file under `dir`.
fn pages(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).expect("read the book's source").flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(pages(&path));
        } else if path.extension().is_some_and(|e| e == "md") {
            out.push(path);
        }
    }
    out.sort();
    out
}

#[test]
fn every_link_of_the_book_and_the_readme_resolves() {
    let src = book_src();
    let mut broken = Vec::new();
    for page in pages(&src) {
        let text = std::fs::read_to_string(&page).expect("read a page");
        broken.extend(broken_links(&page, &text, Some(&src)));
    }
    let readme = root().join("README.md");
    broken.extend(broken_links(&readme, &std::fs::read_to_string(&readme).expect("README"), None));
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn every_page_of_the_book_is_in_its_summary_and_every_entry_exists() {
    let src = book_src();
    let summary = std::fs::read_to_string(src.join("SUMMARY.md")).expect("SUMMARY.md");
    let listed: BTreeSet<PathBuf> = links(&summary).into_iter().map(|(_, t)| src.join(t)).collect();
    let missing: Vec<_> = listed.iter().filter(|p| !p.exists()).collect();
    assert!(
        missing.is_empty(),
        "SUMMARY.md lists pages that do not exist (mdBook would create them empty): {missing:?}"
    );
    let unlisted: Vec<_> =
        pages(&src).into_iter().filter(|p| !p.ends_with("SUMMARY.md") && !listed.contains(p)).collect();
    assert!(unlisted.is_empty(), "pages no chapter of SUMMARY.md reaches: {unlisted:?}");
}

#[test]
fn the_link_check_names_a_missing_file_a_missing_heading_and_a_page_outside_the_book() {
    let src = book_src();
    let page = src.join("operating/example.md");
    let text = "# Example\n\n## A heading: `with` code\n\nSee [it](#a-heading-with-code), [ok](../running.md), \
                [gone](../nowhere.md), [no anchor](../running.md#no-such-heading), \
                [outside](../../README.md), `[code](not-a-link.md)`, [web](https://example.org).\n\n\
                ```\n[fenced](not-a-link.md)\n```\n";
    let broken = broken_links(&page, text, Some(&src));
    assert_eq!(broken.len(), 3, "{broken:#?}");
    assert!(broken[0].contains("nowhere.md") && broken[0].contains("no such file"), "{}", broken[0]);
    assert!(broken[1].contains("no heading `#no-such-heading`"), "{}", broken[1]);
    assert!(broken[2].contains("README.md") && broken[2].contains("leaves the book"), "{}", broken[2]);
    assert_eq!(heading_id("The MuJoCo engine (`engine = \"mujoco\"`)"), "the-mujoco-engine-engine--mujoco");
    let ids = heading_ids("# A\n## A\n## A\n");
    assert_eq!(ids, ["a", "a-1", "a-2"].into_iter().map(String::from).collect());
}

// ---------------------------------------------------------------------------------------
// Generated reference pages

/// The programs whose command lines the book describes.
const PROGRAMS: [&str; 5] = ["tactus", "tactusd", "tactus-sim", "tactus-fri", "tactus-bridge"];

/// `program args... --help`, as clap prints it (100 columns).
fn help(program: &str, args: &[&str]) -> String {
    let out = Command::new(bin_dir().join(program))
        .args(args)
        .arg("--help")
        .env("COLUMNS", "100")
        .output()
        .unwrap_or_else(|e| panic!("run {program}: {e}"));
    assert!(out.status.success(), "{program} {args:?} --help: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("UTF-8 help")
}

/// The subcommands a help text lists under `Commands:` (without `help`).
fn subcommands(help: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in help.lines() {
        if line == "Commands:" {
            inside = true;
            continue;
        }
        if inside {
            if !line.starts_with("  ") {
                break;
            }
            // A command's name is indented by two; its wrapped description by more.
            if let Some(name) = line.strip_prefix("  ").filter(|l| !l.starts_with(' ')) {
                let name = name.split_whitespace().next().unwrap_or_default();
                if name != "help" {
                    out.push(name.to_owned());
                }
            }
        }
    }
    out
}

fn cli_page() -> String {
    let mut page = String::from(
        "# Command line\n\n<!-- Generated by tests/book.rs from each program's clap help; do not edit \
         (TACTUS_BLESS=1 cargo test -p tactus-system-tests --test book). -->\n\n\
         Every program's `--help`, and each subcommand's, as clap prints them.\n",
    );
    for program in PROGRAMS {
        let mut stack = vec![Vec::<String>::new()];
        while let Some(args) = stack.pop() {
            let refs: Vec<&str> = args.iter().map(String::as_str).collect();
            let text = help(program, &refs);
            let title = std::iter::once(program).chain(refs.iter().copied()).collect::<Vec<_>>().join(" ");
            let depth = if args.is_empty() { "##" } else { "###" };
            let _ = write!(page, "\n{depth} `{title}`\n\n```text\n{}\n```\n", text.trim_end());
            for sub in subcommands(&text).into_iter().rev() {
                let mut next = args.clone();
                next.push(sub);
                stack.push(next);
            }
        }
    }
    page
}

/// The codes of a help's `Exit codes: 0 what; 1 what; ...` line.
fn exit_codes(help: &str) -> Vec<(u32, String)> {
    let Some(line) = help.lines().find_map(|l| l.strip_prefix("Exit codes: ")) else { return Vec::new() };
    line.trim_end_matches('.')
        .split("; ")
        .map(|item| {
            let (code, meaning) = item.split_once(' ').unwrap_or_else(|| panic!("`{item}`: not `CODE meaning`"));
            (code.parse().unwrap_or_else(|_| panic!("`{code}`: not an exit code")), meaning.to_owned())
        })
        .collect()
}

fn exit_codes_page() -> String {
    let mut page = String::from(
        "# Exit codes\n\n<!-- Generated by tests/book.rs from each program's `--help` (its `Exit codes:` \
         line); do not edit (TACTUS_BLESS=1 cargo test -p tactus-system-tests --test book). -->\n",
    );
    for program in PROGRAMS {
        let codes = exit_codes(&help(program, &[]));
        assert!(!codes.is_empty(), "{program} --help names no exit codes");
        let _ = write!(page, "\n## `{program}`\n\n| code | meaning |\n|---|---|\n");
        for (code, meaning) in codes {
            let _ = writeln!(page, "| {code} | {meaning} |");
        }
    }
    page
}

fn wire_page() -> String {
    let path = root().join("python/tactus/wire.json");
    let wire: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("wire.json")).expect("wire.json is JSON");
    let mut page = format!(
        "# Wire layouts\n\n<!-- Generated by tests/book.rs from python/tactus/wire.json (itself generated \
         from core/src/wire/messages.rs); do not edit (TACTUS_BLESS=1 cargo test -p tactus-system-tests --test \
         book). -->\n\nSchema version {}: every service's name carries it, and every message's first \
         field. At most {} joints; a refusal's reason holds {} bytes. Offsets and sizes in bytes, as \
         `#[repr(C)]` lays the messages out on x86-64 and aarch64.\n\n## Services\n\n| service | name |\n|---|---|\n",
        wire["schema_version"], wire["max_joints"], wire["reason_len"]
    );
    for (k, v) in wire["services"].as_object().expect("services") {
        let _ = writeln!(page, "| `{k}` | `{}` |", v.as_str().unwrap_or_default());
    }
    page.push_str("\n## Messages\n");
    for m in wire["messages"].as_array().expect("messages") {
        let _ = write!(
            page,
            "\n### `{}`\n\nType name `{}`, {} bytes, aligned to {}.\n\n| field | type | offset | size |\n|---|---|---|---|\n",
            m["name"].as_str().unwrap_or_default(),
            m["type_name"].as_str().unwrap_or_default(),
            m["size"],
            m["align"]
        );
        for f in m["fields"].as_array().expect("fields") {
            let ty = match f["length"].as_u64() {
                Some(n) => format!("[{}; {n}]", f["type"].as_str().unwrap_or_default()),
                None => f["type"].as_str().unwrap_or_default().to_owned(),
            };
            let _ = writeln!(
                page,
                "| `{}` | `{ty}` | {} | {} |",
                f["name"].as_str().unwrap_or_default(),
                f["offset"],
                f["size"]
            );
        }
    }
    page.push_str(
        "\n## Enumerations\n\nThe codes of the messages' enumerated fields, and their names in status and JSON.\n",
    );
    for (name, values) in wire["enums"].as_object().expect("enums") {
        let _ = write!(page, "\n### `{name}`\n\n| code | name |\n|---|---|\n");
        for v in values.as_array().expect("values") {
            let _ = writeln!(page, "| {} | `{}` |", v["code"], v["name"].as_str().unwrap_or_default());
        }
    }
    page
}

/// A telemetry sample whose every optional part is present (a fault, a true force, an FRI
/// link), so the status object shows every key with its type.
fn sample_telemetry() -> tactus_core::wire::messages::Telemetry {
    let mut t = tactus_core::wire::messages::Telemetry::empty();
    t.dof = 7;
    t.fault = 4;
    t.true_force_n = 5.0;
    t.link.kind = 1;
    t
}

/// Every key path of `value` (`a.b` for nested objects) with its JSON type.
fn key_paths(value: &serde_json::Value, prefix: &str, out: &mut Vec<(String, &'static str)>) {
    let Some(object) = value.as_object() else { return };
    for (k, v) in object {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        let ty = match v {
            serde_json::Value::Null => "null or a value",
            serde_json::Value::Bool(_) => "bool",
            serde_json::Value::Number(_) => "number",
            serde_json::Value::String(_) => "string",
            serde_json::Value::Array(_) => "array",
            serde_json::Value::Object(_) => "object",
        };
        out.push((path.clone(), ty));
        key_paths(v, &path, out);
    }
}

fn status_page() -> String {
    let status = tactus_scope::status::status_json(&sample_telemetry());
    let mut keys = Vec::new();
    key_paths(&status, "", &mut keys);
    let mut page = String::from(
        "# The status object\n\n<!-- Generated by tests/book.rs from tactus-scope's `status_json`; do not \
         edit (TACTUS_BLESS=1 cargo test -p tactus-system-tests --test book). -->\n\n\
         `tactus status --json` prints one object (the Python client's `Status` and the bridge's \
         status query carry the same). Its keys, in order, with their JSON types; what each means, \
         with its unit: [the status object](../running.md#the-status-object).\n\n| key | type |\n|---|---|\n",
    );
    for (path, ty) in keys {
        let _ = writeln!(page, "| `{path}` | {ty} |");
    }
    page
}

#[test]
fn every_key_of_the_status_object_is_explained_in_the_book() {
    let status = tactus_scope::status::status_json(&sample_telemetry());
    let mut keys = Vec::new();
    key_paths(&status, "", &mut keys);
    let running = std::fs::read_to_string(book_src().join("running.md")).expect("running.md");
    let prose = running.split("## The status object").nth(1).expect("running.md has its status section");
    let prose = prose.split("\n## ").next().unwrap_or_default();
    let unexplained: Vec<_> = keys
        .iter()
        .map(|(p, _)| p.rsplit('.').next().unwrap_or(p))
        .filter(|leaf| !leaf.ends_with("_share") && !prose.contains(&format!("`{leaf}`")))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    assert!(unexplained.is_empty(), "status keys running.md's \"The status object\" does not explain: {unexplained:?}");
}

/// One field of a config section, as its source declares it.
#[derive(Debug)]
struct ConfigField {
    key: String,
    ty: String,
    default: String,
    doc: String,
}

/// The fields of `pub struct NAME` in `file` (a path from the repository root), read from
/// the source: each field's doc comment, type and serde default, under the struct's
/// `rename_all`; a `#[serde(flatten)]` field brings the fields of its type, found in
/// `flattened`'s file.
fn config_fields(file: &str, name: &str, flattened: &[(&str, &str)]) -> Vec<ConfigField> {
    let text = std::fs::read_to_string(root().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    let lines: Vec<&str> = text.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.trim() == format!("pub struct {name} {{"))
        .unwrap_or_else(|| panic!("no `pub struct {name}` in {file}"));
    // The struct's own attributes, above it.
    let mut above = start;
    while above > 0
        && (lines[above - 1].trim_start().starts_with("#[") || lines[above - 1].trim_start().starts_with("///"))
    {
        above -= 1;
    }
    let struct_attrs = lines[above..start].join(" ");
    let kebab = struct_attrs.contains("rename_all = \"kebab-case\"");
    // `#[serde(default)]` on the struct, alone or among other options.
    let struct_default = struct_attrs
        .split("#[serde(")
        .skip(1)
        .any(|attr| attr.split(")]").next().unwrap_or_default().split(',').any(|option| option.trim() == "default"));
    // The struct's `Default`: each field's value as its literal writes it.
    let default_literal = |field: &str| -> Option<String> {
        let at = text.find(&format!("impl Default for {name} {{"))?;
        let body = &text[at..];
        let end = body.find("\n}\n")?;
        body[..end].lines().find_map(|l| {
            let value = l.trim().strip_prefix(&format!("{field}: "))?;
            Some(format!("`{}`", value.trim_end_matches(',')))
        })
    };
    let (mut doc, mut attrs) = (Vec::<String>::new(), String::new());
    let mut out = Vec::new();
    for line in &lines[start + 1..] {
        let l = line.trim();
        if l == "}" {
            break;
        }
        if let Some(d) = l.strip_prefix("///") {
            doc.push(d.trim().to_owned());
        } else if l.starts_with("#[") || (!attrs.is_empty() && !attrs.ends_with(")]")) {
            attrs.push_str(l);
        } else if let Some(decl) = l.strip_prefix("pub ") {
            let (field, ty) = decl.split_once(':').unwrap_or_else(|| panic!("{file}: `{l}`"));
            let ty = ty.trim().trim_end_matches(',').to_owned();
            if attrs.contains("flatten") {
                let (f, n) =
                    flattened.iter().find(|(_, n)| *n == ty).unwrap_or_else(|| panic!("{ty}: flattened, not given"));
                out.extend(config_fields(f, n, &[]));
            } else {
                let key = if kebab { field.replace('_', "-") } else { field.to_owned() };
                let default = if let Some(rest) = attrs.split("default = \"").nth(1) {
                    let function = rest.split('"').next().unwrap_or_default();
                    default_value(&text, function).unwrap_or_else(|| format!("`{function}()`"))
                } else if attrs.contains("default") || struct_default {
                    if let Some(value) = default_literal(field).filter(|_| struct_default) {
                        value
                    } else if ty.starts_with("Option<") {
                        "unset".to_owned()
                    } else {
                        "the type's default".to_owned()
                    }
                } else {
                    "required".to_owned()
                };
                out.push(ConfigField { key, ty, default, doc: without_intra_doc_links(&doc.join(" ")) });
            }
            (doc, attrs) = (Vec::new(), String::new());
        } else if l.is_empty() || l.starts_with("//") {
        } else {
            panic!("{file}: {name}: a line the reader does not know: `{l}`");
        }
    }
    out
}

/// A doc comment as the book shows it: rustdoc's intra-doc links (`` [`a::b::Item`] ``), which
/// mean nothing outside rustdoc, become the item's name in code (`` `Item` ``).
fn without_intra_doc_links(doc: &str) -> String {
    let mut out = String::new();
    let mut rest = doc;
    while let Some(at) = rest.find("[`") {
        let Some(len) = rest[at + 2..].find("`]") else { break };
        let path = &rest[at + 2..at + 2 + len];
        out.push_str(&rest[..at]);
        out.push('`');
        out.push_str(path.rsplit("::").next().unwrap_or(path));
        out.push('`');
        rest = &rest[at + 2 + len + 2..];
    }
    out.push_str(rest);
    out
}

/// The value a one-expression default function `function` of `text` returns, as written.
fn default_value(text: &str, function: &str) -> Option<String> {
    let at = text.find(&format!("fn {function}()"))?;
    let body = &text[at..];
    let open = body.find('{')?;
    let close = body.find('}')?;
    let expr = body[open + 1..close].trim();
    if expr.contains('\n') || expr.contains(';') {
        return None;
    }
    // A named constant of the same file: its value.
    let constant = (!expr.is_empty() && expr.chars().all(|c| c.is_ascii_uppercase() || c == '_' || c.is_ascii_digit()))
        .then(|| text.split(&format!("const {expr}:")).nth(1))
        .flatten()
        .and_then(|rest| rest.split_once('=').map(|(_, v)| v.split(';').next().unwrap_or_default().trim().to_owned()));
    Some(format!("`{}`", constant.unwrap_or_else(|| expr.to_owned())))
}

/// The sections of each file kind: the table's name, its struct and where it is declared.
const CONFIG_SECTIONS: [(&str, &str, &str, &str); 12] = [
    ("robot config", "robot", "RobotSection", "core/src/config/mod.rs"),
    ("robot config", "limits", "LimitsSection", "core/src/config/mod.rs"),
    ("robot config", "limits.workspace", "WorkspaceSection", "core/src/config/mod.rs"),
    ("robot config", "controller", "ControllerSettings", "core/src/control/settings.rs"),
    ("robot config", "sim", "SimSection", "plant-sim/src/config.rs"),
    ("robot config", "daemon", "DaemonSection", "daemon/src/config.rs"),
    ("robot config", "fri", "FriSection", "fri/src/config.rs"),
    ("robot config", "faults", "FaultPlan", "core/src/config/faults.rs"),
    ("scenario", "setpoint", "Setpoint", "core/src/control/setpoint.rs"),
    ("scenario", "plant", "PlantSection", "core/src/config/scenario.rs"),
    ("scenario", "controller", "ControllerSettings", "core/src/control/settings.rs"),
    ("scenario", "paper", "PaperFigures", "core/src/config/scenario.rs"),
];

const FLATTENED: [(&str, &str); 1] = [("core/src/config/scenario.rs", "PlantSection")];

fn config_page() -> String {
    let mut page = String::from(
        "# Config keys\n\n<!-- Generated by tests/book.rs from the config sections' declarations (their \
         doc comments, types and serde defaults; tests/book.rs checks each list against the one \
         `--check-config` uses); do not edit (TACTUS_BLESS=1 cargo test -p tactus-system-tests --test \
         book). -->\n\nEvery key of every section, by file kind: a robot config (`configs/iiwa7.toml`), \
         a scenario (`configs/scenarios/`). Units are in each key's description. A name no section \
         knows is refused with the nearest valid one ([Config files](../operating/config-files.md)); \
         `[faults]` is read by the fault-injection builds only.\n",
    );
    let mut kind = "";
    for (file_kind, section, name, file) in CONFIG_SECTIONS {
        if file_kind != kind {
            kind = file_kind;
            let _ = write!(page, "\n## {}\n", if kind == "robot config" { "A robot config" } else { "A scenario" });
        }
        let _ = write!(
            page,
            "\n### `[{section}]`\n\n`{name}` in `{file}`.\n\n| key | type | default | meaning |\n|---|---|---|---|\n"
        );
        for f in config_fields(file, name, &FLATTENED) {
            let cell = |s: &str| s.replace('|', "\\|");
            let _ = writeln!(page, "| `{}` | `{}` | {} | {} |", f.key, cell(&f.ty), cell(&f.default), cell(&f.doc));
        }
    }
    page
}

#[test]
fn the_config_page_reads_the_fields_the_checker_knows() {
    use tactus_core::config::file::fields_of;
    let checked: [(&str, &str, &str, &[&str]); 9] = [
        ("RobotSection", "core/src/config/mod.rs", "robot", fields_of::<tactus_core::config::RobotSection>()),
        ("LimitsSection", "core/src/config/mod.rs", "limits", fields_of::<tactus_core::config::LimitsSection>()),
        (
            "ControllerSettings",
            "core/src/control/settings.rs",
            "controller",
            fields_of::<tactus_core::control::settings::ControllerSettings>(),
        ),
        ("FaultPlan", "core/src/config/faults.rs", "faults", fields_of::<tactus_core::config::faults::FaultPlan>()),
        (
            "Setpoint",
            "core/src/control/setpoint.rs",
            "setpoint",
            fields_of::<tactus_core::control::setpoint::Setpoint>(),
        ),
        (
            "PlantSection",
            "core/src/config/scenario.rs",
            "plant",
            fields_of::<tactus_core::config::scenario::PlantSection>(),
        ),
        (
            "PaperFigures",
            "core/src/config/scenario.rs",
            "paper",
            fields_of::<tactus_core::config::scenario::PaperFigures>(),
        ),
        ("FriSection", "fri/src/config.rs", "fri", (tactus_fri::config::FRI_FILE[3].1.expect("[fri]'s fields"))()),
        (
            "SimSection",
            "plant-sim/src/config.rs",
            "sim",
            (tactus_plant::config::SIM_FILE[3].1.expect("[sim]'s fields"))(),
        ),
    ];
    for (name, file, section, fields) in checked {
        let read: BTreeSet<String> = config_fields(file, name, &FLATTENED).into_iter().map(|f| f.key).collect();
        let known: BTreeSet<String> = fields.iter().map(|f| (*f).to_owned()).collect();
        assert_eq!(read, known, "[{section}]: the page's keys (from {file}) are not the ones --check-config knows");
    }
    // The daemon's section (a binary's): every key of the shipped config is on the page.
    let daemon: BTreeSet<String> =
        config_fields("daemon/src/config.rs", "DaemonSection", &[]).into_iter().map(|f| f.key).collect();
    let shipped: toml::Table =
        toml::from_str(&std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("config")).expect("TOML");
    for key in shipped["daemon"].as_table().expect("[daemon]").keys() {
        assert!(daemon.contains(key), "[daemon] {key} of configs/iiwa7.toml is not on the page: {daemon:?}");
    }
}

/// Every generated page: its path under the book's source and its text.
fn generated() -> Vec<(&'static str, String)> {
    vec![
        ("reference/cli.md", cli_page()),
        ("reference/exit-codes.md", exit_codes_page()),
        ("reference/wire.md", wire_page()),
        ("reference/status.md", status_page()),
        ("reference/config.md", config_page()),
    ]
}

#[test]
fn every_generated_reference_page_is_the_one_the_code_makes_now() {
    let mut stale = Vec::new();
    for (path, text) in generated() {
        let file = book_src().join(path);
        if std::env::var_os("TACTUS_BLESS").is_some() {
            std::fs::create_dir_all(file.parent().expect("a directory")).expect("create the reference directory");
            std::fs::write(&file, &text).expect("write a reference page");
        }
        if std::fs::read_to_string(&file).unwrap_or_default() != text {
            stale.push(path);
        }
    }
    assert!(
        stale.is_empty(),
        "stale reference pages (the code changed, the book did not): {stale:?}; regenerate them with \
         `TACTUS_BLESS=1 cargo test -p tactus-system-tests --test book`"
    );
}

#[test]
fn the_exit_code_reader_takes_every_code_and_its_meaning() {
    let help = "Usage: x\n\nExit codes: 0 success; 1 config error; 130 interrupted.\n";
    assert_eq!(exit_codes(help), vec![(0, "success".into()), (1, "config error".into()), (130, "interrupted".into())]);
    let listing = "Commands:\n  model   Inspect\n          a model\n  help    Print this\n\nOptions:\n  -h\n";
    assert_eq!(subcommands(listing), vec!["model".to_owned()]);
}

#[test]
fn intra_doc_links_become_the_items_name() {
    assert_eq!(
        without_intra_doc_links("as [`crate::control::network::polish`] does, and [`Phase`]; `x` [1]"),
        "as `polish` does, and `Phase`; `x` [1]"
    );
    assert_eq!(without_intra_doc_links("an open [`link"), "an open [`link");
}
