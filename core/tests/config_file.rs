//! Config files refuse what they do not know: a typo in any table of a robot config or a
//! scenario is an error naming the file, the key and the nearest valid name.

use std::path::{Path, PathBuf};
use tactus_core::config::file::{fields_of, nearest, ConfigFile};
use tactus_core::config::scenario::Scenario;
use tactus_core::config::ConfigError;
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::settings::ControllerSettings;

fn configs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

/// A copy of a shipped file with `from` replaced by `to`, in the temp directory; relative
/// paths inside it (the URDF, a scenario's robot) made absolute.
fn edited(name: &str, from: &str, to: &str) -> PathBuf {
    let src = configs().join(name);
    let text = std::fs::read_to_string(&src).expect("shipped file");
    assert!(text.contains(from), "{name} has no `{from}`");
    let dir = src.parent().expect("dir").to_str().expect("utf-8").to_owned();
    let text = text
        .replace(from, to)
        .replace("urdf = \"", &format!("urdf = \"{dir}/"))
        .replace("robot = \"../", &format!("robot = \"{dir}/../"));
    let tag: String = to.chars().filter(|c| c.is_ascii_alphanumeric()).collect();
    let out = std::env::temp_dir().join(format!("tactus-typo-{}-{tag}-{}", std::process::id(), name.replace('/', "-")));
    std::fs::write(&out, text).expect("write");
    out
}

fn unknown(result: Result<impl std::fmt::Debug, ConfigError>) -> String {
    match result {
        Err(e @ ConfigError::Unknown { .. }) => e.to_string(),
        other => panic!("expected an unknown-name error, got {other:?}"),
    }
}

fn robot(path: &Path) -> Result<RobotConfig, ConfigError> {
    RobotConfig::load(path)
}

#[test]
fn a_typo_in_any_table_of_a_robot_config_is_named_with_a_suggestion() {
    for (from, to, expected) in [
        ("[controller]", "[controler]", "unknown section `controler`"),
        ("tip_link =", "tip_lnk =", "unknown key `tip_lnk` in [robot]"),
        ("torque = 10.0", "torqe = 10.0", "unknown key `torqe` in [limits]"),
        ("alpha = 10.0", "alpah = 10.0", "unknown key `alpah` in [controller]"),
    ] {
        let path = edited("planar4.toml", from, to);
        let e = unknown(robot(&path));
        assert!(e.contains(expected), "{e}");
        let right = from.trim_matches(|c| c == '[' || c == ']').split([' ', '=']).next().expect("name");
        assert!(e.contains(&format!("did you mean `{right}`?")), "{e}");
        assert!(e.contains(path.to_str().expect("utf-8")), "names the file: {e}");
    }
}

#[test]
fn every_unknown_name_is_listed_not_only_the_first() {
    let path = edited("iiwa7.toml", "[controller]", "[controler]");
    let text =
        "speed = 3\n".to_owned() + &std::fs::read_to_string(&path).expect("read").replace("[daemon]", "[deamon]");
    std::fs::write(&path, text).expect("write");
    let file = ConfigFile::read(&path).expect("TOML");
    let errors: Vec<String> =
        file.unknown_names(&tactus_core::config::ROBOT_TABLES_AND_OTHERS).iter().map(ToString::to_string).collect();
    assert_eq!(errors.len(), 3, "{errors:?}");
    assert!(errors.iter().any(|e| e.contains("`deamon`") && e.contains("`daemon`")), "{errors:?}");
    assert!(errors.iter().any(|e| e.contains("unknown key `speed`")), "{errors:?}");
}

#[test]
fn a_typo_in_any_table_of_a_scenario_is_named_with_a_suggestion() {
    for (from, to, expected, right) in [
        ("settle =", "setle =", "unknown key `setle`", "settle"),
        ("[plant]", "[plnat]", "unknown section `plnat`", "plant"),
        ("[paper]", "[papers]", "unknown section `papers`", "paper"),
        ("surface =", "surfce =", "unknown key `surfce` in [plant]", "surface"),
        ("tau_final_rnn", "tau_final_rn", "unknown key `tau_final_rn` in [paper]", "tau_final_rnn"),
        ("force =", "forse =", "unknown key `forse` in [setpoint]", "force"),
    ] {
        let path = edited("scenarios/planar-point.toml", from, to);
        let e = unknown(Scenario::load(&path));
        assert!(e.contains(expected) && e.contains(&format!("did you mean `{right}`?")), "{from} → {to}: {e}");
    }
    // A scenario's [controller] table, and an override on the command line.
    let path = edited("scenarios/iiwa-point.toml", "[controller]", "[controller]\nmuu = 0.1");
    let e = unknown(Scenario::load(&path));
    assert!(e.contains("unknown key `muu` in [controller]") && e.contains("did you mean `mu`?"), "{e}");
    let mut set = toml::Table::new();
    set.insert("max_iteration".into(), toml::Value::Integer(5));
    let e = unknown(Scenario::load_with(&configs().join("scenarios/iiwa-point.toml"), &set));
    assert!(e.contains("`max_iteration` in --set") && e.contains("did you mean `max_iterations`?"), "{e}");
}

#[test]
fn the_shipped_files_are_clean() {
    for name in ["planar4.toml", "iiwa7.toml", "iiwa14.toml"] {
        robot(&configs().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    for entry in std::fs::read_dir(configs().join("scenarios")).expect("scenarios") {
        let path = entry.expect("entry").path();
        Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

#[test]
fn field_names_come_from_the_types_and_suggestions_only_for_near_misses() {
    let fields = fields_of::<ControllerSettings>();
    assert!(fields.contains(&"max_normal_speed") && fields.contains(&"cold_start_iterations"), "{fields:?}");
    assert_eq!(nearest("stifness", fields), Some("stiffness"));
    assert_eq!(nearest("varient", fields), Some("variant"));
    assert_eq!(nearest("banana", fields), None, "no suggestion for a name that is nothing like any");
}
