//! The law registry: every law a scenario can name (`[controller] kind`), built
//! in or registered by a user's crate, and how the engine builds one UAV's law
//! from the scenario. The built-in laws (`pid`, `formation`,
//! `leader-follower`, in [`builtin`]) are registered here through the same
//! [`LawFactory`] path as a user's (docs/controllers.md).
//!
//! A user registers a typed law with [`Registry::register`]: its parameters are
//! the scenario's `[controller.params]` table read into the law's own
//! [`RegisteredLaw::Params`], with errors that name the field. The process's
//! registry ([`registry`]) is the built-in one until a `main` installs its own
//! ([`install`]); the scenario parser, the engine, every command, the runtime
//! and the Python package read it.

pub mod builtin;

use crate::scenario::{ControllerKind, Scenario, ScenarioError, UavSpec};
use nalgebra::Vector3;
use skein_formation::trigger::{SelfTriggerRule, TriggerMode};
use skein_formation::{FormationDesign, Graph};
use skein_law::{Flown, FlownLaw, Law};
use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock, RwLock};

/// What a law's construction may read of the formation: the scenario (design
/// time: the file), its graph and the paper's design of that graph, when the
/// law talks over the network.
#[derive(Clone, Copy)]
pub struct LawContext<'a> {
    pub scenario: &'a Scenario,
    pub graph: Option<&'a Graph>,
    pub design: Option<&'a FormationDesign>,
}

/// What one UAV's law is built for: the UAV and its vehicle's limits.
#[derive(Debug, Clone)]
pub struct LawSetup<'a> {
    /// The UAV's place in the scenario's `[[uav]]` list.
    pub index: usize,
    pub uav: &'a UavSpec,
    /// Whose messages it hears (UAV ids, in the graph's order), and who hears it.
    pub in_neighbours: Vec<u32>,
    pub receivers: Vec<u32>,
    pub control_dt_s: f64,
    /// The sensor's latency in control steps (as PX4's EKF2 is told it).
    pub measurement_delay_steps: usize,
    /// The largest acceleration the inner loop realises, per axis group (m/s²).
    pub max_horizontal_accel_mps2: f64,
    pub max_vertical_accel_mps2: f64,
    /// The inner loop's effective lag (s): 0 on the point mass.
    pub inner_lag_s: f64,
}

impl LawSetup<'_> {
    pub fn id(&self) -> u32 {
        self.uav.id
    }

    pub fn offset_m(&self) -> Vector3<f64> {
        self.uav.offset_m
    }
}

/// What a formation run's messages were triggered by (summary.json's
/// `formation.trigger`): the formation law's rule, or the leader–follower
/// scheme's message every control step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlownTrigger {
    Continuous,
    Periodic,
    Event,
    SelfPaper,
    SelfPredictive,
    SelfModel,
    LeaderFollower,
    /// A registered law's own rule (whatever it sends, when it chooses).
    Own,
}

impl FlownTrigger {
    pub fn name(self) -> &'static str {
        match self {
            FlownTrigger::Continuous => "continuous",
            FlownTrigger::Periodic => "periodic",
            FlownTrigger::Event => "event",
            FlownTrigger::SelfPaper => "self-paper",
            FlownTrigger::SelfPredictive => "self-predictive",
            FlownTrigger::SelfModel => "self-model",
            FlownTrigger::LeaderFollower => "leader-follower",
            FlownTrigger::Own => "own",
        }
    }

    /// The formation law's trigger rule.
    pub fn of(mode: &TriggerMode) -> Self {
        match mode {
            TriggerMode::Continuous => FlownTrigger::Continuous,
            TriggerMode::Periodic { .. } => FlownTrigger::Periodic,
            TriggerMode::Event { .. } => FlownTrigger::Event,
            TriggerMode::SelfTriggered(SelfTriggerRule::Paper) => FlownTrigger::SelfPaper,
            TriggerMode::SelfTriggered(SelfTriggerRule::Predictive) => FlownTrigger::SelfPredictive,
            TriggerMode::SelfTriggered(SelfTriggerRule::Model) => FlownTrigger::SelfModel,
        }
    }
}

/// How a registered law is checked and built.
pub trait LawFactory: Send + Sync {
    /// Whether its UAVs talk over the scenario's network (it then needs a
    /// connected graph).
    fn uses_network(&self) -> bool;
    /// Checks what the law reads of the scenario (its `[controller.params]`
    /// first), naming the field.
    fn check(&self, scenario: &Scenario) -> Result<(), ScenarioError>;
    /// One UAV's law.
    fn build(
        &self,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Box<dyn FlownLaw>, ScenarioError>;
    /// What summary.json's `formation.trigger` says about its messages.
    fn trigger(&self, _scenario: &Scenario) -> FlownTrigger {
        FlownTrigger::Own
    }
    /// Whether the formation design's margins (the paper's loop through the
    /// inner lag) apply to it.
    fn uses_paper_design(&self) -> bool {
        false
    }
}

/// A typed law with a parameter table, registered by name.
pub trait RegisteredLaw: Law {
    /// Its `[controller.params]` (unknown fields are the law's to refuse, with
    /// `#[serde(deny_unknown_fields)]`).
    type Params: serde::de::DeserializeOwned;
    /// Whether it talks over the network.
    const USES_NETWORK: bool = true;
    /// The law of one UAV; an error names what is wrong (it is reported against
    /// `controller.params`).
    fn new(
        params: &Self::Params,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Self, String>;
}

/// The `[controller.params]` of `scenario` read into `P`, errors naming the field.
pub fn read_params<P: serde::de::DeserializeOwned>(
    scenario: &Scenario,
) -> Result<P, ScenarioError> {
    let value = toml::Value::Table(scenario.controller.params.clone());
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." || path.is_empty() {
            "controller.params".to_string()
        } else {
            format!("controller.params.{path}")
        };
        // toml repeats the field on a line of its own: the path says it already.
        let message = e.into_inner().to_string();
        let first = message.lines().next().unwrap_or_default().to_string();
        ScenarioError::new(field, first)
    })
}

