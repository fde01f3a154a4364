//! Small linear time-invariant tools: exact zero-order-hold discretisation,
//! continuous Lyapunov equations and single-output observer gains.

use nalgebra::{DMatrix, DVector};

/// Errors from the linear-systems tools.
#[derive(Debug, Clone, PartialEq)]
pub enum LtiError {
    /// The matrices have incompatible shapes.
    Shape(String),
    /// A linear system that should have a unique solution is singular.
    Singular(&'static str),
}

impl std::fmt::Display for LtiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LtiError::Shape(s) => write!(f, "shape mismatch: {s}"),
            LtiError::Singular(what) => write!(f, "singular system while computing {what}"),
        }
    }
}

impl std::error::Error for LtiError {}

/// Exact zero-order-hold discretisation of `ẋ = A x + B u` over `dt`
/// (Van Loan: the exponential of the augmented matrix `[[A, B], [0, 0]]·dt`).
pub fn zoh_discretize(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), LtiError> {
    let n = a.nrows();
    if a.ncols() != n || b.nrows() != n {
        return Err(LtiError::Shape(format!(
            "A is {}x{}, B is {}x{}",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols()
        )));
    }
    let m = b.ncols();
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = aug.exp();
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// Solves the continuous Lyapunov equation `A X + X Aᵀ + Q = 0` by vectorisation.
/// Meant for the small systems of this project (n ≤ 12).
pub fn lyapunov_continuous(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, LtiError> {
    let n = a.nrows();
    if a.ncols() != n || q.shape() != (n, n) {
        return Err(LtiError::Shape(format!(
            "A is {}x{}, Q is {}x{}",
            a.nrows(),
            a.ncols(),
            q.nrows(),
            q.ncols()
        )));
    }
    let eye = DMatrix::<f64>::identity(n, n);
    // vec(A X) = (I ⊗ A) vec X, vec(X Aᵀ) = (A ⊗ I) vec X (column-major vec).
    let k = eye.kronecker(a) + a.kronecker(&eye);
    let rhs = -DVector::from_column_slice(q.as_slice());
    let x = k
        .lu()
        .solve(&rhs)
        .ok_or(LtiError::Singular("Lyapunov solution"))?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    Ok((&x + x.transpose()) * 0.5)
}

/// Monic characteristic polynomial coefficients `[c_{n−1}, …, c_0]` of
/// `z^n + c_{n−1} z^{n−1} + … + c_0` from its roots, given as real roots and complex
/// conjugate pairs `(re, im)` (one entry per pair).
pub fn poly_from_roots(real: &[f64], pairs: &[(f64, f64)]) -> Vec<f64> {
    // Coefficients highest power first, leading 1.
    let mut poly = vec![1.0];
    let mul = |poly: &Vec<f64>, factor: &[f64]| {
        let mut out = vec![0.0; poly.len() + factor.len() - 1];
        for (i, p) in poly.iter().enumerate() {
            for (j, f) in factor.iter().enumerate() {
                out[i + j] += p * f;
            }
        }
        out
    };
    for &r in real {
        poly = mul(&poly, &[1.0, -r]);
    }
    for &(re, im) in pairs {
        poly = mul(&poly, &[1.0, -2.0 * re, re * re + im * im]);
    }
    poly[1..].to_vec()
}

/// Observer gain for a single-output pair from the desired characteristic
/// polynomial `[c_{n−1}, …, c_0]` of `A − L C` (Ackermann's formula).
pub fn observer_gain_from_poly(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    coeffs: &[f64],
) -> Result<DVector<f64>, LtiError> {
    let n = a.nrows();
    if a.ncols() != n || c.shape() != (1, n) || coeffs.len() != n {
        return Err(LtiError::Shape(format!(
            "A is {}x{}, C is {}x{}, {} coefficients",
            a.nrows(),
            a.ncols(),
            c.nrows(),
            c.ncols(),
            coeffs.len()
        )));
    }
    let mut obs = DMatrix::zeros(n, n);
    let mut row = c.clone();
    for i in 0..n {
        obs.row_mut(i).copy_from(&row.row(0));
        row = &row * a;
    }
    // φ(A) = A^n + c_{n−1} A^{n−1} + … + c_0 I (Horner).
    let eye = DMatrix::<f64>::identity(n, n);
    let mut phi = eye.clone();
    for &ck in coeffs {
        phi = &phi * a + &eye * ck;
    }
    let mut e_last = DVector::zeros(n);
    e_last[n - 1] = 1.0;
    let sol = obs
        .lu()
        .solve(&e_last)
        .ok_or(LtiError::Singular("observer gain (pair not observable)"))?;
    Ok(phi * sol)
}

/// Observer gain `L` (predictor form `x̂⁺ = A x̂ + B u + L (y − C x̂)`) placing the
/// eigenvalues of `A − L C` at `poles`, for a single-output pair (Ackermann's formula).
pub fn observer_gain_ackermann(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    poles: &[f64],
) -> Result<DVector<f64>, LtiError> {
    if poles.len() != a.nrows() {
        return Err(LtiError::Shape(format!(
            "{} poles for a {}-state system",
            poles.len(),
            a.nrows()
        )));
    }
    observer_gain_from_poly(a, c, &poly_from_roots(poles, &[]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_of_a_double_integrator_is_the_closed_form() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let dt = 0.01;
        let (ad, bd) = zoh_discretize(&a, &b, dt).unwrap();
        assert!((ad[(0, 1)] - dt).abs() < 1e-15);
        assert!((ad[(0, 0)] - 1.0).abs() < 1e-15);
        assert!((bd[(0, 0)] - 0.5 * dt * dt).abs() < 1e-15);
        assert!((bd[(1, 0)] - dt).abs() < 1e-15);
    }

    #[test]
    fn lyapunov_of_a_first_order_lag_is_its_variance() {
        // ẋ = −x/T + w, intensity q: stationary variance q T / 2.
        let t = 3.0;
        let a = DMatrix::from_element(1, 1, -1.0 / t);
        let q = DMatrix::from_element(1, 1, 2.0);
        let x = lyapunov_continuous(&a, &q).unwrap();
        assert!((x[(0, 0)] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn lyapunov_residual_is_zero_for_a_coupled_system() {
        let a = DMatrix::from_row_slice(3, 3, &[-1.0, 2.0, 0.0, -0.5, -3.0, 1.0, 0.0, 0.2, -0.7]);
        let q = DMatrix::from_row_slice(3, 3, &[2.0, 0.1, 0.0, 0.1, 1.0, 0.3, 0.0, 0.3, 4.0]);
        let x = lyapunov_continuous(&a, &q).unwrap();
        let residual = &a * &x + &x * a.transpose() + &q;
        assert!(residual.abs().max() < 1e-12);
    }

    #[test]
    fn complex_pole_pairs_are_placed() {
        let dt = 0.01;
        let a = DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let coeffs = poly_from_roots(&[], &[(0.97, 0.02)]);
        let l = observer_gain_from_poly(&a, &c, &coeffs).unwrap();
        let eig = (&a - &l * &c).complex_eigenvalues();
        for z in eig.iter() {
            assert!(
                (z.re - 0.97).abs() < 1e-9 && (z.im.abs() - 0.02).abs() < 1e-9,
                "{z}"
            );
        }
    }

    #[test]
    fn ackermann_places_the_observer_poles() {
        let dt = 0.01;
        let a =
            DMatrix::from_row_slice(3, 3, &[1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        let poles = [0.9, 0.92, 0.95];
        let l = observer_gain_ackermann(&a, &c, &poles).unwrap();
        let closed = &a - &l * &c;
        let mut eig: Vec<f64> = closed.complex_eigenvalues().iter().map(|z| z.re).collect();
        eig.sort_by(|x, y| x.partial_cmp(y).unwrap());
        for (got, want) in eig.iter().zip(poles) {
            assert!((got - want).abs() < 1e-6, "{eig:?}");
        }
    }
}
