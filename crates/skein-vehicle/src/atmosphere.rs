//! Atmosphere and disturbance models: mean wind, Dryden turbulence (MIL-F-8785C,
//! low-altitude form) and a Gauss–Markov acceleration disturbance. Every random model
//! owns a seeded ChaCha8 generator, so a seed fixes its whole sample path.

use crate::VehicleError;
use nalgebra::{DMatrix, DVector, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use skein_math::lti::lyapunov_continuous;

const FT_PER_M: f64 = 1.0 / 0.3048;
const MPS_PER_KNOT: f64 = 0.514444;

/// One standard normal draw.
pub fn std_normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// A seeded generator for one random model: `stream` separates the models of one run.
pub fn seeded_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Turbulence intensity classes of MIL-F-8785C (wind speed at 20 ft).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TurbulenceSeverity {
    None,
    Light,
    Moderate,
    Severe,
}

impl TurbulenceSeverity {
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Light => "light",
            Self::Moderate => "moderate",
            Self::Severe => "severe",
        }
    }

    /// W20, the wind speed at 20 ft: 15, 30 and 45 knots (MIL-F-8785C §3.7.3.4).
    pub fn wind_at_20ft_mps(self) -> f64 {
        MPS_PER_KNOT
            * match self {
                Self::None => 0.0,
                Self::Light => 15.0,
                Self::Moderate => 30.0,
                Self::Severe => 45.0,
            }
    }
}

/// Scale lengths and intensities of the low-altitude Dryden model (h < 1000 ft).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrydenScales {
    pub length_u_m: f64,
    pub length_v_m: f64,
    pub length_w_m: f64,
    pub sigma_u_mps: f64,
    pub sigma_v_mps: f64,
    pub sigma_w_mps: f64,
}

impl DrydenScales {
    /// MIL-F-8785C low altitude: L_w = h, L_u = L_v = h/(0.177 + 0.000823 h)^1.2,
    /// σ_w = 0.1 W20, σ_u = σ_v = σ_w/(0.177 + 0.000823 h)^0.4 (h in ft).
    /// The altitude is clamped to the model's 10–1000 ft range.
    pub fn low_altitude(severity: TurbulenceSeverity, altitude_m: f64) -> Self {
        let h_ft = (altitude_m * FT_PER_M).clamp(10.0, 1000.0);
        let k = 0.177 + 0.000823 * h_ft;
        let l_uv_ft = h_ft / k.powf(1.2);
        let sigma_w = 0.1 * severity.wind_at_20ft_mps();
        let sigma_uv = sigma_w / k.powf(0.4);
        Self {
            length_u_m: l_uv_ft / FT_PER_M,
            length_v_m: l_uv_ft / FT_PER_M,
            length_w_m: h_ft / FT_PER_M,
            sigma_u_mps: sigma_uv,
            sigma_v_mps: sigma_uv,
            sigma_w_mps: sigma_w,
        }
    }
}

/// A stationary linear filter driven by white noise, discretised exactly:
/// `x⁺ = Φ x + G n`, `G Gᵀ = Σ − Φ Σ Φᵀ`, with Σ the stationary covariance.
#[derive(Debug, Clone)]
struct ShapingFilter {
    phi: DMatrix<f64>,
    noise_gain: DMatrix<f64>,
    output: DVector<f64>,
    state: DVector<f64>,
}

impl ShapingFilter {
    /// `a`, `b` continuous dynamics with unit white noise, `c` output row scaled so the
    /// output has standard deviation `sigma`.
    fn new(
        a: DMatrix<f64>,
        b: DVector<f64>,
        c: DVector<f64>,
        sigma: f64,
        dt: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, VehicleError> {
        let n = a.nrows();
        let q = &b * b.transpose();
        let cov =
            lyapunov_continuous(&a, &q).map_err(|e| VehicleError::Turbulence(e.to_string()))?;
        let out_var = (c.transpose() * &cov * &c)[(0, 0)];
        if out_var <= 0.0 || !out_var.is_finite() {
            return Err(VehicleError::Turbulence("degenerate shaping filter".into()));
        }
        let output = c * (sigma / out_var.sqrt());
        let phi = (a * dt).exp();
        let qd = &cov - &phi * &cov * phi.transpose();
        let qd = (&qd + qd.transpose()) * 0.5;
        let eig = qd.symmetric_eigen();
        let sqrt_vals = DMatrix::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()));
        let noise_gain = &eig.eigenvectors * sqrt_vals;
        // Start in the stationary distribution so statistics hold from t = 0.
        let eig0 = cov.symmetric_eigen();
        let s0 = &eig0.eigenvectors
            * DMatrix::from_diagonal(&eig0.eigenvalues.map(|v| v.max(0.0).sqrt()));
        let draw = DVector::from_fn(n, |_, _| std_normal(rng));
        let state = s0 * draw;
        Ok(Self {
            phi,
            noise_gain,
            output,
            state,
        })
    }

    fn value(&self) -> f64 {
        self.output.dot(&self.state)
    }

    fn step(&mut self, rng: &mut ChaCha8Rng) {
        let n = self.state.len();
        let draw = DVector::from_fn(n, |_, _| std_normal(rng));
        self.state = &self.phi * &self.state + &self.noise_gain * draw;
    }
}

