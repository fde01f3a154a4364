//! Why a receiver refused a frame, as runtime.json counts it (`rejected`): the
//! wire decoder's reason (docs/wire.md), or an authentic frame published under
//! another UAV's key expression. Named only where serde writes it; the counts
//! are kept in name order, as runtime.json has always listed them.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use skein_wire::Reject;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// The decoder refused it.
    Decode(Reject),
    /// Authentic, but published under another sender's key expression.
    WrongKey,
}

impl Refusal {
    pub fn name(self) -> &'static str {
        match self {
            Refusal::Decode(r) => r.name(),
            Refusal::WrongKey => "wrong_key",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        if name == Refusal::WrongKey.name() {
            return Some(Refusal::WrongKey);
        }
        Reject::ALL
            .into_iter()
            .find(|r| r.name() == name)
            .map(Refusal::Decode)
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// By name: a map of counts lists its reasons alphabetically.
impl Ord for Refusal {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.name().cmp(other.name())
    }
}

impl PartialOrd for Refusal {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Serialize for Refusal {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Refusal {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Refusal::from_name(&name)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown refusal {name:?}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn every_refusal_reads_back_and_counts_serialise_by_name() {
        let all: Vec<Refusal> = Reject::ALL
            .into_iter()
            .map(Refusal::Decode)
            .chain([Refusal::WrongKey])
            .collect();
        for r in &all {
            assert_eq!(Refusal::from_name(r.name()), Some(*r));
        }
        let counts: BTreeMap<Refusal, u64> = all.iter().map(|r| (*r, 1)).collect();
        let text = serde_json::to_string(&counts).unwrap();
        let mut names: Vec<&str> = all.iter().map(|r| r.name()).collect();
        names.sort_unstable();
        let expected: Vec<String> = names.iter().map(|n| format!("\"{n}\":1")).collect();
        assert_eq!(text, format!("{{{}}}", expected.join(",")));
        let back: BTreeMap<Refusal, u64> = serde_json::from_str(&text).unwrap();
        assert_eq!(back, counts);
    }
}
