//! `consensus2-event`: the consensus law of [`crate::consensus`] with
//! event-triggered broadcasting.
//!
//! What the neighbours hold of UAV i is its last message held to now,
//! `ê_i(t) = e_i(t_k) + ė_i(t_k) (t − t_k)`. UAV i broadcasts when its own
//! estimate has drifted from that by more than the threshold:
//!
//! ```text
//! ‖e_i − ê_i‖ + w_v ‖ė_i − ė_i(t_k)‖  >  c0 + c1 e^(−α t) + σ ‖z_i‖
//! ```
//!
//! (`z_i` the position part of its local consensus error; the decaying offset is
//! Seyboth, Dimarogonas and Johansson's, which rules out Zeno behaviour, and the
//! σ term makes the threshold state-dependent), but never sooner than
//! `min_interval_s` after its last message, and at least every `max_interval_s`
//! (a heartbeat, so that a neighbour can tell silence from loss).

use crate::consensus::{ConsensusParams, Core, SlotError};
use serde::Deserialize;
use skein_law::{Avoid, Law, Observation, Received, Step};
use skein_sim::laws::{LawContext, LawSetup, RegisteredLaw};

macro_rules! default {
    ($name:ident, $v:expr) => {
        fn $name() -> f64 {
            $v
        }
    };
}
default!(k_p, 1.5);
default!(k_v, 4.0);
default!(stale, 0.5);
default!(c0, 0.01);
default!(c1, 0.1);
default!(alpha, 0.5);
default!(sigma, 0.1);
default!(w_v, 0.5);
default!(min_interval, 0.05);
default!(max_interval, 0.25);
fn yes() -> bool {
    true
}

/// `[controller.params]` of `consensus2-event`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventParams {
    #[serde(default = "k_p")]
    pub k_p_per_s2: f64,
    #[serde(default = "k_v")]
    pub k_v_per_s: f64,
    #[serde(default = "stale")]
    pub stale_after_s: f64,
    #[serde(default = "yes")]
    pub disturbance_compensation: bool,
    /// The threshold's floor (m).
    #[serde(default = "c0")]
    pub c0_m: f64,
    /// Its decaying part at t = 0 (m), and the decay rate (1/s).
    #[serde(default = "c1")]
    pub c1_m: f64,
    #[serde(default = "alpha")]
    pub alpha_per_s: f64,
    /// The state-dependent part: σ times the local consensus error.
    #[serde(default = "sigma")]
    pub sigma: f64,
    /// The weight of the velocity drift against the position's (s).
    #[serde(default = "w_v")]
    pub velocity_weight_s: f64,
    #[serde(default = "min_interval")]
    pub min_interval_s: f64,
    #[serde(default = "max_interval")]
    pub max_interval_s: f64,
}

impl EventParams {
    fn consensus(&self) -> ConsensusParams {
        ConsensusParams {
            k_p_per_s2: self.k_p_per_s2,
            k_v_per_s: self.k_v_per_s,
            stale_after_s: self.stale_after_s,
            disturbance_compensation: self.disturbance_compensation,
        }
    }

    fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("c0_m", self.c0_m),
            ("c1_m", self.c1_m),
            ("alpha_per_s", self.alpha_per_s),
            ("sigma", self.sigma),
            ("velocity_weight_s", self.velocity_weight_s),
            ("min_interval_s", self.min_interval_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be zero or positive, got {v}"));
            }
        }
        if self.c0_m <= 0.0 && self.min_interval_s <= 0.0 {
            return Err("c0_m or min_interval_s must be positive (else events may pile up)".into());
        }
        if !(self.max_interval_s > self.min_interval_s && self.max_interval_s < self.stale_after_s)
        {
            return Err(format!(
                "max_interval_s ({}) must lie between min_interval_s ({}) and stale_after_s ({})",
                self.max_interval_s, self.min_interval_s, self.stale_after_s
            ));
        }
        Ok(())
    }
}

/// `consensus2-event`.
#[derive(Debug, Clone)]
pub struct EventConsensus2 {
    core: Core,
    params: EventParams,
    /// The last message sent, and when.
    last: Option<(f64, SlotError)>,
}

impl EventConsensus2 {
    /// Whether UAV i must broadcast `own` now.
    fn due(&self, t_s: f64, own: &SlotError) -> bool {
        let p = &self.params;
        let Some((t_k, sent)) = self.last else {
            return true;
        };
        let since = t_s - t_k;
        if since < p.min_interval_s - 1e-9 {
            return false;
        }
        if since >= p.max_interval_s - 1e-9 {
            return true;
        }
        let predicted = sent.e_m + sent.e_dot_mps * since;
        let drift = (own.e_m - predicted).norm()
            + p.velocity_weight_s * (own.e_dot_mps - sent.e_dot_mps).norm();
        let (z_p, _) = self.core.consensus_error(t_s, own);
        drift > p.c0_m + p.c1_m * (-p.alpha_per_s * t_s).exp() + p.sigma * z_p.norm()
    }
}

impl Law for EventConsensus2 {
    type Message = SlotError;

    fn step(&mut self, obs: &Observation<'_>, _avoid: &mut Avoid<'_, '_>) -> Step<SlotError> {
        let own = Core::own_error(obs);
        let step = Step::command(self.core.command(obs, &own));
        if self.due(obs.t_s, &own) {
            self.last = Some((obs.t_s, own));
            step.broadcasting(own)
        } else {
            step
        }
    }

    fn receive(&mut self, msg: &Received<SlotError>) {
        self.core.receive(msg);
    }
}

impl RegisteredLaw for EventConsensus2 {
    type Params = EventParams;

    fn new(
        params: &EventParams,
        _cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Self, String> {
        params.check()?;
        Ok(Self {
            core: Core::new(params.consensus(), setup)?,
            params: *params,
            last: None,
        })
    }
}
