//! Exact tolerance of periodic denial of service on the analysis model: the
//! monodromy (Floquet) matrix of one attack period on the double integrator, with
//! the consensus law in force while communication works (continuous data) and the
//! denial estimator while it does not. The formation error decays iff the spectral
//! radius of the monodromy matrix is below one.
//!
//! Per axis (the three axes decouple): state δ ∈ R^{2N}; with communication
//! `δ̇ = (I⊗A + M⊗η1 B K1) δ`. During the attack an estimate state is added:
//! - `paper` (Eqs 22–23): ẑ̇ = (I⊗A) ẑ from ẑ = (M⊗I) δ, U = η1 K1 ẑ;
//! - `predictive`: each neighbour's δ̂_j propagated by A from its value at the
//!   attack's start, own δ_i live: z_i = Σ_j a_ij (δ_i − δ̂_j) + c_i δ_i;
//! - `hold`: the control at the attack's start is held; `zero`: no feedback.

use crate::agent::DenialEstimator;
use crate::design::FormationDesign;
use crate::graph::Graph;
use nalgebra::DMatrix;

/// Per-axis matrices over the stacked state [δ_p(1..N); δ_v(1..N)].
struct AxisModel {
    n: usize,
    a: DMatrix<f64>,
    /// U = k · z_stacked, z = [z_p; z_v]: k = η1 [−kp I, −kv I].
    k: DMatrix<f64>,
    /// z = mz · δ (M acting on positions and velocities).
    mz: DMatrix<f64>,
    b: DMatrix<f64>,
}

impl AxisModel {
    fn new(design: &FormationDesign, graph: &Graph) -> Self {
        let n = graph.len();
        let i = DMatrix::<f64>::identity(n, n);
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).copy_from(&i);
        let mut b = DMatrix::zeros(2 * n, n);
        b.view_mut((n, 0), (n, n)).copy_from(&i);
        let g = design.gains.eta1;
        let mut k = DMatrix::zeros(n, 2 * n);
        k.view_mut((0, 0), (n, n))
            .copy_from(&(&i * (-g * design.kp)));
        k.view_mut((0, n), (n, n))
            .copy_from(&(&i * (-g * design.kv)));
        let m = graph.m_matrix();
        let mut mz = DMatrix::zeros(2 * n, 2 * n);
        mz.view_mut((0, 0), (n, n)).copy_from(&m);
        mz.view_mut((n, n), (n, n)).copy_from(&m);
        Self { n, a, k, mz, b }
    }
}

