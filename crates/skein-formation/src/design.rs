//! The formation design, computed from the scenario (never typed in): the Riccati
//! solution of Eq 10 with `Q = q_weight · CᵀC`, `K1 = −BᵀP`, the observer gain H of
//! Eq 12, `‖A − HC‖`, the self-trigger's constant τ2 (Eq 26), the gain condition
//! `η1 ≥ 1/(2 min Re λ(M))` and the closed-loop eigenvalues.
//!
//! Model (control notes): `X = [p; v] ∈ R⁶`, `A = [[0, I], [0, 0]]`, `B = [0; I]`,
//! `C = [I, 0]`.

use crate::graph::Graph;
use nalgebra::{Complex, DMatrix};
use skein_math::riccati::solve_care;
use skein_vehicle::actuation::ActuationLag;
use skein_vehicle::inner::MOTOR_POLE_RATIO;

/// Largest formation for which the dense eigen-decomposition of M is computed.
pub const MAX_EIGEN_UAVS: usize = 400;

/// Tuning of the formation controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationGains {
    /// η1 of Eq 18.
    pub eta1: f64,
    /// Weight on Q = q_weight CᵀC in Eq 10.
    pub q_weight: f64,
    /// ω_o of H = [2ζω_o I; ω_o² I].
    pub observer_omega_radps: f64,
    /// ζ of H.
    pub observer_damping: f64,
    /// ξ1, ξ2 of Eqs 19–20 and 25–26.
    pub xi1: f64,
    pub xi2: f64,
    /// The predictive self-trigger's lead, a fraction of its planned interval
    /// from 0 to 1: at a trigger the UAV holds Eq 18's feedback of the z it
    /// predicts that far ahead, not of z at the trigger (0: Eq 18 as written).
    /// A feedback held over an interval h acts about h/2 late; the lead gives
    /// back part of that phase, which a lightly damped loop through a slow inner
    /// loop has none of to spare ([`CHOSEN_HOLD_LEAD`], docs/control.md).
    pub hold_lead: f64,
}

impl Default for FormationGains {
    fn default() -> Self {
        Self {
            eta1: 2.0,
            q_weight: 16.0,
            observer_omega_radps: 4.0,
            observer_damping: std::f64::consts::FRAC_1_SQRT_2,
            xi1: 0.2,
            xi2: 0.5,
            hold_lead: 0.0,
        }
    }
}

/// Errors in the design.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("`{field}` = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("the Riccati equation has no stabilising solution: {0}")]
    Riccati(String),
    #[error("even q_weight = {MIN_CHOSEN_Q} leaves the formation loop through the vehicle's inner loop with damping {min_damping:.3}, below {MIN_DAMPING}; lower `{field}`{hint}")]
    TooFast {
        field: &'static str,
        min_damping: f64,
        /// What else would help (empty, or text starting with ", ").
        hint: &'static str,
    },
    #[error("with observer_input = \"commanded\" no q_weight from {MIN_CHOSEN_Q} to {MAX_CHOSEN_Q} reaches the damping the chooser aims at ({CHOSEN_DAMPING}; at best {best:.3}), where the realised input reaches {realised:.3}: use observer_input = \"realised\", set q_weight, or set allow_fast_design = true")]
    CommandedBelowAim {
        field: &'static str,
        /// The commanded loop's best damping, at the smallest q.
        best: f64,
        /// The realised loop's, at the same q.
        realised: f64,
    },
}

/// Everything derived from the gains and the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationDesign {
    pub gains: FormationGains,
    pub p: DMatrix<f64>,
    pub k1: DMatrix<f64>,
    pub h: DMatrix<f64>,
    /// K1 = −[kp I, kv I].
    pub kp: f64,
    pub kv: f64,
    pub riccati_residual: f64,
    /// Eigenvalues of M (empty above [`MAX_EIGEN_UAVS`] or if they did not converge).
    pub eig_m: Vec<Complex<f64>>,
    /// 1 / (2 min Re λ(M)); None when not computed.
    pub eta1_min: Option<f64>,
    pub norm_a_minus_hc: f64,
    pub norm_bbt_p: f64,
    pub norm_h: f64,
    /// τ2 = ξ2 / ((1 + ξ2) ‖A − HC‖), Eq 26 solved.
    pub tau2_s: f64,
    /// Largest real part of the eigenvalues of I⊗A + M⊗(η1 B K1); None when not computed.
    pub closed_loop_max_real_eig: Option<f64>,
    /// Largest magnitude of those eigenvalues: the consensus loop's fastest mode
    /// (rad/s); None when not computed.
    pub fastest_mode_radps: Option<f64>,
}

