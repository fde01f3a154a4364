//! Fixed-step integrators. The models they integrate live elsewhere (as in nyx):
//! an integrator only sees a derivative function.

use nalgebra::SVector;

/// One classical fourth-order Runge–Kutta step of `ẋ = f(t, x)` from `t` to `t + dt`.
pub fn rk4_step<const N: usize>(
    f: impl Fn(f64, &SVector<f64, N>) -> SVector<f64, N>,
    t: f64,
    x: &SVector<f64, N>,
    dt: f64,
) -> SVector<f64, N> {
    let half = 0.5 * dt;
    let k1 = f(t, x);
    let k2 = f(t + half, &(x + k1 * half));
    let k3 = f(t + half, &(x + k2 * half));
    let k4 = f(t + dt, &(x + k3 * dt));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn rk4_is_fourth_order_on_a_harmonic_oscillator() {
        // ẍ = −x, exact solution cos t. Halving dt should shrink the error ≈ 16×.
        let f = |_t: f64, x: &Vector2<f64>| Vector2::new(x.y, -x.x);
        let err = |dt: f64| {
            let mut x = Vector2::new(1.0, 0.0);
            let n = (1.0 / dt).round() as usize;
            for k in 0..n {
                x = rk4_step(f, k as f64 * dt, &x, dt);
            }
            (x.x - 1f64.cos()).abs()
        };
        let ratio = err(0.02) / err(0.01);
        assert!((13.0..19.0).contains(&ratio), "ratio {ratio}");
    }
}
