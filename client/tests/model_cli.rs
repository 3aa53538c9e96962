//! `tactus model check|fk` as a user runs it: the built binary, real config files.

use std::process::Command;

fn tactus(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tactus"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(args)
        .output()
        .expect("run tactus");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn model_check_prints_joints_and_tcp_at_zero() {
    let (code, out, _) = tactus(&["model", "check", "configs/iiwa7.toml"]);
    assert_eq!(code, 0);
    assert!(out.contains("iiwa7_a7"), "{out}");
    assert!(out.contains("TCP at zero: [0.0000, 0.0000, 1.4610] m"), "{out}");
}

#[test]
fn model_check_of_a_missing_file_fails_with_its_name() {
    let (code, _, err) = tactus(&["model", "check", "configs/nope.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("nope.toml"), "{err}");
}

#[test]
fn fk_json_has_the_documented_keys_and_shapes() {
    let (code, out, err) = tactus(&[
        "model",
        "fk",
        "configs/iiwa7.toml",
        "--q",
        "-0.118,0.736,-0.004,-1.574,0.004,0.831,-0.909",
        "--force",
        "0,0,5",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    let p: Vec<f64> = serde_json::from_value(v["p"].clone()).expect("p");
    assert!((p[0] - 0.56).abs() < 1e-3 && (p[1] + 0.068).abs() < 1e-3 && (p[2] - 0.046).abs() < 1e-3, "{p:?}");
    assert_eq!(v["R"].as_array().map(|r| r.len()), Some(3));
    assert_eq!(v["J"].as_array().map(|r| r.len()), Some(6));
    assert_eq!(v["J"][0].as_array().map(|r| r.len()), Some(7));
    assert_eq!(v["H"].as_array().map(|r| r.len()), Some(7));
    let tau: Vec<f64> = serde_json::from_value(v["tau"].clone()).expect("tau");
    let norm = tau.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm - 3.19).abs() < 0.01, "{norm}");
    assert_eq!(v["grad"].as_array().map(|r| r.len()), Some(7));
}

#[test]
fn fk_without_force_has_no_torque_keys() {
    let (code, out, _) = tactus(&["model", "fk", "configs/planar4.toml", "--q", "0,0,0,0", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert!(v.get("tau").is_none() && v.get("H").is_none());
    assert!((v["p"][0].as_f64().unwrap_or(0.0) - 0.4).abs() < 1e-12);
}

#[test]
fn fk_rejects_wrong_joint_count_non_numbers_and_nan() {
    for (q, needle) in [("1,2", "has 2 values"), ("1,x,2,3", "`x` is not a number"), ("1,NaN,2,3", "must be finite")] {
        let (code, _, err) = tactus(&["model", "fk", "configs/planar4.toml", "--q", q]);
        assert_eq!(code, 3, "{q}");
        assert!(err.contains(needle), "{q}: {err}");
    }
    let (code, _, err) = tactus(&["model", "fk", "configs/planar4.toml", "--q", "0,0,0,0", "--force", "1"]);
    assert_eq!(code, 3);
    assert!(err.contains("--force has 1 values"), "{err}");
}
