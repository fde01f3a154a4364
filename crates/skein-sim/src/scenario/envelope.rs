//! What a scenario asks of its vehicle against what the vehicle can do
//! (issue 31): the force the leader's reference, the wind, the gusts and the
//! acceleration noise need, at every instant of the reference, against the
//! force the rotors can give within the inner loop's tilt limit
//! (`skein_vehicle::envelope`).
//!
//! The steady force balance of a quadrotor following a reference with velocity
//! v and acceleration a, in a wind w, with the drag −K (v − w) of Eq 2:
//!
//! ```text
//! thrust = m a + m g ẑ + K (v − w)
//! ```
//!
//! Its vertical part T_z must stay below the rotors' thrust T_max (judged as
//! the share of the spare thrust T_max − m g it takes), and its horizontal part
//! F_h below what the rest of the thrust gives within the tilt limit. Gusts
//! (the Dryden model's σ) and the acceleration noise add [`DISTURBANCE_SIGMAS`]
//! standard deviations to the magnitudes.
//!
//! Three demands are judged:
//!
//! - **sustained** (the drag of the reference's speed, the wind, the gusts, the
//!   noise; no acceleration), over the whole run: what the vehicle must hold for
//!   as long as the file flies at that speed;
//! - **in the steady-state window** (t ≥ `sim.settle_s`, with the reference's
//!   acceleration): what the claim is measured on;
//! - **transient** (t < `sim.settle_s`, with the acceleration): a speed ramp
//!   that saturates the vehicle before the window only makes the UAVs trail
//!   their slots for a while (the shipped 25 m/s lines ask 81 % on the iris and
//!   105 % on the M300 in their 12.5 s ramps, and fly within 0.02 m after it).
//!
//! Either of the first two above [`ENVELOPE_MARGIN`] of the capacity leaves the
//! position loop too little to correct errors: validation refuses the file,
//! naming the field with the largest share, unless `sim.allow_beyond_envelope`
//! is set (then a warning is recorded). A transient above the capacity is a
//! warning.
//!
//! Only the quadrotor plant has an envelope; the double integrator (the paper's
//! analysis model) has none and is not checked.

use super::{keys, PlantKind, Scenario};
use skein_vehicle::atmosphere::{DrydenScales, TurbulenceSeverity};
pub use skein_vehicle::envelope::Envelope as VehicleEnvelope;

/// The share of the vehicle's force a file may ask for: the rest is the position
/// loop's, to correct what the reference does not say (start errors, gusts beyond
/// the bound, avoidance, the trigger's errors). A Crazyflie on the 25 m/s line
/// asks 0.90 of its horizontal force and trails its slot by 0.39 m (issue 31);
/// the most a shipped file asks is 0.77 (the M300's `line-25mps`, 0.019 m).
pub const ENVELOPE_MARGIN: f64 = 0.8;

/// Gusts and acceleration noise are bounded by this many standard deviations.
pub const DISTURBANCE_SIGMAS: f64 = 3.0;

/// The reference is sampled at this step (s), or coarser for runs longer than
/// [`MAX_SAMPLES`] steps.
const SAMPLE_STEP_S: f64 = 0.01;
const MAX_SAMPLES: f64 = 200_000.0;

/// Which part of the file a demand comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemandSource {
    /// The drag of the leader's speed.
    ReferenceSpeed,
    /// The leader's acceleration along its path (its speed ramps).
    ReferenceRamp,
    /// The leader's centripetal acceleration on a circle.
    ReferenceTurn,
    /// The steady wind.
    Wind,
    /// The turbulence's gusts.
    Turbulence,
    /// The acceleration noise.
    AccelNoise,
}

impl DemandSource {
    /// The file's key the source is set by.
    pub fn field(self) -> &'static str {
        match self {
            Self::ReferenceSpeed => keys::LEADER_SPEED_MPS,
            Self::ReferenceRamp => keys::LEADER_RAMP_S,
            Self::ReferenceTurn => keys::LEADER_RADIUS_M,
            Self::Wind => keys::DISTURBANCE_WIND_MPS,
            Self::Turbulence => keys::DISTURBANCE_TURBULENCE,
            Self::AccelNoise => keys::DISTURBANCE_ACCEL_NOISE_MPS2,
        }
    }
}

/// One demand relative to the capacity, at the instant it is largest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeDemand {
    pub vehicle: VehicleEnvelope,
    /// When (s) it falls.
    pub t_s: f64,
    /// The demand over the capacity, whichever is larger: the horizontal force
    /// over the available one, or the thrust beyond the weight over the spare.
    pub ratio: f64,
    /// The horizontal force needed and the one available at that instant.
    pub horizontal_force_n: f64,
    pub available_horizontal_force_n: f64,
    /// The vertical thrust needed at that instant (against `max_thrust_n`).
    pub vertical_thrust_n: f64,
    /// The reference's speed and acceleration at that instant.
    pub reference_speed_mps: f64,
    pub reference_accel_mps2: f64,
    /// The part of the file with the largest share of the horizontal force.
    pub source: DemandSource,
}

