//! How an agent detects denial on the network it flies over. The simulator's
//! defaults (`attack.detection_margin_s` 20 ms, the first missing message, the
//! file's heartbeat) suit its simulated links; on a real lossy one they read every
//! lost frame as an attack. The `lossy` profile waits for several missing frames
//! in a row at a faster heartbeat, so that a lost frame is ridden out and a real
//! cut is still seen within a quarter of a second (docs/runtime.md, "Lossy links").

use anyhow::{bail, Result};
use skein_sim::Scenario;

/// A detection profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LinkProfile {
    /// Heartbeat 35 ms, 5 missing frames in a row, 60 ms margin: a cut is seen
    /// within 0.035 + 0.06 + 4 × 0.035 = 0.235 s; at 5 % independent loss a false
    /// alarm needs 5 losses in a row (p⁵ = 3·10⁻⁷ per frame).
    Lossy,
    /// The scenario file's own settings, as the simulator flies them.
    Scenario,
}

impl LinkProfile {
    pub fn name(self) -> &'static str {
        match self {
            LinkProfile::Lossy => "lossy",
            LinkProfile::Scenario => "scenario",
        }
    }
}

/// The `lossy` profile's values.
pub const LOSSY_HEARTBEAT_MS: f64 = 35.0;
pub const LOSSY_DETECTION_MISSES: u32 = 5;
pub const LOSSY_DETECTION_MARGIN_MS: f64 = 60.0;

/// The command line's detection options (`skein agent`, `skein launch`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LinkArgs {
    /// `lossy` (the default of `agent`): detection for real networks; `scenario`
    /// (the default of `launch`, whose agents share one host's loopback): the
    /// file's own settings.
    #[arg(long, value_enum)]
    pub link_profile: Option<LinkProfile>,
    /// The longest a UAV stays silent \[ms\] (caps `controller.max_interval_s`).
    #[arg(long)]
    pub heartbeat_ms: Option<f64>,
    /// Missing frames in a row before a UAV switches to its denial estimator
    /// (`attack.detection_misses`).
    #[arg(long)]
    pub detection_misses: Option<u32>,
    /// How long past a promised frame a UAV waits \[ms\] (`attack.detection_margin_s`).
    #[arg(long)]
    pub detection_margin_ms: Option<f64>,
}

impl LinkArgs {
    /// The profile in effect: the one given, else `default`.
    pub fn profile(&self, default: LinkProfile) -> LinkProfile {
        self.link_profile.unwrap_or(default)
    }

    /// Applies the profile and the single options to the scenario.
    pub fn apply(&self, sc: &mut Scenario, default: LinkProfile) -> Result<()> {
        let (mut heartbeat_ms, mut misses, mut margin_ms) = (None, None, None);
        if self.profile(default) == LinkProfile::Lossy {
            heartbeat_ms = Some(LOSSY_HEARTBEAT_MS);
            misses = Some(LOSSY_DETECTION_MISSES);
            margin_ms = Some(LOSSY_DETECTION_MARGIN_MS);
        }
        heartbeat_ms = self.heartbeat_ms.or(heartbeat_ms);
        misses = self.detection_misses.or(misses);
        margin_ms = self.detection_margin_ms.or(margin_ms);
        if let Some(h) = heartbeat_ms {
            if !(h.is_finite() && h > 0.0) {
                bail!("--heartbeat-ms must be a positive number of milliseconds, got {h}");
            }
            let f = &mut sc.controller.formation;
            let t = &mut f.trigger;
            if !f.trigger_dwell_given {
                // A dwell left to the rule (the model rule's 0.1 s at most)
                // gives way to the heartbeat; one the file sets does not.
                t.min_dwell_s = t.min_dwell_s.min(h * 1e-3);
            }
            t.max_interval_s = t.max_interval_s.min(h * 1e-3).max(t.min_dwell_s);
        }
        if let Some(m) = misses {
            if m == 0 {
                bail!("--detection-misses must be at least 1");
            }
            sc.attack.detection_misses = m;
        }
        if let Some(m) = margin_ms {
            if !(m.is_finite() && m >= 0.0) {
                bail!("--detection-margin-ms must be a non-negative number, got {m}");
            }
            sc.attack.detection_margin_s = m * 1e-3;
        }
        Ok(())
    }

    /// The options to pass on to an agent (what `launch` does).
    pub fn to_args(&self, default: LinkProfile) -> Vec<String> {
        let mut a = vec!["--link-profile".into(), self.profile(default).name().into()];
        if let Some(h) = self.heartbeat_ms {
            a.extend(["--heartbeat-ms".into(), h.to_string()]);
        }
        if let Some(m) = self.detection_misses {
            a.extend(["--detection-misses".into(), m.to_string()]);
        }
        if let Some(m) = self.detection_margin_ms {
            a.extend(["--detection-margin-ms".into(), m.to_string()]);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring() -> Scenario {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/ring5-hover-self.toml"
        );
        skein_io::load_scenario(std::path::Path::new(p)).unwrap()
    }

    /// The model rule's dwell, left to it, gives way to the lossy heartbeat (it
    /// would otherwise hold the heartbeat at 0.1 s); a dwell the file sets is kept.
    #[test]
    fn the_lossy_heartbeat_shortens_a_dwell_left_to_the_rule() {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/pair-hover-model.toml"
        );
        let text = std::fs::read_to_string(p).unwrap();
        let path = std::path::Path::new(p);
        let mut sc = skein_io::parse_scenario(&text, path).unwrap();
        LinkArgs::default()
            .apply(&mut sc, LinkProfile::Lossy)
            .unwrap();
        let t = sc.controller.formation.trigger;
        assert!((t.max_interval_s - 0.035).abs() < 1e-12, "{t:?}");
        assert!((t.min_dwell_s - 0.035).abs() < 1e-12, "{t:?}");
        let set = text.replace("clip_ratio = 2.0", "clip_ratio = 2.0\nmin_dwell_s = 0.05");
        let mut sc = skein_io::parse_scenario(&set, path).unwrap();
        LinkArgs::default()
            .apply(&mut sc, LinkProfile::Lossy)
            .unwrap();
        let t = sc.controller.formation.trigger;
        assert_eq!((t.min_dwell_s, t.max_interval_s), (0.05, 0.05));
    }

    #[test]
    fn the_lossy_profile_sets_detection_and_single_options_win() {
        let mut sc = ring();
        LinkArgs::default()
            .apply(&mut sc, LinkProfile::Lossy)
            .unwrap();
        assert_eq!(sc.attack.detection_misses, 5);
        assert!((sc.attack.detection_margin_s - 0.06).abs() < 1e-12);
        assert!((sc.controller.formation.trigger.max_interval_s - 0.035).abs() < 1e-12);
        let mut sc = ring();
        let before = (
            sc.attack.detection_misses,
            sc.controller.formation.trigger.max_interval_s,
        );
        let args = LinkArgs {
            detection_misses: Some(3),
            ..Default::default()
        };
        args.apply(&mut sc, LinkProfile::Scenario).unwrap();
        assert_eq!(sc.attack.detection_misses, 3);
        assert_eq!(sc.controller.formation.trigger.max_interval_s, before.1);
        let bad = LinkArgs {
            detection_misses: Some(0),
            ..Default::default()
        };
        assert!(bad.apply(&mut ring(), LinkProfile::Scenario).is_err());
        assert_eq!(
            args.to_args(LinkProfile::Scenario),
            ["--link-profile", "scenario", "--detection-misses", "3"]
        );
    }
}