fn spectral_norm(m: &DMatrix<f64>) -> f64 {
    m.clone().svd(false, false).singular_values.max()
}

fn check(field: &'static str, value: f64, positive: bool) -> Result<(), DesignError> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(DesignError::Invalid {
            field,
            value,
            reason: if positive {
                "must be a positive number"
            } else {
                "must be a non-negative number"
            },
        })
    }
}

impl FormationDesign {
    pub fn new(gains: FormationGains, graph: &Graph) -> Result<Self, DesignError> {
        check("eta1", gains.eta1, true)?;
        check("q_weight", gains.q_weight, true)?;
        check("observer_omega_rad_s", gains.observer_omega_radps, true)?;
        check("observer_damping", gains.observer_damping, true)?;
        check("xi1", gains.xi1, true)?;
        check("xi2", gains.xi2, true)?;
        if !(0.0..=1.0).contains(&gains.hold_lead) {
            return Err(DesignError::Invalid {
                field: "hold_lead",
                value: gains.hold_lead,
                reason: "must be a fraction of the planned interval from 0 to 1",
            });
        }
        let i3 = DMatrix::<f64>::identity(3, 3);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]).kronecker(&i3);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]).kronecker(&i3);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]).kronecker(&i3);
        let q = c.transpose() * &c * gains.q_weight;
        let sol = solve_care(&a, &b, &q, &i3).map_err(|e| DesignError::Riccati(e.to_string()))?;
        let p = sol.p;
        let k1 = -(b.transpose() * &p);
        let (kp, kv) = (-k1[(0, 0)], -k1[(0, 3)]);
        let (w, z) = (gains.observer_omega_radps, gains.observer_damping);
        let h = DMatrix::from_row_slice(2, 1, &[2.0 * z * w, w * w]).kronecker(&i3);
        let norm_a_minus_hc = spectral_norm(&(&a - &h * &c));
        let norm_bbt_p = spectral_norm(&(&b * b.transpose() * &p));
        let norm_h = spectral_norm(&h);
        let tau2_s = gains.xi2 / ((1.0 + gains.xi2) * norm_a_minus_hc);
        let eig = if graph.len() <= MAX_EIGEN_UAVS {
            graph.m_eigenvalues()
        } else {
            None
        };
        let (eig_m, eta1_min, closed) = if let Some(eig) = eig {
            let min_re = eig.iter().map(|l| l.re).fold(f64::INFINITY, f64::min);
            // Per eigenvalue λ of M, each axis is s² + η1 λ kv s + η1 λ kp = 0.
            let mut max_re = f64::NEG_INFINITY;
            let mut fastest = 0.0f64;
            for l in &eig {
                let bcoef = *l * (gains.eta1 * kv);
                let ccoef = *l * (gains.eta1 * kp);
                let disc = (bcoef * bcoef - ccoef * 4.0).sqrt();
                for s in [(-bcoef + disc) * 0.5, (-bcoef - disc) * 0.5] {
                    max_re = max_re.max(s.re);
                    fastest = fastest.max(s.norm());
                }
            }
            (
                eig,
                (min_re > 0.0).then(|| 1.0 / (2.0 * min_re)),
                Some((max_re, fastest)),
            )
        } else {
            (Vec::new(), None, None)
        };
        Ok(Self {
            gains,
            p,
            k1,
            h,
            kp,
            kv,
            riccati_residual: sol.residual,
            eig_m,
            eta1_min,
            norm_a_minus_hc,
            norm_bbt_p,
            norm_h,
            tau2_s,
            closed_loop_max_real_eig: closed.map(|c| c.0),
            fastest_mode_radps: closed.map(|c| c.1),
        })
    }

    /// True when η1 satisfies the sufficient condition (or it could not be checked).
    pub fn gain_condition_holds(&self) -> bool {
        self.eta1_min.is_none_or(|m| self.gains.eta1 >= m)
    }

    /// The least damping ratio, over every eigenvalue λ of M, of the consensus loop
    /// closed through the inner loop's designed lag: per λ and axis,
    /// `p̈ = a`, `a = G(s) u`, `u = −η1 λ (kp p + kv ṗ)`, G the roll/pitch closed
    /// loop of [`skein_vehicle::actuation`]. With the observer propagated with the
    /// realised acceleration its poles separate from these, so this is the damping
    /// of the formation's slowest-decaying oscillation (negative: unstable). None
    /// when λ(M) was not computed.
    pub fn min_damping_with_lag(&self, lag: &ActuationLag) -> Option<f64> {
        if self.eig_m.is_empty() {
            return None;
        }
        let lag = CascadeLag::of(lag);
        let mut least = f64::INFINITY;
        for l in &self.eig_m {
            // States [p, v, m, a, ȧ]: the lag in cascade form (well conditioned for
            // fast loops) driven by u.
            let gain = *l * self.gains.eta1;
            let mut re = DMatrix::<f64>::zeros(5, 5);
            let mut im = DMatrix::<f64>::zeros(5, 5);
            re[(0, 1)] = 1.0;
            re[(1, 3)] = 1.0;
            lag.rows(&mut re, 2);
            re[(2, 0)] = -lag.p * gain.re * self.kp;
            re[(2, 1)] = -lag.p * gain.re * self.kv;
            im[(2, 0)] = -lag.p * gain.im * self.kp;
            im[(2, 1)] = -lag.p * gain.im * self.kv;
            least = least.min(least_damping(&real_double_eigenvalues(&re, &im)));
        }
        Some(least)
    }

    /// The least damping ratio of the whole loop a UAV closes, over every
    /// eigenvalue λ of M: the vehicle behind its designed inner lag, its
    /// extended-state observer (Eq 12 with the disturbance state, poles
    /// `s² + 2ζ_o ω_o s + ω_o²` and `s + ω_o`; without compensation no disturbance
    /// state) propagated with `observer`'s input, the disturbance estimate
    /// cancelled (`disturbance_compensation`), and the consensus feedback
    /// `−η1 λ (kp p̂ + kv v̂)` on the estimates. With the realised input and an exact
    /// lag model the observer separates and this is
    /// [`Self::min_damping_with_lag`] (or the observer's and the lag's own
    /// damping, if less); with the commanded input the observer's disturbance
    /// loop goes through the lag and couples with the consensus modes, which the
    /// consensus-only check does not see. None when λ(M) was not computed.
    pub fn min_damping_full_loop(
        &self,
        lag: &ActuationLag,
        observer: LoopObserver,
        disturbance_compensation: bool,
    ) -> Option<f64> {
        let spectrum = self.full_loop_spectrum(lag, observer, disturbance_compensation)?;
        Some(least_damping(&spectrum))
    }

    /// The slowest decay rate −Re(s) of the same whole loop (1/s): its modes'
    /// envelopes fall as e^(−σt), so a start error takes about 4/σ to fall to
    /// 2 %. None when λ(M) was not computed.
    pub fn slowest_decay_full_loop_per_s(
        &self,
        lag: &ActuationLag,
        observer: LoopObserver,
        disturbance_compensation: bool,
    ) -> Option<f64> {
        let spectrum = self.full_loop_spectrum(lag, observer, disturbance_compensation)?;
        Some(slowest_decay(&spectrum))
    }

    /// Every eigenvalue of the whole loop of [`Self::min_damping_full_loop`], over
    /// every λ(M) (each complex system as its real double, so with the
    /// eigenvalues at λ̄ too).
    fn full_loop_spectrum(
        &self,
        lag: &ActuationLag,
        observer: LoopObserver,
        disturbance_compensation: bool,
    ) -> Option<Vec<nalgebra::Complex<f64>>> {
        if self.eig_m.is_empty() {
            return None;
        }
        let lag = CascadeLag::of(lag);
        let (wo, zo) = (self.gains.observer_omega_radps, self.gains.observer_damping);
        // Observer gains: s³ + l1 s² + l2 s + l3 = (s² + 2ζω s + ω²)(s + ω), or the
        // second-order factor alone without a disturbance state.
        let (l1, l2, l3) = if disturbance_compensation {
            (
                2.0 * zo * wo + wo,
                wo * wo + 2.0 * zo * wo * wo,
                wo * wo * wo,
            )
        } else {
            (2.0 * zo * wo, wo * wo, 0.0)
        };
        // States: plant p, v; lag m, a, ȧ (cascade form, as in
        // min_damping_with_lag); observer p̂, v̂, d̂; with the realised input the
        // observer's copy of the lag m̃, ã, ȧ̃.
        const P: usize = 0;
        const V: usize = 1;
        const M: usize = 2;
        const A: usize = 3;
        const PH: usize = 5;
        const VH: usize = 6;
        const DH: usize = 7;
        const MM: usize = 8;
        let n = match observer {
            LoopObserver::Commanded => 8,
            LoopObserver::Realised => 11,
        };
        let mut spectrum = Vec::new();
        for l in &self.eig_m {
            let g = *l * self.gains.eta1;
            let mut re = DMatrix::<f64>::zeros(n, n);
            let mut im = DMatrix::<f64>::zeros(n, n);
            // The command U = −g (kp p̂ + kv v̂) − d̂ into row `row` with weight `w`.
            let command = |re: &mut DMatrix<f64>, im: &mut DMatrix<f64>, row: usize, w: f64| {
                re[(row, PH)] -= w * g.re * self.kp;
                re[(row, VH)] -= w * g.re * self.kv;
                im[(row, PH)] -= w * g.im * self.kp;
                im[(row, VH)] -= w * g.im * self.kv;
                if disturbance_compensation {
                    re[(row, DH)] -= w;
                }
            };
            re[(P, V)] = 1.0;
            re[(V, A)] = 1.0;
            lag.rows(&mut re, M);
            command(&mut re, &mut im, M, lag.p);
            // The observer, innovation e = p − p̂.
            for (row, gain) in [(PH, l1), (VH, l2), (DH, l3)] {
                re[(row, P)] += gain;
                re[(row, PH)] -= gain;
            }
            re[(PH, VH)] += 1.0;
            if disturbance_compensation {
                re[(VH, DH)] += 1.0;
            }
            match observer {
                LoopObserver::Commanded => command(&mut re, &mut im, VH, 1.0),
                LoopObserver::Realised => {
                    re[(VH, MM + 1)] += 1.0;
                    lag.rows(&mut re, MM);
                    command(&mut re, &mut im, MM, lag.p);
                }
            }
            spectrum.extend(real_double_eigenvalues(&re, &im));
        }
        Some(spectrum)
    }

    /// The inner loop's bandwidth over the consensus loop's fastest mode (None when
    /// the eigenvalues of M were not computed).
    pub fn separation_ratio(&self, inner_bandwidth_radps: f64) -> Option<f64> {
        self.fastest_mode_radps.map(|f| inner_bandwidth_radps / f)
    }
}

