//! KUKA's FRI Client SDK 1.15 built from its vendored source (`FRI-Client-SDK_Cpp-1.15.zip`
//! beside this file) with the flags of the SDK's own GNU make build: the harness
//! (`harness.cpp`) and the SDK's example `LBRJointSineOverlay` app. Shared by
//! `fri/tests/sdk.rs` and the system test `tests/fri.rs`. Needs gcc, g++ and unzip.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The SDK's compiler flags (`build/GNUMake/tools.mak`).
const SDK_FLAGS: &[&str] = &[
    "-O2",
    "-DHAVE_SOCKLEN_T",
    "-DPB_SYSTEM_HEADER=\"pb_syshdr.h\"",
    "-DPB_FIELD_16BIT",
    "-DHAVE_STDINT_H",
    "-DHAVE_STDDEF_H",
    "-DHAVE_STDBOOL_H",
    "-DHAVE_STDLIB_H",
    "-DHAVE_STRING_H",
];

fn run(what: &str, cmd: &mut Command) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what}:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The SDK's programs, built once per test binary from the vendored zip: the harness and
/// the SDK's example `LBRJointSineOverlay` app.
pub struct Sdk {
    /// The harness (`tests/fri.rs` runs only the app).
    #[allow(dead_code)]
    pub harness: PathBuf,
    /// `LBRJointSineOverlayApp` (`[hostname [port [jointMask [frequency [amplitude]]]]]`;
    /// it listens on port 30200 by default).
    pub sine_app: PathBuf,
}

pub fn built() -> &'static Sdk {
    static SDK: OnceLock<Sdk> = OnceLock::new();
    SDK.get_or_init(|| {
        let here = Path::new(file!()).parent().map(|d| d.to_path_buf()).unwrap_or_default();
        let here = if here.is_absolute() { here } else { workspace_root().join(here) };
        let dir = std::env::temp_dir().join(format!("fri-sdk-1.15-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for sub in ["lib", "harness", "sine"] {
            std::fs::create_dir_all(dir.join(sub)).expect("scratch dir");
        }
        run(
            "unzip the SDK",
            Command::new("unzip")
                .arg("-q")
                .arg(here.join("FRI-Client-SDK_Cpp-1.15.zip"))
                .arg("-d")
                .arg(dir.join("sdk")),
        );
        let src = dir.join("sdk/src");
        let includes: Vec<String> = [
            dir.join("sdk/include"),
            src.join("nanopb-0.2.8"),
            src.join("protobuf_gen"),
            src.join("protobuf"),
            src.join("base"),
        ]
        .iter()
        .map(|p| format!("-I{}", p.display()))
        .collect();
        let files = |folder: &Path, ext: &str| -> Vec<PathBuf> {
            let mut v: Vec<PathBuf> = std::fs::read_dir(folder)
                .expect("SDK folder")
                .map(|e| e.expect("entry").path())
                .filter(|p| p.extension().is_some_and(|e| e == ext))
                .collect();
            v.sort();
            v
        };
        let compile = |what: &str, compiler: &str, out: &str, sources: Vec<PathBuf>| {
            run(
                what,
                Command::new(compiler)
                    .current_dir(dir.join(out))
                    .args(SDK_FLAGS)
                    .args(&includes)
                    .arg("-c")
                    .args(sources),
            );
        };
        let c = [
            "nanopb-0.2.8/pb_encode.c",
            "nanopb-0.2.8/pb_decode.c",
            "protobuf_gen/FRIMessages.pb.c",
            "protobuf/pb_frimessages_callbacks.c",
        ];
        compile(
            "gcc (the SDK's nanopb and its generated tables)",
            "gcc",
            "lib",
            c.iter().map(|f| src.join(f)).collect(),
        );
        let cpp: Vec<PathBuf> = ["protobuf", "base", "client_lbr", "client_trafo", "connection"]
            .iter()
            .flat_map(|d| files(&src.join(d), "cpp"))
            .collect();
        compile("g++ (the SDK's client library)", "g++", "lib", cpp);
        compile("g++ (the harness)", "g++", "harness", vec![here.join("harness.cpp")]);
        compile(
            "g++ (the SDK's LBRJointSineOverlay example)",
            "g++",
            "sine",
            files(&dir.join("sdk/example/LBRJointSineOverlay"), "cpp"),
        );
        let link = |name: &str, folder: &str| -> PathBuf {
            let exe = dir.join(name);
            let mut objects = files(&dir.join("lib"), "o");
            objects.extend(files(&dir.join(folder), "o"));
            run(&format!("link {name}"), Command::new("g++").arg("-o").arg(&exe).args(&objects));
            exe
        };
        Sdk { harness: link("harness-bin", "harness"), sine_app: link("LBRJointSineOverlayApp", "sine") }
    })
}

/// The workspace's root: `file!()` is relative to it.
fn workspace_root() -> PathBuf {
    let mut dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    while !dir.join("Cargo.lock").exists() {
        if !dir.pop() {
            break;
        }
    }
    dir
}
