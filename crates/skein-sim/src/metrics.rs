//! Run metrics, accumulated as the run goes, and the summary they produce.

use crate::named::{by_name, by_name_opt, by_name_vec, ChosenGain, FlownTrigger};
use crate::scenario::{ControllerKind, ObserverInput, PlantKind};
use crate::status::CollisionWith;
use serde::{Deserialize, Serialize};
use skein_avoid::AvoidanceMethod;
use skein_formation::denial::DenialEstimator;
use skein_vehicle::atmosphere::TurbulenceSeverity;
use skein_vehicle::Preset;

/// Formation error below which a UAV counts as converged (issue contract: 0.1 m).
pub const CONVERGENCE_THRESHOLD_M: f64 = 0.1;
/// Band for in-run yaw convergence: |yaw − yaw_ref| ≤ 2° from then on.
pub const ATTITUDE_BAND_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

#[path = "metrics_attitude.rs"]
mod attitude;
#[cfg(test)]
use attitude::SIN_BAND;
pub use attitude::{roll_pitch_error_rad, yaw_in_band};
use attitude::{yaw_in_band_of, YawTrig};

/// "Stays inside a band from some time on": remembers the last time outside.
#[derive(Debug, Clone, Copy, Default)]
struct SettleTracker {
    last_outside_s: Option<f64>,
    samples: u64,
    outside_at_last_sample: bool,
    last_sample_s: f64,
}

impl SettleTracker {
    fn observe(&mut self, t_s: f64, inside: bool) {
        self.samples += 1;
        self.last_sample_s = t_s;
        self.outside_at_last_sample = !inside;
        if !inside {
            self.last_outside_s = Some(t_s);
        }
    }

    /// Time from which the signal stayed inside (0 if always), None if it ends outside.
    fn settle_time_s(&self, sample_period_s: f64) -> Option<f64> {
        if self.samples == 0 || self.outside_at_last_sample {
            return None;
        }
        Some(self.last_outside_s.map_or(0.0, |t| t + sample_period_s))
    }
}

/// Per-UAV accumulators fed at the control rate.
#[derive(Debug, Clone)]
pub struct UavMetrics {
    pub id: u32,
    settle_s: f64,
    sample_period_s: f64,
    ss_count: u64,
    ss_sum_sq: f64,
    ss_max: f64,
    max_error: f64,
    convergence: SettleTracker,
    yaw: SettleTracker,
    attitude_ss_max: Option<f64>,
    attitude_ss_sum_sq: f64,
    attitude_ss_count: u64,
    /// The least cos of the tilt seen (1 before any sample: no tilt).
    min_tilt_cos: f64,
    final_error: f64,
    step_test: Option<AttitudeStepTest>,
    comm: Option<CommStats>,
    attack: Option<AttackStats>,
    lost_leader_first_s: Option<f64>,
    lost_leader_time_s: f64,
    absent_time_s: f64,
    lost_cause: Option<&'static str>,
    /// The last yaw reference and its sine and cosine ([`UavMetrics::yaw_in_band`]).
    yaw_ref: YawTrig,
}

/// Fault statistics of one UAV under an attack schedule.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct AttackStats {
    detection_delay_sum_s: f64,
    detections: u64,
    false_alarms: u64,
    error_max_during_attack: f64,
    last_attack_end_s: f64,
    recovery_bound_m: f64,
    last_above_after_end_s: Option<f64>,
    above_at_last_sample: bool,
    samples_after_end: u64,
    /// Whether an attack schedule exists (else only switches are counted).
    scheduled: bool,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Communication statistics of one UAV (formation controller).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct CommStats {
    transmissions: u64,
    undecodable: u64,
    triggers: u64,
    last_trigger_s: Option<f64>,
    min_inter_s: f64,
    sum_inter_s: f64,
    n_inter: u64,
    h1_violations: u64,
    h1_violations_ss: u64,
}

/// Settling times of the Fig 6 attitude step test on a UAV's true vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeStepTest {
    pub roll_pitch_settle_s: Option<f64>,
    pub yaw_settle_s: Option<f64>,
}