/// The vehicle's side of the loop a design is checked on: its inner loop's lag,
/// what the observer is propagated with and whether the disturbance estimate is
/// cancelled ([`FormationDesign::min_damping_full_loop`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopModel {
    pub lag: ActuationLag,
    pub observer: LoopObserver,
    pub disturbance_compensation: bool,
}

impl LoopModel {
    /// The least damping of `design`'s whole loop on this vehicle.
    pub fn min_damping(&self, design: &FormationDesign) -> Option<f64> {
        design.min_damping_full_loop(&self.lag, self.observer, self.disturbance_compensation)
    }

    /// The least damping and the slowest decay rate (1/s) of `design`'s whole
    /// loop on this vehicle, from one eigen-decomposition of it (what
    /// [`FormationDesign::min_damping_full_loop`] and
    /// [`FormationDesign::slowest_decay_full_loop_per_s`] give apart).
    pub fn damping_and_decay(&self, design: &FormationDesign) -> Option<(f64, f64)> {
        let spectrum =
            design.full_loop_spectrum(&self.lag, self.observer, self.disturbance_compensation)?;
        Some((least_damping(&spectrum), slowest_decay(&spectrum)))
    }
}

/// The inner loop's designed lag in cascade form: the motor-pole stage
/// `ṁ = p (u − m)` then `ä = ω_n² (m − a) − 2ζω_n ȧ` (well conditioned for fast
/// loops; the same `G(s)` as [`skein_vehicle::actuation`]).
struct CascadeLag {
    wn: f64,
    z: f64,
    p: f64,
}

