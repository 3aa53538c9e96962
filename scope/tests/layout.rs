//! The shipped Foxglove layout (`configs/foxglove/tactus.json`) names only channels and
//! fields that exist: a renamed topic or tick field breaks this test, not a user's panel.

use serde_json::Value;
use tactus_core::wire::messages::TickRecord;
use tactus_scope::channels::{tick_json, topics};

fn strings<'a>(v: &'a Value, out: &mut Vec<(&'a str, &'a str)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                if let Value::String(s) = x {
                    out.push((k.as_str(), s.as_str()));
                }
                if k == "topics" {
                    if let Value::Object(t) = x {
                        out.extend(t.keys().map(|name| ("topics", name.as_str())));
                    }
                }
                strings(x, out);
            }
        }
        Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
        _ => {}
    }
}

#[test]
fn the_shipped_layout_names_only_existing_channels_and_fields() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/foxglove/tactus.json"))
        .expect("the layout");
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    let known = [
        topics::TICK,
        topics::TELEMETRY,
        topics::ORDER,
        topics::DESCRIPTION,
        topics::ROBOT_DESCRIPTION,
        topics::TF,
        topics::TCP,
        topics::TARGET,
        topics::SCENE,
        topics::LOG,
    ];
    let mut tick = TickRecord::empty();
    tick.dof = 7;
    let fields = tick_json(&tick);
    let mut named = Vec::new();
    strings(&layout, &mut named);
    let mut checked = 0;
    for (key, value) in named {
        if !["value", "topic", "topicPath", "topicToRender", "topics"].contains(&key) {
            continue;
        }
        let (topic, path) = value.split_once('.').unwrap_or((value, ""));
        let compared = topic.strip_prefix("/tactus/compare/").and_then(|r| r.strip_suffix("/tick"));
        let is_tick = topic == topics::TICK || compared.is_some_and(|c| topics::compare(c) == topic);
        assert!(known.contains(&topic) || is_tick, "{key} = {value}: no such channel");
        if is_tick && !path.is_empty() {
            let field = path.split('[').next().expect("a field");
            assert!(fields.get(field).is_some(), "{value}: the tick has no field {field}");
            if let Some(i) = path.split('[').nth(1).and_then(|r| r.trim_end_matches(']').parse::<usize>().ok()) {
                assert!(fields[field].as_array().is_some_and(|a| i < a.len()), "{value}: index out of range");
            }
        }
        checked += 1;
    }
    assert!(checked >= 15, "the layout's panels name {checked} channels");
}
