//! Paths into the workspace (`params/`, the fixtures) and the `plant-sim`
//! binary for end-to-end CLI checks.

use crate::SuiteError;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root (`hil-tests/..`).
pub fn root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .map_or_else(|| manifest.join(".."), Path::to_owned)
}

/// A file under `params/scenarios/` (`rel` as in the tables, e.g.
/// `events/scr18-phase-jump-plus20.toml`).
pub fn scenario(rel: &str) -> PathBuf {
    root().join("params").join("scenarios").join(rel)
}

/// A file under `hil-tests/fixtures/`.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

/// `path` relative to the workspace root when it lies inside it (for
/// messages), else as given.
pub fn display(path: &Path) -> String {
    let root = root();
    path.strip_prefix(&root)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The `plant-sim` binary, built by `cargo build` on first use (once per
/// test process) with the profile of the running test: `--release` when the
/// test runs from `target/release`, else `--profile test` (the profile the
/// test's own dependencies were built with, so nothing is recompiled but
/// the binary). `cargo build` is a no-op when the binary is fresh, so the
/// binary always matches the sources. The target directory is the one the
/// running test lives in (`<target>/<profile>/deps/<test>`).
pub fn plant_sim_binary() -> Result<PathBuf, SuiteError> {
    static BIN: OnceLock<Result<PathBuf, SuiteError>> = OnceLock::new();
    BIN.get_or_init(build_plant_sim).clone()
}

fn build_plant_sim() -> Result<PathBuf, SuiteError> {
    let fail = |reason: String| SuiteError::tool("building plant-sim", reason);
    let exe = std::env::current_exe()
        .map_err(|e| fail(format!("cannot find the test executable: {e}")))?;
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .ok_or_else(|| fail(format!("{}: not in <target>/<profile>/deps", exe.display())))?;
    let target_dir = profile_dir.parent().ok_or_else(|| {
        fail(format!(
            "{}: no target directory above it",
            profile_dir.display()
        ))
    })?;
    let release = profile_dir.file_name().is_some_and(|n| n == "release");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(root())
        .args([
            "build",
            "--quiet",
            "-p",
            "plant-sim",
            "--bin",
            "plant-sim",
            "--target-dir",
        ])
        .arg(target_dir);
    if release {
        cmd.arg("--release");
    } else {
        cmd.args(["--profile", "test"]);
    }
    let out = cmd
        .output()
        .map_err(|e| fail(format!("cannot run cargo: {e}")))?;
    if !out.status.success() {
        return Err(fail(format!(
            "`cargo build -p plant-sim` failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    let bin = profile_dir.join(format!("plant-sim{}", std::env::consts::EXE_SUFFIX));
    if bin.is_file() {
        Ok(bin)
    } else {
        Err(fail(format!(
            "cargo built plant-sim but {} is missing",
            bin.display()
        )))
    }
}
