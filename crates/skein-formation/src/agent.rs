//! One UAV's formation controller: its observer (Eq 12, exact discrete form, with
//! an optional disturbance state), its consensus error (Eq 13 repaired) from the
//! latest messages it received, the held control law (Eq 18) with the leader's
//! acceleration fed forward, and its triggering rule. Pure: time, measurements and
//! messages come in as arguments; commands and messages go out as values.

pub use crate::denial::DenialEstimator;
use crate::design::FormationDesign;
use crate::message::{MessageKind, StateMessage};
use crate::trigger::{self, NeighbourReport, SelfTriggerRule, TriggerConfig, TriggerMode};
use nalgebra::{Vector3, Vector6};
use skein_traj::ReferenceSample;
use skein_vehicle::actuation::{
    ActuationLag, LagTransient, RealisedAccelModel, TransientPropagator,
};
use skein_vehicle::estimator::{ExtendedStateObserver, ObserverPoles, TranslationalEstimate};
use skein_vehicle::position::saturate_accel;

/// Static description of one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentConfig {
    pub id: u32,
    pub offset_m: Vector3<f64>,
    /// c_i: > 0 if this UAV receives the leader.
    pub leader_gain: f64,
    /// Ids this UAV receives from (a_ij = 1).
    pub neighbour_ids: Vec<u32>,
    pub trigger: TriggerConfig,
    pub control_dt_s: f64,
    /// Feed the leader's acceleration forward (not in the paper; control notes).
    pub leader_feedforward: bool,
    /// Estimate a lumped acceleration disturbance and cancel it locally (not in the
    /// paper; control notes). Without it the observer is Eq 12 exactly.
    pub disturbance_compensation: bool,
    /// The acceleration envelope the inner loop can realise: horizontal magnitude,
    /// and vertical range. The command is saturated to it, and the observer is
    /// propagated with the saturated command (not with what cannot happen).
    pub max_horizontal_accel_mps2: f64,
    pub max_vertical_accel_mps2: f64,
    /// The inner loop the commands go through (`None`: realised at once, as on the
    /// paper's double integrator). The observer is propagated with the acceleration
    /// this model says is realised, not with the command, so that it does not read
    /// the inner loop's lag as a disturbance and cancel it (docs/robustness.md).
    pub actuation: Option<ActuationLag>,
    /// Position measurements arrive this many control steps after they were
    /// taken; the observer compensates ([`ExtendedStateObserver::with_measurement_delay`]).
    pub measurement_delay_steps: usize,
    /// What replaces the missing neighbour data while communication is denied.
    pub estimator: DenialEstimator,
    /// How long past a neighbour's promised next message this UAV waits before it
    /// considers itself cut off (covers latency and jitter).
    pub detection_margin_s: f64,
    /// How many of a neighbour's messages in a row may be missing before this UAV
    /// considers itself cut off (1: the first overdue promise). Each further miss
    /// waits one `trigger.max_interval_s` more, the longest a neighbour stays
    /// silent while it is heard (docs/runtime.md, "Lossy links").
    pub detection_misses: u32,
    /// A neighbour silent this long beyond that is dropped from the consensus until
    /// it is heard again; a UAV without the leader and without live neighbours has
    /// lost the leader and holds its position.
    pub neighbour_timeout_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct Neighbour {
    id: u32,
    latest: Option<StateMessage>,
}

/// What one control step produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentOutput {
    /// Commanded world-frame acceleration for the inner loops.
    pub accel_cmd_mps2: Vector3<f64>,
    /// The message to broadcast to this UAV's receivers, if any.
    pub broadcast: Option<StateMessage>,
    /// Whether the held control was updated this step.
    pub triggered: bool,
}

