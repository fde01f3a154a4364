//! The enums the outputs name by a fixed word (summary.json, the CSV tables,
//! Python): the core keeps the enum, and the word appears only where serde writes
//! it. [`Named`] gives each its name and back; [`by_name`], [`by_name_opt`] and
//! [`by_name_vec`] are the `#[serde(with = …)]` modules that write and read it, so
//! summary.json's bytes are what they were when these fields were strings.

pub use crate::scenario::laws::FlownTrigger;
use crate::scenario::{ControllerKind, ObserverInput, PlantKind};
use skein_avoid::AvoidanceMethod;
use skein_formation::denial::DenialEstimator;
use skein_vehicle::atmosphere::TurbulenceSeverity;
use skein_vehicle::Preset;

/// An enum with a fixed name for each value.
pub trait Named: Sized + Copy + 'static {
    /// Every value, in the order the names are listed in errors.
    const ALL: &'static [Self];
    /// What the enum is, for errors ("plant", "vehicle preset").
    const WHAT: &'static str;
    fn name(self) -> &'static str;
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == name)
    }
}

macro_rules! named {
    ($t:ty, $what:literal, [$($v:expr),+ $(,)?]) => {
        impl Named for $t {
            const ALL: &'static [Self] = &[$($v),+];
            const WHAT: &'static str = $what;
            fn name(self) -> &'static str {
                <$t>::name(self)
            }
        }
    };
}

named!(
    PlantKind,
    "plant",
    [PlantKind::Quadrotor, PlantKind::DoubleIntegrator]
);
named!(
    Preset,
    "vehicle preset",
    [Preset::Iris, Preset::M300, Preset::Crazyflie]
);
/// The built-in laws are listed; any law the process registered is read back.
impl Named for ControllerKind {
    const ALL: &'static [Self] = &[
        ControllerKind::PID,
        ControllerKind::FORMATION,
        ControllerKind::LEADER_FOLLOWER,
    ];
    const WHAT: &'static str = "controller";
    fn name(self) -> &'static str {
        ControllerKind::name(self)
    }
    fn from_name(name: &str) -> Option<Self> {
        ControllerKind::named(name)
    }
}
named!(
    TurbulenceSeverity,
    "turbulence",
    [
        TurbulenceSeverity::None,
        TurbulenceSeverity::Light,
        TurbulenceSeverity::Moderate,
        TurbulenceSeverity::Severe
    ]
);
named!(
    DenialEstimator,
    "denial estimator",
    [
        DenialEstimator::Predictive,
        DenialEstimator::Paper,
        DenialEstimator::Hold,
        DenialEstimator::Zero
    ]
);
named!(
    AvoidanceMethod,
    "avoidance method",
    [
        AvoidanceMethod::None,
        AvoidanceMethod::Apf,
        AvoidanceMethod::Cbf,
        AvoidanceMethod::ApfCbf
    ]
);
named!(
    ObserverInput,
    "observer input",
    [ObserverInput::Realised, ObserverInput::Commanded]
);
named!(
    FlownTrigger,
    "trigger",
    [
        FlownTrigger::Continuous,
        FlownTrigger::Periodic,
        FlownTrigger::Event,
        FlownTrigger::SelfPaper,
        FlownTrigger::SelfPredictive,
        FlownTrigger::SelfModel,
        FlownTrigger::LeaderFollower,
        FlownTrigger::Own
    ]
);
named!(
    ChosenGain,
    "gain",
    [ChosenGain::QWeight, ChosenGain::Eta1, ChosenGain::Xi1]
);

impl std::fmt::Display for FlownTrigger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A gain the design chose because the scenario left it out (summary.json's
/// `formation.chosen_gains`, named by its scenario field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChosenGain {
    QWeight,
    Eta1,
    /// The model-based rule's relative threshold.
    Xi1,
}

