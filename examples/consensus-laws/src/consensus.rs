//! `consensus2`: leader-following second-order consensus, every UAV broadcasting
//! its slot error every control step.
//!
//! With `e_i = p̂_i − s_i` and `ė_i = v̂_i − ṡ_i` (the UAV's estimate against its
//! slot `s_i`, the leader's plan moved by its offset) the command is
//!
//! ```text
//! u_i = a_L + â_d,i-cancel − [k_p (b_i e_i + Σ_j (e_i − ê_j)) + k_v (b_i ė_i + Σ_j (ė_i − ė_j))] / (b_i + n_i)
//! ```
//!
//! over the in-neighbours `j` heard within `stale_after_s` (`n_i` of them), with
//! `ê_j = e_j + ė_j · age` (the neighbour's message held to now, first order),
//! `b_i` the UAV's leader gain and `a_L` the leader's planned acceleration. The
//! normalisation by `b_i + n_i` keeps the loop's gains those of one neighbour
//! whatever the degree. A UAV that hears nobody and has no leader gain flies to
//! its slot. `â_d` is the UAV's own disturbance estimate (cancelled when
//! `disturbance_compensation`), which removes the steady offset a wind would
//! leave on a law without integral action.

use nalgebra::Vector3;
use serde::Deserialize;
use skein_law::{
    Avoid, DecodeError, Header, Law, LawMessage, Observation, PayloadReader, PayloadWriter,
    Received, Step,
};
use skein_sim::laws::{LawContext, LawSetup, RegisteredLaw};

/// What a UAV broadcasts: its error to its slot and that error's rate (48 bytes:
/// 6 little-endian f64, position then velocity, world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotError {
    pub e_m: Vector3<f64>,
    pub e_dot_mps: Vector3<f64>,
}

impl LawMessage for SlotError {
    fn encode(&self, w: &mut PayloadWriter) {
        w.f64s(self.e_m.as_slice()).f64s(self.e_dot_mps.as_slice());
    }

    fn decode(_header: &Header, r: &mut PayloadReader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            e_m: Vector3::from(r.f64s::<3>()?),
            e_dot_mps: Vector3::from(r.f64s::<3>()?),
        })
    }
}

fn default_k_p() -> f64 {
    1.5
}
fn default_k_v() -> f64 {
    4.0
}
fn default_stale() -> f64 {
    0.5
}
fn default_true() -> bool {
    true
}

/// `[controller.params]` of `consensus2`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsensusParams {
    /// Position gain (1/s²).
    #[serde(default = "default_k_p")]
    pub k_p_per_s2: f64,
    /// Velocity gain (1/s): with k_p = 1.5 a damping ratio of 1.6 on one
    /// neighbour, which the directed ring of five needs (its slowest consensus
    /// mode rings at 2.5: 0.30 m steady-state on ring5-hover-self, against
    /// 0.018 m at 4.0; docs/controllers.md).
    #[serde(default = "default_k_v")]
    pub k_v_per_s: f64,
    /// A neighbour's message older than this no longer counts (s).
    #[serde(default = "default_stale")]
    pub stale_after_s: f64,
    /// Cancel the UAV's own disturbance estimate.
    #[serde(default = "default_true")]
    pub disturbance_compensation: bool,
}

impl ConsensusParams {
    /// Positive finite gains and horizon.
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("k_p_per_s2", self.k_p_per_s2),
            ("k_v_per_s", self.k_v_per_s),
            ("stale_after_s", self.stale_after_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        Ok(())
    }
}

/// What a neighbour last told this UAV.
#[derive(Debug, Clone, Copy)]
struct Heard {
    id: u32,
    latest: Option<(f64, SlotError)>,
}

/// The consensus command both laws fly.
#[derive(Debug, Clone)]
pub(crate) struct Core {
    params: ConsensusParams,
    leader_gain: f64,
    heard: Vec<Heard>,
    max_horizontal_accel_mps2: f64,
    max_vertical_accel_mps2: f64,
}

