//! What the engine reports: each control step's metric samples and trajectory
//! rows, and the [`Summary`] of the run.

use super::uav::{Airframe, AvoidTrack, Uav};
use super::{FormationRuntime, RunStatus, Simulation};
use crate::metrics::{AvoidanceSummary, CollisionReport, FormationSummary, MetricSample, Summary};
use crate::record::{Recorder, TrajectoryRow};
use crate::SCHEMA_VERSION;
use nalgebra::Vector3;
use skein_math::rotation::EulerZyx;

impl Simulation {
    /// The metrics of every UAV at the current time, and its trajectory row when
    /// `log` (and the UAV is logged).
    pub(super) fn metrics_and_log<R: Recorder>(
        &mut self,
        recorder: &mut R,
        log: bool,
    ) -> Result<(), R::Error> {
        let t = self.time_s();
        let cx = ObserveContext::at(
            &self.scenario,
            self.formation.as_ref(),
            self.goal_m,
            t,
            log && recorder.wants_rows(),
        );
        if self.parallel() && !cx.log {
            // Each UAV's metrics in parallel, no row to keep.
            use rayon::prelude::*;
            self.uavs.par_iter_mut().for_each(|a| {
                observe_uav(&cx, a);
            });
        } else if self.parallel() {
            // Each UAV's metrics in parallel; the rows go to the recorder in order.
            use rayon::prelude::*;
            let rows: Vec<Option<TrajectoryRow>> = self
                .uavs
                .par_iter_mut()
                .map(|a| observe_uav(&cx, a))
                .collect();
            for row in rows.iter().flatten() {
                recorder.record(row)?;
            }
        } else {
            for a in &mut self.uavs {
                if let Some(row) = observe_uav(&cx, a) {
                    recorder.record(&row)?;
                }
            }
        }
        Ok(())
    }

    /// Every UAV's state now, as the trajectory log would have it (logged or not);
    /// takes no metric sample.
    pub fn snapshot(&self) -> Vec<TrajectoryRow> {
        let t = self.time_s();
        let leader = self.scenario.leader.sample(t);
        self.uavs
            .iter()
            .map(|a| {
                let p = a.airframe.position();
                let error = (p - leader.position_m - a.offset_m).norm();
                let e = EulerZyx::from_quaternion(&a.airframe.attitude());
                let cmd = EulerZyx::from_quaternion(&a.command.setpoint.world_from_body);
                trajectory_row(a, t, p, &e, &cmd, error)
            })
            .collect()
    }

    /// The summary as of now (complete once the run is finished).
    pub fn summary(&self) -> Summary {
        let status = self.status.clone().unwrap_or(RunStatus::Completed);
        let sc = &self.scenario;
        let avoidance = self.avoidance_summary(&status);
        let attack = self.formation.as_ref().map(|f| f.network.attack());
        let attacked = attack.filter(|a| a.last_end_s().is_some());
        Summary {
            schema: SCHEMA_VERSION,
            scenario: sc.name.clone(),
            seed: sc.seed,
            status: status.outcome(),
            status_detail: status.detail(),
            duration_s: sc.duration_s,
            simulated_s: self.time_s(),
            plant: sc.sim.plant,
            vehicle: sc.vehicle_preset,
            controller: sc.controller.kind,
            settle_s: sc.sim.settle_s,
            turbulence: sc.disturbance.turbulence,
            turbulence_airspeed_mps: sc.turbulence_airspeed_mps(),
            plant_steps: self.clock.tick,
            attack_time_s: attacked.map(|a| a.attacked_time_s(self.time_s())),
            attack_estimator: attacked.map(|_| sc.attack.estimator),
            warnings: self.warnings.clone(),
            converged: matches!(self.status, Some(RunStatus::Completed))
                && self.uavs.iter().all(|a| a.metrics.converged()),
            unreachable_uavs: self.unreachable.clone(),
            formation: self.formation.as_ref().map(|f| {
                self.formation_summary(f, avoidance.as_ref().and_then(|a| a.reform_time_s))
            }),
            collision: match &status {
                RunStatus::Collision {
                    uav,
                    t_s,
                    with,
                    speed_mps,
                } => Some(CollisionReport {
                    uav: *uav,
                    with: with.clone(),
                    t_s: *t_s,
                    speed_mps: *speed_mps,
                }),
                _ => None,
            },
            avoidance,
            uavs: self.uavs.iter().map(|a| self.uav_summary(a)).collect(),
        }
    }