/// One control-rate sample for the metrics.
#[derive(Debug, Clone, Copy)]
pub struct MetricSample {
    pub t_s: f64,
    pub formation_error_m: f64,
    /// max(|roll − roll_cmd|, |pitch − pitch_cmd|); None on the point-mass plant,
    /// and may be None before the steady-state window, where it is not used
    /// ([`UavMetrics::in_steady_state`]).
    pub roll_pitch_error_rad: Option<f64>,
    /// |yaw − yaw reference| ≤ [`ATTITUDE_BAND_RAD`] (wrapped): [`yaw_in_band`].
    pub yaw_in_band: bool,
    /// cos of the tilt: the body z axis's upward component, clamped to [−1, 1].
    /// The maximum tilt is `acos` of the least (acos falls monotonically), taken
    /// once in the summary instead of once a sample.
    pub tilt_cos: f64,
}

impl UavMetrics {
    /// `step_test` is None on the point-mass plant, which has no attitude dynamics.
    pub fn new(
        id: u32,
        settle_s: f64,
        sample_period_s: f64,
        step_test: Option<AttitudeStepTest>,
    ) -> Self {
        Self {
            id,
            settle_s,
            sample_period_s,
            ss_count: 0,
            ss_sum_sq: 0.0,
            ss_max: 0.0,
            max_error: 0.0,
            convergence: SettleTracker::default(),
            yaw: SettleTracker::default(),
            attitude_ss_max: None,
            attitude_ss_sum_sq: 0.0,
            attitude_ss_count: 0,
            min_tilt_cos: 1.0,
            final_error: f64::NAN,
            step_test,
            comm: None,
            attack: None,
            lost_leader_first_s: None,
            lost_leader_time_s: 0.0,
            absent_time_s: 0.0,
            lost_cause: None,
            yaw_ref: YawTrig::UNSEEN,
        }
    }

    /// [`yaw_in_band`], the reference's sine and cosine computed only when it
    /// changes (compared bit for bit, so the answer is the same).
    pub fn yaw_in_band(
        &mut self,
        world_from_body: &nalgebra::Matrix3<f64>,
        yaw_ref_rad: f64,
    ) -> bool {
        if self.yaw_ref.yaw_rad.to_bits() != yaw_ref_rad.to_bits() {
            self.yaw_ref = YawTrig::of(yaw_ref_rad);
        }
        yaw_in_band_of(world_from_body, &self.yaw_ref)
    }

    /// This UAV was out of the formation (departed) for one control step of `dt_s`.
    pub fn on_absent(&mut self, dt_s: f64) {
        self.absent_time_s += dt_s;
        self.lost_cause.get_or_insert("left the formation (landed)");
    }

    /// This UAV held its position for one control step of `dt_s` because it had lost
    /// the leader.
    pub fn on_lost_leader(&mut self, t_s: f64, dt_s: f64, own_radio_dead: bool) {
        self.lost_leader_first_s.get_or_insert(t_s);
        self.lost_leader_time_s += dt_s;
        self.lost_cause.get_or_insert(if own_radio_dead {
            "radio silent"
        } else {
            "cut off from the leader"
        });
    }

    /// Enables the fault statistics: switches to the denial estimator are always
    /// counted (a switch without an attack is a false alarm, e.g. from lossy links);
    /// with an attack schedule whose last window ends at `last_attack_end_s`, also the
    /// error during attacks and the recovery.
    pub fn with_faults(mut self, last_attack_end_s: Option<f64>, recovery_bound_m: f64) -> Self {
        self.attack = Some(AttackStats {
            last_attack_end_s: last_attack_end_s.unwrap_or(f64::INFINITY),
            recovery_bound_m,
            scheduled: last_attack_end_s.is_some(),
            ..Default::default()
        });
        self
    }

    /// The UAV switched to its denial estimator at `t_s`; `attack_start_s` is the
    /// start of the attack under way (None: no attack, a false alarm).
    pub fn on_detection(&mut self, t_s: f64, attack_start_s: Option<f64>) {
        if let Some(a) = self.attack.as_mut() {
            match attack_start_s {
                Some(start) => {
                    a.detection_delay_sum_s += t_s - start;
                    a.detections += 1;
                }
                None => a.false_alarms += 1,
            }
        }
    }

    /// Formation error sample for the attack statistics.
    pub fn observe_attack(&mut self, t_s: f64, error_m: f64, attacked: bool) {
        if let Some(a) = self.attack.as_mut() {
            if attacked {
                a.error_max_during_attack = a.error_max_during_attack.max(error_m);
            }
            if t_s >= a.last_attack_end_s {
                a.samples_after_end += 1;
                let above = error_m >= a.recovery_bound_m;
                a.above_at_last_sample = above;
                if above {
                    a.last_above_after_end_s = Some(t_s);
                }
            }
        }
    }

