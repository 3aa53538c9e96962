//! The wire description other languages build their message types from
//! (`python/tactus/wire.json`): every `#[repr(C)]` message of `core/src/wire/messages.rs` with its
//! pinned type name, size, alignment and each field's offset and type, the wire enums'
//! codes and names, the schema version and the service names.
//!
//! The fields are read from the source's declarations (declaration order is the layout of
//! a `#[repr(C)]` struct) and laid out by C's rules; each message's computed size and
//! alignment must equal what the compiler gives, so a field added, removed, retyped or
//! moved changes the description and this test fails until the file is regenerated
//! (`TACTUS_BLESS=1 cargo test -p tactus-core --test wire_layout`). The Python package
//! then checks the same description against ctypes' own layout of the structures it
//! builds, so the two languages cannot drift apart unnoticed.

use serde_json::{json, Value};
use std::collections::BTreeMap;
use tactus_core::wire::messages::{
    places, service_settings, AcceptedOrder, Fault, JointCommand, LinkKind, LinkQuality, LinkSession, Mode, Phase,
    PlantState, Request, RequestKind, Response, RobotLinkStatus, ServiceNames, TaskKind, Telemetry, TickRecord,
    TickStatus, WireSetpoint, REASON_LEN, ROBOT_NAME_LEN, SCHEMA_VERSION,
};
use tactus_core::MAX_JOINTS;

const SOURCE: &str = include_str!("../src/wire/messages.rs");

/// One declared field: name and type text.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: String,
}

/// The `#[repr(C)]` structs with a pinned type name, in source order.
fn declared_structs() -> Vec<(String, String, Vec<Field>)> {
    let lines: Vec<&str> = SOURCE.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim() == "#[repr(C)]" {
            let type_name = lines[i + 1]
                .trim()
                .strip_prefix("#[type_name(\"")
                .and_then(|s| s.strip_suffix("\")]"))
                .map(str::to_owned);
            let decl = lines[i + 2].trim();
            if let (Some(type_name), Some(name)) =
                (type_name, decl.strip_prefix("pub struct ").and_then(|s| s.strip_suffix(" {")))
            {
                let mut fields = Vec::new();
                let mut j = i + 3;
                while lines[j].trim() != "}" {
                    let l = lines[j].trim();
                    if let Some(f) = l.strip_prefix("pub ").and_then(|s| s.strip_suffix(',')) {
                        let (n, t) = f.split_once(": ").expect("`name: type`");
                        fields.push(Field { name: n.to_owned(), ty: t.to_owned() });
                    }
                    j += 1;
                }
                out.push((name.to_owned(), type_name, fields));
                i = j;
            }
        }
        i += 1;
    }
    out
}

/// (size, alignment, element type, array length) of a field type; nested messages by name.
fn type_shape(ty: &str, known: &BTreeMap<String, (usize, usize)>) -> (usize, usize, String, Option<usize>) {
    let consts = |n: &str| match n {
        "MAX_JOINTS" => MAX_JOINTS,
        "REASON_LEN" => REASON_LEN,
        "ROBOT_NAME_LEN" => ROBOT_NAME_LEN,
        n => n.parse().unwrap_or_else(|_| panic!("array length `{n}`")),
    };
    if let Some(inner) = ty.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
        let (elem, n) = inner.split_once("; ").expect("[T; N]");
        let (size, align, scalar, inner_len) = type_shape(elem, known);
        assert!(inner_len.is_none(), "arrays of arrays are not on the wire");
        return (size * consts(n), align, scalar, Some(consts(n)));
    }
    match ty {
        "u8" | "i8" => (1, 1, ty.to_owned(), None),
        "u16" | "i16" => (2, 2, ty.to_owned(), None),
        "u32" | "i32" | "f32" => (4, 4, ty.to_owned(), None),
        "u64" | "i64" | "f64" => (8, 8, ty.to_owned(), None),
        other => {
            let &(size, align) = known.get(other).unwrap_or_else(|| panic!("type `{other}` is not a wire type"));
            (size, align, other.to_owned(), None)
        }
    }
}

/// The compiler's size and alignment of each message.
fn compiled() -> BTreeMap<&'static str, (usize, usize)> {
    fn of<T>() -> (usize, usize) {
        (std::mem::size_of::<T>(), std::mem::align_of::<T>())
    }
    BTreeMap::from([
        ("RobotLinkStatus", of::<RobotLinkStatus>()),
        ("PlantState", of::<PlantState>()),
        ("JointCommand", of::<JointCommand>()),
        ("WireSetpoint", of::<WireSetpoint>()),
        ("Request", of::<Request>()),
        ("Telemetry", of::<Telemetry>()),
        ("Response", of::<Response>()),
        ("TickRecord", of::<TickRecord>()),
        ("AcceptedOrder", of::<AcceptedOrder>()),
    ])
}

fn enums() -> Value {
    fn table<T: Copy>(all: &[T], code: fn(T) -> u32, name: fn(T) -> &'static str) -> Value {
        all.iter().map(|&v| json!({ "code": code(v), "name": name(v) })).collect()
    }
    json!({
        "Mode": table(Mode::ALL, Mode::code, Mode::name),
        "Fault": table(Fault::ALL, Fault::code, Fault::name),
        "Phase": table(Phase::ALL, Phase::code, Phase::name),
        "TickStatus": table(TickStatus::ALL, TickStatus::code, TickStatus::name),
        "RequestKind": table(RequestKind::ALL, RequestKind::code, RequestKind::name),
        "TaskKind": table(TaskKind::ALL, TaskKind::code, TaskKind::name),
        "LinkKind": table(LinkKind::ALL, LinkKind::code, LinkKind::name),
        "LinkSession": table(LinkSession::ALL, LinkSession::code, LinkSession::name),
        "LinkQuality": table(LinkQuality::ALL, LinkQuality::code, LinkQuality::name),
    })
}

