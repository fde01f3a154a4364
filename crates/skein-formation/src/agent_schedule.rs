//! The formation agent's triggering: when it updates its held control and talks
//! (the rules of [`crate::trigger`] applied to what the agent knows), and the
//! prediction's inputs (the consensus input, the own inner loop's transient).

use super::*;

impl FormationAgent {
    /// This UAV's inner-loop transient if `feedback_mps2` is held from now on.
    pub(super) fn own_transient(&self, feedback_mps2: &Vector3<f64>) -> Option<LagTransient> {
        self.actuation
            .as_ref()
            .map(|m| m.transient(&(feedback_mps2 + self.command_bias_mps2)))
    }

    /// The inner loop's share of z's coming motion, `feedback_mps2` held: z holds
    /// the own estimate with weight c_i plus one per live neighbour with data
    /// ([`Self::estimate`]), and it is the own estimate that goes through the inner
    /// loop (realised-input observer). The neighbours' parts are extrapolated with
    /// their held controls alone, as [`Self::neighbour_delta`] will compute them:
    /// the prediction is of the z this UAV will compute. (Extrapolating the
    /// neighbours through their lag too, closer to their true motion, removes the
    /// lead the double-integrator extrapolation gives the consensus loop: the ring
    /// of ten went from 0.019 to 0.40 m; docs/control.md.)
    pub(super) fn consensus_transient(
        &self,
        t_s: f64,
        feedback_mps2: &Vector3<f64>,
    ) -> Option<LagTransient> {
        let own = self.own_transient(feedback_mps2)?;
        let live = self
            .neighbours
            .iter()
            .filter(|n| n.latest.is_some_and(|m| self.is_live(&m, t_s)))
            .count();
        Some(own.scaled(self.cfg.leader_gain + live as f64))
    }

    /// The consensus input g = Σ_j a_ij (w_i − w_j) + c_i w_i of the prediction.
    pub(super) fn consensus_input(&self, own_feedback: &Vector3<f64>) -> Vector3<f64> {
        let mut g = own_feedback * self.cfg.leader_gain;
        for n in &self.neighbours {
            let wj = n.latest.map_or(*own_feedback, |m| {
                Vector3::from_column_slice(&m.feedback_mps2)
            });
            g += own_feedback - wj;
        }
        g
    }

    /// Whether `t_s` is a trigger instant under the configured rule.
    pub(super) fn is_trigger_instant(&mut self, t_s: f64, z: &Vector6<f64>) -> bool {
        let tc = self.cfg.trigger;
        let since = self.last_trigger_s.map(|t0| t_s - t0);
        let dwell_ok = since.is_none_or(|s| s >= tc.min_dwell_s - TIME_EPS_S);
        let overdue = since.is_none_or(|s| s >= tc.max_interval_s - TIME_EPS_S);
        let g = &self.design.gains;
        (self.return_pending && dwell_ok)
            || match tc.mode {
                TriggerMode::Continuous => true,
                TriggerMode::Periodic { .. } => t_s >= self.next_trigger_s - TIME_EPS_S,
                TriggerMode::Event { use_h2 } => {
                    overdue
                        || (dwell_ok
                            && (trigger::h1_trips(&self.held_z, z, g.xi1, tc.floor)
                                || (use_h2
                                    && trigger::h2_trips(&self.output_error, z, g.xi2, tc.floor))))
                }
                TriggerMode::SelfTriggered(rule) => {
                    self.self_trigger_due(rule, t_s, z, since, dwell_ok, overdue)
                }
            }
    }