    /// Enables the communication statistics (formation controller).
    pub fn with_communication(mut self) -> Self {
        self.comm = Some(CommStats {
            min_inter_s: f64::INFINITY,
            ..Default::default()
        });
        self
    }

    /// A delivered message whose payload was not the law's: dropped.
    pub fn on_undecodable(&mut self) {
        if let Some(c) = self.comm.as_mut() {
            c.undecodable += 1;
        }
    }

    /// A message left this UAV.
    pub fn on_transmission(&mut self) {
        if let Some(c) = self.comm.as_mut() {
            c.transmissions += 1;
        }
    }

    /// This UAV updated its held control at `t_s`.
    pub fn on_trigger(&mut self, t_s: f64) {
        if let Some(c) = self.comm.as_mut() {
            c.triggers += 1;
            if let Some(t0) = c.last_trigger_s {
                let dt = t_s - t0;
                c.min_inter_s = c.min_inter_s.min(dt);
                c.sum_inter_s += dt;
                c.n_inter += 1;
            }
            c.last_trigger_s = Some(t_s);
        }
    }

    /// Between triggers, the event condition h1 held on the true information.
    pub fn on_h1_violation(&mut self, t_s: f64) {
        if let Some(c) = self.comm.as_mut() {
            c.h1_violations += 1;
            if t_s >= self.settle_s - 1e-9 {
                c.h1_violations_ss += 1;
            }
        }
    }

    /// (Σ e², count, max) over the steady-state window.
    pub fn steady_state_sums(&self) -> (f64, u64, f64) {
        (self.ss_sum_sq, self.ss_count, self.ss_max)
    }

    pub fn transmissions(&self) -> u64 {
        self.comm.map_or(0, |c| c.transmissions)
    }

    /// Whether a sample at `t_s` falls in the steady-state window (where the
    /// roll/pitch error is accumulated; before it a sample may leave it out).
    pub fn in_steady_state(&self, t_s: f64) -> bool {
        t_s >= self.settle_s - 1e-9
    }

    pub fn observe(&mut self, s: &MetricSample) {
        let e = s.formation_error_m;
        self.max_error = self.max_error.max(e);
        self.final_error = e;
        if self.in_steady_state(s.t_s) {
            self.ss_count += 1;
            self.ss_sum_sq += e * e;
            self.ss_max = self.ss_max.max(e);
            if let Some(att) = s.roll_pitch_error_rad {
                self.attitude_ss_max = Some(self.attitude_ss_max.unwrap_or(0.0).max(att));
                self.attitude_ss_sum_sq += att * att;
                self.attitude_ss_count += 1;
            }
        }
        self.convergence.observe(s.t_s, e < CONVERGENCE_THRESHOLD_M);
        self.yaw.observe(s.t_s, s.yaw_in_band);
        self.min_tilt_cos = self.min_tilt_cos.min(s.tilt_cos);
    }

    /// Inside the convergence band over the whole steady-state window (t ≥ settle_s;
    /// the last 10 % of the samples when settle_s is 0), not merely at the last sample.
    pub fn converged(&self) -> bool {
        let c = &self.convergence;
        let window_start_s = if self.settle_s > 0.0 {
            self.settle_s
        } else {
            0.9 * c.last_sample_s
        };
        c.settle_time_s(self.sample_period_s)
            .is_some_and(|t| t <= window_start_s + 1e-9 && c.last_sample_s >= window_start_s)
    }

