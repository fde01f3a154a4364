//! The paper's distributed formation controller (§2.2), pure and transport-agnostic.
//!
//! - [`graph`]: who receives whom, leader gains, L and M = L + diag(c) (Lemma 1 repaired).
//! - [`design`]: the Riccati design of Eq 10, K1, the observer gain H, τ2, checks.
//!   The observer of Eq 12 is `skein_vehicle::estimator::ExtendedStateObserver` with `ObserverPoles::SecondOrder`.
//! - [`message`]: what a UAV sends its neighbours at a trigger instant.
//! - [`trigger`]: continuous, periodic, event (Eqs 19–20) and self-triggering (Eqs 25–28, predictive).
//! - [`agent`]: one UAV's controller: observer, consensus error (Eq 13 repaired), held
//!   control law (Eq 18) with leader feed-forward, triggering.
//!
//! An agent sees only its own measurements and the messages delivered to it; the
//! simulator, a network runtime or a flight computer feed it the same way.

pub mod agent;
pub mod denial;
pub mod design;
pub mod floquet;
pub mod graph;
pub mod laws;
pub mod leader_follower;
pub mod message;
pub mod outer;
pub mod trigger;

pub use agent::{AgentConfig, AgentOutput, FormationAgent};
pub use design::{FormationDesign, FormationGains};
pub use graph::{Graph, GraphError};
pub use leader_follower::LeaderFollowerLoop;
pub use message::StateMessage;
pub use outer::PidLoop;
pub use trigger::{SelfTriggerRule, TriggerConfig, TriggerMode};