struct Typed<L>(std::marker::PhantomData<fn() -> L>);

impl<L: RegisteredLaw> LawFactory for Typed<L> {
    fn uses_network(&self) -> bool {
        L::USES_NETWORK
    }

    fn check(&self, scenario: &Scenario) -> Result<(), ScenarioError> {
        read_params::<L::Params>(scenario).map(|_| ())
    }

    fn build(
        &self,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Box<dyn FlownLaw>, ScenarioError> {
        let params = read_params::<L::Params>(cx.scenario)?;
        let law = L::new(&params, cx, setup).map_err(|e| {
            ScenarioError::new("controller.params", format!("UAV {}: {e}", setup.id()))
        })?;
        Ok(Flown::boxed(law, setup.id()))
    }
}

/// The laws a process can fly, by name.
#[derive(Clone)]
pub struct Registry {
    laws: BTreeMap<&'static str, Arc<dyn LawFactory>>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.laws.keys()).finish()
    }
}

impl Default for Registry {
    fn default() -> Self {
        Self::builtin()
    }
}

impl Registry {
    /// The built-in laws: `pid`, `formation`, `leader-follower`.
    pub fn builtin() -> Self {
        let mut r = Self {
            laws: BTreeMap::new(),
        };
        r.insert(ControllerKind::PID.name(), Arc::new(builtin::Pid));
        r.insert(ControllerKind::FORMATION.name(), Arc::new(builtin::Paper));
        r.insert(
            ControllerKind::LEADER_FOLLOWER.name(),
            Arc::new(builtin::LeaderFollower),
        );
        r
    }

    fn insert(&mut self, name: &str, factory: Arc<dyn LawFactory>) {
        let name: &'static str = match self.laws.get_key_value(name) {
            Some((&k, _)) => k,
            None => interned(name),
        };
        self.laws.insert(name, factory);
    }

    /// Registers the typed law `L` as `name` (replacing a law of that name).
    pub fn register<L: RegisteredLaw>(&mut self, name: &str) -> &mut Self {
        self.insert(name, Arc::new(Typed::<L>(std::marker::PhantomData)));
        self
    }

    /// Registers a law with a factory of its own.
    pub fn register_factory(&mut self, name: &str, factory: Arc<dyn LawFactory>) -> &mut Self {
        self.insert(name, factory);
        self
    }

    /// The registered names, sorted.
    pub fn names(&self) -> Vec<&'static str> {
        self.laws.keys().copied().collect()
    }

    /// The kind named `name`, if registered.
    pub fn kind(&self, name: &str) -> Option<ControllerKind> {
        (self.laws.get_key_value(name)).map(|(&k, _)| ControllerKind::from_static(k))
    }

    pub fn factory(&self, kind: ControllerKind) -> Option<Arc<dyn LawFactory>> {
        self.laws.get(kind.name()).cloned()
    }

    /// The error for a name not registered: the field, and what is.
    pub fn unknown(&self, name: &str) -> ScenarioError {
        ScenarioError::new(
            crate::scenario::keys::CONTROLLER_KIND,
            format!(
                "no law named `{name}` is registered (registered: {})",
                self.names().join(", ")
            ),
        )
    }
}

/// Names live as long as the process (a registry hands out `ControllerKind`s
/// that are `Copy`); each distinct name is leaked once.
fn interned(name: &str) -> &'static str {
    static NAMES: OnceLock<RwLock<Vec<&'static str>>> = OnceLock::new();
    let names = NAMES.get_or_init(|| RwLock::new(Vec::new()));
    if let Some(&n) = names.read().expect("names").iter().find(|&&n| n == name) {
        return n;
    }
    let mut w = names.write().expect("names");
    if let Some(&n) = w.iter().find(|&&n| n == name) {
        return n;
    }
    let n: &'static str = Box::leak(name.to_owned().into_boxed_str());
    w.push(n);
    n
}

fn global() -> &'static RwLock<Arc<Registry>> {
    static GLOBAL: OnceLock<RwLock<Arc<Registry>>> = OnceLock::new();
    GLOBAL.get_or_init(|| RwLock::new(Arc::new(Registry::builtin())))
}

/// The process's registry.
pub fn registry() -> Arc<Registry> {
    global().read().expect("registry").clone()
}

/// Makes `registry` the process's (a user's `main`, before anything reads a
/// scenario).
pub fn install(registry: Registry) {
    *global().write().expect("registry") = Arc::new(registry);
}
