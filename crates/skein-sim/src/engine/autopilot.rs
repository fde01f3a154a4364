//! The autopilot of a UAV a vehicle link flies (mode not `Auto`): what PX4's
//! navigator and position controller would command in hold, land, take-off,
//! mission, return and offboard. Every mode but hold ends in the same velocity
//! loop (a PI on the velocity error, bumpless from the previous controller); hold
//! keeps the scenario's position PID. Pure: the vehicle's state in, an
//! acceleration and heading out, mode changes logged with why.

use super::link::{change_mode, AIRBORNE_ABOVE_M};
use super::link_state::{LinkState, ReturnPhase};
use super::uav::Uav;
use crate::vehicle_link::{
    AutopilotParams, MissionItem, ModeChange, OffboardSetpoint, VehicleMode, POSITION_GAIN_PER_S,
    SETPOINT_VELOCITY_GAIN_PER_S, SETPOINT_VELOCITY_INTEGRAL_PER_S2, VELOCITY_INTEGRAL_MAX_M,
};
use nalgebra::Vector3;
use skein_traj::ReferenceSample;

/// A take-off or a mission's take-off item is done this close to its height (m).
const TAKEOFF_DONE_WITHIN_M: f64 = 0.2;
/// A waypoint is reached only this close in height too (m; PX4's `NAV_MC_ALT_RAD`
/// default is 0.8).
const ALTITUDE_ACCEPTANCE_M: f64 = 0.8;
/// A return's climb is done this close to the return height, its leg home this
/// close to home, and a reposition this close to its target (m).
const RETURN_DONE_WITHIN_M: f64 = 0.5;
/// On the ground and slower than this (m/s): landed.
const LANDED_BELOW_MPS: f64 = 0.3;

/// What the autopilot wants in one mode.
enum Guidance {
    /// The position PID on the hold point.
    Hold,
    /// The velocity loop on this target, with this acceleration feed-forward
    /// (an offboard setpoint).
    Velocity(Vector3<f64>, Vector3<f64>),
    /// The velocity loop on the autopilot's own target (take-off, mission,
    /// return, land), its proportional part on half the target: the response
    /// to a step is then first order, 1/(1 + s), so it never passes the target
    /// and the speed limits hold.
    Navigate(Vector3<f64>),
    /// This acceleration as it is (an offboard acceleration setpoint alone).
    Acceleration(Vector3<f64>),
}

/// The acceleration and heading of a UAV a vehicle link flies.
pub(super) fn linked_command(
    a: &mut Uav,
    t_s: f64,
    dt_s: f64,
    vertical_limit_mps2: f64,
    changes: &mut Vec<ModeChange>,
) -> (Vector3<f64>, f64) {
    // A mode may hand over to another (take-off done: hold; a mission's return
    // item: return); the next one decides in the same tick.
    let mut guidance = Guidance::Hold;
    for _ in 0..4 {
        let mode = a.link.mode;
        guidance = guide(a, t_s, changes);
        if a.link.mode == mode {
            break;
        }
    }
    hand_over_to_the_mass_estimate(a);
    let v = a.airframe.velocity();
    let height_m = a.airframe.position().z;
    let on_ground = height_m <= AIRBORNE_ABOVE_M;
    let accel = match guidance {
        Guidance::Hold => {
            let p = a.measured_position_m;
            let l = &mut a.link;
            let hold = ReferenceSample {
                position_m: l.hold_at_m,
                yaw_rad: l.hold_yaw_rad,
                ..ReferenceSample::default()
            };
            l.hold_pid.update(dt_s, &p, &v, &hold)
        }
        Guidance::Velocity(target, feed_forward) => {
            feed_forward + velocity_loop(&mut a.link, &target, &target, &v, dt_s, on_ground)
        }
        Guidance::Navigate(target) => {
            let proportional = target * NAVIGATE_SETPOINT_WEIGHT;
            velocity_loop(&mut a.link, &proportional, &target, &v, dt_s, on_ground)
        }
        Guidance::Acceleration(accel) => accel,
    };
    let accel = skein_vehicle::position::saturate_accel(
        super::link::level_on_the_ground(accel, height_m),
        a.inner.max_horizontal_accel_mps2(),
        vertical_limit_mps2,
    );
    (accel, a.link.hold_yaw_rad)
}

