//! The binary's refusals of a bad configuration, which come before it binds the
//! queue (so they need neither root nor NFQUEUE): each names the file and, where
//! there is one, the field. (This test also makes `cargo test --workspace` build
//! the debug `skein-shaper` the namespace harness runs in CI.)

use std::path::PathBuf;
use std::process::Command;

fn shaper_with(name: &str, config: Option<&str>) -> (i32, String, PathBuf) {
    let dir = std::env::temp_dir().join(format!("skein-shaper-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("shaper.json");
    if let Some(text) = config {
        std::fs::write(&path, text).unwrap();
    }
    let out = Command::new(env!("CARGO_BIN_EXE_skein-shaper"))
        .args(["--queue", "7", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let _ = std::fs::remove_dir_all(&dir);
    (out.status.code().unwrap_or(-1), stderr, path)
}

#[test]
fn a_missing_file_is_named() {
    let (code, stderr, path) = shaper_with("missing", None);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains(&path.display().to_string()), "{stderr}");
    assert!(stderr.contains("cannot read"), "{stderr}");
}

#[test]
fn malformed_json_and_unknown_keys_are_refused() {
    for (name, text) in [
        ("truncated", r#"{"destinations": ["10.0.0.2""#),
        ("unknown", r#"{"destinations": [], "defualt": {}}"#),
        (
            "field",
            r#"{"destinations": [], "default": {"delay_msec": 3}}"#,
        ),
    ] {
        let (code, stderr, path) = shaper_with(name, Some(text));
        assert_eq!(code, 1, "{name}: {stderr}");
        assert!(
            stderr.contains(&path.display().to_string()),
            "{name}: {stderr}"
        );
        assert!(
            stderr.contains("not a shaper configuration"),
            "{name}: {stderr}"
        );
    }
}

#[test]
fn an_impossible_value_names_the_link_and_field() {
    let text = r#"{"destinations": ["10.0.0.2", "10.0.0.3"],
        "links": {"10.0.0.3": {"delay_ms": 5, "loss": 1.5}}}"#;
    let (code, stderr, _) = shaper_with("loss", Some(text));
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("link to 10.0.0.3"), "{stderr}");
    assert!(
        stderr.contains("`loss` must be a probability in [0, 1], got 1.5"),
        "{stderr}"
    );

    let text = r#"{"destinations": ["10.0.0.2"], "default": {"jitter_ms": -1}}"#;
    let (code, stderr, _) = shaper_with("jitter", Some(text));
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("`jitter_ms` must be a finite number ≥ 0, got -1"),
        "{stderr}"
    );
}

#[test]
fn a_link_to_an_unlisted_destination_is_refused() {
    let text = r#"{"destinations": ["10.0.0.2"], "links": {"10.0.0.9": {"delay_ms": 5}}}"#;
    let (code, stderr, _) = shaper_with("unlisted", Some(text));
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("10.0.0.9 is not among the destinations"),
        "{stderr}"
    );
}