    fn formation_summary(
        &self,
        f: &FormationRuntime,
        reform_time_s: Option<f64>,
    ) -> FormationSummary {
        let (mut sum, mut count, mut max) = (0.0, 0u64, None::<f64>);
        let mut total = 0;
        for a in &self.uavs {
            let (s2, n, m) = a.metrics.steady_state_sums();
            sum += s2;
            count += n;
            if n > 0 {
                max = Some(max.map_or(m, |x: f64| x.max(m)));
            }
            total += a.metrics.transmissions();
        }
        let elapsed = self.time_s().max(1e-9);
        FormationSummary {
            trigger: f.trigger,
            formation_error_ss_max_m: max,
            formation_error_ss_rms_m: (count > 0).then(|| (sum / count as f64).sqrt()),
            transmissions_total: total,
            transmissions_per_uav_per_s: total as f64 / (self.uavs.len() as f64 * elapsed),
            links: f.graph.link_count(),
            eta1_min: f.eta1_min,
            reform_time_s,
            q_weight: f.q_weight,
            eta1: f.eta1,
            chosen_gains: f.chosen_gains.clone(),
            observer_input: f.observer_input,
            inner_bandwidth_radps: f.inner_bandwidth_radps,
            separation_ratio: f.separation_ratio,
            min_damping: f.min_damping,
            min_damping_full_loop: f.min_damping_full_loop,
            hold_lead: f.hold_lead,
        }
    }

    fn uav_summary(&self, a: &Uav) -> crate::UavSummary {
        let mut s = a.metrics.summary();
        let e = &a.energy.meter;
        s.energy_j = e.total_j();
        s.energy_rotor_shaft_j = e.rotor_shaft_j;
        s.energy_drive_loss_j = e.drive_loss_j;
        s.energy_avionics_j = e.avionics_j;
        s.energy_radio_tx_j = e.radio_tx_j;
        s.energy_radio_rx_j = e.radio_rx_j;
        s.mean_power_w = e.total_j() / self.time_s().max(1e-9);
        s.battery_remaining = e.state_of_charge(&a.energy.model.params);
        let tr = &a.track;
        let finite = |x: f64| x.is_finite().then_some(x);
        if !self.map.is_empty() {
            s.min_obstacle_clearance_m = finite(tr.min_clearance_m);
        }
        if self.uavs.len() > 1 {
            s.min_separation_m = finite(tr.min_centre_distance_m);
            s.min_separation_gap_m =
                finite(tr.min_centre_distance_m).map(|d| d - 2.0 * self.body_radius_m);
        }
        if self.scenario.avoidance.reported() {
            s.stall_events = Some(tr.stall_times_s.len() as u32);
            s.stall_times_s = Some(tr.stall_times_s.clone());
            s.reached_goal = Some(tr.goal_error_m < self.scenario.avoidance.goal_tolerance_m);
            s.goal_time_s = tr.goal_time_s;
            s.avoidance_engaged_s = Some(tr.engaged_s);
            s.cbf_infeasible_steps = Some(tr.infeasible_steps);
        }
        s
    }

    fn avoidance_summary(&self, status: &RunStatus) -> Option<AvoidanceSummary> {
        let av = &self.scenario.avoidance;
        if !av.reported() {
            return None;
        }
        let tracks: Vec<&AvoidTrack> = self.uavs.iter().map(|a| &*a.track).collect();
        let field_exit_s = tracks
            .iter()
            .filter_map(|t| t.last_engaged_s)
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))));
        let reformed = tracks.iter().all(|t| !t.above_reform_now);
        let reformed_at = tracks
            .iter()
            .filter_map(|t| t.last_above_reform_s)
            .map(|t| t + self.clock.control_dt_s)
            .fold(0.0, f64::max);
        let reform_time_s = match (reformed, field_exit_s) {
            (false, _) => None,
            (true, Some(exit)) => Some((reformed_at - exit).max(0.0)),
            (true, None) => Some(0.0),
        };
        let min = |f: &dyn Fn(&AvoidTrack) -> f64| {
            let m = tracks.iter().map(|t| f(t)).fold(f64::INFINITY, f64::min);
            m.is_finite().then_some(m)
        };
        let reached_goal = tracks.iter().all(|t| t.goal_error_m < av.goal_tolerance_m);
        let collided = matches!(status, RunStatus::Collision { .. });
        let several = self.uavs.len() > 1;
        Some(AvoidanceSummary {
            method: av.config.method,
            obstacles: self.map.len(),
            reform_time_s,
            field_exit_s,
            reform_error_m: av.reform_error_m,
            collisions: u32::from(collided),
            stall_events: tracks.iter().map(|t| t.stall_times_s.len() as u32).sum(),
            min_obstacle_clearance_m: if self.map.is_empty() {
                None
            } else {
                min(&|t| t.min_clearance_m)
            },
            min_separation_m: several.then(|| min(&|t| t.min_centre_distance_m)).flatten(),
            min_separation_gap_m: several
                .then(|| min(&|t| t.min_centre_distance_m).map(|d| d - 2.0 * self.body_radius_m))
                .flatten(),
            reached_goal,
            success: matches!(status, RunStatus::Completed) && reached_goal && reformed,
        })
    }
}

