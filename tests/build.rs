//! The system tests link tactus-plant, with the MuJoCo engine when `scripts/test` turns its
//! `mujoco` feature on: give them the same rpath to libmujoco as tactus-plant's own
//! binaries have (an rpath to a folder that does not exist costs nothing).
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