/// As PX4 does when its hover-thrust estimate changes
/// (`PositionControl::updateHoverThrust`): the velocity integral gives up what
/// the inner loop's mass estimate has taken over, so the thrust for the same
/// command stays where it was. Without it, the integral that had made up for a
/// heavier vehicle and the estimate that then learns the same mass add up: a
/// take-off at +20 % mass climbed at 1.68–1.71 m/s for MPC_TKO_SPEED 1.5.
fn hand_over_to_the_mass_estimate(a: &mut Uav) {
    let mass_kg = a.inner.mass_estimate_kg();
    let l = &mut a.link;
    if let Some(before_kg) = l.integral_mass_kg.filter(|m| *m > 0.0 && mass_kg > 0.0) {
        // Thrust ∝ m (a + g): keep m (a + g) as the mass estimate moves.
        let specific_mps2 = a.command.accel_mps2 + Vector3::new(0.0, 0.0, a.inner.gravity_mps2());
        let shift = specific_mps2 * (before_kg / mass_kg - 1.0) / SETPOINT_VELOCITY_INTEGRAL_PER_S2;
        for k in 0..3 {
            let i = l.velocity_integral_mps[k];
            // Only what the integral holds is handed over: toward zero, not past it.
            if i * shift[k] < 0.0 {
                let moved = i + shift[k];
                l.velocity_integral_mps[k] = if moved * i < 0.0 { 0.0 } else { moved };
            }
        }
    }
    l.integral_mass_kg = Some(mass_kg);
}

/// The autopilot's velocity PI: the proportional part on `proportional_target`
/// minus the velocity, the integral on `target` minus the velocity (on the
/// ground, where only the vertical command is flown, the vertical error only).
fn velocity_loop(
    l: &mut LinkState,
    proportional_target: &Vector3<f64>,
    target: &Vector3<f64>,
    v: &Vector3<f64>,
    dt_s: f64,
    on_ground: bool,
) -> Vector3<f64> {
    let mut e = target - v;
    if on_ground {
        e.x = 0.0;
        e.y = 0.0;
    }
    let i = (l.velocity_integral_mps + e * dt_s)
        .map(|x| x.clamp(-VELOCITY_INTEGRAL_MAX_M, VELOCITY_INTEGRAL_MAX_M));
    l.velocity_integral_mps = i;
    (proportional_target - v) * SETPOINT_VELOCITY_GAIN_PER_S + i * SETPOINT_VELOCITY_INTEGRAL_PER_S2
}

/// The weight of the target in the proportional part of [`Guidance::Navigate`]:
/// with the loop's gains (2 /s, 1 /s² on a vehicle that integrates the
/// acceleration) the closed loop is (2b·s + 1)/(s + 1)², which b = ½ makes
/// 1/(s + 1) (b = 1 overshoots a step by 14 %).
const NAVIGATE_SETPOINT_WEIGHT: f64 = 0.5;

fn guide(a: &mut Uav, t_s: f64, changes: &mut Vec<ModeChange>) -> Guidance {
    let p = a.measured_position_m;
    let params = a.link.params;
    match a.link.mode {
        VehicleMode::Auto => Guidance::Hold,
        VehicleMode::Hold => match a.link.reposition {
            Some((target, speed)) if (target - p).norm() > RETURN_DONE_WITHIN_M => {
                Guidance::Navigate(goto_velocity(&params, &p, &target, speed))
            }
            Some((target, _)) => {
                // There: hold it.
                a.link.hold_at_m = target;
                a.link.reposition = None;
                Guidance::Hold
            }
            None => Guidance::Hold,
        },
        VehicleMode::Offboard => match a.link.fresh_offboard(t_s) {
            Some(sp) => {
                if let Some(yaw) = sp.yaw_rad {
                    a.link.hold_yaw_rad = yaw;
                }
                offboard_guidance(&params, &p, &sp)
            }
            None => {
                let reason = match a.link.offboard {
                    None => "offboard without a setpoint".to_string(),
                    Some((at, _)) => format!(
                        "offboard setpoints stopped ({:.2} s since the last)",
                        t_s - at
                    ),
                };
                change_mode(a, t_s, VehicleMode::Hold, reason, changes);
                Guidance::Hold
            }
        },
        VehicleMode::Land => {
            let spot = a.link.hold_at_m.xy();
            Guidance::Navigate(landing_velocity(&params, &p, &[spot.x, spot.y]))
        }
        VehicleMode::Takeoff => {
            let target = a.link.target_m;
            if (target.z - p.z).abs() < TAKEOFF_DONE_WITHIN_M {
                change_mode(
                    a,
                    t_s,
                    VehicleMode::Hold,
                    "take-off altitude reached".into(),
                    changes,
                );
                a.link.hold_at_m = target;
                return Guidance::Hold;
            }
            Guidance::Navigate(climb_velocity(&params, &p, &target))
        }
        VehicleMode::Mission => mission_guidance(a, t_s, changes),
        VehicleMode::ReturnToLaunch => return_guidance(a),
    }
}

