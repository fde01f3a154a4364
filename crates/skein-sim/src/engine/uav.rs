//! One UAV of the engine: its airframe (plant and state), inner loop, outer loop,
//! the seeded disturbances and sensor models that act on it, its energy meter and
//! what the engine measures about it; and the plant phase, [`Uav::step_plant`].

use super::link_state::LinkState;
use crate::metrics::UavMetrics;
use crate::sensor::DelayLine;
use crate::status::{check_finite, check_quadrotor, RunStatus, QUADROTOR_SCREEN};
use nalgebra::{UnitQuaternion, Vector3};
use skein_avoid::{AvoidanceOutput, Avoider};
use skein_law::FlownLaw;
use skein_traj::ReferenceSample;
use skein_vehicle::atmosphere::{DrydenTurbulence, GaussMarkovAccel, GaussianNoise};
use skein_vehicle::batch::{InputBlock, StateBlock};
use skein_vehicle::energy::{EnergyMeter, EnergyParams};
use skein_vehicle::estimator::ExtendedStateObserver;
use skein_vehicle::inner::{AttitudeInputs, AttitudeSetpoint, Heading, InnerLoop};
use skein_vehicle::plant::{GroundContact, PlantInput, QuadState, QuadrotorPlant};
use skein_vehicle::point_mass::{PointMassPlant, PointMassState};
use std::sync::Arc;

// One value per UAV, built once and never moved in the hot loop. The quadrotor's
// plant (its constants) is behind a pointer: the batched plant steps with its own
// copy and reads only the state here, which the plant phase streams every tick.
#[derive(Debug, Clone)]
pub(super) enum Airframe {
    Quadrotor {
        /// Shared by every quadrotor of the simulation (one true vehicle).
        plant: Arc<QuadrotorPlant>,
        state: QuadState,
    },
    PointMass {
        plant: PointMassPlant,
        state: PointMassState,
    },
    /// A real vehicle flown through a link: its state is what it last reported.
    External { state: PointMassState },
}

impl Airframe {
    pub(super) fn position(&self) -> Vector3<f64> {
        match self {
            Airframe::Quadrotor { state, .. } => state.position_m,
            Airframe::PointMass { state, .. } | Airframe::External { state } => state.position_m,
        }
    }

    pub(super) fn velocity(&self) -> Vector3<f64> {
        match self {
            Airframe::Quadrotor { state, .. } => state.velocity_mps,
            Airframe::PointMass { state, .. } | Airframe::External { state } => state.velocity_mps,
        }
    }

    pub(super) fn attitude(&self) -> UnitQuaternion<f64> {
        match self {
            Airframe::Quadrotor { state, .. } => state.world_from_body,
            Airframe::PointMass { state, .. } | Airframe::External { state } => {
                state.world_from_body
            }
        }
    }

    /// Body rates and rotor speeds (NaN where the airframe has none).
    pub(super) fn rates_and_rotors(&self) -> (Vector3<f64>, [f64; 4]) {
        match self {
            Airframe::Quadrotor { state, .. } => (state.body_rates_radps, state.rotor_speeds_radps),
            Airframe::PointMass { .. } | Airframe::External { .. } => {
                (Vector3::repeat(f64::NAN), [f64::NAN; 4])
            }
        }
    }
}

/// The seeded random processes and the position sensor of one UAV: read at the
/// control rate only, so kept apart from the state the plant steps every tick.
#[derive(Debug, Clone)]
pub(super) struct DisturbanceProcesses {
    pub(super) position_noise: GaussianNoise,
    /// The measurement's age when the controller gets it.
    pub(super) position_delay: DelayLine,
    pub(super) turbulence: Option<DrydenTurbulence>,
    pub(super) accel: Option<GaussMarkovAccel>,
    pub(super) mean_wind_mps: Vector3<f64>,
}

impl DisturbanceProcesses {
    fn wind(&self) -> Vector3<f64> {
        self.mean_wind_mps
            + self
                .turbulence
                .as_ref()
                .map_or(Vector3::zeros(), |t| t.gust_world_mps())
    }

    fn accel_mps2(&self) -> Vector3<f64> {
        self.accel
            .as_ref()
            .map_or(Vector3::zeros(), |d| d.value_mps2())
    }
}

/// The seeded disturbances and the position sensor of one UAV. The wind and the
/// disturbing acceleration change only when the processes step (once per control
/// step), so the plant phase reads them from here, not from the processes.
#[derive(Debug, Clone)]
pub(super) struct Disturbances {
    wind_mps: Vector3<f64>,
    accel_mps2: Vector3<f64>,
    pub(super) processes: Box<DisturbanceProcesses>,
}