impl CascadeLag {
    fn of(lag: &ActuationLag) -> Self {
        Self {
            wn: lag.attitude_natural_freq_radps,
            z: lag.attitude_damping_ratio,
            p: MOTOR_POLE_RATIO / lag.motor_lag_s,
        }
    }

    /// Its dynamics in rows `m, m + 1, m + 2` (states m, a, ȧ), input apart.
    fn rows(&self, re: &mut DMatrix<f64>, m: usize) {
        let (wn, z) = (self.wn, self.z);
        re[(m, m)] = -self.p;
        re[(m + 1, m + 2)] = 1.0;
        re[(m + 2, m)] = wn * wn;
        re[(m + 2, m + 1)] = -wn * wn;
        re[(m + 2, m + 2)] = -2.0 * z * wn;
    }
}

/// The eigenvalues of the complex system `re + i im`, as those of the real
/// system `[[re, −im], [im, re]]`: those at λ and at λ̄ (also an eigenvalue of
/// the real M).
fn real_double_eigenvalues(re: &DMatrix<f64>, im: &DMatrix<f64>) -> Vec<nalgebra::Complex<f64>> {
    let n = re.nrows();
    let mut m = DMatrix::<f64>::zeros(2 * n, 2 * n);
    m.view_mut((0, 0), (n, n)).copy_from(re);
    m.view_mut((n, n), (n, n)).copy_from(re);
    m.view_mut((0, n), (n, n)).copy_from(&(-im));
    m.view_mut((n, 0), (n, n)).copy_from(im);
    m.complex_eigenvalues().iter().copied().collect()
}