impl EnvelopeDemand {
    /// Whether the demand leaves the position loop its margin.
    pub fn within_margin(&self) -> bool {
        self.ratio <= ENVELOPE_MARGIN
    }

    /// One sentence: what the file asks, what the vehicle has.
    pub fn describe(&self, preset: &str) -> String {
        let v = &self.vehicle;
        format!(
            "at t = {:.2} s the file asks {:.0} % of what the {preset} can give ({:.3} N horizontal of {:.3} N available, {:.3} N vertical of {:.3} N; reference {:.2} m/s, {:.2} m/s²; largest share: {}); the vehicle holds at most {:.1} m/s of level airspeed at {:.0}° tilt, and a file may ask {:.0} % (docs/robustness.md)",
            self.t_s,
            100.0 * self.ratio,
            self.horizontal_force_n,
            self.available_horizontal_force_n,
            self.vertical_thrust_n,
            v.max_thrust_n,
            self.reference_speed_mps,
            self.reference_accel_mps2,
            self.source.field(),
            v.max_airspeed_mps,
            v.max_tilt_deg,
            100.0 * ENVELOPE_MARGIN,
        )
    }
}

/// The three demands of a run (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeCheck {
    /// Without the reference's acceleration, over the whole run.
    pub sustained: EnvelopeDemand,
    /// With it, for t ≥ `sim.settle_s`.
    pub steady_window: EnvelopeDemand,
    /// With it, for t < `sim.settle_s` (None when the window starts at 0).
    pub transient: Option<EnvelopeDemand>,
}

impl EnvelopeCheck {
    /// The demand that makes the file beyond the envelope, if one does.
    pub fn beyond_margin(&self) -> Option<&EnvelopeDemand> {
        [&self.sustained, &self.steady_window]
            .into_iter()
            .filter(|d| !d.within_margin())
            .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
    }

    /// A transient the vehicle cannot follow (above its whole capacity).
    pub fn saturating_transient(&self) -> Option<&EnvelopeDemand> {
        self.transient.as_ref().filter(|d| d.ratio > 1.0)
    }

    /// The largest of the three.
    pub fn peak(&self) -> &EnvelopeDemand {
        [
            Some(&self.sustained),
            Some(&self.steady_window),
            self.transient.as_ref(),
        ]
        .into_iter()
        .flatten()
        .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
        .expect("the sustained demand is always there")
    }
}

impl Scenario {
    /// What the true vehicle can give in hover (None for the double-integrator
    /// plant): the nominal constants with `disturbance.mass_scale` applied.
    pub fn vehicle_envelope(&self) -> Option<VehicleEnvelope> {
        (self.sim.plant == PlantKind::Quadrotor)
            .then(|| self.true_vehicle().envelope(self.sim.gravity_mps2))
    }

    /// The demands the file makes of its vehicle (None for the double-integrator
    /// plant).
    pub fn envelope_check(&self) -> Option<EnvelopeCheck> {
        let vehicle = self.vehicle_envelope()?;
        let demand = Demand::of(self, vehicle);
        let steps = (self.duration_s / SAMPLE_STEP_S).min(MAX_SAMPLES).ceil() as usize;
        let larger = |worst: Option<EnvelopeDemand>, d: EnvelopeDemand| match worst {
            Some(w) if w.ratio >= d.ratio => Some(w),
            _ => Some(d),
        };
        let (mut sustained, mut window, mut transient) = (None, None, None);
        for i in 0..=steps {
            let t_s = self.duration_s * i as f64 / steps as f64;
            sustained = larger(sustained, demand.at(t_s, false));
            let full = demand.at(t_s, true);
            if t_s >= self.sim.settle_s {
                window = larger(window, full);
            } else {
                transient = larger(transient, full);
            }
        }
        Some(EnvelopeCheck {
            sustained: sustained?,
            steady_window: window?,
            transient,
        })
    }
}

/// Two listed columns closer than the vehicle can pass between.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NarrowGap {
    /// Their indices among the listed obstacles (`obstacle[i]`).
    pub obstacles: [usize; 2],
    /// Surface to surface (m).
    pub gap_m: f64,
}

impl Scenario {
    /// The width a UAV needs to pass between two obstacles: its body and the
    /// avoider's barrier (`avoidance.min_clearance_m`) on both sides.
    pub fn passage_width_m(&self) -> f64 {
        2.0 * (self.vehicle.body_radius_m + self.avoidance.config.min_clearance_m)
    }

    /// The random field may draw columns closer than [`Self::passage_width_m`]
    /// (its `min_gap_m` is below it): the vehicle may not get through.
    pub fn field_too_dense(&self) -> Option<f64> {
        let f = self.avoidance.field.as_ref()?;
        (f.count > 0 && f.min_gap_m < self.passage_width_m()).then_some(f.min_gap_m)
    }

