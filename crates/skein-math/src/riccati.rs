//! The continuous algebraic Riccati equation `Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q = 0`
//! (the paper's Eq 10 with R = I), solved by the matrix sign function of the
//! Hamiltonian and polished with Newton–Kleinman steps.

use crate::lti::{lyapunov_continuous, LtiError};
use nalgebra::DMatrix;

/// The stabilising solution and how well it satisfies the equation.
#[derive(Debug, Clone, PartialEq)]
pub struct CareSolution {
    pub p: DMatrix<f64>,
    /// Max-abs entry of `Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q`.
    pub residual: f64,
    /// Sign-function iterations used.
    pub iterations: usize,
}

/// Residual matrix of the CARE for a candidate `p`.
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LtiError> {
    let r_inv = r.clone().try_inverse().ok_or(LtiError::Singular("R"))?;
    Ok(a.transpose() * p + p * a - p * b * r_inv * b.transpose() * p + q)
}

/// Solves the CARE for the stabilising `P` (requires (A, B) stabilisable and
/// (A, Q) detectable; fails with an error otherwise).
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution, LtiError> {
    let n = a.nrows();
    if a.ncols() != n
        || b.nrows() != n
        || q.shape() != (n, n)
        || r.shape() != (b.ncols(), b.ncols())
    {
        return Err(LtiError::Shape(format!(
            "A {}x{}, B {}x{}, Q {}x{}, R {}x{}",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols(),
            q.nrows(),
            q.ncols(),
            r.nrows(),
            r.ncols()
        )));
    }
    let r_inv = r.clone().try_inverse().ok_or(LtiError::Singular("R"))?;
    let g = b * &r_inv * b.transpose();
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));

    // Matrix sign function with determinant scaling (Byers 1987).
    let mut z = h;
    let mut iterations = 0;
    for k in 0..100 {
        iterations = k + 1;
        let z_inv = z.clone().try_inverse().ok_or(LtiError::Singular(
            "Hamiltonian (eigenvalue on the imaginary axis)",
        ))?;
        let det = z.determinant().abs();
        let c = if det > 0.0 && det.is_finite() {
            det.powf(-1.0 / (2 * n) as f64)
        } else {
            1.0
        };
        let next = (&z * c + z_inv / c) * 0.5;
        let change = (&next - &z).norm() / next.norm().max(1e-300);
        z = next;
        if change < 1e-13 {
            break;
        }
    }
    let w11 = z.view((0, 0), (n, n)).into_owned();
    let w12 = z.view((0, n), (n, n)).into_owned();
    let w21 = z.view((n, 0), (n, n)).into_owned();
    let w22 = z.view((n, n), (n, n)).into_owned();
    let eye = DMatrix::<f64>::identity(n, n);
    // [W12; W22 + I] P = −[W11 + I; W21], least squares.
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n)).copy_from(&w12);
    lhs.view_mut((n, 0), (n, n)).copy_from(&(w22 + &eye));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n)).copy_from(&(-(w11 + &eye)));
    rhs.view_mut((n, 0), (n, n)).copy_from(&(-w21));
    let p = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|_| LtiError::Singular("Riccati subspace"))?;
    let mut p = (&p + p.transpose()) * 0.5;

    // Newton–Kleinman polish: (A − G P)ᵀ X + X (A − G P) + Q + P G P = 0.
    for _ in 0..3 {
        let a_cl = a - &g * &p;
        let rhs = q + &p * &g * &p;
        let next = lyapunov_continuous(&a_cl.transpose(), &rhs)?;
        if !next.iter().all(|v| v.is_finite()) {
            break;
        }
        p = next;
    }
    let residual = care_residual(a, b, q, r, &p)?.abs().max();
    if !residual.is_finite() {
        return Err(LtiError::Singular("Riccati solution is not finite"));
    }
    Ok(CareSolution {
        p,
        residual,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn double_integrator() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        (a, b, c)
    }

    #[test]
    fn matches_the_closed_form_of_the_control_notes() {
        // Q = w CᵀC: P = [[√(2)·w^{3/4}, √w], [√w, √2·w^{1/4}]]; w = 1 gives [[√2, 1], [1, √2]].
        let (a, b, c) = double_integrator();
        for w in [1.0f64, 16.0, 0.25] {
            let q = c.transpose() * &c * w;
            let sol = solve_care(&a, &b, &q, &DMatrix::identity(1, 1)).unwrap();
            let s = w.sqrt();
            let p22 = (2.0 * s).sqrt();
            let p11 = s * p22;
            let expected = DMatrix::from_row_slice(2, 2, &[p11, s, s, p22]);
            assert!((&sol.p - &expected).abs().max() < 1e-10, "w {w}: {}", sol.p);
            assert!(sol.residual < 1e-10);
        }
    }

    #[test]
    fn scalar_case() {
        let a = DMatrix::from_element(1, 1, 0.7);
        let b = DMatrix::from_element(1, 1, 1.0);
        let q = DMatrix::from_element(1, 1, 2.0);
        let sol = solve_care(&a, &b, &q, &DMatrix::identity(1, 1)).unwrap();
        assert!((sol.p[(0, 0)] - (0.7 + (0.49f64 + 2.0).sqrt())).abs() < 1e-12);
    }
}