fn zero() -> Vector3<f64> {
    Vector3::zeros()
}

/// A velocity target toward `target_m`: the position error times the position
/// gain, at most `speed_mps` horizontally and within the climb and descent limits.
fn goto_velocity(
    params: &AutopilotParams,
    p: &Vector3<f64>,
    target_m: &Vector3<f64>,
    speed_mps: f64,
) -> Vector3<f64> {
    limit_velocity(
        params,
        (target_m - p) * POSITION_GAIN_PER_S,
        speed_mps.min(params.max_horizontal_speed_mps),
    )
}

fn limit_velocity(params: &AutopilotParams, mut v: Vector3<f64>, speed_mps: f64) -> Vector3<f64> {
    let h = v.xy().norm();
    if h > speed_mps {
        v.x *= speed_mps / h;
        v.y *= speed_mps / h;
    }
    v.z = v.z.clamp(-params.max_descent_mps, params.max_climb_mps);
    v
}

/// Straight up (or down) to `target_m` at the take-off speed, holding x and y.
fn climb_velocity(
    params: &AutopilotParams,
    p: &Vector3<f64>,
    target_m: &Vector3<f64>,
) -> Vector3<f64> {
    let mut v = goto_velocity(params, p, target_m, params.cruise_speed_mps);
    v.z = v.z.clamp(-params.max_descent_mps, params.takeoff_speed_mps);
    v
}

/// Down at the two-stage landing speed of the height, toward `spot` (x, y).
fn landing_velocity(params: &AutopilotParams, p: &Vector3<f64>, spot: &[f64; 2]) -> Vector3<f64> {
    let e = Vector3::new(spot[0] - p.x, spot[1] - p.y, 0.0) * POSITION_GAIN_PER_S;
    let mut v = limit_velocity(params, e, params.cruise_speed_mps);
    v.z = -params.landing_descent_mps(p.z.max(0.0));
    v
}

fn offboard_guidance(
    params: &AutopilotParams,
    p: &Vector3<f64>,
    sp: &OffboardSetpoint,
) -> Guidance {
    let feed_forward = sp.accel_mps2.unwrap_or_else(zero);
    let velocity = sp.velocity_mps.unwrap_or_else(zero);
    let target = match sp.position_m {
        Some(at) => velocity + (at - p) * POSITION_GAIN_PER_S,
        None => velocity,
    };
    if sp.position_m.is_none() && sp.velocity_mps.is_none() {
        // An acceleration setpoint alone: flown as it is (what the bridge sends).
        return Guidance::Acceleration(feed_forward);
    }
    Guidance::Velocity(
        limit_velocity(params, target, params.max_horizontal_speed_mps),
        feed_forward,
    )
}