/// What every UAV's metric sample reads at a control step.
pub(super) struct ObserveContext<'a> {
    t_s: f64,
    leader_position_m: Vector3<f64>,
    goal_m: Vector3<f64>,
    attacked: bool,
    log: bool,
    avoidance: &'a crate::scenario::AvoidanceSpec,
}

impl<'a> ObserveContext<'a> {
    /// The samples' context at `t_s`; with `log`, the rows of the logged UAVs
    /// are kept too.
    pub(super) fn at(
        scenario: &'a crate::scenario::Scenario,
        formation: Option<&FormationRuntime>,
        goal_m: Vector3<f64>,
        t_s: f64,
        log: bool,
    ) -> Self {
        Self {
            t_s,
            leader_position_m: scenario.leader.sample(t_s).position_m,
            goal_m,
            attacked: formation.is_some_and(|f| f.network.attack().is_attacked(t_s)),
            log,
            avoidance: &scenario.avoidance,
        }
    }
}

skein_math::avx2_or_baseline! {
    /// One UAV's metric sample observed, and its trajectory row when it is
    /// logged now; compiled for AVX2 too (skein_math::isa).
    pub(super) fn observe_uav(cx: &ObserveContext<'_>, a: &mut Uav) -> Option<TrajectoryRow>
        => observe_uav_avx2, observe_uav_baseline
}

#[inline(always)]
fn observe_uav_baseline(cx: &ObserveContext<'_>, a: &mut Uav) -> Option<TrajectoryRow> {
    let (t, av) = (cx.t_s, cx.avoidance);
    let p = a.airframe.position();
    let error = (p - cx.leader_position_m - a.offset_m).norm();
    a.track.slot_error_m = error;
    if av.reported() {
        let tr = &mut a.track;
        tr.above_reform_now = error > av.reform_error_m;
        if tr.above_reform_now {
            tr.last_above_reform_s = Some(t);
        }
        tr.goal_error_m = (p - cx.goal_m - a.offset_m).norm();
        if tr.goal_error_m < av.goal_tolerance_m && tr.goal_time_s.is_none() {
            tr.goal_time_s = Some(t);
        }
    }
    let q = a.airframe.attitude();
    let world_from_body = q.to_rotation_matrix();
    let r = world_from_body.matrix();
    let body_z = q * Vector3::z();
    // Only what the metrics use: the yaw band every sample, the roll and pitch
    // errors against the setpoint in the steady-state window (one atan2 for the
    // roll error, metrics::roll_pitch_error_rad), whole Euler angles only for a
    // trajectory row.
    let roll_pitch_error_rad = match a.airframe {
        Airframe::Quadrotor { .. } if a.metrics.in_steady_state(t) => {
            let cmd = a.command.setpoint.world_from_body.to_rotation_matrix();
            Some(crate::metrics::roll_pitch_error_rad(r, cmd.matrix()))
        }
        Airframe::Quadrotor { .. } | Airframe::PointMass { .. } | Airframe::External { .. } => None,
    };
    let sample = MetricSample {
        t_s: t,
        formation_error_m: error,
        roll_pitch_error_rad,
        yaw_in_band: a.metrics.yaw_in_band(r, a.reference.yaw_rad),
        tilt_cos: body_z.z.clamp(-1.0, 1.0),
    };
    a.metrics.observe(&sample);
    a.metrics.observe_attack(t, error, cx.attacked);
    (cx.log && a.logged).then(|| {
        let e = EulerZyx::from_world_from_body(r);
        let cmd = EulerZyx::from_quaternion(&a.command.setpoint.world_from_body);
        trajectory_row(a, t, p, &e, &cmd, error)
    })
}

fn trajectory_row(
    a: &Uav,
    t: f64,
    p: Vector3<f64>,
    e: &EulerZyx,
    cmd: &EulerZyx,
    error: f64,
) -> TrajectoryRow {
    let (rates, rotors) = a.airframe.rates_and_rotors();
    TrajectoryRow {
        t_s: t,
        uav: a.id,
        position_m: p,
        velocity_mps: a.airframe.velocity(),
        roll_rad: e.roll_rad,
        pitch_rad: e.pitch_rad,
        yaw_rad: e.yaw_rad,
        body_rates_radps: rates,
        rotor_speeds_radps: rotors,
        accel_cmd_mps2: a.command.accel_mps2,
        roll_cmd_rad: cmd.roll_rad,
        pitch_cmd_rad: cmd.pitch_rad,
        yaw_cmd_rad: cmd.yaw_rad,
        thrust_cmd_n: a.command.setpoint.thrust_world_n.norm(),
        ref_position_m: a.reference.position_m,
        ref_velocity_mps: a.reference.velocity_mps,
        measured_position_m: a.measured_position_m,
        formation_error_m: error,
        wind_mps: a.disturbances.wind(),
        energy_j: a.energy.meter.total_j(),
    }
}
