//! Every rejected URDF gives its own error, naming the joint or link.

mod common;

use tactus_core::config::ConfigError;
use tactus_core::control::robot::RobotConfig;
use tactus_core::{ModelError, RobotModel};

fn urdf(joints: &str, links: &[&str]) -> String {
    let links: String = links.iter().map(|l| format!("<link name=\"{l}\"/>")).collect();
    format!("<robot name=\"t\">{links}{joints}</robot>")
}

fn revolute(name: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    )
}

fn load(joints: &str, links: &[&str]) -> Result<RobotModel, ModelError> {
    RobotModel::from_urdf_str(&urdf(joints, links), "base", "tip")
}

#[test]
fn missing_tip_link_is_named() {
    let e = load(&revolute("j1", "base", "a"), &["base", "a"]).unwrap_err();
    assert!(matches!(&e, ModelError::MissingLink { link, role } if link == "tip" && role == "tip link"), "{e}");
    assert!(e.to_string().contains("`tip`"));
}

#[test]
fn missing_base_link_is_named() {
    let e = RobotModel::from_urdf_str(&urdf(&revolute("j1", "a", "tip"), &["a", "tip"]), "base", "tip").unwrap_err();
    assert!(matches!(&e, ModelError::MissingLink { link, .. } if link == "base"), "{e}");
}

#[test]
fn joint_naming_a_missing_parent_link_is_named() {
    let e = load(&(revolute("j1", "base", "a") + &revolute("j2", "ghost", "tip")), &["base", "a", "tip"]).unwrap_err();
    assert!(matches!(&e, ModelError::MissingLink { link, role } if link == "ghost" && role.contains("j2")), "{e}");
}

#[test]
fn tip_on_another_branch_is_rejected() {
    let joints = revolute("j1", "base", "a") + &revolute("j2", "other_root", "tip");
    let e = load(&joints, &["base", "a", "other_root", "tip"]).unwrap_err();
    assert!(matches!(&e, ModelError::TipNotBelowBase { root, .. } if root == "other_root"), "{e}");
}

#[test]
fn link_with_two_parents_is_rejected() {
    let joints = revolute("j1", "base", "tip") + &revolute("j2", "a", "tip");
    let e = load(&joints, &["base", "a", "tip"]).unwrap_err();
    assert!(
        matches!(&e, ModelError::TwoParents { link, first, second } if link == "tip" && first == "j1" && second == "j2"),
        "{e}"
    );
}

#[test]
fn floating_joint_is_rejected_by_name() {
    let joints = r#"<joint name="free" type="floating"><parent link="base"/><child link="tip"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(
        matches!(&e, ModelError::UnsupportedJointType { joint, kind } if joint == "free" && kind == "floating"),
        "{e}"
    );
}

#[test]
fn planar_joint_is_rejected_by_name() {
    let joints =
        r#"<joint name="slide2d" type="planar"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(matches!(&e, ModelError::UnsupportedJointType { joint, .. } if joint == "slide2d"), "{e}");
}

#[test]
fn mimic_joint_is_rejected_by_name() {
    let joints = r#"<joint name="m" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="other"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(matches!(&e, ModelError::MimicJoint { joint, mimicked } if joint == "m" && mimicked == "other"), "{e}");
}

#[test]
fn nan_origin_is_rejected_by_joint_and_field() {
    let joints = r#"<joint name="bad" type="revolute"><parent link="base"/><child link="tip"/><origin xyz="0 NaN 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(
        matches!(&e, ModelError::NonFinite { joint, field, .. } if joint == "bad" && *field == "origin xyz"),
        "{e}"
    );
}

#[test]
fn infinite_limit_is_rejected_by_joint_and_field() {
    let joints = r#"<joint name="bad" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/><limit lower="-1" upper="inf" effort="1" velocity="1"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(
        matches!(&e, ModelError::NonFinite { joint, field, .. } if joint == "bad" && *field == "limit upper"),
        "{e}"
    );
}

#[test]
fn zero_axis_is_rejected_by_name() {
    let joints = r#"<joint name="still" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(matches!(&e, ModelError::ZeroAxis { joint } if joint == "still"), "{e}");
}

#[test]
fn inverted_limits_are_rejected_by_name() {
    let joints = r#"<joint name="inv" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/><limit lower="1" upper="-1" effort="1" velocity="1"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(matches!(&e, ModelError::InvertedLimits { joint, .. } if joint == "inv"), "{e}");
}

#[test]
fn negative_velocity_limit_is_rejected_by_name() {
    let joints = r#"<joint name="neg" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="-1"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(
        matches!(&e, ModelError::NegativeLimit { joint, field, .. } if joint == "neg" && *field == "velocity"),
        "{e}"
    );
}

#[test]
fn chain_of_fixed_joints_only_is_rejected() {
    let joints = r#"<joint name="f" type="fixed"><parent link="base"/><child link="tip"/></joint>"#;
    let e = load(joints, &["base", "tip"]).unwrap_err();
    assert!(matches!(e, ModelError::NoMovableJoint { .. }), "{e}");
}