    /// The self-triggered rules between their scheduled instants: the predictive
    /// rule re-plans on fresh neighbour data and checks h1 on what it knows.
    pub(super) fn self_trigger_due(
        &mut self,
        rule: SelfTriggerRule,
        t_s: f64,
        z: &Vector6<f64>,
        since: Option<f64>,
        dwell_ok: bool,
        overdue: bool,
    ) -> bool {
        let tc = self.cfg.trigger;
        let g = self.design.gains;
        let dt = self.cfg.control_dt_s;
        if rule == SelfTriggerRule::Predictive && self.fresh_data && !overdue {
            // New neighbour data: re-plan from what we know now.
            let gin = self.consensus_input(&self.held_feedback);
            let lag = self.consensus_transient(t_s, &self.held_feedback);
            let elapsed = since.unwrap_or(0.0);
            let delay = if trigger::h1_trips(&self.held_z, z, g.xi1, tc.floor) {
                Some(0.0)
            } else {
                // Only an earlier instant than the one promised counts: the
                // prediction stops there.
                trigger::predictive_delay_before_s(
                    &self.held_z,
                    z,
                    &gin,
                    g.xi1,
                    tc.floor,
                    dt,
                    elapsed,
                    tc.max_interval_s,
                    self.transients.as_ref().zip(lag.as_ref()),
                    self.next_trigger_s - t_s,
                )
            };
            if let Some(delay) = delay {
                let earliest = self.last_trigger_s.map_or(t_s, |t0| t0 + tc.min_dwell_s);
                // Never later than already promised to the neighbours.
                self.next_trigger_s = (t_s + delay).max(earliest).min(self.next_trigger_s);
            }
        }
        self.fresh_data = false;
        // The predictive rule also checks h1 every step on what the UAV knows
        // without communicating: its own live estimate and its neighbours'
        // predicted states. This catches what the model cannot predict
        // (saturation, disturbances) and costs no message.
        let local_check = rule == SelfTriggerRule::Predictive
            && dwell_ok
            && trigger::h1_trips(&self.held_z, z, g.xi1, tc.floor);
        overdue || t_s >= self.next_trigger_s - TIME_EPS_S || local_check
    }

    /// A trigger instant: z held, Eq 18's control updated, the next instant
    /// scheduled. With the predictive rule's lead
    /// ([`crate::design::FormationGains::hold_lead`]) the feedback held is Eq 18's
    /// at the z predicted that fraction of the planned interval ahead (Eq 18's
    /// own feedback held over it), and the instant is planned again with the
    /// feedback now held; h1 still compares with z at the trigger. Not on the
    /// trigger that follows a denial or a rejoin, where every neighbour
    /// re-triggers at once and the prediction, which holds their feedbacks, is
    /// least right.
    pub(super) fn trigger(&mut self, t_s: f64, z: Vector6<f64>) {
        let returning = self.return_pending;
        self.return_pending = false;
        self.held_z = z;
        self.held_feedback = self.consensus_feedback(&z);
        self.last_trigger_s = Some(t_s);
        self.next_trigger_s = self.next_instant_after_trigger(t_s, &z);
        let lead = self.design.gains.hold_lead;
        if lead > 0.0 && !returning && self.cfg.trigger.mode.is_predictive() {
            let steps = (lead * (self.next_trigger_s - t_s) / self.cfg.control_dt_s).round();
            if steps >= 1.0 {
                let ahead = self.predicted_z(t_s, &z, steps as usize);
                self.held_feedback = self.consensus_feedback(&ahead);
                self.next_trigger_s = self.next_instant_after_trigger(t_s, &z);
            }
        }
    }

    /// Eq 18: U = η1 K1 z, K1 = −[kp I, kv I].
    pub(super) fn consensus_feedback(&self, z: &Vector6<f64>) -> Vector3<f64> {
        let zp = z.fixed_rows::<3>(0);
        let zv = z.fixed_rows::<3>(3);
        -(zp * self.design.kp + zv * self.design.kv) * self.design.gains.eta1
    }

    /// The z this UAV predicts `steps` control steps after `t_s` from `z`, the
    /// feedback it holds now held (the predictive rule's model: the double
    /// integrator and, with the inner loop known, its transient).
    pub(super) fn predicted_z(&self, t_s: f64, z: &Vector6<f64>, steps: usize) -> Vector6<f64> {
        let s = steps as f64 * self.cfg.control_dt_s;
        let gin = self.consensus_input(&self.held_feedback);
        let mut ahead = trigger::predict_z(z, &gin, s);
        if let (Some(prop), Some(lag)) = (
            self.transients.as_ref(),
            self.consensus_transient(t_s, &self.held_feedback),
        ) {
            ahead += prop.after_steps(&lag, steps).position_velocity();
        }
        ahead
    }