/// Dryden turbulence velocities in the wind axes (u along the mean wind, v lateral,
/// w vertical), rotated into the world frame.
#[derive(Debug, Clone)]
pub struct DrydenTurbulence {
    u: ShapingFilter,
    v: ShapingFilter,
    w: ShapingFilter,
    along: Vector3<f64>,
    lateral: Vector3<f64>,
    rng: ChaCha8Rng,
    pub scales: DrydenScales,
    pub airspeed_mps: f64,
}

impl DrydenTurbulence {
    /// `airspeed_mps` is the frozen-turbulence speed V of the Dryden filters;
    /// `mean_wind_world_mps` sets the along-wind direction (world x when calm).
    pub fn new(
        severity: TurbulenceSeverity,
        altitude_m: f64,
        airspeed_mps: f64,
        mean_wind_world_mps: Vector3<f64>,
        dt_s: f64,
        mut rng: ChaCha8Rng,
    ) -> Result<Self, VehicleError> {
        if !(airspeed_mps > 0.0 && airspeed_mps.is_finite()) {
            return Err(VehicleError::Turbulence(format!(
                "frozen-turbulence airspeed must be positive, got {airspeed_mps}"
            )));
        }
        let scales = DrydenScales::low_altitude(severity, altitude_m);
        let first_order = |length_m: f64, sigma: f64, rng: &mut ChaCha8Rng| {
            let t = length_m / airspeed_mps;
            ShapingFilter::new(
                DMatrix::from_element(1, 1, -1.0 / t),
                DVector::from_element(1, 1.0),
                DVector::from_element(1, 1.0),
                sigma,
                dt_s,
                rng,
            )
        };
        // (1 + √3 T s)/(1 + T s)² in controllable canonical form.
        let second_order = |length_m: f64, sigma: f64, rng: &mut ChaCha8Rng| {
            let t = length_m / airspeed_mps;
            ShapingFilter::new(
                DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0 / (t * t), -2.0 / t]),
                DVector::from_column_slice(&[0.0, 1.0]),
                DVector::from_column_slice(&[1.0 / (t * t), 3f64.sqrt() / t]),
                sigma,
                dt_s,
                rng,
            )
        };
        let u = first_order(scales.length_u_m, scales.sigma_u_mps, &mut rng)?;
        let v = second_order(scales.length_v_m, scales.sigma_v_mps, &mut rng)?;
        let w = second_order(scales.length_w_m, scales.sigma_w_mps, &mut rng)?;
        let horizontal = Vector3::new(mean_wind_world_mps.x, mean_wind_world_mps.y, 0.0);
        let along = if horizontal.norm() > 0.1 {
            horizontal.normalize()
        } else {
            Vector3::x()
        };
        let lateral = Vector3::z().cross(&along);
        Ok(Self {
            u,
            v,
            w,
            along,
            lateral,
            rng,
            scales,
            airspeed_mps,
        })
    }

    /// Current gust velocity in the world frame.
    pub fn gust_world_mps(&self) -> Vector3<f64> {
        self.along * self.u.value() + self.lateral * self.v.value() + Vector3::z() * self.w.value()
    }

    /// Advances the gust by one step of the `dt_s` given at construction.
    pub fn step(&mut self) {
        self.u.step(&mut self.rng);
        self.v.step(&mut self.rng);
        self.w.step(&mut self.rng);
    }
}