impl Disturbances {
    pub(super) fn new(processes: DisturbanceProcesses) -> Self {
        Self {
            wind_mps: processes.wind(),
            accel_mps2: processes.accel_mps2(),
            processes: Box::new(processes),
        }
    }

    pub(super) fn wind(&self) -> Vector3<f64> {
        self.wind_mps
    }

    pub(super) fn accel_mps2(&self) -> Vector3<f64> {
        self.accel_mps2
    }

    /// The position measurement the controller gets now of the true `position_m`.
    pub(super) fn measure(&mut self, position_m: Vector3<f64>) -> Vector3<f64> {
        let p = &mut *self.processes;
        let taken = position_m + p.position_noise.sample3();
        p.position_delay.push(taken)
    }

    /// Advances the random processes by one control step.
    pub(super) fn step(&mut self) {
        let p = &mut *self.processes;
        if let Some(turb) = p.turbulence.as_mut() {
            turb.step();
        }
        if let Some(dist) = p.accel.as_mut() {
            dist.step();
        }
        self.wind_mps = p.wind();
        self.accel_mps2 = p.accel_mps2();
    }
}

/// What the inner loops are told to do.
#[derive(Debug, Clone)]
pub(super) struct Command {
    pub(super) setpoint: AttitudeSetpoint,
    pub(super) accel_mps2: Vector3<f64>,
    pub(super) yaw_rad: f64,
    /// The heading of the newest setpoint with its sine and cosine (kept while
    /// the yaw holds).
    pub(super) heading: Heading,
    pub(super) rotor_radps: [f64; 4],
}

/// What the energy meter needs of the vehicle: the same for every UAV of a run
/// (one copy, shared).
#[derive(Debug)]
pub(super) struct EnergyModel {
    pub(super) params: EnergyParams,
    pub(super) torque_coeff_nm_per_radps2: f64,
    pub(super) thrust_coeff: f64,
}

/// Energy: the meter and what it needs of the vehicle.
#[derive(Debug, Clone)]
pub(super) struct Energy {
    pub(super) meter: EnergyMeter,
    pub(super) model: std::sync::Arc<EnergyModel>,
}

impl Energy {
    fn add_flight(&mut self, rotor_speeds_radps: &[f64; 4], dt_s: f64) {
        let m = &*self.model;
        self.meter.add_flight(
            &m.params,
            m.torque_coeff_nm_per_radps2,
            rotor_speeds_radps,
            dt_s,
        );
    }

    pub(super) fn add_sent(&mut self, bytes: usize) {
        self.meter.add_sent(&self.model.params, bytes);
    }

    pub(super) fn add_received(&mut self, bytes: usize) {
        self.meter.add_received(&self.model.params, bytes);
    }
}

/// A scripted departure: the window in which the UAV lands (radio off) and where.
#[derive(Debug, Clone, Default)]
pub(super) struct Departure {
    pub(super) window_s: Option<(f64, f64)>,
    pub(super) landing_spot_m: Option<Vector3<f64>>,
}

impl Departure {
    /// Where to land at `t_s` if the departure is under way; the spot below where
    /// the UAV was when it left (`position_m` is its true position).
    pub(super) fn landing_spot(
        &mut self,
        t_s: f64,
        position_m: Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        if self.window_s.is_some_and(|(s0, s1)| t_s >= s0 && t_s < s1) {
            let p = position_m;
            Some(
                *self
                    .landing_spot_m
                    .get_or_insert(Vector3::new(p.x, p.y, 0.0)),
            )
        } else {
            self.landing_spot_m = None;
            None
        }
    }
}

/// What the engine records about avoidance for one UAV.
#[derive(Debug, Clone)]
pub(super) struct AvoidTrack {
    pub(super) min_clearance_m: f64,
    pub(super) min_centre_distance_m: f64,
    pub(super) engaged_s: f64,
    pub(super) last_engaged_s: Option<f64>,
    /// Last sample with the formation error above the re-form bound, and whether
    /// the newest sample is.
    pub(super) last_above_reform_s: Option<f64>,
    pub(super) above_reform_now: bool,
    pub(super) stall_times_s: Vec<f64>,
    pub(super) infeasible_steps: u64,
    pub(super) goal_time_s: Option<f64>,
    pub(super) goal_error_m: f64,
    /// The distance from the slot at the newest metric sample.
    pub(super) slot_error_m: f64,
    /// Flown by the scenario's own controller throughout so far (the divergence
    /// bound applies).
    pub(super) judged_for_divergence: bool,
}

