//! A UAV a vehicle link flies (a ground station or script over MAVLink): the
//! autopilot's state (mode, setpoints, home, mission, parameters), taken over
//! from the scenario's controller and handed back (`Auto`). What it commands in
//! each mode is in [`super::autopilot`].

use super::link_state::{LinkState, ReturnPhase};
use super::uav::{Airframe, Uav};
use crate::vehicle_link::{
    AutopilotParams, MissionItem, MissionProgress, ModeChange, OffboardSetpoint, VehicleMode,
    VehicleTelemetry, SETPOINT_VELOCITY_INTEGRAL_PER_S2, VELOCITY_INTEGRAL_MAX_M,
};
use nalgebra::Vector3;
use skein_law::Envelope;
use skein_math::rotation::EulerZyx;

/// Switches `a` to `to`; entering hold or land fixes where.
/// Bumpless transfer: the velocity loop's integral starts where the acceleration
/// command was (it carries what the previous controller had learned, e.g. the
/// weight of a heavier vehicle).
fn start_velocity_loop(a: &mut Uav) {
    a.link.velocity_integral_mps = (a.command.accel_mps2 / SETPOINT_VELOCITY_INTEGRAL_PER_S2)
        .map(|x| x.clamp(-VELOCITY_INTEGRAL_MAX_M, VELOCITY_INTEGRAL_MAX_M));
    a.link.integral_mass_kg = None;
}

pub(super) fn change_mode(
    a: &mut Uav,
    t_s: f64,
    to: VehicleMode,
    reason: String,
    changes: &mut Vec<ModeChange>,
) {
    if a.link.mode == to {
        return;
    }
    start_velocity_loop(a);
    a.link.reposition = None;
    let here = a.airframe.position();
    if to != VehicleMode::Offboard {
        a.link.hold_at_m = here;
        a.link.hold_yaw_rad = EulerZyx::from_quaternion(&a.airframe.attitude()).yaw_rad;
    }
    let l = &mut a.link;
    l.leg_from_m = here;
    l.arrived_at_s = None;
    match to {
        VehicleMode::Takeoff => {
            let height = l.takeoff_height_m.take();
            let height = height.unwrap_or(l.home_m.z + l.params.takeoff_altitude_m);
            l.target_m = Vector3::new(here.x, here.y, height);
        }
        VehicleMode::ReturnToLaunch => {
            l.return_phase = ReturnPhase::Climb;
            let height = (l.home_m.z + l.params.return_altitude_m).max(here.z);
            l.target_m = Vector3::new(here.x, here.y, height);
        }
        _ => {}
    }
    changes.push(ModeChange {
        t_s,
        uav: a.id,
        from: a.link.mode,
        to,
        reason,
    });
    a.link.mode = to;
}

impl super::Simulation {
    /// Hands UAV `uav` to a vehicle link (`Hold`, `Offboard`, `Land`) or back to
    /// the scenario's controller (`Auto`). `false` if there is no such UAV.
    pub fn set_mode(&mut self, uav: u32, mode: VehicleMode, reason: &str) -> bool {
        let t = self.time_s();
        let Some(a) = self.uavs.iter_mut().find(|a| a.id == uav) else {
            return false;
        };
        change_mode(a, t, mode, reason.into(), &mut self.mode_changes);
        true
    }

    /// Every UAV in `mode` from the start, e.g. a fleet of simulated vehicles
    /// holding where they are until their links take over (`Hold`).
    pub fn with_mode(mut self, mode: VehicleMode) -> Self {
        for a in &mut self.uavs {
            a.link.mode = mode;
        }
        self
    }

    /// An offboard setpoint for UAV `uav`, received now. `false` if no such UAV.
    pub fn set_offboard_setpoint(&mut self, uav: u32, sp: OffboardSetpoint) -> bool {
        let t = self.time_s();
        match self.uavs.iter_mut().find(|a| a.id == uav) {
            Some(a) => {
                a.link.offboard = Some((t, sp));
                true
            }
            None => false,
        }
    }

