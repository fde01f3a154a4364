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

/// The largest `q_weight` the chooser considers (the paper's Q = 16 CᵀC).
pub const MAX_CHOSEN_Q: f64 = 16.0;
/// The smallest one: below it the consensus loop is too slow to be useful.
pub const MIN_CHOSEN_Q: f64 = 0.05;

/// Which of the gains the scenario left to the design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GainChoice {
    pub q_weight: bool,
    pub eta1: bool,
}

impl GainChoice {
    pub fn any(self) -> bool {
        self.q_weight || self.eta1
    }

    /// The scenario fields left to the design, by name.
    pub fn names(self) -> Vec<&'static str> {
        [("q_weight", self.q_weight), ("eta1", self.eta1)]
            .into_iter()
            .filter_map(|(name, chosen)| chosen.then_some(name))
            .collect()
    }
}

/// The damping the chooser aims at, above the floor [`MIN_DAMPING`] that
/// validation holds every design to. At the floor the loop is near its limit and
/// costs messages before it costs error; measured (docs/robustness.md, the M300 pair
/// on the realised input, one seed): q at ζ 0.10 / 0.15 / 0.22 holds the hover
/// within 0.020 / 0.019 / 0.023 m at 12.0 / 7.6 / 5.8 messages per UAV per
/// second, and the 80 % DoS file within 0.054 / 0.038 / 0.033 m.
pub const CHOSEN_DAMPING: f64 = 0.15;

/// A mode's envelope e^(−σt) falls to 2 % in 4/σ: the settling time the
/// steady-state window must not open before.
pub const SETTLING_DECAYS: f64 = 4.0;

/// The 2 % settling time [`SETTLING_DECAYS`] / σ (s) of a loop whose slowest mode
/// decays at σ (1/s); none for a loop that does not decay.
pub fn settling_time_s(slowest_decay_per_s: f64) -> Option<f64> {
    (slowest_decay_per_s > 0.0).then(|| SETTLING_DECAYS / slowest_decay_per_s)
}