impl Core {
    pub(crate) fn new(params: ConsensusParams, setup: &LawSetup<'_>) -> Result<Self, String> {
        params.check()?;
        Ok(Self {
            params,
            leader_gain: setup.uav.leader_gain,
            heard: (setup.in_neighbours.iter())
                .map(|&id| Heard { id, latest: None })
                .collect(),
            max_horizontal_accel_mps2: setup.max_horizontal_accel_mps2,
            max_vertical_accel_mps2: setup.max_vertical_accel_mps2,
        })
    }

    /// This UAV's error to its slot.
    pub(crate) fn own_error(obs: &Observation<'_>) -> SlotError {
        SlotError {
            e_m: obs.position_estimate_m - obs.slot.position_m,
            e_dot_mps: obs.velocity_estimate_mps - obs.slot.velocity_mps,
        }
    }

    /// Keeps a neighbour's newest message.
    pub(crate) fn receive(&mut self, msg: &Received<SlotError>) {
        if let Some(h) = self.heard.iter_mut().find(|h| h.id == msg.header.sender) {
            if h.latest.is_none_or(|(t, _)| msg.header.stamp_s >= t) {
                h.latest = Some((msg.header.stamp_s, msg.message));
            }
        }
    }

    /// The local consensus error z_i (position and velocity parts), normalised.
    pub(crate) fn consensus_error(
        &self,
        t_s: f64,
        own: &SlotError,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let b = self.leader_gain;
        let (mut z_p, mut z_v, mut weight) = (b * own.e_m, b * own.e_dot_mps, b);
        for (stamp_s, m) in self.heard.iter().filter_map(|h| h.latest) {
            let age = (t_s - stamp_s).max(0.0);
            if age > self.params.stale_after_s {
                continue;
            }
            z_p += own.e_m - (m.e_m + m.e_dot_mps * age);
            z_v += own.e_dot_mps - m.e_dot_mps;
            weight += 1.0;
        }
        if weight <= 0.0 {
            // Nobody heard and no leader gain: fly to the slot.
            return (own.e_m, own.e_dot_mps);
        }
        (z_p / weight, z_v / weight)
    }

    /// The command, within the vehicle's envelope.
    pub(crate) fn command(&self, obs: &Observation<'_>, own: &SlotError) -> Vector3<f64> {
        let (z_p, z_v) = self.consensus_error(obs.t_s, own);
        let p = &self.params;
        let mut u = obs.leader_accel_ahead_mps2 - p.k_p_per_s2 * z_p - p.k_v_per_s * z_v;
        if p.disturbance_compensation {
            u -= obs.disturbance_estimate_mps2;
        }
        let h = u.xy().norm();
        if h > self.max_horizontal_accel_mps2 {
            let k = self.max_horizontal_accel_mps2 / h;
            u.x *= k;
            u.y *= k;
        }
        u.z =
            u.z.clamp(-self.max_vertical_accel_mps2, self.max_vertical_accel_mps2);
        u
    }
}

/// `consensus2`: the law above, broadcasting every control step.
#[derive(Debug, Clone)]
pub struct Consensus2 {
    core: Core,
}

impl Law for Consensus2 {
    type Message = SlotError;

    fn step(&mut self, obs: &Observation<'_>, _avoid: &mut Avoid<'_, '_>) -> Step<SlotError> {
        let own = Core::own_error(obs);
        Step::command(self.core.command(obs, &own)).broadcasting(own)
    }

    fn receive(&mut self, msg: &Received<SlotError>) {
        self.core.receive(msg);
    }
}

impl RegisteredLaw for Consensus2 {
    type Params = ConsensusParams;

    fn new(
        params: &ConsensusParams,
        _cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Self, String> {
        Ok(Self {
            core: Core::new(*params, setup)?,
        })
    }
}
