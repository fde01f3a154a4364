//! What the runtime's process tests share: the shipped scenarios, JSON outputs,
//! and the Python interpreter of the Python tests.
#![allow(dead_code)] // each test file uses its own part

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn scenario(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(file)
}

pub fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A Python interpreter that can import `module`: `SKEIN_PYTHON`, else the venv
/// `.ci/run` makes. `None` (the test prints SKIPPED and passes) on a developer's
/// machine without one; in CI (`skein_testkit::strict`, or `SKEIN_REQUIRE_PYTHON`
/// as `.ci/run` sets it) a missing one is a failure.
pub fn python_with(module: &str) -> Option<PathBuf> {
    let candidate = std::env::var_os("SKEIN_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/ci-venv/bin/python")
        });
    let works = Command::new(&candidate)
        .args(["-c", &format!("import {module}")])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        works || std::env::var_os("SKEIN_REQUIRE_PYTHON").is_none(),
        "{}: no Python with {module} (SKEIN_REQUIRE_PYTHON is set)",
        candidate.display()
    );
    skein_testkit::have(
        works,
        &format!("no Python with {module} at {}", candidate.display()),
        "set SKEIN_PYTHON, or run .ci/run, which makes target/ci-venv",
    )
    .then_some(candidate)
}
