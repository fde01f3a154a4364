//! Scenarios given as a table rather than a file (the Python binding's dicts and
//! overrides): the deserializer's complaints turned into field errors, naming the
//! field by its dotted path (`controller.eta1`, `uav[1].offset_m`), never a line
//! and column of a document the user did not write.

use crate::IoError;
use std::path::Path;

/// The error of deserializing a table at `origin` as a field error.
pub(super) fn field_error(
    origin: &Path,
    e: serde_path_to_error::Error<toml::de::Error>,
) -> IoError {
    let at = e.path().to_string();
    let at = if at == "." { String::new() } else { at };
    let message = e.inner().message().trim_end().to_string();
    let (field, message) = explain(&at, &message);
    IoError::Invalid {
        path: origin.to_path_buf(),
        field,
        message,
    }
}

/// The field and the message for serde's `message` at the path `at`.
fn explain(at: &str, message: &str) -> (String, String) {
    let join = |name: &str| {
        if at.is_empty() || at == name || at.ends_with(&format!(".{name}")) {
            if at.is_empty() {
                name.to_string()
            } else {
                at.to_string()
            }
        } else {
            format!("{at}.{name}")
        }
    };
    if let Some(rest) = message.strip_prefix("unknown field `") {
        let (name, expected) = split_expected(rest);
        return (
            join(name),
            format!("unknown field{}", suggestion(name, &expected)),
        );
    }
    if let Some(rest) = message.strip_prefix("unknown variant `") {
        let (name, expected) = split_expected(rest);
        let known = if expected.is_empty() {
            String::new()
        } else {
            format!("; one of {}", quoted(&expected))
        };
        return (
            at.to_string(),
            format!(
                "unknown value \"{name}\"{}{known}",
                suggestion(name, &expected)
            ),
        );
    }
    if let Some(rest) = message.strip_prefix("missing field `") {
        let name = rest.split('`').next().unwrap_or(rest);
        return (join(name), "missing".to_string());
    }
    if let Some(rest) = message.strip_prefix("invalid type: ") {
        if let Some((got, expected)) = rest.split_once(", expected ") {
            return (
                at.to_string(),
                format!(
                    "expected {}, got {}",
                    expected_word(expected),
                    got_word(got)
                ),
            );
        }
    }
    (at.to_string(), message.to_string())
}

/// `name`, and the names after "expected one of", from "name`, expected one of `a`, `b`".
fn split_expected(rest: &str) -> (&str, Vec<&str>) {
    let (name, tail) = rest.split_once('`').unwrap_or((rest, ""));
    let expected = tail.split('`').skip(1).step_by(2).collect();
    (name, expected)
}

fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ")
}

/// " (did you mean `x`?)" for the nearest known name, if one is near.
fn suggestion(name: &str, known: &[&str]) -> String {
    known
        .iter()
        .map(|k| (edit_distance(name, k), *k))
        .filter(|(d, k)| *d <= (k.len().max(name.len()) / 3).max(2))
        .min()
        .map_or_else(String::new, |(_, k)| format!(" (did you mean `{k}`?)"))
}

/// Levenshtein distance between `a` and `b` (characters).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let next = (row[j + 1] + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// serde's name of the type it wanted, in the scenario format's words.
fn expected_word(expected: &str) -> String {
    match expected {
        "f64" | "f32" => "a number".into(),
        "u8" | "u16" | "u32" | "u64" | "usize" | "i8" | "i16" | "i32" | "i64" | "isize" => {
            "a whole number".into()
        }
        "a boolean" | "bool" => "true or false".into(),
        "a sequence" => "an array".into(),
        e if e.starts_with("struct ") || e == "a map" => "a table".into(),
        e if e.starts_with("an array of length ") || e.starts_with("a tuple of size ") => {
            let n = e.rsplit(' ').next().unwrap_or("");
            format!("an array of {n} numbers")
        }
        other => other.into(),
    }
}

/// serde's description of the value it got, as the user wrote it.
fn got_word(got: &str) -> String {
    if let Some(s) = got.strip_prefix("string ") {
        return s.to_string();
    }
    for prefix in ["floating point ", "integer ", "boolean "] {
        if let Some(v) = got.strip_prefix(prefix) {
            return v.trim_matches('`').to_string();
        }
    }
    match got {
        "sequence" => "an array".into(),
        "map" => "a table".into(),
        other => other.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_messages_become_field_messages() {
        assert_eq!(
            explain(
                "controller.eta1",
                "invalid type: string \"fast\", expected f64"
            ),
            (
                "controller.eta1".into(),
                "expected a number, got \"fast\"".into()
            )
        );
        assert_eq!(
            explain(
                "controller",
                "unknown field `etaa1`, expected one of `kind`, `eta1`, `q_weight`"
            ),
            (
                "controller.etaa1".into(),
                "unknown field (did you mean `eta1`?)".into()
            )
        );
        assert_eq!(
            explain("", "unknown field `zzzz`, expected one of `schema`, `name`"),
            ("zzzz".into(), "unknown field".into())
        );
        assert_eq!(
            explain("sim", "missing field `duration_s`"),
            ("sim.duration_s".into(), "missing".into())
        );
        assert_eq!(
            explain(
                "controller.kind",
                "unknown variant `formatoin`, expected one of `pid`, `formation`"
            ),
            (
                "controller.kind".into(),
                "unknown value \"formatoin\" (did you mean `formation`?); one of \"pid\", \"formation\""
                    .into()
            )
        );
        assert_eq!(
            explain(
                "uav[0].offset_m",
                "invalid type: integer `3`, expected a sequence"
            )
            .1,
            "expected an array, got 3"
        );
    }

    #[test]
    fn edit_distance_counts_single_character_edits() {
        assert_eq!(edit_distance("etaa1", "eta1"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("same", "same"), 0);
    }
}
