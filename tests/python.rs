//! The Python client's tests (`python/tests`, pytest) against the real processes, as part
//! of `cargo test --workspace`: the package is installed into a virtual environment under
//! `target/python-venv` (made once, with `iceoryx2`, `pytest`, `numpy` and `pandas` from
//! the package registry), then pytest runs with the release binaries this test built.

use std::path::Path;
use std::process::Command;
use tactus_system_tests::{bin_dir, root, run_checked, serial};

/// The venv with the package installed (re-installed each run: the package is the repo's).
fn venv() -> std::path::PathBuf {
    let dir = root().join("target/python-venv");
    let python = dir.join("bin/python");
    if !python.exists() {
        run_checked("python3 -m venv", Command::new("python3").args(["-m", "venv"]).arg(&dir));
        run_checked(
            "pip install the test dependencies",
            Command::new(&python).args([
                "-m",
                "pip",
                "install",
                "-q",
                "iceoryx2==0.10.0",
                "pytest",
                "numpy",
                "pandas",
                "wheel",
                "setuptools>=61",
            ]),
        );
    }
    // The repo's package, afresh (its dependency is there already; setuptools comes with
    // the venv).
    run_checked(
        "pip install ./python",
        Command::new(&python)
            .args(["-m", "pip", "install", "-q", "--force-reinstall", "--no-deps", "--no-build-isolation"])
            .arg(root().join("python")),
    );
    python
}

#[test]
fn the_python_client_passes_its_tests_against_the_real_processes() {
    let _g = serial();
    let bins = bin_dir();
    let python = venv();
    let out = Command::new(&python)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "python/tests"])
        .current_dir(root())
        .env("TACTUS_BIN_DIR", bins)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run pytest");
    let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    println!("{text}");
    assert!(out.status.success(), "pytest failed:\n{text}");
    // Nothing skipped: every test ran (pandas and numpy are installed here).
    assert!(!text.contains("skipped"), "a Python test was skipped:\n{text}");
    assert!(Path::new(&root().join("python/tactus/wire.json")).exists());
}
