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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_weight_gives_the_closed_form_of_the_notes() {
        let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
        let gains = FormationGains {
            q_weight: 1.0,
            ..Default::default()
        };
        let d = FormationDesign::new(gains, &g).unwrap();
        // P = [[√2, 1], [1, √2]] ⊗ I3, K1 = −[1, √2] ⊗ I3.
        assert!((d.p[(0, 0)] - 2f64.sqrt()).abs() < 1e-10);
        assert!((d.p[(0, 3)] - 1.0).abs() < 1e-10);
        assert!((d.p[(4, 4)] - 2f64.sqrt()).abs() < 1e-10);
        assert!((d.kp - 1.0).abs() < 1e-10 && (d.kv - 2f64.sqrt()).abs() < 1e-10);
        // η1 ≥ 1/(2 · 0.382) = 1.31.
        assert!((d.eta1_min.unwrap() - 1.0 / (3.0 - 5f64.sqrt())).abs() < 1e-9);
        assert!(d.gain_condition_holds());
        assert!(d.closed_loop_max_real_eig.unwrap() < 0.0);
        assert!(d.riccati_residual < 1e-10);
        // Fastest mode: λ_max = (3 + √5)/2, η1 = 2, s² + 2λ√2 s + 2λ = 0.
        let g = 2.0 * (3.0 + 5f64.sqrt()) / 2.0;
        let fast = (g * 2f64.sqrt() + (2.0 * g * g - 4.0 * g).sqrt()) / 2.0;
        assert!((d.fastest_mode_radps.unwrap() - fast).abs() < 1e-9);
    }

    #[test]
    fn closed_loop_eigenvalues_match_the_full_matrix() {
        let ids: Vec<u32> = (1..=4).collect();
        let links = [[1, 2], [2, 3], [3, 4], [4, 1], [2, 1]];
        let g = Graph::new(&ids, &links, &[1.0, 0.0, 0.5, 0.0]).unwrap();
        let d = FormationDesign::new(FormationGains::default(), &g).unwrap();
        let i3 = DMatrix::<f64>::identity(3, 3);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]).kronecker(&i3);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]).kronecker(&i3);
        let n = g.len();
        let full = DMatrix::<f64>::identity(n, n).kronecker(&a)
            + g.m_matrix().kronecker(&(&b * &d.k1 * d.gains.eta1));
        // Independent check on the full 24×24 matrix (bounded Schur iteration).
        let eig = crate::graph::eigenvalues(full).expect("converges");
        let max_re = eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (max_re - d.closed_loop_max_real_eig.unwrap()).abs() < 1e-6,
            "{max_re} vs {:?}",
            d.closed_loop_max_real_eig
        );
    }

    #[test]
    fn tau2_is_the_solution_of_eq_26() {
        let g = Graph::new(&[1], &[], &[1.0]).unwrap();
        let d = FormationDesign::new(FormationGains::default(), &g).unwrap();
        // ∫ ‖A − HC‖ ‖z‖ dt = ξ2/(1 + ξ2) ‖z‖ at t = τ2.
        let lhs = d.norm_a_minus_hc * d.tau2_s;
        assert!((lhs - 0.5 / 1.5).abs() < 1e-12);
    }
}
