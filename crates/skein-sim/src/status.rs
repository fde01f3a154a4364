//! How a run ends: [`RunStatus`] with its causes as data, its name in summary.json
//! as the closed set [`Outcome`], and the validity checks of a plant step.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use skein_vehicle::batch::PlainBounds;
use skein_vehicle::plant::{GroundContact, QuadState};
use std::fmt;

/// Position or speed beyond which a run counts as diverged.
pub const DIVERGED_POSITION_M: f64 = 1.0e5;
pub const DIVERGED_SPEED_MPS: f64 = 500.0;

/// A simulated UAV this many times further from its slot than any UAV started
/// (or lands, on a scripted departure; at least [`DIVERGED_ERROR_MIN_M`]) ends the
/// run diverged, unless the
/// scenario sets `sim.divergence_error_m`: a formation that converges never gets
/// further from its slots than it started (the shipped files peak at their
/// initial error; avoidance detours stay under 5 m).
pub const DIVERGED_ERROR_FACTOR: f64 = 3.0;
pub const DIVERGED_ERROR_MIN_M: f64 = 20.0;

/// The `status` of a run in summary.json and everywhere after the engine: the
/// engine's own outcomes and the two the distributed launcher adds. Serialised
/// with the names summary.json has always used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Completed,
    Diverged,
    AttitudeLimit,
    Collision,
    Interrupted,
    /// A distributed launch: an agent process failed (exited with an error and
    /// no summary of its own) while the others completed.
    AgentFailed,
    /// The run stopped because its outputs could not be written (the recorder
    /// failed); `status_detail` says why and what was written is kept.
    Aborted,
    /// A UAV's law failed (a Python law raised, a message did not fit in 256
    /// bytes); `status_detail` names the UAV and the error.
    LawFailed,
}

impl Outcome {
    pub const ALL: [Outcome; 8] = [
        Outcome::Completed,
        Outcome::Diverged,
        Outcome::AttitudeLimit,
        Outcome::Collision,
        Outcome::Interrupted,
        Outcome::AgentFailed,
        Outcome::Aborted,
        Outcome::LawFailed,
    ];

    /// The name in summary.json and the CSV outputs.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Diverged => "diverged",
            Outcome::AttitudeLimit => "attitude_limit",
            Outcome::Collision => "collision",
            Outcome::Interrupted => "interrupted",
            Outcome::AgentFailed => "agent_failed",
            Outcome::Aborted => "aborted",
            Outcome::LawFailed => "law_failed",
        }
    }

    /// The outcome of this name, if any.
    pub fn from_name(name: &str) -> Option<Outcome> {
        Outcome::ALL.into_iter().find(|o| o.name() == name)
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a UAV hit.
#[derive(Debug, Clone, PartialEq)]
pub enum CollisionWith {
    Ground,
    /// An obstacle of the scenario's map, by index, with where it is.
    Obstacle {
        index: usize,
        description: String,
    },
    /// Another UAV, by id.
    Uav(u32),
}

impl fmt::Display for CollisionWith {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CollisionWith::Ground => f.write_str("the ground"),
            CollisionWith::Obstacle { description, .. } => f.write_str(description),
            CollisionWith::Uav(id) => write!(f, "UAV {id}"),
        }
    }
}

impl CollisionWith {
    /// The value `text` (as written by [`fmt::Display`]) names: "the ground",
    /// "UAV 2", or an obstacle's description (`obstacle[3] (column at …)`).
    pub fn from_text(text: &str) -> Option<Self> {
        if text == "the ground" {
            return Some(CollisionWith::Ground);
        }
        if let Some(id) = text.strip_prefix("UAV ") {
            return id.parse().ok().map(CollisionWith::Uav);
        }
        let index = text
            .strip_prefix("obstacle[")?
            .split(']')
            .next()?
            .parse()
            .ok()?;
        Some(CollisionWith::Obstacle {
            index,
            description: text.to_string(),
        })
    }
}