    /// A control step of the model-based rule ([`SelfTriggerRule::Model`]): Eq 18's
    /// feedback on the live z (own estimate now, the neighbours extrapolated from
    /// their messages), and a message when the promise falls due, or (after the
    /// dwell time) when the own estimate has left what the receivers extrapolate
    /// of it or communication has just come back.
    pub(super) fn step_model(
        &mut self,
        t_s: f64,
        est: &TranslationalEstimate,
        z: Vector6<f64>,
        leader: &ReferenceSample,
        shape: &mut dyn FnMut(&Vector3<f64>, &TranslationalEstimate) -> Vector3<f64>,
    ) -> AgentOutput {
        let tc = self.cfg.trigger;
        let since = self.last_trigger_s.map(|t0| t_s - t0);
        let dwell_ok = since.is_none_or(|s| s >= tc.min_dwell_s - TIME_EPS_S);
        let promised = since.is_none() || t_s >= self.next_trigger_s - TIME_EPS_S;
        let left = self.sent.is_some_and(|sent| {
            trigger::broadcast_error_trips(
                &self.delta_hat,
                &Self::neighbour_delta(&sent, t_s),
                &z,
                self.design.gains.xi1,
                tc.floor,
            )
        });
        let triggered = promised || (dwell_ok && (self.return_pending || left));
        self.fresh_data = false;
        self.held_feedback = self.consensus_feedback(&z);
        let mut out = self.output(est, leader, triggered, shape);
        if triggered {
            // What the receivers extrapolate this UAV with is the feedback it
            // flies: Eq 18's, saturated to the envelope and shaped by the avoider.
            self.held_feedback = out.accel_cmd_mps2 - self.command_bias_mps2;
            self.return_pending = false;
            self.held_z = z;
            self.last_trigger_s = Some(t_s);
            self.next_trigger_s = self.next_instant_after_trigger(t_s, &z);
            out.broadcast = Some(self.message(t_s, true));
        }
        out
    }

    /// The model-based rule's next promise from now, the feedback just set
    /// ([`trigger::model_delay_s`] over the neighbours with live data, as z
    /// counts them).
    fn model_promise_s(&self, t_s: f64) -> f64 {
        let neighbours: Vec<(Vector6<f64>, Vector3<f64>)> = self
            .neighbours
            .iter()
            .filter_map(|n| n.latest.filter(|m| self.is_live(m, t_s)))
            .map(|m| {
                (
                    Self::neighbour_delta(&m, t_s),
                    Vector3::from_column_slice(&m.feedback_mps2),
                )
            })
            .collect();
        let g = &self.design.gains;
        let plan = trigger::ModelPlan {
            own: self.delta_hat,
            feedback: self.held_feedback,
            neighbours: &neighbours,
            leader_gain: self.cfg.leader_gain,
            kp: self.design.kp,
            kv: self.design.kv,
            eta1: g.eta1,
            xi: g.xi1,
            floor: self.cfg.trigger.floor,
        };
        trigger::model_delay_s(
            &plan,
            self.cfg.control_dt_s,
            self.cfg.trigger.max_interval_s,
        )
    }

    /// When the configured rule triggers next after a trigger at `t_s` with `z`.
    pub(super) fn next_instant_after_trigger(&self, t_s: f64, z: &Vector6<f64>) -> f64 {
        let tc = &self.cfg.trigger;
        let dt = self.cfg.control_dt_s;
        match tc.mode {
            TriggerMode::Continuous | TriggerMode::Event { .. } => t_s + dt,
            TriggerMode::Periodic { rate_hz } => t_s + (1.0 / rate_hz).max(dt),
            TriggerMode::SelfTriggered(SelfTriggerRule::Paper) => {
                let reports: Vec<NeighbourReport> = self
                    .neighbours
                    .iter()
                    .filter_map(|n| n.latest)
                    .map(|m| NeighbourReport {
                        z: v6(&m.z),
                        output_error: Vector3::from_column_slice(&m.output_error_m),
                    })
                    .collect();
                let tau = trigger::paper_interval_s(
                    &self.design,
                    z,
                    &self.output_error,
                    self.cfg.leader_gain,
                    &reports,
                    tc.clip_ratio,
                    dt,
                );
                t_s + tau.clamp(tc.min_dwell_s, tc.max_interval_s)
            }
            TriggerMode::SelfTriggered(SelfTriggerRule::Model) => {
                t_s + self.model_promise_s(t_s).max(tc.min_dwell_s)
            }
            TriggerMode::SelfTriggered(SelfTriggerRule::Predictive) => {
                let gin = self.consensus_input(&self.held_feedback);
                let lag = self.consensus_transient(t_s, &self.held_feedback);
                let delay = trigger::predictive_delay_s(
                    z,
                    z,
                    &gin,
                    self.design.gains.xi1,
                    tc.floor,
                    dt,
                    0.0,
                    tc.max_interval_s,
                    self.transients.as_ref().zip(lag.as_ref()),
                );
                t_s + delay.max(tc.min_dwell_s)
            }
        }
    }
}