/// The slowest decay rate −Re(s) of a spectrum (zero eigenvalues apart).
fn slowest_decay(spectrum: &[nalgebra::Complex<f64>]) -> f64 {
    spectrum
        .iter()
        .filter(|s| s.norm() > 1e-12)
        .map(|s| -s.re)
        .fold(f64::INFINITY, f64::min)
}

/// The least damping ratio −Re(s)/|s| of a spectrum (zero eigenvalues apart).
fn least_damping(spectrum: &[nalgebra::Complex<f64>]) -> f64 {
    let mut least = f64::INFINITY;
    for s in spectrum {
        let norm = s.norm();
        if norm > 1e-12 {
            least = least.min(-s.re / norm);
        }
    }
    least
}

/// What the formation observer is propagated with, for the loop analysis
/// ([`FormationDesign::min_damping_full_loop`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopObserver {
    /// The commanded acceleration (the paper's Eq 12).
    Commanded,
    /// The acceleration the designed inner loop realises of the command.
    Realised,
}

/// With the observer propagated with the commanded acceleration (the paper's Eq
/// 12), its disturbance state closes a loop through the inner loop's lag at about
/// the observer's bandwidth: the smallest ratio of inner-loop bandwidth to
/// `observer_omega_rad_s` allowed. Measured (docs/robustness.md): the M300 pair
/// collides at 1.9 (ω_o = 4) and flies at 3.1 (ω_o = 2.5); the iris flies at 3.2
/// (ω_o = 6) and fails at 2.4 (ω_o = 8).
pub const OBSERVER_SEPARATION_MARGIN: f64 = 2.5;

/// The least closed-loop damping (consensus through the inner lag, over λ(M),
/// [`FormationDesign::min_damping_with_lag`]) a design may have with the
/// realised-input observer. Measured (docs/robustness.md): the M300 pair at
/// ζ 0.11 (q = 1) stays within 0.024 m over mass 0.8–1.2 × inertia 1–1.25 and at
/// 0.04 (q = 2) degrades to 0.043 m; ring5 at 0.10 (q = 1.5) holds 0.019 m and at
/// 0.02 (q = 2) 0.073 m; random20 at 0.03 (q = 4) is 0.17 m.
pub const MIN_DAMPING: f64 = 0.1;

/// A mode's envelope e^(−σt) falls to 2 % in 4/σ: the settling time the
/// steady-state window must not open before.
pub const SETTLING_DECAYS: f64 = 4.0;

/// The 2 % settling time [`SETTLING_DECAYS`] / σ (s) of a loop whose slowest mode
/// decays at σ (1/s); none for a loop that does not decay.
pub fn settling_time_s(slowest_decay_per_s: f64) -> Option<f64> {
    (slowest_decay_per_s > 0.0).then(|| SETTLING_DECAYS / slowest_decay_per_s)
}

#[path = "design_choose.rs"]
mod choose;
pub use choose::{
    choose_gains, GainChoice, CHOSEN_DAMPING, CHOSEN_HOLD_LEAD, CHOSEN_MODEL_XI1,
    CHOSEN_MODEL_XI1_LIGHT, MAX_CHOSEN_Q, MIN_CHOSEN_Q,
};

#[cfg(test)]
#[path = "design_tests.rs"]
mod tests;