    /// An outside policy flies UAV `uav` (a learning environment, a notebook): from
    /// the next control step its world-frame acceleration command (ENU, m/s²) takes
    /// the place of the outer loop's, through the same inner loops. The outer loop
    /// still runs: its observer (which takes the difference for a disturbance), its
    /// trigger and its messages to the neighbours go on as in the scenario. The
    /// command is held until replaced; `None` hands the UAV back. On the ground
    /// only its vertical part is flown, until the UAV is airborne. `false` if there
    /// is no such UAV or the command is not finite.
    pub fn set_policy_command(&mut self, uav: u32, accel_mps2: Option<Vector3<f64>>) -> bool {
        if accel_mps2.is_some_and(|a| !a.iter().all(|x| x.is_finite())) {
            return false;
        }
        match self.uavs.iter_mut().find(|a| a.id == uav) {
            Some(a) => {
                a.policy_accel_mps2 = accel_mps2;
                true
            }
            None => false,
        }
    }

    /// The newest message UAV `uav` has received from each of its in-neighbours
    /// (what the paper's agent knows of the others); empty for laws that do not
    /// listen. `None` if there is no such UAV.
    pub fn latest_received(&self, uav: u32) -> Option<Vec<Envelope>> {
        let a = self.uavs.iter().find(|a| a.id == uav)?;
        Some(a.outer.latest_received())
    }

    /// Has UAV `uav` a fresh offboard setpoint (one within the offboard-loss
    /// timeout)? An autopilot refuses offboard without one (PX4 does), and drops
    /// out of offboard when it goes stale. `false` if there is no such UAV.
    pub fn offboard_setpoint_fresh(&self, uav: u32) -> bool {
        let t = self.time_s();
        self.uavs
            .iter()
            .find(|a| a.id == uav)
            .is_some_and(|a| a.link.fresh_offboard(t).is_some())
    }

    /// Takes off to `height_m` above the ground (None: home's height plus the
    /// take-off altitude parameter), then holds. `false` if there is no such UAV.
    pub fn take_off(&mut self, uav: u32, height_m: Option<f64>, reason: &str) -> bool {
        let t = self.time_s();
        let Some(a) = self.uavs.iter_mut().find(|a| a.id == uav) else {
            return false;
        };
        a.link.takeoff_height_m = height_m.filter(|h| h.is_finite());
        if a.link.mode == VehicleMode::Takeoff {
            // A new height for the take-off under way.
            a.link.mode = VehicleMode::Hold;
        }
        change_mode(
            a,
            t,
            VehicleMode::Takeoff,
            reason.into(),
            &mut self.mode_changes,
        );
        true
    }

    /// Flies UAV `uav` to `target_m` at `speed_mps` horizontally (None, or not
    /// positive: the cruise speed; at most the horizontal speed limit), within the
    /// climb and descent limits, then holds there, facing `yaw_rad` (None: the
    /// heading it has). Switches to `Hold` if it is in another mode (PX4's
    /// DO_REPOSITION). `false` if there is no such UAV or the target is not
    /// finite.
    pub fn reposition(
        &mut self,
        uav: u32,
        target_m: Vector3<f64>,
        speed_mps: Option<f64>,
        yaw_rad: Option<f64>,
        reason: &str,
    ) -> bool {
        let t = self.time_s();
        let Some(a) = self.uavs.iter_mut().find(|a| a.id == uav) else {
            return false;
        };
        if !target_m.iter().all(|x| x.is_finite()) {
            return false;
        }
        if a.link.mode == VehicleMode::Hold {
            // From the hold's position loop to the velocity loop, within the mode.
            start_velocity_loop(a);
        }
        change_mode(
            a,
            t,
            VehicleMode::Hold,
            reason.into(),
            &mut self.mode_changes,
        );
        let l = &mut a.link;
        let speed = speed_mps
            .filter(|v| v.is_finite() && *v > 0.0)
            .unwrap_or(l.params.cruise_speed_mps)
            .min(l.params.max_horizontal_speed_mps);
        l.reposition = Some((target_m, speed));
        if let Some(yaw) = yaw_rad.filter(|y| y.is_finite()) {
            l.hold_yaw_rad = yaw;
        }
        true
    }