impl AvoidTrack {
    pub(super) fn new() -> Self {
        Self {
            min_clearance_m: f64::INFINITY,
            min_centre_distance_m: f64::INFINITY,
            engaged_s: 0.0,
            last_engaged_s: None,
            last_above_reform_s: None,
            above_reform_now: false,
            stall_times_s: Vec::new(),
            infeasible_steps: 0,
            goal_time_s: None,
            goal_error_m: f64::INFINITY,
            slot_error_m: 0.0,
            judged_for_divergence: true,
        }
    }

    pub(super) fn on_step(&mut self, t_s: f64, dt_s: f64, out: &AvoidanceOutput) {
        if out.engaged {
            self.engaged_s += dt_s;
            self.last_engaged_s = Some(t_s);
        }
        if out.stall_detected {
            self.stall_times_s.push(t_s);
        }
        if out.infeasible {
            self.infeasible_steps += 1;
        }
    }
}

/// After a quadrotor's plant step to `state`: its energy metered, and the state
/// checked unless the screen found it `plainly_inside`
/// ([`crate::status::QUADROTOR_SCREEN`]) and it did not hit the ground (the
/// check would pass it).
fn stepped_quadrotor(
    energy: &mut Energy,
    id: u32,
    state: &QuadState,
    contact: GroundContact,
    plainly_inside: bool,
    (dt, t_next): (f64, f64),
) -> Option<RunStatus> {
    energy.add_flight(&state.rotor_speeds_radps, dt);
    if plainly_inside && !matches!(contact, GroundContact::Impact { .. }) {
        debug_assert_eq!(check_quadrotor(id, t_next, state, contact), None);
        return None;
    }
    check_quadrotor(id, t_next, state, contact)
}

/// The attitude loop's rotor commands when it is due (`inner_tick`), and the
/// plant input of this step.
fn quadrotor_input(
    inner: &InnerLoop,
    cmd: &mut Command,
    disturbances: &Disturbances,
    state: &QuadState,
    inner_tick: bool,
) -> PlantInput {
    if inner_tick {
        cmd.rotor_radps = inner
            .rotor_commands(
                &cmd.setpoint,
                &state.world_from_body,
                &state.body_rates_radps,
                &state.rotor_speeds_radps,
            )
            .rotor_speed_cmd_radps;
    }
    PlantInput {
        rotor_speed_cmd_radps: cmd.rotor_radps,
        wind_world_mps: disturbances.wind(),
        accel_disturbance_mps2: disturbances.accel_mps2(),
    }
}

/// The estimate a UAV keeps for a law without its own: an extended-state
/// observer on the measured position, propagated with the acceleration the inner
/// loop realises of the command (its designed closed loop, exactly discretised),
/// so that the lag is not read as a disturbance and fed back.
#[derive(Debug, Clone)]
pub(super) struct OwnEstimate {
    pub(super) observer: ExtendedStateObserver,
    pub(super) realised: Option<skein_vehicle::actuation::RealisedAccelModel>,
}

impl OwnEstimate {
    /// Propagates over the step in which `accel_cmd_mps2` is held.
    pub(super) fn predict(&mut self, accel_cmd_mps2: &Vector3<f64>) {
        let realised = match &mut self.realised {
            Some(model) => model.step(accel_cmd_mps2),
            None => *accel_cmd_mps2,
        };
        self.observer.predict(&realised);
    }
}

/// `f` on every UAV, in parallel when `parallel` (`f` touches only the UAV it is
/// given, so the order does not change a result).
pub(super) fn each_uav(uavs: &mut [Uav], parallel: bool, f: impl Fn(&mut Uav) + Sync + Send) {
    if parallel {
        use rayon::prelude::*;
        uavs.par_iter_mut().for_each(f);
    } else {
        uavs.iter_mut().for_each(f);
    }
}