/// Fills in the gains marked in `choose` from the vehicle and the graph: η1 the
/// larger of `base.eta1` and the gain condition's 1/(2 min Re λ(M)); `q_weight` the
/// largest in [[`MIN_CHOSEN_Q`], [`MAX_CHOSEN_Q`]] whose whole loop on the vehicle
/// ([`LoopModel::min_damping`]: the inner lag, the observer with its input, the
/// consensus) keeps [`CHOSEN_DAMPING`] (bisection in log q: the damping falls as q
/// grows), unless that design settles ([`SETTLING_DECAYS`] / σ, σ the slowest
/// decay) later than `settle_by_s`: then the smallest q towards the one that
/// keeps the floor [`MIN_DAMPING`] that settles in time (or that one). Errors when
/// even the smallest q is below the floor, unless `allow_fast` (then the smallest
/// q); `meet_gain_condition = false` (the scenario's `allow_low_gain`) keeps
/// `base.eta1`. Without λ(M) (beyond [`MAX_EIGEN_UAVS`]: no loop to check) q is
/// [`MAX_CHOSEN_Q`], the default; without an inner loop (`vehicle = None`: the
/// analysis model realises a command at once) it stays as given.
pub fn choose_gains(
    base: FormationGains,
    graph: &Graph,
    vehicle: Option<&LoopModel>,
    choose: GainChoice,
    meet_gain_condition: bool,
    allow_fast: bool,
    settle_by_s: Option<f64>,
) -> Result<FormationGains, DesignError> {
    let mut gains = base;
    if !choose.any() {
        return Ok(gains);
    }
    if choose.eta1 && meet_gain_condition {
        let d = FormationDesign::new(gains, graph)?;
        if let Some(min) = d.eta1_min {
            gains.eta1 = gains.eta1.max(min);
        }
    }
    let (true, Some(vehicle)) = (choose.q_weight, vehicle) else {
        return Ok(gains);
    };
    // (least damping, slowest decay rate) of the design at q.
    let spectrum = |q: f64| -> Result<Option<(f64, f64)>, DesignError> {
        Ok(vehicle.damping_and_decay(&FormationDesign::new(
            FormationGains {
                q_weight: q,
                ..gains
            },
            graph,
        )?))
    };
    // The least damping at q (none: no loop to check, it keeps every margin).
    let damping =
        |q: f64| -> Result<f64, DesignError> { Ok(spectrum(q)?.map_or(f64::INFINITY, |(z, _)| z)) };
    let damping_at_least =
        |q: f64, floor: f64| -> Result<bool, DesignError> { Ok(damping(q)? >= floor) };
    let (at_max, at_min) = (damping(MAX_CHOSEN_Q)?, damping(MIN_CHOSEN_Q)?);
    if at_max >= CHOSEN_DAMPING {
        gains.q_weight = MAX_CHOSEN_Q;
        return Ok(gains);
    }
    if at_min < MIN_DAMPING {
        if allow_fast {
            gains.q_weight = MIN_CHOSEN_Q;
            return Ok(gains);
        }
        let slowest = at_min;
        // The commanded observer's disturbance loop is what a slower
        // consensus cannot fix.
        return Err(match vehicle.observer {
            LoopObserver::Commanded => DesignError::TooFast {
                field: "observer_omega_rad_s",
                min_damping: slowest,
                hint: ", or use observer_input = \"realised\"",
            },
            LoopObserver::Realised => DesignError::TooFast {
                field: "eta1",
                min_damping: slowest,
                hint: "",
            },
        });
    }
    // The largest q keeping the floor, then the largest keeping the aim.
    let at_floor = if at_max >= MIN_DAMPING {
        MAX_CHOSEN_Q
    } else {
        bisect_log_q(MIN_CHOSEN_Q, MAX_CHOSEN_Q, |q| {
            damping_at_least(q, MIN_DAMPING)
        })?
    };
    let aimed = if at_min >= CHOSEN_DAMPING {
        bisect_log_q(MIN_CHOSEN_Q, at_floor, |q| {
            damping_at_least(q, CHOSEN_DAMPING)
        })?
    } else {
        // The aim is out of reach. On the commanded input, when the realised one
        // would reach it, the input is what to change: the floor's design on a
        // slow vehicle is lightly damped and slow (docs/robustness.md).
        if vehicle.observer == LoopObserver::Commanded && !allow_fast {
            commanded_below_aim(vehicle, gains, graph, at_min)?;
        }
        at_floor
    };
    let settles_in_time = |q: f64| -> Result<bool, DesignError> {
        Ok(match (settle_by_s, spectrum(q)?) {
            (Some(by), Some((_, decay))) if by > 0.0 => {
                settling_time_s(decay).is_some_and(|t| t <= by)
            }
            _ => true,
        })
    };
    // Three significant figures, rounded towards the floor's q when the
    // settling time sets it (keeps it in time), else down (keeps the damping).
    let sig3 = |q: f64, up: bool| {
        let scale = 10f64.powi(2 - q.log10().floor() as i32);
        if up {
            (q * scale).ceil().min((at_floor * scale).floor()) / scale
        } else {
            (q * scale).floor() / scale
        }
    };
    gains.q_weight = if settles_in_time(aimed)? {
        sig3(aimed, false)
    } else if !settles_in_time(at_floor)? {
        // Not in time even at the floor: validation refuses it, naming settle_s.
        sig3(at_floor, false)
    } else {
        // The slowest q that still settles in time (settling quickens with q).
        sig3(bisect_log_q(at_floor, aimed, settles_in_time)?, true)
    };
    Ok(gains)
}

/// On a commanded-input loop that cannot reach [`CHOSEN_DAMPING`] even at
/// [`MIN_CHOSEN_Q`] (where its damping is `best`): the error naming the input
/// when the realised input would.
fn commanded_below_aim(
    vehicle: &LoopModel,
    gains: FormationGains,
    graph: &Graph,
    best: f64,
) -> Result<(), DesignError> {
    let design = FormationDesign::new(
        FormationGains {
            q_weight: MIN_CHOSEN_Q,
            ..gains
        },
        graph,
    )?;
    let realised = LoopModel {
        observer: LoopObserver::Realised,
        ..*vehicle
    }
    .min_damping(&design)
    .unwrap_or(f64::INFINITY);
    if realised >= CHOSEN_DAMPING {
        return Err(DesignError::CommandedBelowAim {
            field: "observer_input",
            best,
            realised,
        });
    }
    Ok(())
}

/// The q furthest from `from` towards `to` (on a log scale, either way) for
/// which `keeps` holds, given that it holds at `from` and is lost once past a
/// single boundary.
fn bisect_log_q(
    from: f64,
    to: f64,
    mut keeps: impl FnMut(f64) -> Result<bool, DesignError>,
) -> Result<f64, DesignError> {
    let (mut kept, mut lost) = (from.ln(), to.ln());
    for _ in 0..40 {
        let mid = 0.5 * (kept + lost);
        if keeps(mid.exp())? {
            kept = mid;
        } else {
            lost = mid;
        }
    }
    Ok(kept.exp())
}

#[cfg(test)]
#[path = "design_tests.rs"]
mod tests;