/// Spectral radius of the monodromy matrix for attacks of `period_s` and `duty`.
pub fn monodromy_radius(
    design: &FormationDesign,
    graph: &Graph,
    estimator: DenialEstimator,
    period_s: f64,
    duty: f64,
) -> f64 {
    let m = AxisModel::new(design, graph);
    let n2 = 2 * m.n;
    let t_on = duty * period_s;
    let t_off = (1.0 - duty) * period_s;
    // Normal phase.
    let a_normal = &m.a + &m.b * &m.k * &m.mz;
    let phi_off = (a_normal * t_off).exp();
    // Attack phase on the augmented state [δ; e], e the estimator state.
    let (a_aug, entry): (DMatrix<f64>, DMatrix<f64>) = match estimator {
        DenialEstimator::Paper => {
            // e = ẑ: δ̇ = A δ + B K ẑ, ẑ̇ = A ẑ; ẑ(0) = mz δ(0).
            let mut aa = DMatrix::zeros(2 * n2, 2 * n2);
            aa.view_mut((0, 0), (n2, n2)).copy_from(&m.a);
            aa.view_mut((0, n2), (n2, n2)).copy_from(&(&m.b * &m.k));
            aa.view_mut((n2, n2), (n2, n2)).copy_from(&m.a);
            (aa, m.mz.clone())
        }
        DenialEstimator::Predictive => {
            // e = δ̂ (neighbours' propagated values): z = (D + C) δ − Adj e, with
            // M = D + C − Adj, D the in-degrees, Adj the adjacency.
            let n = m.n;
            let adj = {
                let mm = graph.m_matrix();
                let mut adj = -mm.clone();
                for i in 0..n {
                    adj[(i, i)] = 0.0;
                }
                adj
            };
            let diag = graph.m_matrix() + &adj; // D + C
            let lift = |x: &DMatrix<f64>| {
                let mut out = DMatrix::zeros(2 * n, 2 * n);
                out.view_mut((0, 0), (n, n)).copy_from(x);
                out.view_mut((n, n), (n, n)).copy_from(x);
                out
            };
            let bk = &m.b * &m.k;
            let mut aa = DMatrix::zeros(2 * n2, 2 * n2);
            aa.view_mut((0, 0), (n2, n2))
                .copy_from(&(&m.a + &bk * lift(&diag)));
            aa.view_mut((0, n2), (n2, n2))
                .copy_from(&(-(&bk * lift(&adj))));
            aa.view_mut((n2, n2), (n2, n2)).copy_from(&m.a);
            (aa, DMatrix::identity(n2, n2))
        }
        DenialEstimator::Hold => {
            // e = held control u (n states, constant): δ̇ = A δ + B u; u(0) = K mz δ(0).
            let n = m.n;
            let mut aa = DMatrix::zeros(n2 + n, n2 + n);
            aa.view_mut((0, 0), (n2, n2)).copy_from(&m.a);
            aa.view_mut((0, n2), (n2, n)).copy_from(&m.b);
            (aa, &m.k * &m.mz)
        }
        DenialEstimator::Zero => (m.a.clone(), DMatrix::zeros(0, n2)),
    };
    let extra = a_aug.nrows() - n2;
    let mut into = DMatrix::zeros(n2 + extra, n2);
    into.view_mut((0, 0), (n2, n2))
        .copy_from(&DMatrix::identity(n2, n2));
    if extra > 0 {
        into.view_mut((n2, 0), (extra, n2)).copy_from(&entry);
    }
    let phi_on_full = (a_aug * t_on).exp();
    let phi_on = phi_on_full.view((0, 0), (n2, n2 + extra)).into_owned() * into;
    let mono = phi_off * phi_on;
    crate::graph::eigenvalues(mono)
        .map(|e| e.iter().map(|z| z.norm()).fold(0.0, f64::max))
        .unwrap_or(f64::INFINITY)
}

/// Largest duty in [0, 1) for which the monodromy radius stays below one (bisection
/// to `tol`); the stable set is assumed to be an interval from zero duty.
pub fn max_tolerated_duty(
    design: &FormationDesign,
    graph: &Graph,
    estimator: DenialEstimator,
    period_s: f64,
    tol: f64,
) -> f64 {
    let stable = |d: f64| monodromy_radius(design, graph, estimator, period_s, d) < 1.0;
    if !stable(0.0) {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, 0.999);
    if stable(hi) {
        return hi;
    }
    while hi - lo > tol {
        let mid = 0.5 * (lo + hi);
        if stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::FormationGains;

    fn pair() -> (FormationDesign, Graph) {
        let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
        (
            FormationDesign::new(FormationGains::default(), &g).unwrap(),
            g,
        )
    }

    #[test]
    fn without_attacks_the_loop_contracts() {
        let (d, g) = pair();
        let r = monodromy_radius(&d, &g, DenialEstimator::Predictive, 2.0, 0.0);
        // e^{2 s · max Re λ} with max Re λ = −1.08.
        assert!(
            (r - (2.0 * d.closed_loop_max_real_eig.unwrap()).exp()).abs() < 1e-6,
            "{r}"
        );
    }

    #[test]
    fn the_predictive_estimator_tolerates_more_than_the_papers() {
        let (d, g) = pair();
        let paper = max_tolerated_duty(&d, &g, DenialEstimator::Paper, 2.0, 1e-3);
        let predictive = max_tolerated_duty(&d, &g, DenialEstimator::Predictive, 2.0, 1e-3);
        assert!(paper < 0.8, "paper {paper}");
        assert!(
            predictive > paper,
            "predictive {predictive} vs paper {paper}"
        );
    }
}