    /// Replaces UAV `uav`'s mission (flown from its first item in `Mission`).
    /// `false` if there is no such UAV.
    pub fn set_mission(&mut self, uav: u32, items: Vec<MissionItem>) -> bool {
        self.link_mut(uav)
            .map(|l| {
                l.mission = items;
                l.mission_current = 0;
                l.mission_reached.clear();
                l.mission_speed_mps = None;
                l.arrived_at_s = None;
            })
            .is_some()
    }

    /// Makes item `seq` the current one. `false` if there is no such UAV or item.
    pub fn set_mission_current(&mut self, uav: u32, seq: usize) -> bool {
        let here = self.telemetry(uav).map(|t| t.position_m);
        match (self.link_mut(uav), here) {
            (Some(l), Some(p)) if seq < l.mission.len() => {
                l.mission_current = seq;
                l.arrived_at_s = None;
                l.leg_from_m = p;
                true
            }
            _ => false,
        }
    }

    /// UAV `uav`'s mission: its items, the current one.
    pub fn mission(&self, uav: u32) -> Option<(&[MissionItem], MissionProgress)> {
        let l = &self.uavs.iter().find(|a| a.id == uav)?.link;
        Some((
            &l.mission,
            MissionProgress {
                current: l.mission_current,
                count: l.mission.len(),
            },
        ))
    }

    /// The mission items UAV `uav` has reached since the last call, oldest first.
    pub fn take_mission_reached(&mut self, uav: u32) -> Vec<usize> {
        self.link_mut(uav)
            .map(|l| std::mem::take(&mut l.mission_reached))
            .unwrap_or_default()
    }

    /// UAV `uav`'s autopilot settings.
    pub fn autopilot_params(&self, uav: u32) -> Option<AutopilotParams> {
        Some(self.uavs.iter().find(|a| a.id == uav)?.link.params)
    }

    /// Sets UAV `uav`'s autopilot settings; refused (naming the field) if one is
    /// not finite or a speed not positive, or if there is no such UAV.
    pub fn set_autopilot_params(
        &mut self,
        uav: u32,
        params: AutopilotParams,
    ) -> Result<(), String> {
        params
            .check()
            .map_err(|f| format!("UAV {uav}: autopilot parameter {f}"))?;
        let l = self.link_mut(uav).ok_or_else(|| format!("no UAV {uav}"))?;
        l.params = params;
        Ok(())
    }

    /// Where UAV `uav` returns to.
    pub fn home_m(&self, uav: u32) -> Option<Vector3<f64>> {
        Some(self.uavs.iter().find(|a| a.id == uav)?.link.home_m)
    }

    /// Sets UAV `uav`'s home (an autopilot sets it where it arms). `false` if
    /// there is no such UAV.
    pub fn set_home(&mut self, uav: u32, home_m: Vector3<f64>) -> bool {
        self.link_mut(uav).map(|l| l.home_m = home_m).is_some()
    }

    fn link_mut(&mut self, uav: u32) -> Option<&mut LinkState> {
        self.uavs
            .iter_mut()
            .find(|a| a.id == uav)
            .map(|a| &mut *a.link)
    }

    /// The mode changes since the last call.
    pub fn take_mode_changes(&mut self) -> Vec<ModeChange> {
        std::mem::take(&mut self.mode_changes)
    }

    /// What an autopilot would report about UAV `uav` now.
    pub fn telemetry(&self, uav: u32) -> Option<VehicleTelemetry> {
        let a = self.uavs.iter().find(|a| a.id == uav)?;
        let rates = match &a.airframe {
            Airframe::Quadrotor { state, .. } => state.body_rates_radps,
            Airframe::PointMass { .. } | Airframe::External { .. } => Vector3::zeros(),
        };
        Some(VehicleTelemetry {
            uav,
            t_s: self.time_s(),
            position_m: a.airframe.position(),
            velocity_mps: a.airframe.velocity(),
            world_from_body: a.airframe.attitude(),
            body_rates_radps: rates,
            mode: a.link.mode,
            battery_remaining: a.energy.meter.state_of_charge(&a.energy.model.params),
            energy_j: a.energy.meter.total_j(),
            airborne: a.airframe.position().z > AIRBORNE_ABOVE_M,
        })
    }
}