/// `#[serde(with = "collision_with")]`: what a UAV hit, as the text summary.json
/// has always had.
pub mod collision_with {
    use super::CollisionWith;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(with: &CollisionWith, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(with)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<CollisionWith, D::Error> {
        let text = String::deserialize(d)?;
        CollisionWith::from_text(&text).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "{text:?} is not \"the ground\", \"UAV <id>\" or \"obstacle[<index>] …\""
            ))
        })
    }
}

/// Why a run diverged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DivergedBecause {
    NonFinite,
    /// The state ran away beyond [`DIVERGED_POSITION_M`] or [`DIVERGED_SPEED_MPS`].
    RanAway {
        position_m: f64,
        speed_mps: f64,
    },
    /// The UAV's distance from its slot passed the run's divergence bound.
    FormationError {
        error_m: f64,
        bound: DivergenceBound,
    },
}

/// How far from its slot a simulated UAV may get before the run ends diverged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DivergenceBound {
    /// `sim.divergence_error_m`.
    Set { bound_m: f64 },
    /// [`DIVERGED_ERROR_FACTOR`] × the largest distance from a slot the scenario
    /// asks for (a start; a departure's landing below its slot), at least
    /// [`DIVERGED_ERROR_MIN_M`].
    FromStart { initial_error_m: f64 },
}

impl DivergenceBound {
    pub fn bound_m(&self) -> f64 {
        match *self {
            DivergenceBound::Set { bound_m } => bound_m,
            DivergenceBound::FromStart { initial_error_m } => {
                (DIVERGED_ERROR_FACTOR * initial_error_m).max(DIVERGED_ERROR_MIN_M)
            }
        }
    }
}

impl fmt::Display for DivergenceBound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DivergenceBound::Set { bound_m } => {
                write!(f, "the bound sim.divergence_error_m = {bound_m} m")
            }
            DivergenceBound::FromStart { initial_error_m } => write!(
                f,
                "the divergence bound {:.2} m ({DIVERGED_ERROR_FACTOR} × the largest distance from a slot the scenario starts or lands at, {initial_error_m:.2} m, at least {DIVERGED_ERROR_MIN_M} m; sim.divergence_error_m sets another)",
                self.bound_m()
            ),
        }
    }
}

impl fmt::Display for DivergedBecause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DivergedBecause::NonFinite => f.write_str("non-finite state"),
            DivergedBecause::FormationError { error_m, bound } => {
                write!(f, "{error_m:.2} m from its slot, past {bound}")
            }
            DivergedBecause::RanAway {
                position_m,
                speed_mps,
            } => write!(
                f,
                "state ran away (|p| = {position_m:.0} m, |v| = {speed_mps:.0} m/s)"
            ),
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    Completed,
    /// A state became non-finite or ran away.
    Diverged {
        uav: u32,
        t_s: f64,
        reason: DivergedBecause,
    },
    /// Roll or pitch left assumption (7)'s (−90°, 90°).
    AttitudeLimit {
        uav: u32,
        t_s: f64,
        roll_deg: f64,
        pitch_deg: f64,
    },
    /// True geometry touched something.
    Collision {
        uav: u32,
        t_s: f64,
        with: CollisionWith,
        speed_mps: f64,
    },
    /// The caller stopped the run (for example on Ctrl-C).
    Interrupted {
        t_s: f64,
    },
    /// A UAV's law failed ([`skein_law::FlownLaw::fault`]).
    LawFailed {
        uav: u32,
        t_s: f64,
        reason: String,
    },
}

impl RunStatus {
    pub fn outcome(&self) -> Outcome {
        match self {
            RunStatus::Completed => Outcome::Completed,
            RunStatus::Diverged { .. } => Outcome::Diverged,
            RunStatus::AttitudeLimit { .. } => Outcome::AttitudeLimit,
            RunStatus::Collision { .. } => Outcome::Collision,
            RunStatus::Interrupted { .. } => Outcome::Interrupted,
            RunStatus::LawFailed { .. } => Outcome::LawFailed,
        }
    }