    pub fn summary(&self) -> UavSummary {
        let ss = self.ss_count > 0;
        UavSummary {
            id: self.id,
            formation_error_ss_max_m: ss.then_some(self.ss_max),
            formation_error_ss_rms_m: ss.then(|| (self.ss_sum_sq / self.ss_count as f64).sqrt()),
            convergence_time_s: self.convergence.settle_time_s(self.sample_period_s),
            converged: self.converged(),
            roll_pitch_settle_s: self.step_test.and_then(|t| t.roll_pitch_settle_s),
            yaw_settle_s: self.step_test.and_then(|t| t.yaw_settle_s),
            yaw_convergence_time_s: self.yaw.settle_time_s(self.sample_period_s),
            attitude_error_ss_max_deg: self.attitude_ss_max.map(f64::to_degrees),
            attitude_error_ss_rms_deg: (self.attitude_ss_count > 0).then(|| {
                (self.attitude_ss_sum_sq / self.attitude_ss_count as f64)
                    .sqrt()
                    .to_degrees()
            }),
            formation_error_max_m: self.max_error,
            formation_error_final_m: self.final_error,
            max_tilt_deg: self.min_tilt_cos.acos().to_degrees(),
            transmissions: self.comm.map(|c| c.transmissions),
            undecodable_messages: self.comm.map_or(0, |c| c.undecodable),
            triggers: self.comm.map(|c| c.triggers),
            min_inter_event_s: self
                .comm
                .and_then(|c| (c.n_inter > 0).then_some(c.min_inter_s)),
            mean_inter_event_s: self
                .comm
                .and_then(|c| (c.n_inter > 0).then(|| c.sum_inter_s / c.n_inter as f64)),
            h1_violations: self.comm.map(|c| c.h1_violations),
            h1_violations_ss: self.comm.map(|c| c.h1_violations_ss),
            detection_delay_s: self.attack.and_then(|a| {
                (a.detections > 0).then(|| a.detection_delay_sum_s / a.detections as f64)
            }),
            detections: self.attack.map(|a| a.detections),
            switches: self.attack.map(|a| a.detections + a.false_alarms),
            lost_leader_s: self.lost_leader_first_s,
            lost_leader_time_s: self.comm.map(|_| self.lost_leader_time_s),
            absent_time_s: self.comm.map(|_| self.absent_time_s),
            lost_cause: self.lost_cause.map(String::from),
            false_alarms: self.attack.map(|a| a.false_alarms),
            formation_error_max_during_attack_m: self
                .attack
                .and_then(|a| a.scheduled.then_some(a.error_max_during_attack)),
            energy_j: 0.0,
            energy_rotor_shaft_j: 0.0,
            energy_drive_loss_j: 0.0,
            energy_avionics_j: 0.0,
            energy_radio_tx_j: 0.0,
            energy_radio_rx_j: 0.0,
            mean_power_w: 0.0,
            battery_remaining: 1.0,
            min_obstacle_clearance_m: None,
            min_separation_m: None,
            min_separation_gap_m: None,
            stall_events: None,
            stall_times_s: None,
            reached_goal: None,
            goal_time_s: None,
            avoidance_engaged_s: None,
            cbf_infeasible_steps: None,
            recovery_time_s: self.attack.and_then(|a| {
                if a.samples_after_end == 0 || a.above_at_last_sample {
                    None
                } else {
                    Some(
                        a.last_above_after_end_s
                            .map_or(0.0, |t| t + self.sample_period_s - a.last_attack_end_s),
                    )
                }
            }),
        }
    }
}

