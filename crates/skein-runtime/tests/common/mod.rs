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
/// `.ci/run` makes. `None` (the test says it skipped) unless `SKEIN_REQUIRE_PYTHON`
/// is set, as CI sets it, which makes a missing one a failure.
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
    if works {
        return Some(candidate);
    }
    assert!(
        std::env::var_os("SKEIN_REQUIRE_PYTHON").is_none(),
        "{}: no Python with {module} (SKEIN_REQUIRE_PYTHON is set)",
        candidate.display()
    );
    eprintln!(
        "SKIPPED: no Python with {module} at {} (set SKEIN_PYTHON, or run .ci/run)",
        candidate.display()
    );
    None
}