impl ChosenGain {
    pub fn name(self) -> &'static str {
        match self {
            ChosenGain::QWeight => "q_weight",
            ChosenGain::Eta1 => "eta1",
            ChosenGain::Xi1 => "xi1",
        }
    }

    /// The gains `choice` leaves to the design, in the scenario's order.
    pub fn of(choice: skein_formation::design::GainChoice) -> Vec<Self> {
        [
            (ChosenGain::QWeight, choice.q_weight),
            (ChosenGain::Eta1, choice.eta1),
            (ChosenGain::Xi1, choice.model_xi1),
        ]
        .into_iter()
        .filter_map(|(gain, chosen)| chosen.then_some(gain))
        .collect()
    }
}

fn unknown<T: Named, E: serde::de::Error>(name: &str) -> E {
    let known: Vec<&str> = T::ALL.iter().map(|v| v.name()).collect();
    E::custom(format!(
        "unknown {} {name:?}; one of {}",
        T::WHAT,
        known.join(", ")
    ))
}

/// `#[serde(with = "by_name")]`: the value as its name.
pub mod by_name {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Named, S: Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(value.name())
    }

    pub fn deserialize<'de, T: Named, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        let name = String::deserialize(d)?;
        T::from_name(&name).ok_or_else(|| super::unknown::<T, D::Error>(&name))
    }
}

/// `#[serde(with = "by_name_opt")]`: an optional value as its name or null.
pub mod by_name_opt {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Named, S: Serializer>(value: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
        match value {
            Some(v) => s.serialize_some(v.name()),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, T: Named, D: Deserializer<'de>>(d: D) -> Result<Option<T>, D::Error> {
        Option::<String>::deserialize(d)?
            .map(|name| T::from_name(&name).ok_or_else(|| super::unknown::<T, D::Error>(&name)))
            .transpose()
    }
}

/// `#[serde(with = "by_name_vec")]`: values as a list of their names.
pub mod by_name_vec {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Named, S: Serializer>(values: &[T], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(values.iter().map(|v| v.name()))
    }

    pub fn deserialize<'de, T: Named, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
        Vec::<String>::deserialize(d)?
            .iter()
            .map(|name| T::from_name(name).ok_or_else(|| super::unknown::<T, D::Error>(name)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_formation::trigger::{SelfTriggerRule, TriggerMode};

    fn round_trip<T: Named + PartialEq + std::fmt::Debug>() {
        let mut names = std::collections::BTreeSet::new();
        for v in T::ALL {
            assert_eq!(T::from_name(v.name()), Some(*v), "{}", v.name());
            assert!(names.insert(v.name()), "{} named twice", v.name());
        }
        assert_eq!(T::from_name("no such name"), None);
    }

    #[test]
    fn every_name_reads_back_as_its_value_and_names_are_distinct() {
        round_trip::<PlantKind>();
        round_trip::<Preset>();
        round_trip::<ControllerKind>();
        round_trip::<TurbulenceSeverity>();
        round_trip::<DenialEstimator>();
        round_trip::<AvoidanceMethod>();
        round_trip::<ObserverInput>();
        round_trip::<FlownTrigger>();
        round_trip::<ChosenGain>();
        assert_eq!(Preset::ALL.len(), <Preset as Named>::ALL.len());
    }

    #[test]
    fn the_trigger_flown_is_named_as_the_trigger_mode() {
        for mode in [
            TriggerMode::Continuous,
            TriggerMode::Periodic { rate_hz: 20.0 },
            TriggerMode::Event { use_h2: true },
            TriggerMode::SelfTriggered(SelfTriggerRule::Paper),
            TriggerMode::SelfTriggered(SelfTriggerRule::Predictive),
        ] {
            assert_eq!(FlownTrigger::of(&mode).name(), mode.name());
        }
    }

    #[test]
    fn chosen_gains_are_named_as_the_design_names_them() {
        for (q_weight, eta1, model_xi1) in [
            (false, false, false),
            (true, false, true),
            (false, true, false),
            (true, true, true),
        ] {
            // The lead is not a gain of the loop: never named.
            let choice = skein_formation::design::GainChoice {
                q_weight,
                eta1,
                hold_lead: true,
                model_xi1,
            };
            let names: Vec<&str> = ChosenGain::of(choice).iter().map(|g| g.name()).collect();
            assert_eq!(names, choice.names());
        }
    }
}