    pub fn name(&self) -> &'static str {
        self.outcome().name()
    }

    pub fn detail(&self) -> Option<String> {
        match self {
            RunStatus::Completed => None,
            RunStatus::Diverged { uav, t_s, reason } => Some(format!("UAV {uav} diverged at t = {t_s:.3} s: {reason}")),
            RunStatus::AttitudeLimit { uav, t_s, roll_deg, pitch_deg } => Some(format!(
                "UAV {uav} left the attitude limits of assumption (7) at t = {t_s:.3} s (roll {roll_deg:.1}°, pitch {pitch_deg:.1}°)"
            )),
            RunStatus::Collision { uav, t_s, with, speed_mps } => {
                Some(format!("UAV {uav} hit {with} at t = {t_s:.3} s at {speed_mps:.2} m/s"))
            }
            RunStatus::Interrupted { t_s } => Some(format!("interrupted at t = {t_s:.3} s")),
            RunStatus::LawFailed { uav, t_s, reason } => {
                Some(format!("UAV {uav}'s law failed at t = {t_s:.3} s: {reason}"))
            }
        }
    }
}

/// A point mass's (or a reported vehicle's) state makes sense: finite, not run away.
pub fn check_finite(uav: u32, t_s: f64, p: &Vector3<f64>, v: &Vector3<f64>) -> Option<RunStatus> {
    if !(p.iter().all(|x| x.is_finite()) && v.iter().all(|x| x.is_finite())) {
        return Some(RunStatus::Diverged {
            uav,
            t_s,
            reason: DivergedBecause::NonFinite,
        });
    }
    check_range(uav, t_s, p, v)
}

/// Position and velocity (finite) within the bounds of a run that has not
/// run away.
fn check_range(uav: u32, t_s: f64, p: &Vector3<f64>, v: &Vector3<f64>) -> Option<RunStatus> {
    if p.norm() > DIVERGED_POSITION_M || v.norm() > DIVERGED_SPEED_MPS {
        return Some(RunStatus::Diverged {
            uav,
            t_s,
            reason: DivergedBecause::RanAway {
                position_m: p.norm(),
                speed_mps: v.norm(),
            },
        });
    }
    None
}

/// The screen the plant phase runs across a block of lanes before
/// [`check_quadrotor`] ([`skein_vehicle::batch::StateBlock::plainly_within`]):
/// a lane inside it, without a ground impact, passes the check, so the check
/// runs only on the others. The bounds sit a part in 10⁹ inside the check's, so
/// that no rounding of a squared norm lets through a state the check would stop.
pub const QUADROTOR_SCREEN: PlainBounds = {
    let position_m = DIVERGED_POSITION_M * (1.0 - 1e-9);
    let speed_mps = DIVERGED_SPEED_MPS * (1.0 - 1e-9);
    PlainBounds {
        position_sq_m2: position_m * position_m,
        speed_sq_m2ps2: speed_mps * speed_mps,
    }
};

/// A quadrotor's state after a step: finite, on or above the ground without an
/// impact, within assumption (7)'s attitude limits.
pub fn check_quadrotor(
    uav: u32,
    t_s: f64,
    s: &QuadState,
    contact: GroundContact,
) -> Option<RunStatus> {
    if !s.is_finite() {
        return Some(RunStatus::Diverged {
            uav,
            t_s,
            reason: DivergedBecause::NonFinite,
        });
    }
    if let Some(st) = check_range(uav, t_s, &s.position_m, &s.velocity_mps) {
        return Some(st);
    }
    if let GroundContact::Impact { vertical_speed_mps } = contact {
        return Some(RunStatus::Collision {
            uav,
            t_s,
            with: CollisionWith::Ground,
            speed_mps: -vertical_speed_mps,
        });
    }
    // Assumption (7): |φ| < π/2, |θ| < π/2. Body z pointing below the horizon means
    // |roll| or |pitch| reached 90°; pitch is read directly from the Euler angles.
    //
    // Far inside the limits (rotation matrix entries r22 > 0.1, |r20| < 0.9: roll
    // under 85°, pitch under 65°, body z up) no angle is needed; only near them
    // are the Euler angles (an asin and two atan2) computed, with the same result.
    let q = s.world_from_body.quaternion();
    let r22 = 1.0 - 2.0 * (q.i * q.i + q.j * q.j);
    let r20 = 2.0 * (q.i * q.k - q.w * q.j);
    if r22 > 0.1 && r20.abs() < 0.9 {
        return None;
    }
    let e = s.euler();
    let body_z_up = (s.world_from_body * Vector3::z()).z;
    let limit = std::f64::consts::FRAC_PI_2 - 1e-6;
    if body_z_up <= 0.0 || e.roll_rad.abs() >= limit || e.pitch_rad.abs() >= limit {
        return Some(RunStatus::AttitudeLimit {
            uav,
            t_s,
            roll_deg: e.roll_rad.to_degrees(),
            pitch_deg: e.pitch_rad.to_degrees(),
        });
    }
    None
}