/// The per-UAV distributed controller.
#[derive(Debug, Clone)]
pub struct FormationAgent {
    cfg: AgentConfig,
    design: FormationDesign,
    observer: ExtendedStateObserver,
    actuation: Option<RealisedAccelModel>,
    /// What a held command's transient does (with `actuation`): the self-trigger's
    /// prediction of the own estimate goes through the inner loop.
    transients: Option<TransientPropagator>,
    /// What the last command added to the held feedback (leader feed-forward,
    /// disturbance cancellation): the rest of the command a held feedback gives.
    command_bias_mps2: Vector3<f64>,
    neighbours: Vec<Neighbour>,
    held_z: Vector6<f64>,
    held_feedback: Vector3<f64>,
    last_trigger_s: Option<f64>,
    next_trigger_s: f64,
    seq: u64,
    delta_hat: Vector6<f64>,
    z_now: Vector6<f64>,
    output_error: Vector3<f64>,
    fresh_data: bool,
    velocity_estimate: Vector3<f64>,
    /// Eq 11's τ: true while this UAV believes it is cut off.
    denied: bool,
    /// Communication came back: trigger as soon as the dwell time allows.
    return_pending: bool,
    /// No live path to the leader as far as this UAV can tell: hold `hold_point_m`.
    lost_leader: bool,
    /// Back from a departure: fly to the own slot on the leader's plan alone, silent,
    /// until close to it, so as not to drag the neighbours along.
    rejoining: bool,
    hold_point_m: Vector3<f64>,
    /// When the denial was detected, and the z of the paper's estimator (Eq 22).
    denied_since_s: f64,
    paper_z: Vector6<f64>,
    /// This UAV's last message: what its receivers extrapolate it from
    /// ([`Self::neighbour_delta`]; the model-based rule's reference).
    sent: Option<StateMessage>,
}

/// A UAV back from a departure rejoins the consensus within this distance (m) and
/// speed (m/s) of its slot.
const REJOIN_DISTANCE_M: f64 = 0.3;

/// While cut off, a UAV still sends a heartbeat this often, to find out when the
/// network is back.
const DENIED_HEARTBEAT_S: f64 = 0.05;

fn v6(a: &[f64; 6]) -> Vector6<f64> {
    Vector6::from_column_slice(a)
}

impl FormationAgent {
    pub fn new(
        cfg: AgentConfig,
        design: FormationDesign,
        initial_position_m: Vector3<f64>,
    ) -> Result<Self, skein_math::lti::LtiError> {
        let g = &design.gains;
        let poles = ObserverPoles::SecondOrder {
            omega_radps: g.observer_omega_radps,
            damping: g.observer_damping,
            disturbance_omega_radps: cfg
                .disturbance_compensation
                .then_some(g.observer_omega_radps),
        };
        let observer =
            ExtendedStateObserver::with_poles(cfg.control_dt_s, poles, initial_position_m)?
                .with_measurement_delay(cfg.measurement_delay_steps);
        let actuation = cfg
            .actuation
            .map(|lag| RealisedAccelModel::new(&lag, cfg.control_dt_s))
            .transpose()?;
        let transients = cfg
            .actuation
            .map(|lag| TransientPropagator::new(&lag, cfg.control_dt_s))
            .transpose()?;
        let neighbours = cfg
            .neighbour_ids
            .iter()
            .map(|&id| Neighbour { id, latest: None })
            .collect();
        Ok(Self {
            cfg,
            design,
            observer,
            actuation,
            transients,
            command_bias_mps2: Vector3::zeros(),
            neighbours,
            held_z: Vector6::zeros(),
            held_feedback: Vector3::zeros(),
            last_trigger_s: None,
            next_trigger_s: 0.0,
            seq: 0,
            delta_hat: Vector6::zeros(),
            z_now: Vector6::zeros(),
            output_error: Vector3::zeros(),
            fresh_data: false,
            velocity_estimate: Vector3::zeros(),
            denied: false,
            return_pending: false,
            lost_leader: false,
            rejoining: false,
            hold_point_m: Vector3::zeros(),
            denied_since_s: 0.0,
            paper_z: Vector6::zeros(),
            sent: None,
        })
    }

    pub fn id(&self) -> u32 {
        self.cfg.id
    }

    /// Takes a delivered message. Messages from non-neighbours, duplicates and
    /// stale (reordered) ones are ignored; returns whether it was used.
    pub fn receive(&mut self, msg: &StateMessage) -> bool {
        let Some(slot) = self.neighbours.iter_mut().find(|n| n.id == msg.sender) else {
            return false;
        };
        if slot.latest.is_some_and(|old| old.seq >= msg.seq) {
            return false;
        }
        slot.latest = Some(*msg);
        if msg.kind == MessageKind::Trigger {
            self.fresh_data = true;
        }
        true
    }

    /// The newest message taken from each in-neighbour so far, in neighbour order
    /// (what this UAV knows of the others).
    pub fn latest_received(&self) -> Vec<StateMessage> {
        self.neighbours.iter().filter_map(|n| n.latest).collect()
    }

    /// Current δ̂ = X̂ − X_0 − q.
    pub fn delta_hat(&self) -> Vector6<f64> {
        self.delta_hat
    }

    /// z held since the last trigger.
    pub fn held_z(&self) -> Vector6<f64> {
        self.held_z
    }

    /// z from the latest information this UAV has.
    pub fn z_now(&self) -> Vector6<f64> {
        self.z_now
    }