/// A first-order Gauss–Markov acceleration disturbance per world axis, exactly
/// discretised: `x⁺ = e^{−dt/τ} x + σ √(1 − e^{−2dt/τ}) n`.
#[derive(Debug, Clone)]
pub struct GaussMarkovAccel {
    decay: f64,
    noise: f64,
    value: Vector3<f64>,
    rng: ChaCha8Rng,
}

impl GaussMarkovAccel {
    pub fn new(sigma_mps2: f64, correlation_time_s: f64, dt_s: f64, mut rng: ChaCha8Rng) -> Self {
        let decay = (-dt_s / correlation_time_s).exp();
        let noise = sigma_mps2 * (1.0 - decay * decay).sqrt();
        let value = Vector3::from_fn(|_, _| sigma_mps2 * std_normal(&mut rng));
        Self {
            decay,
            noise,
            value,
            rng,
        }
    }

    pub fn value_mps2(&self) -> Vector3<f64> {
        self.value
    }

    pub fn step(&mut self) {
        let n = Vector3::from_fn(|_, _| std_normal(&mut self.rng));
        self.value = self.value * self.decay + n * self.noise;
    }
}

/// Zero-mean Gaussian noise with a fixed standard deviation per axis.
#[derive(Debug, Clone)]
pub struct GaussianNoise {
    sigma: f64,
    rng: ChaCha8Rng,
}

impl GaussianNoise {
    pub fn new(sigma: f64, rng: ChaCha8Rng) -> Self {
        Self { sigma, rng }
    }

    pub fn sample3(&mut self) -> Vector3<f64> {
        if self.sigma == 0.0 {
            return Vector3::zeros();
        }
        Vector3::from_fn(|_, _| self.sigma * std_normal(&mut self.rng))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_turbulence_at_10_m_matches_the_standard() {
        let s = DrydenScales::low_altitude(TurbulenceSeverity::Light, 10.0);
        // σ_w = 0.1 × 15 kt = 0.772 m/s; h = 32.8 ft.
        assert!((s.sigma_w_mps - 0.7717).abs() < 1e-3);
        assert!(
            (s.sigma_u_mps / s.sigma_w_mps
                - 1.0 / (0.177 + 0.000823 * (10.0 / 0.3048f64)).powf(0.4))
            .abs()
                < 1e-9
        );
        assert!((1.4..1.6).contains(&s.sigma_u_mps), "{}", s.sigma_u_mps);
        assert!((s.length_w_m - 10.0).abs() < 1e-9);
    }

    fn sample_std(values: &[f64]) -> f64 {
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64).sqrt()
    }

    #[test]
    fn simulated_gusts_have_the_specified_intensity() {
        // Long record (many correlation times) at a coarse step: both filters must
        // reproduce σ whatever the step, since they are discretised exactly.
        let dt = 0.05;
        let mut t = DrydenTurbulence::new(
            TurbulenceSeverity::Moderate,
            20.0,
            15.0,
            Vector3::new(0.0, 3.0, 0.0),
            dt,
            seeded_rng(11, 0),
        )
        .unwrap();
        let (mut along, mut vertical) = (Vec::new(), Vec::new());
        for _ in 0..400_000 {
            t.step();
            let g = t.gust_world_mps();
            along.push(g.y);
            vertical.push(g.z);
        }
        let su = sample_std(&along);
        let sw = sample_std(&vertical);
        assert!(
            (su / t.scales.sigma_u_mps - 1.0).abs() < 0.1,
            "σu {su} vs {}",
            t.scales.sigma_u_mps
        );
        assert!(
            (sw / t.scales.sigma_w_mps - 1.0).abs() < 0.1,
            "σw {sw} vs {}",
            t.scales.sigma_w_mps
        );
    }

    #[test]
    fn same_seed_same_path_different_seed_different_path() {
        let make = |seed| {
            let mut g = GaussMarkovAccel::new(0.5, 1.0, 0.01, seeded_rng(seed, 3));
            (0..100)
                .map(|_| {
                    g.step();
                    g.value_mps2().x
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(make(5), make(5));
        assert_ne!(make(5), make(6));
    }

    #[test]
    fn gauss_markov_has_its_variance() {
        let mut g = GaussMarkovAccel::new(0.3, 0.5, 0.01, seeded_rng(1, 1));
        let xs: Vec<f64> = (0..300_000)
            .map(|_| {
                g.step();
                g.value_mps2().z
            })
            .collect();
        let s = sample_std(&xs);
        assert!((s / 0.3 - 1.0).abs() < 0.05, "{s}");
    }
}