/// An obstacle as a collision names it.
pub fn describe_obstacle(index: usize, o: &skein_avoid::Obstacle) -> CollisionWith {
    let description = match o {
        skein_avoid::Obstacle::Column { center_m, .. } => format!(
            "obstacle[{index}] (column at ({:.2}, {:.2}))",
            center_m.x, center_m.y
        ),
        skein_avoid::Obstacle::Sphere { center_m, .. } => format!(
            "obstacle[{index}] (sphere at ({:.2}, {:.2}, {:.2}))",
            center_m.x, center_m.y, center_m.z
        ),
        skein_avoid::Obstacle::Box { min_m, max_m } => format!(
            "obstacle[{index}] (box from ({:.2}, {:.2}, {:.2}) to ({:.2}, {:.2}, {:.2}))",
            min_m.x, min_m.y, min_m.z, max_m.x, max_m.y, max_m.z
        ),
    };
    CollisionWith::Obstacle { index, description }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;
    use skein_vehicle::batch::{StateBlock, LANES};

    /// A component: ordinary, zero (so that a vector's norm is often one
    /// component's), at one of the check's bounds (within a few parts in 10⁹
    /// either side, where squaring rounds), or not finite.
    fn component(bound: f64) -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => -0.7 * bound..0.7 * bound,
            3 => Just(0.0),
            2 => (-3e-9..3e-9f64).prop_map(move |d| bound * (1.0 + d)),
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
        ]
    }

    fn state() -> impl Strategy<Value = QuadState> {
        let v = |b: f64| [component(b), component(b), component(b)];
        (
            v(DIVERGED_POSITION_M),
            v(DIVERGED_SPEED_MPS),
            [0.0..1.0f64, -0.6..0.6f64, -0.6..0.6f64, -0.6..0.6f64],
            v(50.0),
            (
                component(2000.0),
                0.0..2000.0f64,
                0.0..2000.0f64,
                0.0..2000.0f64,
            ),
        )
            .prop_map(|(p, v, q, w, (r0, r1, r2, r3))| QuadState {
                position_m: Vector3::from(p),
                velocity_mps: Vector3::from(v),
                world_from_body: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    q[0] + 1e-3,
                    q[1],
                    q[2],
                    q[3],
                )),
                body_rates_radps: Vector3::from(w),
                rotor_speeds_radps: [r0, r1, r2, r3],
            })
    }

    proptest! {
        /// The block screen never passes a state the check would stop: for an
        /// airborne step, a lane it finds plainly inside is one `check_quadrotor`
        /// passes (and it does pass ordinary states, or it would save nothing).
        #[test]
        fn a_screened_lane_passes_the_check(states in prop::array::uniform4(state())) {
            let mut block = StateBlock::default();
            for (lane, s) in states.iter().enumerate().take(LANES) {
                block.set(lane, s);
            }
            let inside = block.plainly_within(&QUADROTOR_SCREEN);
            for (lane, s) in states.iter().enumerate().take(LANES) {
                let checked = check_quadrotor(1, 0.0, s, GroundContact::Airborne);
                if inside[lane] {
                    prop_assert_eq!(checked, None, "lane {} passed the screen: {:?}", lane, s);
                }
            }
        }
    }

    #[test]
    fn the_screen_passes_a_hover_and_stops_what_the_check_stops() {
        let hover = QuadState {
            position_m: Vector3::new(3.0, -2.0, 10.0),
            ..QuadState::default()
        };
        let block = StateBlock::splat(&hover);
        assert!(block.plainly_within(&QUADROTOR_SCREEN).iter().all(|&ok| ok));
        let cases = [
            QuadState {
                position_m: Vector3::new(DIVERGED_POSITION_M, 0.0, 0.0),
                ..hover
            },
            QuadState {
                velocity_mps: Vector3::new(0.0, 0.0, -DIVERGED_SPEED_MPS),
                ..hover
            },
            QuadState {
                body_rates_radps: Vector3::new(f64::NAN, 0.0, 0.0),
                ..hover
            },
            QuadState {
                world_from_body: UnitQuaternion::from_euler_angles(1.5, 0.0, 0.0),
                ..hover
            },
            QuadState {
                world_from_body: UnitQuaternion::from_euler_angles(0.0, 1.2, 0.0),
                ..hover
            },
        ];
        for s in cases {
            let inside = StateBlock::splat(&s).plainly_within(&QUADROTOR_SCREEN);
            assert!(inside.iter().all(|&ok| !ok), "{s:?} passed the screen");
        }
    }

    #[test]
    fn the_attitude_check_without_angles_decides_as_the_euler_check() {
        // The check as it was, on Euler angles for every state.
        let by_euler = |s: &QuadState| {
            let e = s.euler();
            let up = (s.world_from_body * Vector3::z()).z;
            let limit = std::f64::consts::FRAC_PI_2 - 1e-6;
            up <= 0.0 || e.roll_rad.abs() >= limit || e.pitch_rad.abs() >= limit
        };
        let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0, 500.0);
        let (mut inside, mut outside) = (0, 0);
        for i in -72..=72 {
            for j in -36..=36 {
                for yaw in [-2.0, 0.0, 0.7, 3.1] {
                    let (roll, pitch) = (
                        i as f64 * 2.5f64.to_radians(),
                        j as f64 * 2.5f64.to_radians(),
                    );
                    s.world_from_body = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
                    let fails = check_quadrotor(1, 0.0, &s, GroundContact::Airborne).is_some();
                    assert_eq!(fails, by_euler(&s), "roll {roll} pitch {pitch} yaw {yaw}");
                    if fails {
                        outside += 1
                    } else {
                        inside += 1
                    }
                }
            }
        }
        assert!(inside > 1000 && outside > 1000, "{inside} {outside}");
    }

    #[test]
    fn outcomes_keep_their_summary_names_both_ways() {
        for o in Outcome::ALL {
            let json = serde_json::to_string(&o).unwrap();
            assert_eq!(json, format!("\"{}\"", o.name()));
            assert_eq!(serde_json::from_str::<Outcome>(&json).unwrap(), o);
            assert_eq!(Outcome::from_name(o.name()), Some(o));
        }
        assert_eq!(Outcome::from_name("finished"), None);
    }

    #[test]
    fn a_collision_names_what_was_hit_as_before() {
        let s = RunStatus::Collision {
            uav: 2,
            t_s: 1.5,
            with: CollisionWith::Uav(3),
            speed_mps: 0.25,
        };
        assert_eq!(s.outcome(), Outcome::Collision);
        assert_eq!(
            s.detail().unwrap(),
            "UAV 2 hit UAV 3 at t = 1.500 s at 0.25 m/s"
        );
        assert_eq!(CollisionWith::Ground.to_string(), "the ground");
    }

    #[test]
    fn runaway_and_non_finite_states_are_divergence() {
        let far = Vector3::new(2.0 * DIVERGED_POSITION_M, 0.0, 0.0);
        let st = check_finite(1, 0.0, &far, &Vector3::zeros()).unwrap();
        assert!(matches!(
            st,
            RunStatus::Diverged {
                reason: DivergedBecause::RanAway { .. },
                ..
            }
        ));
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        assert!(check_finite(1, 0.0, &Vector3::zeros(), &nan).is_some());
        assert!(check_finite(1, 0.0, &Vector3::zeros(), &Vector3::zeros()).is_none());
    }
}
