//! The one rule for tests that need something outside the Rust toolchain
//! (Chromium, a Python package, root): on a developer's machine they print one
//! `SKIPPED` line naming what to install and pass, so that the README's
//! `cargo test --workspace` is green on a fresh machine; in CI they fail.
//!
//! CI is recognised by `CI` (set by every CI service and by
//! `../shared/scripts/fresh-clone-check`) or `SKEIN_STRICT` (set by `.ci/run`),
//! either set to anything but `""`, `0` or `false`.

/// True where a missing prerequisite is a failure (CI), false where it is a skip.
pub fn strict() -> bool {
    ["CI", "SKEIN_STRICT"].iter().any(|name| {
        std::env::var(name).is_ok_and(|v| !matches!(v.trim(), "" | "0" | "false" | "FALSE"))
    })
}

/// Whether a test may go on: `true` when its prerequisite `what` is `present`.
/// When it is missing, panics in CI (see [`strict`]) with `what` and `install`,
/// and elsewhere prints `SKIPPED: <what> (<install>)` on the terminal (also from
/// a test whose output the harness captures) and returns `false`, for the
/// test to return early and pass.
///
/// ```
/// if !skein_testkit::have(true, "chromium", "apt-get install chromium") {
///     return;
/// }
/// ```
pub fn have(present: bool, what: &str, install: &str) -> bool {
    if present {
        return true;
    }
    assert!(
        !strict(),
        "missing in CI: {what} ({install}); CI or SKEIN_STRICT is set, so this is a failure, not a skip"
    );
    // Straight to the terminal, not through eprintln!: the test harness keeps a
    // passing test's printed output to itself, and a skip must be seen.
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "SKIPPED: {what} ({install})");
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn present_prerequisites_run_everywhere() {
        assert!(have(true, "anything", "nothing to install"));
    }

    #[test]
    fn a_missing_prerequisite_fails_exactly_when_strict() {
        let outcome = std::panic::catch_unwind(|| {
            have(
                false,
                "nothing: skein-testkit's own test of a missing prerequisite",
                "this line is expected",
            )
        });
        match outcome {
            Ok(go_on) => {
                assert!(!strict(), "a missing prerequisite passed in CI");
                assert!(!go_on);
            }
            Err(_) => assert!(strict(), "a missing prerequisite failed outside CI"),
        }
    }
}