fn mission_guidance(a: &mut Uav, t_s: f64, changes: &mut Vec<ModeChange>) -> Guidance {
    let p = a.measured_position_m;
    let v = a.airframe.velocity();
    let params = a.link.params;
    loop {
        let l = &mut a.link;
        let Some(item) = l.mission.get(l.mission_current).copied() else {
            // Done: hold where the last item left it.
            return Guidance::Hold;
        };
        let speed = l.mission_speed_mps.unwrap_or(params.cruise_speed_mps);
        // Each arm returns what to fly while its item is not done; falling
        // through, the item is reached.
        match item {
            MissionItem::ChangeSpeed { speed_mps } => {
                if speed_mps.is_finite() && speed_mps > 0.0 {
                    l.mission_speed_mps = Some(speed_mps);
                }
            }
            MissionItem::Takeoff { altitude_m } => {
                let target = Vector3::new(l.leg_from_m.x, l.leg_from_m.y, altitude_m);
                if (altitude_m - p.z).abs() >= TAKEOFF_DONE_WITHIN_M {
                    return Guidance::Navigate(climb_velocity(&params, &p, &target));
                }
            }
            MissionItem::Waypoint {
                position_m,
                acceptance_radius_m,
                hold_s,
                yaw_rad,
            } => {
                if let Some(yaw) = yaw_rad {
                    l.hold_yaw_rad = yaw;
                }
                let radius = acceptance_radius_m
                    .filter(|r| r.is_finite() && *r > 0.0)
                    .unwrap_or(params.acceptance_radius_m);
                let within = (position_m.xy() - p.xy()).norm() <= radius
                    && (position_m.z - p.z).abs() <= ALTITUDE_ACCEPTANCE_M;
                if within && l.arrived_at_s.is_none() {
                    l.arrived_at_s = Some(t_s);
                }
                if !l.arrived_at_s.is_some_and(|at| t_s - at >= hold_s.max(0.0)) {
                    let v = goto_velocity(&params, &p, &position_m, speed);
                    return Guidance::Navigate(v);
                }
            }
            MissionItem::Land { at_m } => {
                let spot = at_m.unwrap_or([l.leg_from_m.x, l.leg_from_m.y]);
                let off = (nalgebra::Vector2::new(spot[0], spot[1]) - p.xy()).norm();
                let landed = p.z <= AIRBORNE_ABOVE_M && v.norm() < LANDED_BELOW_MPS;
                if !landed {
                    let v = if off > RETURN_DONE_WITHIN_M && p.z > AIRBORNE_ABOVE_M {
                        // Over the spot first, at the height it is.
                        let over = Vector3::new(spot[0], spot[1], p.z);
                        goto_velocity(&params, &p, &over, speed)
                    } else {
                        landing_velocity(&params, &p, &spot)
                    };
                    return Guidance::Navigate(v);
                }
            }
            // Reached at once: the return takes over below.
            MissionItem::ReturnToLaunch => {}
            MissionItem::Payload => {}
        }
        let n = l.mission_current;
        l.mission_reached.push(n);
        l.mission_current += 1;
        l.arrived_at_s = None;
        l.leg_from_m = p;
        // What to hold if the mission ends here: the item's own point (PX4
        // loiters at the last waypoint, not where its acceptance radius was met).
        l.hold_at_m = match item {
            MissionItem::Waypoint { position_m, .. } => position_m,
            MissionItem::Takeoff { altitude_m } => Vector3::new(p.x, p.y, altitude_m),
            _ => p,
        };
        if item == MissionItem::ReturnToLaunch {
            let reason = format!("mission item {n}: return to launch");
            change_mode(a, t_s, VehicleMode::ReturnToLaunch, reason, changes);
            return Guidance::Hold;
        }
    }
}

fn return_guidance(a: &mut Uav) -> Guidance {
    let p = a.measured_position_m;
    let params = a.link.params;
    let l = &mut a.link;
    let home = l.home_m;
    loop {
        match l.return_phase {
            ReturnPhase::Climb => {
                let target = Vector3::new(l.leg_from_m.x, l.leg_from_m.y, l.target_m.z);
                if p.z >= l.target_m.z - RETURN_DONE_WITHIN_M {
                    l.return_phase = ReturnPhase::Home;
                    continue;
                }
                return Guidance::Navigate(climb_velocity(&params, &p, &target));
            }
            ReturnPhase::Home => {
                let target = Vector3::new(home.x, home.y, l.target_m.z);
                if (target.xy() - p.xy()).norm() <= RETURN_DONE_WITHIN_M {
                    l.return_phase = ReturnPhase::Land;
                    continue;
                }
                let speed = params.cruise_speed_mps;
                return Guidance::Navigate(goto_velocity(&params, &p, &target, speed));
            }
            ReturnPhase::Land => {
                l.hold_at_m = Vector3::new(home.x, home.y, p.z);
                return Guidance::Velocity(
                    landing_velocity(&params, &p, &[home.x, home.y]),
                    zero(),
                );
            }
        }
    }
}