/// A vehicle reports itself airborne above this height (m): clear of the ground
/// contact model's compression and of sensor noise at rest.
pub(super) const AIRBORNE_ABOVE_M: f64 = 0.02;

/// A command as the vehicle flies it (a policy's, or its autopilot's when a link
/// flies it): on the ground only its vertical part, as an autopilot's take-off
/// does (PX4 keeps the vehicle level until its land detector says airborne); a
/// tilt command against the ground contact would wind the attitude loop up and
/// leave a rotor at idle.
pub(super) fn level_on_the_ground(accel_mps2: Vector3<f64>, height_m: f64) -> Vector3<f64> {
    if height_m <= AIRBORNE_ABOVE_M {
        Vector3::new(0.0, 0.0, accel_mps2.z)
    } else {
        accel_mps2
    }
}

#[cfg(test)]
mod tests {
    use super::super::hover_line;
    use crate::record::MemoryRecorder;
    use crate::scenario::ControllerKind;
    use crate::Simulation;
    use nalgebra::Vector3;

    fn pair() -> Simulation {
        let mut s = hover_line(ControllerKind::FORMATION, &[-1.0, 1.0], 2.0);
        s.network.links = vec![[1, 2], [2, 1]];
        Simulation::new(s).unwrap()
    }

    #[test]
    fn a_policy_flies_its_uav_while_the_uav_goes_on_sending() {
        let mut sim = pair();
        // Climb at 1 m/s² from the hover at 2 m.
        assert!(sim.set_policy_command(2, Some(Vector3::new(0.0, 0.0, 1.0))));
        let mut rec = MemoryRecorder::default();
        while sim.time_s() < 1.5 {
            sim.step(&mut rec).unwrap();
        }
        let z = |sim: &Simulation, uav: u32| {
            sim.snapshot()
                .iter()
                .find(|r| r.uav == uav)
                .unwrap()
                .position_m
                .z
        };
        // ½·1·1.5² ≈ 1.1 m up, less the inner loop's lag; UAV 1, tied to the
        // leader and to UAV 2's messages, rises by much less.
        let (z1, z2) = (z(&sim, 1) - 2.0, z(&sim, 2) - 2.0);
        assert!((0.6..1.2).contains(&z2), "{z2}");
        assert!(z1 > 0.02 && z1 < 0.5 * z2, "{z1}");
        let logged = rec.rows.iter().rfind(|r| r.uav == 2).unwrap();
        assert_eq!(logged.accel_cmd_mps2, Vector3::new(0.0, 0.0, 1.0));
        // Its observer, trigger and messages went on: UAV 1 hears it.
        assert!(rec.events.iter().filter(|e| e.sender == 2).count() > 1);
        let heard = sim.latest_received(1).unwrap();
        assert_eq!(heard.len(), 1);
        let heard = heard[0].open::<skein_formation::StateMessage>().unwrap();
        assert_eq!(heard.sender, 2);
        assert!(heard.delta_hat[2] > 0.3, "{:?}", heard.delta_hat);
        assert_eq!(sim.sources_of(1), vec![2]);
        // Handed back, the formation law brings it down again.
        assert!(sim.set_policy_command(2, None));
        while sim.time_s() < 2.0 {
            sim.step(&mut rec).unwrap();
        }
        assert_ne!(
            rec.rows
                .iter()
                .rfind(|r| r.uav == 2)
                .unwrap()
                .accel_cmd_mps2,
            Vector3::new(0.0, 0.0, 1.0)
        );
    }

    #[test]
    fn a_policy_command_for_no_uav_or_not_finite_is_refused() {
        let mut sim = pair();
        assert!(!sim.set_policy_command(9, Some(Vector3::zeros())));
        assert!(!sim.set_policy_command(1, Some(Vector3::new(f64::NAN, 0.0, 0.0))));
        assert!(sim.latest_received(9).is_none());
        assert!(sim.sources_of(9).is_empty());
    }

    #[test]
    fn on_the_ground_a_policy_command_is_flown_vertical_only() {
        let policy = |z_m| super::level_on_the_ground(Vector3::new(3.0, -2.0, 1.0), z_m);
        assert_eq!(policy(0.0), Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(policy(0.5), Vector3::new(3.0, -2.0, 1.0));
    }
}
