//! What a campaign varies (`--vary NAME=…`: the knobs and their values) and how it
//! is split (`--shard K/N`).

use skein_sim::Scenario;

/// A scenario parameter a campaign can vary, and how to set it.
pub(super) struct Knob {
    pub(super) name: &'static str,
    /// The scenario field it sets (documentation).
    #[allow(dead_code)]
    help: &'static str,
    pub(super) set: fn(&mut Scenario, f64),
}

pub(super) const KNOBS: [Knob; 16] = [
    Knob {
        name: "eta1",
        help: "controller.eta1",
        set: |s, v| {
            s.controller.formation.gains.eta1 = v;
            s.controller.formation.choose.eta1 = false;
        },
    },
    Knob {
        name: "xi1",
        help: "controller.xi1",
        set: |s, v| s.controller.formation.gains.xi1 = v,
    },
    Knob {
        name: "q_weight",
        help: "controller.q_weight",
        set: |s, v| {
            s.controller.formation.gains.q_weight = v;
            s.controller.formation.choose.q_weight = false;
        },
    },
    Knob {
        name: "observer_omega_rad_s",
        help: "controller.observer_omega_rad_s",
        set: |s, v| s.controller.formation.gains.observer_omega_radps = v,
    },
    Knob {
        name: "latency_ms",
        help: "network.latency_ms",
        set: |s, v| s.network.latency_s = v / 1000.0,
    },
    Knob {
        name: "loss",
        help: "network.loss",
        set: |s, v| s.network.loss = v,
    },
    Knob {
        name: "wind_x_mps",
        help: "disturbance.wind_mps[0]",
        set: |s, v| s.disturbance.wind_mps.x = v,
    },
    Knob {
        name: "mass_scale",
        help: "disturbance.mass_scale",
        set: |s, v| s.disturbance.mass_scale = v,
    },
    Knob {
        name: "wind_y_mps",
        help: "disturbance.wind_mps[1]",
        set: |s, v| s.disturbance.wind_mps.y = v,
    },
    Knob {
        name: "inertia_scale",
        help: "disturbance.inertia_scale",
        set: |s, v| s.disturbance.inertia_scale = v,
    },
    Knob {
        name: "position_noise_m",
        help: "disturbance.position_noise_m",
        set: |s, v| s.disturbance.position_noise_m = v,
    },
    Knob {
        name: "position_latency_ms",
        help: "disturbance.position_latency_ms",
        set: |s, v| s.disturbance.position_latency_ms = v,
    },
    Knob {
        name: "influence_range_m",
        help: "avoidance.influence_range_m",
        set: |s, v| s.avoidance.config.influence_range_m = v,
    },
    Knob {
        name: "safety_distance_m",
        help: "avoidance.safety_distance_m",
        set: |s, v| s.avoidance.config.safety_distance_m = v,
    },
    Knob {
        name: "repulsion_gain",
        help: "avoidance.repulsion_gain",
        set: |s, v| s.avoidance.config.repulsion_gain = v,
    },
    Knob {
        name: "cbf_rate_per_s",
        help: "avoidance.cbf_rate_per_s",
        set: |s, v| s.avoidance.config.cbf_rate_per_s = v,
    },
];

/// `NAME=LO:HI:COUNT`, evenly spaced, ends included.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    pub name: String,
    pub values: Vec<f64>,
}

/// A law's own parameter: `params.NAME` sets `[controller.params] NAME` (the
/// law's registration checks it when each run is built).
const LAW_PARAM_PREFIX: &str = "params.";

impl Vary {
    /// `name` takes each of `values` in turn; an error names the known parameters.
    pub fn new(name: &str, values: Vec<f64>) -> Result<Self, String> {
        let law_param = name
            .strip_prefix(LAW_PARAM_PREFIX)
            .is_some_and(|f| !f.is_empty());
        if !law_param && !KNOBS.iter().any(|k| k.name == name) {
            let known = KNOBS.iter().map(|k| k.name).collect::<Vec<_>>().join(", ");
            return Err(format!(
                "unknown parameter {name:?}; known: {known}, or {LAW_PARAM_PREFIX}NAME for the law's [controller.params]"
            ));
        }
        if values.is_empty() || !values.iter().all(|v| v.is_finite()) {
            return Err(format!("{name}: needs at least one value, all finite"));
        }
        Ok(Vary {
            name: name.to_string(),
            values,
        })
    }

    /// Sets this parameter of `s` to `value`.
    pub fn apply(&self, s: &mut Scenario, value: f64) {
        match self.name.strip_prefix(LAW_PARAM_PREFIX) {
            Some(field) => {
                s.controller
                    .params
                    .insert(field.to_string(), toml::Value::Float(value));
            }
            None => {
                let knob = (KNOBS.iter())
                    .find(|k| k.name == self.name)
                    .expect("checked when parsed");
                (knob.set)(s, value);
            }
        }
    }

    /// The names of the parameters a campaign can vary.
    pub fn names() -> Vec<&'static str> {
        KNOBS.iter().map(|k| k.name).collect()
    }
}

impl std::str::FromStr for Vary {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (name, range) = s
            .split_once('=')
            .ok_or_else(|| format!("{s:?}: expected NAME=LO:HI:COUNT"))?;
        // The name first, so that a bad one is reported as such.
        Vary::new(name, vec![0.0])?;
        let parts: Vec<&str> = range.split(':').collect();
        let bad = || format!("{s:?}: expected NAME=LO:HI:COUNT with numbers");
        let values = match parts.as_slice() {
            [v] => vec![v.parse::<f64>().map_err(|_| bad())?],
            [lo, hi, n] => {
                let (lo, hi): (f64, f64) = (
                    lo.parse().map_err(|_| bad())?,
                    hi.parse().map_err(|_| bad())?,
                );
                let n: usize = n.parse().map_err(|_| bad())?;
                if n == 0 || !lo.is_finite() || !hi.is_finite() {
                    return Err(bad());
                }
                if n == 1 {
                    vec![lo]
                } else {
                    (0..n)
                        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
                        .collect()
                }
            }
            _ => return Err(bad()),
        };
        Vary::new(name, values)
    }
}

/// `K/N`: this process runs shard K (0-based) of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected K/N"))?;
        let (index, count): (u64, u64) = (
            k.parse().map_err(|_| format!("{s:?}: K is not a number"))?,
            n.parse().map_err(|_| format!("{s:?}: N is not a number"))?,
        );
        if count == 0 || index >= count {
            return Err(format!("{s:?}: need 0 ≤ K < N"));
        }
        Ok(Shard { index, count })
    }
}
