//! The [`Law`] trait: what one UAV's formation law is given each control step
//! ([`Observation`]), what it returns ([`Step`]), and the avoidance filter it may
//! pass its command through ([`Avoid`]).

use crate::message::{LawMessage, Outgoing, Received};
use nalgebra::{Vector3, Vector6};
use skein_math::reference::ReferenceSample;

/// What a law is given at one control step: only what the UAV itself has.
///
/// There is no field, method or reference here that reaches another UAV's state:
/// what a law knows of the others is what their messages told it.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// This UAV's id.
    pub uav_id: u32,
    /// Time since the start (s).
    pub t_s: f64,
    /// The control step (s).
    pub dt_s: f64,
    /// The position measurement as the UAV gets it (noisy, maybe late).
    pub measured_position_m: Vector3<f64>,
    /// The UAV's own estimate of its position and velocity: an extended-state
    /// observer on the measured position, fed the command flown (the scenario's
    /// `controller.observer_bandwidth_radps`, told the sensor's latency). A law
    /// with [`Law::OWN_ESTIMATOR`] gets the measured position here and its own
    /// previous [`Law::velocity_estimate`] (zero before it has one).
    pub position_estimate_m: Vector3<f64>,
    pub velocity_estimate_mps: Vector3<f64>,
    /// The same observer's estimate of the lumped acceleration disturbance (wind,
    /// model error; m/s², zero for a law with [`Law::OWN_ESTIMATOR`]): a law may
    /// cancel it.
    pub disturbance_estimate_mps2: Vector3<f64>,
    /// This UAV's slot: the leader's planned state moved by its offset.
    pub slot: &'a ReferenceSample,
    /// The leader's planned state now.
    pub leader: &'a ReferenceSample,
    /// The leader's planned acceleration one inner-loop lag ahead (a feed-forward
    /// that is realised on time).
    pub leader_accel_ahead_mps2: Vector3<f64>,
    /// A scripted departure is under way: land here and leave the formation. A law
    /// may ignore it (the engine then keeps flying it).
    pub landing_spot_m: Option<Vector3<f64>>,
}

/// The command shaper a law's nominal command goes through (collision avoidance):
/// `shape(target_m, nominal_mps2)` returns the command to fly.
pub type Shaper<'s> = dyn FnMut(&Vector3<f64>, &Vector3<f64>) -> Vector3<f64> + 's;

/// The shaper of a UAV without an avoider.
pub fn no_shaping(_target_m: &Vector3<f64>, nominal_mps2: &Vector3<f64>) -> Vector3<f64> {
    *nominal_mps2
}

/// The UAV's collision avoider, as a law sees it. A law that needs the command it
/// flies (for an observer of its own) calls [`Avoid::shape`]; for one that does
/// not, the engine shapes the returned command towards the UAV's slot.
pub struct Avoid<'s, 'f> {
    shaper: &'s mut Shaper<'f>,
    used: bool,
}

impl<'s, 'f> Avoid<'s, 'f> {
    pub fn new(shaper: &'s mut Shaper<'f>) -> Self {
        Self {
            shaper,
            used: false,
        }
    }

    /// The command to fly for `nominal_mps2` while heading for `target_m`: the
    /// nominal one when nothing is near.
    pub fn shape(&mut self, target_m: &Vector3<f64>, nominal_mps2: &Vector3<f64>) -> Vector3<f64> {
        self.used = true;
        (self.shaper)(target_m, nominal_mps2)
    }

    /// Whether the law shaped its command this step.
    pub fn used(&self) -> bool {
        self.used
    }
}

/// What a law returns from one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step<M> {
    /// The world-frame acceleration command for the inner loop (m/s²).
    pub accel_cmd_mps2: Vector3<f64>,
    /// The velocity the inner loop's drag feed-forward and mass estimate use;
    /// `None`: the observation's estimate.
    pub velocity_estimate_mps: Option<Vector3<f64>>,
    /// Whether the law updated its held control (a trigger instant).
    pub triggered: bool,
    /// The message to broadcast to this UAV's receivers, if any.
    pub broadcast: Option<Outgoing<M>>,
    /// The UAV is out of the formation this step (a departure).
    pub absent: bool,
}

impl<M> Step<M> {
    /// Fly `accel_cmd_mps2` and send nothing.
    pub fn command(accel_cmd_mps2: Vector3<f64>) -> Self {
        Self {
            accel_cmd_mps2,
            velocity_estimate_mps: None,
            triggered: false,
            broadcast: None,
            absent: false,
        }
    }

    /// The same step, broadcasting `message` at a trigger instant.
    pub fn broadcasting(mut self, message: M) -> Self {
        self.broadcast = Some(Outgoing::trigger(message));
        self.triggered = true;
        self
    }
}

/// What the engine's h1 oracle reads of an event-triggered law: its current δ̂
/// and the consensus error it holds since its last trigger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventState {
    pub delta_hat: Vector6<f64>,
    pub held_z: Vector6<f64>,
}

/// One UAV's distributed formation law.
///
/// The rules (docs/controllers.md): a law is pure and deterministic (no clock, no
/// I/O, no global state; a random law seeds its own generator at construction),
/// and what it knows of the other UAVs comes through [`Law::receive`].
pub trait Law: Clone + Send + Sync + 'static {
    /// What it broadcasts (`()` for a law that sends nothing).
    type Message: LawMessage;

    /// The law keeps its own state estimate: the engine runs no observer for it
    /// (the built-in laws, which have their own).
    const OWN_ESTIMATOR: bool = false;

    /// One control step.
    fn step(&mut self, obs: &Observation<'_>, avoid: &mut Avoid<'_, '_>) -> Step<Self::Message>;

    /// A message from an in-neighbour, delivered before the next step (in arrival
    /// order; duplicates and reordering are the network's, as configured).
    fn receive(&mut self, _msg: &Received<Self::Message>) {}

    /// The law's own velocity estimate, for a real vehicle's link.
    fn velocity_estimate(&self) -> Option<Vector3<f64>> {
        None
    }

    /// Whether the UAV considers itself cut off (the paper's τ of Eq 11).
    fn is_denied(&self) -> bool {
        false
    }

    /// Whether the UAV has lost its way to the leader and holds its position.
    fn has_lost_leader(&self) -> bool {
        false
    }

    /// The event-triggering state, for laws that trigger on the paper's h1.
    fn event_state(&self) -> Option<EventState> {
        None
    }

    /// Why the law cannot go on, if it cannot (a law hosted in another language
    /// whose code raised): the engine ends the run with this reason.
    fn fault(&self) -> Option<String> {
        None
    }

    /// The newest message taken from each in-neighbour (empty for laws that do
    /// not keep them).
    fn latest_received(&self) -> Vec<Received<Self::Message>> {
        Vec::new()
    }
}