    /// Eq 11's τ as this UAV sees it: true while it considers itself cut off.
    pub fn is_denied(&self) -> bool {
        self.denied
    }

    /// True while this UAV, from what it hears, has no path to the leader and holds
    /// its position (the documented safe behaviour).
    pub fn has_lost_leader(&self) -> bool {
        self.lost_leader
    }

    /// Whether a neighbour's last message is recent enough to use at `t_s`.
    fn is_live(&self, m: &StateMessage, t_s: f64) -> bool {
        t_s <= self.cut_off_after(m) + self.cfg.neighbour_timeout_s
    }

    /// When a neighbour whose latest message is `m` counts as missing: its promise,
    /// the margin, and one heartbeat interval for each further miss tolerated.
    fn cut_off_after(&self, m: &StateMessage) -> f64 {
        let extra = self.cfg.detection_misses.max(1) - 1;
        m.next_due_s
            + self.cfg.detection_margin_s
            + f64::from(extra) * self.cfg.trigger.max_interval_s
    }

    /// The observer's current velocity estimate (for the inner loop's drag feed-forward).
    pub fn velocity_estimate(&self) -> Vector3<f64> {
        self.velocity_estimate
    }

    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// A neighbour's δ̂ now, extrapolated from its last message with its held control.
    fn neighbour_delta(msg: &StateMessage, t_s: f64) -> Vector6<f64> {
        let s = (t_s - msg.stamp_s).max(0.0);
        let w = Vector3::from_column_slice(&msg.feedback_mps2);
        trigger::predict_z(&v6(&msg.delta_hat), &w, s)
    }

    /// A control step while cut off: the denial estimator replaces the neighbours'
    /// data; the UAV keeps sending a heartbeat (jammed until the attack ends; the
    /// first one through ends the denial for its receivers).
    fn step_denied(
        &mut self,
        t_s: f64,
        est: &TranslationalEstimate,
        leader: &ReferenceSample,
        shape: &mut dyn FnMut(&Vector3<f64>, &TranslationalEstimate) -> Vector3<f64>,
    ) -> AgentOutput {
        let g = self.design.gains;
        let (kp, kv) = (self.design.kp, self.design.kv);
        self.held_feedback = if self.lost_leader {
            // Safe behaviour: hold the position where the leader was lost.
            let p = est.position_m - self.hold_point_m;
            -(p * kp + est.velocity_mps * kv) * g.eta1
        } else {
            match self.cfg.estimator {
                DenialEstimator::Predictive => {
                    let mut z = self.delta_hat * self.cfg.leader_gain;
                    for n in &self.neighbours {
                        if n.latest.is_some_and(|m| !self.is_live(&m, t_s)) {
                            continue;
                        }
                        let dj = n.latest.map_or(self.delta_hat, |m| {
                            if t_s > m.next_due_s + self.cfg.detection_margin_s {
                                // Missing: propagate its last δ̂ with e^{As}.
                                trigger::predict_z(
                                    &v6(&m.delta_hat),
                                    &Vector3::zeros(),
                                    (t_s - m.stamp_s).max(0.0),
                                )
                            } else {
                                Self::neighbour_delta(&m, t_s)
                            }
                        });
                        z += self.delta_hat - dj;
                    }
                    self.z_now = z;
                    self.consensus_feedback(&z)
                }
                DenialEstimator::Paper => self.consensus_feedback(&trigger::predict_z(
                    &self.paper_z,
                    &Vector3::zeros(),
                    t_s - self.denied_since_s,
                )),
                DenialEstimator::Hold => self.held_feedback,
                DenialEstimator::Zero => Vector3::zeros(),
            }
        };
        let heartbeat_s = DENIED_HEARTBEAT_S.max(self.cfg.trigger.min_dwell_s);
        let due = self
            .last_trigger_s
            .is_none_or(|t0| t_s - t0 >= heartbeat_s - 1e-9);
        let mut broadcast = None;
        if due {
            self.last_trigger_s = Some(t_s);
            self.next_trigger_s = t_s + heartbeat_s;
            self.seq += 1;
            let msg = StateMessage {
                sender: self.cfg.id,
                seq: self.seq,
                stamp_s: t_s,
                kind: MessageKind::Trigger,
                delta_hat: self.delta_hat.into(),
                z: self.z_now.into(),
                feedback_mps2: self.held_feedback.into(),
                output_error_m: self.output_error.into(),
                next_due_s: t_s + heartbeat_s,
            };
            self.sent = Some(msg);
            broadcast = Some(msg);
        }
        let mut out = self.output(est, leader, due, shape);
        if let Some(msg) = broadcast {
            out.broadcast = Some(msg);
        }
        out
    }