/// Per-UAV results in summary.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavSummary {
    pub id: u32,
    /// max ‖p_i − p_0 − q_i‖ over t ≥ settle_s (true state); null if the run ended before.
    pub formation_error_ss_max_m: Option<f64>,
    pub formation_error_ss_rms_m: Option<f64>,
    /// First time after which the formation error stays below 0.1 m; null if it never does.
    pub convergence_time_s: Option<f64>,
    /// The formation error stayed below 0.1 m over the whole steady-state window
    /// (t ≥ settle_s, or the last 10 % of the run when settle_s is 0).
    pub converged: bool,
    /// Fig 6 test: 2 %-band settling time of a 20°/−15° roll/pitch step on this UAV's
    /// true vehicle with its inner loop; null on the point-mass plant or if it does
    /// not settle within the 6 s test.
    pub roll_pitch_settle_s: Option<f64>,
    /// Fig 6 test: 2 %-band settling time of a 60° yaw step; null on the point-mass plant.
    pub yaw_settle_s: Option<f64>,
    /// In this run: time after which yaw stays within 2° of the reference.
    pub yaw_convergence_time_s: Option<f64>,
    /// In this run, t ≥ settle_s: max(|roll − roll_cmd|, |pitch − pitch_cmd|).
    pub attitude_error_ss_max_deg: Option<f64>,
    pub attitude_error_ss_rms_deg: Option<f64>,
    pub formation_error_max_m: f64,
    pub formation_error_final_m: f64,
    pub max_tilt_deg: f64,
    /// Messages this UAV sent (formation controller; null otherwise).
    pub transmissions: Option<u64>,
    /// Delivered messages its law refused as not its own (a payload it could not
    /// decode: non-finite, a wrong length); written only when some were.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub undecodable_messages: u64,
    /// Times it updated its held control.
    pub triggers: Option<u64>,
    /// Shortest and mean time between its triggers.
    pub min_inter_event_s: Option<f64>,
    pub mean_inter_event_s: Option<f64>,
    /// Control steps between triggers at which h1 (Eq 19) held on the true current
    /// information of its neighbours.
    pub h1_violations: Option<u64>,
    /// The same, counted over t ≥ settle_s only.
    pub h1_violations_ss: Option<u64>,
    /// Mean delay from an attack's start to this UAV switching to its estimator
    /// (from what it observes, no oracle); null without attacks or detections.
    pub detection_delay_s: Option<f64>,
    /// Switches that belong to an attack.
    pub detections: Option<u64>,
    /// All switches to the denial estimator (detections plus false alarms).
    pub switches: Option<u64>,
    /// First time this UAV, from what it heard, had lost the leader and held its
    /// position (null if never).
    pub lost_leader_s: Option<f64>,
    /// Total time it held its position for that reason.
    pub lost_leader_time_s: Option<f64>,
    /// Time it spent out of the formation after a scripted departure (landed).
    pub absent_time_s: Option<f64>,
    /// Why it was first lost: "radio silent", "cut off from the leader" or "left the
    /// formation (landed)"; null if it never was.
    pub lost_cause: Option<String>,
    /// Switches while the network was not attacked.
    pub false_alarms: Option<u64>,
    pub formation_error_max_during_attack_m: Option<f64>,
    /// Time after the last attack ends until the error stays under the recovery bound.
    pub recovery_time_s: Option<f64>,
    /// Energy used over the run, all parts (J; docs/energy.md).
    pub energy_j: f64,
    /// What the propellers took: Σ C ω³ dt.
    pub energy_rotor_shaft_j: f64,
    /// Motor and ESC losses.
    pub energy_drive_loss_j: f64,
    pub energy_avionics_j: f64,
    /// Radio energy for the messages sent and received.
    pub energy_radio_tx_j: f64,
    pub energy_radio_rx_j: f64,
    /// energy_j over the simulated time.
    pub mean_power_w: f64,
    /// Battery state of charge at the end (usable capacity of the preset's class).
    pub battery_remaining: f64,
    /// Smallest true clearance, UAV body to obstacle surface, over the run (null
    /// without obstacles). Exact below 1 m (checked every plant step), sampled above.
    pub min_obstacle_clearance_m: Option<f64>,
    /// Smallest true distance between this UAV's centre and another's (null for a
    /// single UAV, or, above 64 UAVs, if no other came within two body radii + 1 m).
    pub min_separation_m: Option<f64>,
    /// The same, body surface to body surface.
    pub min_separation_gap_m: Option<f64>,
    /// Local minima detected by the avoider (null without avoidance metrics).
    pub stall_events: Option<u32>,
    pub stall_times_s: Option<Vec<f64>>,
    /// Ended within avoidance.goal_tolerance_m of its final slot (the leader's last
    /// position plus its offset).
    pub reached_goal: Option<bool>,
    /// First time within that tolerance.
    pub goal_time_s: Option<f64>,
    /// Time with an obstacle within the influence range or a UAV within the safety
    /// distance (or the barrier filter acting).
    pub avoidance_engaged_s: Option<f64>,
    /// Control steps at which the barrier constraints could not all be met within
    /// the acceleration envelope.
    pub cbf_infeasible_steps: Option<u64>,
}

/// How a run that ended in a collision ended (summary.json `collision`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollisionReport {
    pub uav: u32,
    /// Written `obstacle[3] (column at (0.90, 3.10))`, "UAV 2" or "the ground".
    #[serde(with = "crate::status::collision_with")]
    pub with: CollisionWith,
    pub t_s: f64,
    pub speed_mps: f64,
}