#[test]
fn too_many_joints_is_rejected_with_count() {
    let names: Vec<String> = (0..10).map(|i| format!("l{i}")).collect();
    let mut joints = String::new();
    let mut links: Vec<&str> = vec!["base"];
    let mut parent = "base".to_string();
    for (i, name) in names.iter().enumerate() {
        joints += &revolute(&format!("j{i}"), &parent, name);
        links.push(name);
        parent = name.clone();
    }
    joints += &revolute("jt", &parent, "tip");
    links.push("tip");
    let e = load(&joints, &links).unwrap_err();
    assert!(matches!(e, ModelError::TooManyJoints { count: 11, max: 8, .. }), "{e}");
}

#[test]
fn malformed_xml_is_a_parse_error() {
    let e = RobotModel::from_urdf_str("<robot name=\"x\"><link name=", "base", "tip").unwrap_err();
    assert!(matches!(e, ModelError::Parse(_)), "{e}");
}

#[test]
fn fixed_joints_fold_into_the_next_transform() {
    let joints =
        r#"<joint name="f0" type="fixed"><parent link="base"/><child link="a"/><origin xyz="0 0 0.5"/></joint>"#
            .to_string()
            + &revolute("j1", "a", "b")
            + r#"<joint name="f1" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0.2 0 0"/></joint>"#;
    let m = load(&joints, &["base", "a", "b", "tip"]).expect("loads");
    assert_eq!(m.dof(), 1);
    assert!((m.joints()[0].origin.translation.vector.z - 0.6).abs() < 1e-15);
    assert!((m.tip.translation.vector.x - 0.2).abs() < 1e-15);
}

fn write_config(dir: &std::path::Path, body: &str) -> std::path::PathBuf {
    let path = dir.join("robot.toml");
    std::fs::write(&path, body).expect("write config");
    path
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tactus-test-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    std::fs::copy(common::config_path("planar4.urdf"), d.join("planar4.urdf")).expect("copy urdf");
    d
}

const GOOD: &str = "[robot]\nurdf = \"planar4.urdf\"\nbase_link = \"base\"\ntip_link = \"tip\"\ntask = \"planar\"\n[limits]\nposition = 2.0\nvelocity = 2.0\ntorque = 10.0\n";

#[test]
fn config_rejects_nan_limit_naming_field() {
    let d = temp_dir("nan");
    let p = write_config(&d, &GOOD.replace("velocity = 2.0", "velocity = nan"));
    let e = RobotConfig::load(&p).unwrap_err();
    assert!(matches!(&e, ConfigError::Invalid { field, .. } if field == "limits.velocity[0]"), "{e}");
}

#[test]
fn config_rejects_position_limit_beyond_urdf() {
    let d = temp_dir("beyond");
    let p = write_config(&d, &GOOD.replace("position = 2.0", "position = 2.5"));
    let e = RobotConfig::load(&p).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Invalid { field, rule, .. } if field == "limits.position[0]" && rule.contains("joint1")),
        "{e}"
    );
}

#[test]
fn config_rejects_wrong_per_joint_count() {
    let d = temp_dir("count");
    let p = write_config(&d, &GOOD.replace("torque = 10.0", "torque = [10.0, 10.0]"));
    let e = RobotConfig::load(&p).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Invalid { field, rule, .. } if field == "limits.torque" && rule.contains("exactly 4")),
        "{e}"
    );
}

#[test]
fn config_rejects_unknown_field() {
    let d = temp_dir("unknown");
    let p = write_config(&d, &GOOD.replace("task = \"planar\"", "task = \"planar\"\ntpi_link = \"x\""));
    let e = RobotConfig::load(&p).unwrap_err();
    assert!(matches!(&e, ConfigError::Unknown { .. }), "{e:?}");
    assert!(e.to_string().contains("unknown key `tpi_link` in [robot]") && e.to_string().contains("`tip_link`"), "{e}");
}

#[test]
fn config_rejects_spatial_task_on_four_joints() {
    let d = temp_dir("spatial");
    let p = write_config(&d, &GOOD.replace("\"planar\"", "\"spatial\""));
    let e = RobotConfig::load(&p).unwrap_err();
    assert!(matches!(&e, ConfigError::Invalid { field, .. } if field == "robot.task"), "{e}");
}

#[test]
fn config_reports_a_missing_urdf_with_its_path() {
    let d = temp_dir("nourdf");
    let p = write_config(&d, &GOOD.replace("planar4.urdf", "nothere.urdf"));
    let e = RobotConfig::load(&p).unwrap_err();
    assert!(e.to_string().contains("nothere.urdf"), "{e}");
}

#[test]
fn shipped_iiwa7_config_warns_about_velocity_above_datasheet() {
    let cfg = common::robot("iiwa7.toml");
    assert_eq!(cfg.model.dof(), 7);
    assert!(cfg.warnings.iter().any(|w| w.contains("iiwa7_a1") && w.contains("velocity")), "{:?}", cfg.warnings);
    assert!(!cfg.warnings.iter().any(|w| w.contains("iiwa7_a4")), "{:?}", cfg.warnings);
}
