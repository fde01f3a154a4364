//! Helpers shared by the `skein` binary's test files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn skein() -> Command {
    Command::new(env!("CARGO_BIN_EXE_skein"))
}

pub fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name)
}

pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn run_to(dir: &Path, file: &Path, extra: &[&str]) -> std::process::Output {
    skein()
        .arg("run")
        .arg(file)
        .arg("--out")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap()
}

/// A JSON file the run wrote (summary.json, aggregate.json, compare.json).
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}