/// One UAV: airframe, inner and outer loop, disturbances, navigation, energy and
/// what the engine measures about it. Laid out in the order written (`repr(C)`):
/// first what every plant tick reads and writes (state, command, wind, energy,
/// the inner loop's handle, the id), together in the first few cache lines,
/// then what only the control tick reads.
#[derive(Debug, Clone)]
#[repr(C)]
pub(super) struct Uav {
    pub(super) airframe: Airframe,
    pub(super) command: Command,
    pub(super) disturbances: Disturbances,
    pub(super) energy: Energy,
    pub(super) inner: InnerLoop,
    pub(super) id: u32,
    pub(super) logged: bool,
    /// Set by the control phase for the judges: it triggered now, it was cut off.
    pub(super) triggered_now: bool,
    pub(super) denied: bool,
    pub(super) offset_m: Vector3<f64>,
    pub(super) outer: Box<dyn FlownLaw>,
    /// The observer the engine runs for a law without its own (the observation's
    /// position, velocity and disturbance estimate).
    pub(super) estimate: Option<Box<OwnEstimate>>,
    pub(super) departure: Departure,
    /// Who flies it (a vehicle link may take over from the scenario's controller).
    pub(super) link: Box<LinkState>,
    pub(super) avoider: Option<Box<Avoider>>,
    /// The slot this UAV flies to now, and its newest position measurement.
    pub(super) reference: ReferenceSample,
    pub(super) measured_position_m: Vector3<f64>,
    pub(super) metrics: Box<UavMetrics>,
    pub(super) track: Box<AvoidTrack>,
    /// An outside policy's acceleration command, in place of the outer loop's
    /// (which still observes, triggers and sends): [`super::Simulation::set_policy_command`].
    pub(super) policy_accel_mps2: Option<Vector3<f64>>,
}