    /// The command from the held feedback, the leader feed-forward and the local
    /// disturbance cancellation, saturated, then shaped (and saturated again); the
    /// observer is propagated with the result. Nothing to broadcast: a caller
    /// with a message sets it in the output, so that a step without one copies
    /// no message.
    fn output(
        &mut self,
        est: &TranslationalEstimate,
        leader: &ReferenceSample,
        triggered: bool,
        shape: &mut dyn FnMut(&Vector3<f64>, &TranslationalEstimate) -> Vector3<f64>,
    ) -> AgentOutput {
        // Summed in this order (the outputs of the shipped files depend on it).
        let mut accel = self.held_feedback;
        let mut bias = Vector3::zeros();
        if self.cfg.leader_feedforward && !self.lost_leader {
            accel += leader.accel_mps2;
            bias += leader.accel_mps2;
        }
        if self.cfg.disturbance_compensation {
            accel -= est.disturbance_mps2;
            bias -= est.disturbance_mps2;
        }
        self.command_bias_mps2 = bias;
        let accel = saturate_accel(
            accel,
            self.cfg.max_horizontal_accel_mps2,
            self.cfg.max_vertical_accel_mps2,
        );
        let shaped = shape(&accel, est);
        let accel = if shaped == accel {
            accel
        } else {
            saturate_accel(
                shaped,
                self.cfg.max_horizontal_accel_mps2,
                self.cfg.max_vertical_accel_mps2,
            )
        };
        self.propagate(&accel);
        AgentOutput {
            accel_cmd_mps2: accel,
            broadcast: None,
            triggered,
        }
    }

    /// A step while the UAV is out of the formation (landed, or flying a manoeuvre of
    /// its own): the observer keeps tracking with the acceleration actually commanded,
    /// nothing is sent, and the held control is cleared so that the UAV re-triggers
    /// when it resumes.
    pub fn track_only(
        &mut self,
        measured_position_m: &Vector3<f64>,
        accel_applied_mps2: &Vector3<f64>,
    ) -> TranslationalEstimate {
        let est = self.observer.correct(measured_position_m);
        self.velocity_estimate = est.velocity_mps;
        self.propagate(accel_applied_mps2);
        self.held_feedback = Vector3::zeros();
        self.rejoining = true;
        est
    }

    /// Propagates the observer over one step in which `accel_cmd_mps2` is held:
    /// with what the inner loop realises of it, when its model is known.
    fn propagate(&mut self, accel_cmd_mps2: &Vector3<f64>) {
        let realised = match &mut self.actuation {
            Some(model) => model.step(accel_cmd_mps2),
            None => *accel_cmd_mps2,
        };
        self.observer.predict(&realised);
    }

    /// True while the UAV flies back to its slot after a departure.
    pub fn is_rejoining(&self) -> bool {
        self.rejoining
    }

    /// One control step at time `t_s` with the newest measured position and the
    /// leader's pre-planned state.
    pub fn step(
        &mut self,
        t_s: f64,
        measured_position_m: &Vector3<f64>,
        leader: &ReferenceSample,
    ) -> AgentOutput {
        self.step_shaped(t_s, measured_position_m, leader, &mut |a, _| *a)
    }

    /// [`Self::step`] with the command shaped before it is applied (collision
    /// avoidance): `shape` gets the formation command and the UAV's estimate and
    /// returns the command to fly, which is saturated to the envelope and is what
    /// the observer is propagated with (otherwise it would read the shaping as a
    /// disturbance and cancel it).
    pub fn step_shaped(
        &mut self,
        t_s: f64,
        measured_position_m: &Vector3<f64>,
        leader: &ReferenceSample,
        shape: &mut dyn FnMut(&Vector3<f64>, &TranslationalEstimate) -> Vector3<f64>,
    ) -> AgentOutput {
        let (est, z, live) = self.estimate(t_s, measured_position_m, leader);
        if self.rejoining && !self.rejoined() {
            // Own slot on the leader's plan (c = 1, no neighbours), nothing sent, until
            // within REJOIN_DISTANCE_M of it; then back into the consensus.
            self.held_feedback = self.consensus_feedback(&self.delta_hat);
            return self.output(&est, leader, false, shape);
        }
        let lost = self.cfg.leader_gain == 0.0 && !self.neighbours.is_empty() && live == 0;
        if lost && !self.lost_leader {
            self.hold_point_m = est.position_m;
        }
        self.lost_leader = lost;
        let was_denied = self.update_denial(t_s);
        if self.denied {
            return self.step_denied(t_s, &est, leader, shape);
        }
        // All UAVs re-trigger when communication returns (after the dwell time).
        self.return_pending |= was_denied;
        if self.cfg.trigger.mode.is_model() {
            return self.step_model(t_s, &est, z, leader, shape);
        }
        let triggered = self.is_trigger_instant(t_s, &z);
        if triggered {
            self.trigger(t_s, z);
        }
        let broadcast = (triggered || matches!(self.cfg.trigger.mode, TriggerMode::Event { .. }))
            .then(|| self.message(t_s, triggered));
        let mut out = self.output(&est, leader, triggered, shape);
        if let Some(msg) = broadcast {
            out.broadcast = Some(msg);
        }
        out
    }

