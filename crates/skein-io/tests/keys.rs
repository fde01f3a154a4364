//! Every key errors name (`skein_sim::scenario::keys`) is a documented key of the
//! scenario format: its section in docs/scenario.md lists it (vehicle constants
//! are listed in docs/vehicles.md).

use skein_sim::scenario::keys;
use std::path::Path;

fn doc(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../docs")
            .join(name),
    )
    .unwrap()
}

/// The text of the section of docs/scenario.md whose heading names `[section]`.
fn section<'a>(text: &'a str, section: &str) -> Option<&'a str> {
    let headings: Vec<usize> = text.match_indices("\n## ").map(|(i, _)| i).collect();
    headings.iter().enumerate().find_map(|(k, &start)| {
        let end = headings.get(k + 1).copied().unwrap_or(text.len());
        let body = &text[start..end];
        let heading = body.lines().nth(1)?;
        (heading.contains(&format!("`[{section}]`"))
            || heading.contains(&format!("`[[{section}]]`")))
        .then_some(body)
    })
}

#[test]
fn every_key_an_error_names_is_documented_in_its_section() {
    let scenario_md = doc("scenario.md");
    let vehicles_md = doc("vehicles.md");
    let mut undocumented = Vec::new();
    for key in keys::ALL {
        let (sec, name) = key.split_once('.').unwrap();
        let listed = |body: &str| {
            body.contains(&format!("`{name}`"))
                || body.contains(&format!("`{name} ="))
                || body.contains(&format!(" {name} "))
        };
        let ok = section(&scenario_md, sec).is_some_and(listed)
            || (sec == "vehicle" && listed(&vehicles_md));
        if !ok {
            undocumented.push(key);
        }
    }
    assert!(
        undocumented.is_empty(),
        "keys errors name but docs/scenario.md does not list: {undocumented:?}"
    );
}