/// Asks the cache for every line of `value` (a hint: no effect on any result).
#[inline(always)]
fn prefetch<T: ?Sized>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let start = (value as *const T).cast::<i8>();
        for offset in (0..std::mem::size_of_val(value)).step_by(64) {
            // SAFETY: a prefetch reads nothing and cannot fault, and the
            // address is inside `value`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.add(offset)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

impl Uav {
    /// Starts the loads of what this UAV's control step reads: the UAV, and
    /// what it keeps behind pointers (its law, random processes, metrics, track
    /// and link). A large formation's control step asks for the next UAV's
    /// while it computes this one's, so that the next one's memory, far out of
    /// the cache since the last control step, arrives in the meantime.
    #[inline(always)]
    pub(super) fn prefetch_control_step(&self) {
        prefetch(self);
        prefetch(&*self.outer);
        prefetch(&*self.disturbances.processes);
        prefetch(&*self.metrics);
        prefetch(&*self.track);
        prefetch(&*self.link);
    }

    /// One plant step (with the attitude loop when it is due) and its validity
    /// check, behind the same screen as the batched plant's.
    pub(super) fn step_plant(
        &mut self,
        dt: f64,
        inner_tick: bool,
        t_next: f64,
    ) -> Option<RunStatus> {
        let wind = self.disturbances.wind();
        let dist = self.disturbances.accel_mps2();
        let cmd = &mut self.command;
        match &mut self.airframe {
            Airframe::Quadrotor { plant, state } => {
                let input =
                    quadrotor_input(&self.inner, cmd, &self.disturbances, state, inner_tick);
                let contact = plant.step_in_place(state, &input, dt);
                let inside = state.plainly_within(&QUADROTOR_SCREEN);
                stepped_quadrotor(
                    &mut self.energy,
                    self.id,
                    state,
                    contact,
                    inside,
                    (dt, t_next),
                )
            }
            Airframe::PointMass { plant, state } => {
                let accel = plant.acceleration(state, &cmd.setpoint.thrust_world_n, &wind, &dist);
                *state = plant.step(state, &accel, dt);
                // No rotors: the speeds that would give the commanded thrust.
                let w = (cmd.setpoint.thrust_world_n.norm()
                    / (4.0 * self.energy.model.thrust_coeff))
                    .sqrt();
                self.energy.add_flight(&[w; 4], dt);
                state.world_from_body = cmd.setpoint.world_from_body;
                check_finite(self.id, t_next, &state.position_m, &state.velocity_mps)
            }
            // The vehicle flies itself; its reports only need to make sense.
            Airframe::External { state } => {
                check_finite(self.id, t_next, &state.position_m, &state.velocity_mps)
            }
        }
    }

    /// A quadrotor's inner loop; None for the other airframes.
    pub(super) fn quadrotor_inner(&self) -> Option<&InnerLoop> {
        matches!(self.airframe, Airframe::Quadrotor { .. }).then_some(&self.inner)
    }

    /// A quadrotor's attitude-loop inputs written to `lane` of `x` (nothing for
    /// the other airframes).
    pub(super) fn load_attitude_lane(&self, x: &mut AttitudeInputs, lane: usize) {
        if let Airframe::Quadrotor { state, .. } = &self.airframe {
            x.set(
                lane,
                &self.command.setpoint,
                &state.world_from_body,
                &state.body_rates_radps,
                &state.rotor_speeds_radps,
            );
        }
    }

    /// A quadrotor's side of the plant step before the plant: the attitude loop's
    /// rotor commands when it is due, and the state and input the plant steps
    /// from written to `lane` of the blocks. False (nothing written) for the other
    /// airframes.
    pub(super) fn load_lane(
        &mut self,
        inner_tick: bool,
        states: &mut StateBlock,
        inputs: &mut InputBlock,
        lane: usize,
    ) -> bool {
        let Airframe::Quadrotor { state, .. } = &self.airframe else {
            return false;
        };
        let input = quadrotor_input(
            &self.inner,
            &mut self.command,
            &self.disturbances,
            state,
            inner_tick,
        );
        states.set(lane, state);
        inputs.set(lane, &input);
        true
    }

    /// A quadrotor's side of the plant step after the batched plant: the new state
    /// taken from `lane`, energy metered, and the state checked unless the block's
    /// screen found it `plainly_inside` ([`crate::status::QUADROTOR_SCREEN`]) and
    /// it did not hit the ground (the check would pass it).
    pub(super) fn finish_quadrotor_step(
        &mut self,
        states: &StateBlock,
        lane: usize,
        contact: GroundContact,
        plainly_inside: bool,
        dt: f64,
        t_next: f64,
    ) -> Option<RunStatus> {
        let Airframe::Quadrotor { state, .. } = &mut self.airframe else {
            return None;
        };
        states.get_into(lane, state);
        stepped_quadrotor(
            &mut self.energy,
            self.id,
            state,
            contact,
            plainly_inside,
            (dt, t_next),
        )
    }

    /// What the vehicle's own sensors tell its inner loop about its mass: the thrust
    /// its rotors deliver (ESC speeds through the nominal Eq 7) and the
    /// accelerometer's body-z specific force, and the body z axis in the world
    /// frame. None on the ground (the accelerometer reads the ground's reaction
    /// there), on the point-mass analysis model and for vehicles flown through a
    /// link.
    pub(super) fn thrust_and_specific_force(&self) -> Option<(f64, f64, Vector3<f64>)> {
        let input = PlantInput {
            rotor_speed_cmd_radps: self.command.rotor_radps,
            wind_world_mps: self.disturbances.wind(),
            accel_disturbance_mps2: self.disturbances.accel_mps2(),
        };
        let g = Vector3::new(0.0, 0.0, self.inner.gravity_mps2());
        match &self.airframe {
            Airframe::Quadrotor { plant, state } if state.position_m.z > 0.0 => {
                let accel = plant.acceleration(state, &input);
                let body_z = state.world_from_body * Vector3::z();
                Some((
                    self.inner.delivered_thrust_n(&state.rotor_speeds_radps),
                    (accel + g).dot(&body_z),
                    body_z,
                ))
            }
            // The analysis model is the paper's theory: its controller keeps the
            // nominal mass.
            _ => None,
        }
    }

    /// The inner loop's side of a control step: the mass estimate, the attitude
    /// setpoint for the command, and the disturbances advanced.
    pub(super) fn apply_command(&mut self, dt_s: f64, velocity_est: &Vector3<f64>) {
        if let Some((thrust_n, specific_z, body_z)) = self.thrust_and_specific_force() {
            self.inner
                .update_mass_estimate(dt_s, thrust_n, specific_z, &body_z, velocity_est);
        }
        let cmd = &mut self.command;
        cmd.heading = cmd.heading.at(cmd.yaw_rad);
        cmd.setpoint = self
            .inner
            .setpoint_heading(&cmd.accel_mps2, &cmd.heading, velocity_est);
        self.disturbances.step();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plant phase streams every `Uav` each tick: what it does not read at the
    /// plant rate (the random processes, the link, the avoider, the metrics, the
    /// engine's own observer, the plant's constants) stays behind pointers and the
    /// inner loop's constants are shared, so a formation of 10 000 streams 10 000
    /// × this much and not the 5.3 kB it was with all of it inline.
    #[test]
    fn a_uav_keeps_only_its_hot_state_inline() {
        let bytes = std::mem::size_of::<Uav>();
        eprintln!("Uav: {bytes} bytes");
        assert!(bytes <= 800, "Uav is {bytes} bytes inline");
    }
}