    /// The observer's estimate from the measurement, δ̂ against the leader's plan,
    /// and the consensus error z from the live neighbours (with their count).
    fn estimate(
        &mut self,
        t_s: f64,
        measured_position_m: &Vector3<f64>,
        leader: &ReferenceSample,
    ) -> (TranslationalEstimate, Vector6<f64>, usize) {
        let est = self.observer.correct(measured_position_m);
        self.output_error = self.observer.innovation();
        self.velocity_estimate = est.velocity_mps;
        let dp = est.position_m - leader.position_m - self.cfg.offset_m;
        let dv = est.velocity_mps - leader.velocity_mps;
        self.delta_hat = Vector6::new(dp.x, dp.y, dp.z, dv.x, dv.y, dv.z);
        // Eq 13 repaired: z_i = Σ_j a_ij (δ̂_i − δ̂_j) + c_i δ̂_i (= (M δ̂)_i).
        let mut z = self.delta_hat * self.cfg.leader_gain;
        let mut live = 0;
        for n in &self.neighbours {
            match n.latest {
                Some(m) if !self.is_live(&m, t_s) => continue,
                Some(m) => z += self.delta_hat - Self::neighbour_delta(&m, t_s),
                None => {}
            }
            live += 1;
        }
        self.z_now = z;
        (est, z, live)
    }

    /// A UAV flying back to its slot is close enough to rejoin the consensus: it
    /// stops rejoining and triggers as soon as the dwell time allows.
    fn rejoined(&mut self) -> bool {
        let dp = self.delta_hat.fixed_rows::<3>(0).norm();
        let dv = self.delta_hat.fixed_rows::<3>(3).norm();
        let close = dp < REJOIN_DISTANCE_M && dv < REJOIN_DISTANCE_M;
        if close {
            self.rejoining = false;
            self.return_pending = true;
        }
        close
    }

    /// Eq 11 without an oracle: cut off when a neighbour's promised message is
    /// overdue by more than the margin; back when fresh data arrives. Returns
    /// whether the UAV was cut off before this step.
    fn update_denial(&mut self, t_s: f64) -> bool {
        let overdue_neighbour = self
            .neighbours
            .iter()
            .any(|n| n.latest.is_some_and(|m| t_s > self.cut_off_after(&m)));
        let was_denied = self.denied;
        self.denied = overdue_neighbour;
        if self.denied && !was_denied {
            self.denied_since_s = t_s;
            self.paper_z = self.held_z;
        }
        was_denied
    }

    /// The message of this step: a trigger, or (event rule) a monitor message.
    fn message(&mut self, t_s: f64, triggered: bool) -> StateMessage {
        let tc = &self.cfg.trigger;
        self.seq += 1;
        let msg = StateMessage {
            sender: self.cfg.id,
            seq: self.seq,
            stamp_s: t_s,
            kind: if triggered {
                MessageKind::Trigger
            } else {
                MessageKind::Monitor
            },
            delta_hat: self.delta_hat.into(),
            z: self.held_z.into(),
            feedback_mps2: self.held_feedback.into(),
            output_error_m: self.output_error.into(),
            // What this UAV promises its receivers: its next scheduled message.
            next_due_s: match tc.mode {
                TriggerMode::Continuous | TriggerMode::Event { .. } => t_s + self.cfg.control_dt_s,
                _ => self.next_trigger_s.min(t_s + tc.max_interval_s),
            },
        };
        if triggered {
            self.sent = Some(msg);
        }
        msg
    }
}

/// Slack on trigger-time comparisons (s), so that a schedule that falls on a
/// control step is met despite rounding.
const TIME_EPS_S: f64 = 1e-9;

#[path = "agent_schedule.rs"]
mod schedule;

#[cfg(test)]
#[path = "agent_tests.rs"]
mod tests;