/// The whole description, as the file holds it.
fn description() -> Value {
    let compiled = compiled();
    let mut known: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut messages = Vec::new();
    for (name, type_name, fields) in declared_structs() {
        let (mut offset, mut align) = (0usize, 1usize);
        let mut out = Vec::new();
        for f in &fields {
            let (size, a, element, length) = type_shape(&f.ty, &known);
            offset = offset.div_ceil(a) * a;
            out.push(json!({ "name": f.name, "type": element, "length": length, "offset": offset, "size": size }));
            offset += size;
            align = align.max(a);
        }
        let size = offset.div_ceil(align) * align;
        let &(real_size, real_align) =
            compiled.get(name.as_str()).unwrap_or_else(|| panic!("message `{name}` missing from this test's list"));
        assert_eq!((size, align), (real_size, real_align), "{name}: the declared fields do not lay out as compiled");
        known.insert(name.clone(), (size, align));
        messages.push(json!({ "name": name, "type_name": type_name, "size": size, "align": align, "fields": out }));
    }
    assert_eq!(messages.len(), compiled.len(), "every message with a pinned type name is described");
    let names = ServiceNames::for_instance("INSTANCE").expect("a valid name");
    json!({
        "comment": "Generated by core/tests/wire_layout.rs from core/src/wire/messages.rs; do not edit (TACTUS_BLESS=1 cargo test -p tactus-core --test wire_layout).",
        "schema_version": SCHEMA_VERSION,
        "max_joints": MAX_JOINTS,
        "reason_len": REASON_LEN,
        "services": {
            "state_board": names.state_board,
            "state_event": names.state_event,
            "command_board": names.command_board,
            "command_event": names.command_event,
            "control": names.control,
            "telemetry": names.telemetry,
            "trace": names.trace,
        },
        "service_settings": {
            "control": {
                "max_clients": service_settings::CONTROL_MAX_CLIENTS,
                "max_active_requests_per_client": service_settings::CONTROL_MAX_REQUESTS_IN_FLIGHT,
                "max_response_buffer_size": service_settings::CONTROL_RESPONSE_BUFFER,
                "max_nodes": service_settings::CONTROL_MAX_NODES,
            },
            "telemetry": {
                "max_subscribers": service_settings::TELEMETRY_MAX_SUBSCRIBERS,
                "max_nodes": service_settings::TELEMETRY_MAX_NODES,
                "history_size": service_settings::TELEMETRY_HISTORY,
                "subscriber_max_buffer_size": service_settings::TELEMETRY_BUFFER,
            },
            "trace": {
                "max_subscribers": service_settings::TRACE_MAX_SUBSCRIBERS,
                "max_nodes": service_settings::TRACE_MAX_NODES,
                "history_size": service_settings::TRACE_HISTORY,
                "subscriber_max_buffer_size": service_settings::TRACE_BUFFER,
            },
        },
        "places": {
            "runtime_dir_env": places::RUNTIME_DIR_ENV,
            "default_runtime_dir": places::DEFAULT_RUNTIME_DIR,
            "control_socket_file": places::CONTROL_SOCKET_FILE,
            "user_domain_root": places::USER_DOMAIN_ROOT,
            "user_domain_prefix": places::USER_DOMAIN_PREFIX,
        },
        "messages": messages,
        "enums": enums(),
    })
}

fn file() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../python/tactus/wire.json")
}

#[test]
fn the_wire_description_for_other_languages_matches_the_compiled_messages() {
    let text = format!("{}\n", serde_json::to_string_pretty(&description()).expect("json"));
    if std::env::var_os("TACTUS_BLESS").is_some() {
        std::fs::write(file(), &text).expect("write wire.json");
    }
    let on_disk = std::fs::read_to_string(file()).unwrap_or_default();
    assert!(
        on_disk == text,
        "python/tactus/wire.json is not the description of core/src/wire/messages.rs: regenerate it with \
         `TACTUS_BLESS=1 cargo test -p tactus-core --test wire_layout` (and bump the Python side if a field moved)"
    );
}

#[test]
fn the_layout_reader_catches_a_field_it_cannot_place() {
    // A struct whose declared fields would not lay out as compiled is refused: shown on the
    // real Telemetry with one field's type changed in the source text.
    let structs = declared_structs();
    let (_, _, fields) = structs.iter().find(|(n, _, _)| n == "Telemetry").expect("Telemetry");
    let mut known = BTreeMap::new();
    for (n, (s, a)) in compiled() {
        known.insert(n.to_owned(), (s, a));
    }
    let layout = |fields: &[Field]| {
        let (mut offset, mut align) = (0usize, 1usize);
        for f in fields {
            let (size, a, _, _) = type_shape(&f.ty, &known);
            offset = offset.div_ceil(a) * a + size;
            align = align.max(a);
        }
        offset.div_ceil(align) * align
    };
    assert_eq!(layout(fields), std::mem::size_of::<Telemetry>());
    let mut changed = fields.clone();
    let i = changed.iter().position(|f| f.ty == "u32").expect("a u32 field");
    changed[i].ty = "u64".into();
    assert_ne!(layout(&changed), std::mem::size_of::<Telemetry>(), "a widened field changes the layout");
}
