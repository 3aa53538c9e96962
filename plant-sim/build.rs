//! With the `mujoco` feature, tactus-plant's binaries, tests and examples find libmujoco
//! at run time where they were linked against it (an rpath), so neither `cargo test` nor
//! an installed `tactus-sim` needs `LD_LIBRARY_PATH`.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some() {
        if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
            println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
        }
    }
}
