//! The conventional position controller ([`PidLoop`]) as a [`Law`], and the
//! landing command a departing UAV of any built-in law flies. The interface every
//! law implements, built-in or a user's, is `skein_law::Law`; the engine, the
//! distributed runtime and the MAVLink bridge fly it without knowing which law it
//! is. Pure: no clocks, no I/O.

use nalgebra::Vector3;
use skein_law::{Avoid, Law, Observation, Step};
use skein_vehicle::estimator::ExtendedStateObserver;
use skein_vehicle::position::PositionPid;

/// The conventional position controller: an extended-state observer on the measured
/// position and a cascaded PID on its estimate, tracking the UAV's slot.
#[derive(Debug, Clone)]
pub struct PidLoop {
    pub pid: PositionPid,
    pub observer: ExtendedStateObserver,
}

impl PidLoop {
    pub fn new(pid: PositionPid, observer: ExtendedStateObserver) -> Self {
        Self { pid, observer }
    }
}

impl Law for PidLoop {
    type Message = ();
    const OWN_ESTIMATOR: bool = true;

    fn step(&mut self, obs: &Observation<'_>, avoid: &mut Avoid<'_, '_>) -> Step<()> {
        let est = self.observer.correct(&obs.measured_position_m);
        let nominal = self
            .pid
            .update(obs.dt_s, &est.position_m, &est.velocity_mps, obs.slot);
        let accel = avoid.shape(&obs.slot.position_m, &nominal);
        self.observer.predict(&accel);
        Step {
            velocity_estimate_mps: Some(est.velocity_mps),
            ..Step::command(accel)
        }
    }
}

/// Descent to `spot_m` for a departing or landing UAV: a position hold in x and y
/// and a descent at no more than [`LANDING_MAX_DESCENT_MPS`], within
/// [`LANDING_MAX_ACCEL_MPS2`] (a gentle manoeuvre any preset can fly).
pub fn landing_command(
    measured_m: &Vector3<f64>,
    velocity_mps: &Vector3<f64>,
    spot_m: &Vector3<f64>,
) -> Vector3<f64> {
    let e = spot_m - measured_m;
    let v_target = Vector3::new(
        LANDING_POSITION_GAIN_PER_S * e.x,
        LANDING_POSITION_GAIN_PER_S * e.y,
        (LANDING_POSITION_GAIN_PER_S * e.z)
            .clamp(-LANDING_MAX_DESCENT_MPS, LANDING_MAX_DESCENT_MPS),
    );
    skein_vehicle::position::saturate_accel(
        (v_target - velocity_mps) * LANDING_VELOCITY_GAIN_PER_S,
        LANDING_MAX_ACCEL_MPS2,
        LANDING_MAX_ACCEL_MPS2,
    )
}

/// Landing: position error to velocity target (1/s), one time constant of 1 s, well
/// inside every preset's inner-loop bandwidth.
pub const LANDING_POSITION_GAIN_PER_S: f64 = 1.0;
/// Landing: velocity error to acceleration (1/s); twice the position gain gives a
/// critically damped cascade (ζ ≈ 0.7 with the inner lag).
pub const LANDING_VELOCITY_GAIN_PER_S: f64 = 2.0;
/// Landing: the fastest climb or descent (m/s); slow enough to touch down below
/// every preset's gear rating.
pub const LANDING_MAX_DESCENT_MPS: f64 = 1.0;
/// Landing: the largest acceleration per axis group (m/s²), within every preset's
/// envelope.
pub const LANDING_MAX_ACCEL_MPS2: f64 = 3.0;

#[cfg(test)]
mod tests {
    use super::*;
    use skein_law::{no_shaping, Flown, FlownLaw, FlownStep, ReferenceSample};
    use skein_vehicle::position::PositionPidGains;

    fn pid_loop(start_m: Vector3<f64>) -> Box<dyn FlownLaw> {
        let observer = ExtendedStateObserver::new(0.01, 20.0, start_m).unwrap();
        Flown::boxed(
            PidLoop::new(
                PositionPid::new(PositionPidGains::for_inner_bandwidth(20.0), 8.0, 8.0),
                observer,
            ),
            1,
        )
    }

    fn input<'a>(slot: &'a ReferenceSample, measured_m: Vector3<f64>) -> Observation<'a> {
        Observation {
            uav_id: 1,
            t_s: 0.0,
            dt_s: 0.01,
            measured_position_m: measured_m,
            position_estimate_m: measured_m,
            velocity_estimate_mps: Vector3::zeros(),
            disturbance_estimate_mps2: Vector3::zeros(),
            slot,
            leader: slot,
            leader_accel_ahead_mps2: Vector3::zeros(),
            landing_spot_m: None,
        }
    }

    #[test]
    fn the_pid_loop_pulls_towards_its_slot_and_sends_nothing() {
        let slot = ReferenceSample {
            position_m: Vector3::new(1.0, 0.0, 2.0),
            ..ReferenceSample::default()
        };
        let mut law = pid_loop(Vector3::new(0.0, 0.0, 2.0));
        let out: FlownStep = law.step(&input(&slot, Vector3::new(0.0, 0.0, 2.0)), &mut no_shaping);
        assert!(out.accel_cmd_mps2.x > 0.0, "{out:?}");
        assert!(out.broadcast.is_none() && !out.triggered && !out.absent);
        assert!(law.velocity_estimate().is_none() && !law.is_denied());
        assert!(law.own_estimator());
    }

    #[test]
    fn the_shaper_decides_what_the_pid_loop_flies_and_sees_the_slot() {
        let slot = ReferenceSample {
            position_m: Vector3::new(1.0, 2.0, 3.0),
            ..ReferenceSample::default()
        };
        let mut law = pid_loop(Vector3::new(0.0, 0.0, 3.0));
        let mut seen = None;
        let out = law.step(
            &input(&slot, Vector3::new(0.0, 0.0, 3.0)),
            &mut |target, _nominal| {
                seen = Some(*target);
                Vector3::new(0.0, 0.0, -1.0)
            },
        );
        assert_eq!(seen, Some(slot.position_m));
        assert_eq!(out.accel_cmd_mps2, Vector3::new(0.0, 0.0, -1.0));
    }

    #[test]
    fn landing_descends_no_faster_than_its_limit_and_holds_x_and_y() {
        let high = Vector3::new(0.0, 0.0, 10.0);
        let spot = Vector3::zeros();
        // Already descending at the limit: no more downward push.
        let a = landing_command(
            &high,
            &Vector3::new(0.0, 0.0, -LANDING_MAX_DESCENT_MPS),
            &spot,
        );
        assert!(a.norm() < 1e-12, "{a}");
        // Off the spot in x: pushed back, within the envelope.
        let a = landing_command(&Vector3::new(5.0, 0.0, 0.0), &Vector3::zeros(), &spot);
        assert!(a.x < 0.0 && a.x >= -LANDING_MAX_ACCEL_MPS2, "{a}");
    }
}