    /// Pairs of listed columns with a gap the vehicle cannot pass through (it must
    /// go around them), narrowest first.
    pub fn narrow_gaps(&self) -> Vec<NarrowGap> {
        let listed = &self.avoidance.obstacles;
        let column = |i: usize| matches!(listed[i], skein_avoid::Obstacle::Column { .. });
        let mut gaps: Vec<NarrowGap> =
            skein_avoid::plan::narrow_pairs(listed, self.passage_width_m())
                .into_iter()
                .filter(|&([a, b], gap_m)| column(a) && column(b) && gap_m > 0.0)
                .map(|(obstacles, gap_m)| NarrowGap { obstacles, gap_m })
                .collect();
        gaps.sort_by(|a, b| a.gap_m.total_cmp(&b.gap_m));
        gaps
    }
}

/// The force balance of one run's true vehicle.
struct Demand<'a> {
    scenario: &'a Scenario,
    vehicle: VehicleEnvelope,
    params: skein_vehicle::VehicleParams,
    /// The drag of the gust bound, horizontal and vertical (N).
    gust_n: f64,
    gust_vertical_n: f64,
    /// m × the noise bound (N).
    noise_n: f64,
    turn: bool,
}

impl<'a> Demand<'a> {
    fn of(scenario: &'a Scenario, vehicle: VehicleEnvelope) -> Self {
        let params = scenario.true_vehicle();
        let d = &scenario.disturbance;
        let (gust_uv, gust_w) = match d.turbulence {
            TurbulenceSeverity::None => (0.0, 0.0),
            severity => {
                let s = DrydenScales::low_altitude(severity, scenario.turbulence_altitude_m());
                (
                    DISTURBANCE_SIGMAS * s.sigma_u_mps.max(s.sigma_v_mps),
                    DISTURBANCE_SIGMAS * s.sigma_w_mps,
                )
            }
        };
        Self {
            scenario,
            vehicle,
            gust_n: params.k1_n_s_per_m.max(params.k2_n_s_per_m) * gust_uv,
            gust_vertical_n: params.k3_n_s_per_m * gust_w,
            noise_n: params.mass_kg * DISTURBANCE_SIGMAS * d.accel_noise_mps2,
            turn: matches!(scenario.leader, skein_traj::Trajectory::Circle { .. }),
            params,
        }
    }

    /// The demand at `t_s`, with the reference's acceleration or without.
    fn at(&self, t_s: f64, with_accel: bool) -> EnvelopeDemand {
        let p = &self.params;
        let (m, g) = (p.mass_kg, self.scenario.sim.gravity_mps2);
        let [k1, k2, k3] = p.drag_diag_n_s_per_m();
        let wind = self.scenario.disturbance.wind_mps;
        let r = self.scenario.leader.sample(t_s);
        let vel = r.velocity_mps;
        let acc = if with_accel {
            r.accel_mps2
        } else {
            nalgebra::Vector3::zeros()
        };
        let air = vel - wind;
        let fx = m * acc.x + k1 * air.x;
        let fy = m * acc.y + k2 * air.y;
        let horizontal_force_n = fx.hypot(fy) + self.gust_n + self.noise_n;
        let vertical_thrust_n = m * (g + acc.z) + k3 * air.z + self.gust_vertical_n + self.noise_n;
        let available = p.available_horizontal_force_n(vertical_thrust_n);
        // Vertically, what counts is the thrust beyond the weight: hover takes
        // half the rotors' thrust on every preset by design.
        let spare_n = self.vehicle.max_thrust_n - self.vehicle.weight_n;
        let vertical_use = (vertical_thrust_n - self.vehicle.weight_n).max(0.0) / spare_n;
        let ratio = (horizontal_force_n / available.max(f64::MIN_POSITIVE)).max(vertical_use);
        let accel_source = if self.turn {
            DemandSource::ReferenceTurn
        } else {
            DemandSource::ReferenceRamp
        };
        let shares = [
            (DemandSource::ReferenceSpeed, (k1 * vel.x).hypot(k2 * vel.y)),
            (accel_source, m * acc.xy().norm()),
            (DemandSource::Wind, (k1 * wind.x).hypot(k2 * wind.y)),
            (DemandSource::Turbulence, self.gust_n),
            (DemandSource::AccelNoise, self.noise_n),
        ];
        let source = shares
            .iter()
            .fold(shares[0], |best, &s| if s.1 > best.1 { s } else { best })
            .0;
        EnvelopeDemand {
            vehicle: self.vehicle,
            t_s,
            ratio,
            horizontal_force_n,
            available_horizontal_force_n: available,
            vertical_thrust_n,
            reference_speed_mps: vel.norm(),
            reference_accel_mps2: r.accel_mps2.norm(),
            source,
        }
    }
}

#[cfg(test)]
#[path = "envelope_tests.rs"]
mod tests;
