//! The two consensus laws on Skein's shipped scenarios, through the library and
//! through their own `consensus-skein` binary.

use std::path::{Path, PathBuf};
use std::process::Command;

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name)
}

/// A shipped scenario flown by `law` (its paper-law tuning lines dropped).
fn with_law(name: &str, law: &str) -> String {
    let text = std::fs::read_to_string(shipped(name)).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("kind = \"formation\"") {
            out.push_str(&format!("kind = \"{law}\"\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

fn steady_error(text: &str) -> (f64, f64) {
    skein_sim::laws::install(consensus_laws::registry());
    let scenario = skein_io::parse_scenario(text, Path::new("law.toml")).unwrap();
    let mut sim = skein_sim::Simulation::new(scenario).unwrap();
    let s = sim
        .run(&mut skein_sim::record::NullRecorder, |_| true)
        .unwrap();
    let f = s.formation.unwrap();
    (
        f.formation_error_ss_max_m.unwrap(),
        f.transmissions_per_uav_per_s,
    )
}

#[test]
fn both_laws_hold_the_pair_hover_and_the_event_law_sends_less() {
    let (e_c, m_c) = steady_error(&with_law("pair-hover-self.toml", "consensus2"));
    let (e_e, m_e) = steady_error(&with_law("pair-hover-self.toml", "consensus2-event"));
    // docs/controllers.md: 0.017 m at 1000 and 6.9 messages per UAV per second.
    assert!(e_c < 0.03 && e_e < 0.03, "{e_c} {e_e}");
    assert!(m_c > 999.0 && m_e < 20.0, "{m_c} {m_e}");
}

#[test]
fn the_ring_of_five_holds_under_both_laws() {
    for law in ["consensus2", "consensus2-event"] {
        let (e, _) = steady_error(&with_law("ring5-hover-self.toml", law));
        assert!(e < 0.05, "{law}: {e}");
    }
}

fn binary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_consensus-skein"))
}

#[test]
fn the_binary_runs_sweeps_and_compares_the_laws_and_refuses_bad_parameters() {
    let dir = std::env::temp_dir().join(format!("consensus-laws-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("pair.toml");
    std::fs::write(&file, with_law("pair-hover-self.toml", "consensus2-event")).unwrap();
    let ok = |args: &[&str]| {
        let out = binary().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let f = file.to_str().unwrap();
    let d = |s: &str| dir.join(s).to_str().unwrap().to_string();
    ok(&["run", f, "--out", &d("run")]);
    ok(&[
        "sweep",
        f,
        "--seeds",
        "2",
        "--vary",
        "params.sigma=0:0.2:2",
        "--out",
        &d("sweep"),
    ]);
    let runs = std::fs::read_to_string(dir.join("sweep/runs.csv")).unwrap();
    assert!(
        runs.lines().next().unwrap().contains("params.sigma"),
        "{runs}"
    );
    assert_eq!(runs.lines().count(), 1 + 4);
    ok(&[
        "compare",
        f,
        "--controllers",
        "self,consensus2,consensus2-event,leader-follower",
        "--out",
        &d("compare"),
    ]);
    let md = std::fs::read_to_string(dir.join("compare/compare.md")).unwrap();
    assert!(md.contains("consensus2-event") && md.contains("leader-follower"));
    // A wrong type in [controller.params]: exit 2, the field named.
    let bad = dir.join("bad.toml");
    let text = with_law("pair-hover-self.toml", "consensus2").replacen(
        "[[uav]]",
        "[controller.params]\nk_v_per_s = \"stiff\"\n\n[[uav]]",
        1,
    );
    std::fs::write(&bad, text).unwrap();
    let out = binary().arg("validate").arg(&bad).output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "field `controller.params.k_v_per_s`: invalid type: string \"stiff\", expected f64"
        ),
        "{err}"
    );
    // An unregistered one: exit 2, the registered names listed.
    std::fs::write(&bad, with_law("pair-hover-self.toml", "consensus3")).unwrap();
    let out = binary().arg("validate").arg(&bad).output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("registered: consensus2, consensus2-event, formation, leader-follower, pid"),
        "{err}"
    );
}