/// Avoidance results for the run (summary.json `avoidance`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AvoidanceSummary {
    /// none | apf | cbf | apf+cbf
    #[serde(with = "by_name")]
    pub method: AvoidanceMethod,
    pub obstacles: usize,
    /// Time from the last moment any UAV was engaged with an obstacle or a
    /// neighbour until every UAV's formation error stays below reform_error_m; 0 if
    /// they were already; null if the formation had not re-formed at the end.
    pub reform_time_s: Option<f64>,
    /// The last moment any UAV was engaged (null if none ever was).
    pub field_exit_s: Option<f64>,
    pub reform_error_m: f64,
    pub collisions: u32,
    pub stall_events: u32,
    pub min_obstacle_clearance_m: Option<f64>,
    pub min_separation_m: Option<f64>,
    pub min_separation_gap_m: Option<f64>,
    /// Every UAV reached its goal.
    pub reached_goal: bool,
    /// reached_goal, no collision, the formation re-formed.
    pub success: bool,
}

/// Formation-wide results in summary.json (formation controller).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationSummary {
    #[serde(with = "by_name")]
    pub trigger: FlownTrigger,
    /// Max over UAVs of their steady-state max error.
    pub formation_error_ss_max_m: Option<f64>,
    /// RMS over all UAVs' steady-state samples.
    pub formation_error_ss_rms_m: Option<f64>,
    pub transmissions_total: u64,
    pub transmissions_per_uav_per_s: f64,
    pub links: usize,
    pub eta1_min: Option<f64>,
    /// As avoidance.reform_time_s (null without avoidance metrics).
    pub reform_time_s: Option<f64>,
    /// The gains flown (chosen from the vehicle and the graph where the scenario
    /// left them out: named in `chosen_gains`).
    pub q_weight: f64,
    pub eta1: f64,
    #[serde(with = "by_name_vec")]
    pub chosen_gains: Vec<ChosenGain>,
    /// realised | commanded: what the observer was propagated with.
    #[serde(with = "by_name")]
    pub observer_input: ObserverInput,
    /// The inner loop's bandwidth and its ratio to the consensus loop's fastest
    /// mode (null on the analysis model or when λ(M) was not computed).
    pub inner_bandwidth_radps: Option<f64>,
    pub separation_ratio: Option<f64>,
    /// The least damping of the formation loop through the inner loop's lag over
    /// λ(M) (what the design check holds to 0.1; docs/robustness.md).
    pub min_damping: Option<f64>,
    /// The least damping of the whole loop: the inner lag, the observer with its
    /// input, the disturbance cancellation and the consensus (what the design check
    /// holds to 0.1 for either observer input; docs/robustness.md).
    #[serde(default)]
    pub min_damping_full_loop: Option<f64>,
    /// The predictive self-trigger's lead flown, a fraction of its planned
    /// interval (0: Eq 18 as written; chosen where the file leaves it out).
    #[serde(default)]
    pub hold_lead: f64,
}

/// The contents of summary.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub schema: u32,
    pub scenario: String,
    pub seed: u64,
    /// completed | diverged | attitude_limit | collision | interrupted (and, for a
    /// distributed launch, agent_failed | aborted)
    pub status: crate::status::Outcome,
    /// Human-readable reason when the run ended early.
    pub status_detail: Option<String>,
    /// Planned duration of the scenario.
    pub duration_s: f64,
    /// Simulated time actually covered (less than duration_s if the run ended early).
    pub simulated_s: f64,
    #[serde(with = "by_name")]
    pub plant: PlantKind,
    #[serde(with = "by_name")]
    pub vehicle: Preset,
    #[serde(with = "by_name")]
    pub controller: ControllerKind,
    pub settle_s: f64,
    #[serde(with = "by_name")]
    pub turbulence: TurbulenceSeverity,
    pub turbulence_airspeed_mps: f64,
    pub plant_steps: u64,
    /// Total attacked time within the run (null without an attack).
    pub attack_time_s: Option<f64>,
    /// Which denial estimator the UAVs use (null without an attack).
    #[serde(with = "by_name_opt")]
    pub attack_estimator: Option<DenialEstimator>,
    /// Things the user should know that did not stop the run.
    pub warnings: Vec<String>,
    /// The run completed and every UAV converged.
    pub converged: bool,
    /// UAVs the leader could not reach at some time during radio outages (truth,
    /// computed from the graph without the silent UAVs; silent UAVs included).
    pub unreachable_uavs: Vec<u32>,
    pub formation: Option<FormationSummary>,
    /// Set when the run ended in a collision.
    pub collision: Option<CollisionReport>,
    /// Obstacles and avoidance (null for scenarios without either).
    pub avoidance: Option<AvoidanceSummary>,
    pub uavs: Vec<UavSummary>,
}

#[cfg(test)]
#[path = "metrics_tests.rs"]
mod tests;
