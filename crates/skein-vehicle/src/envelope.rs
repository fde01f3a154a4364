//! What a vehicle can give: the rotors' thrust and, within the inner loop's tilt
//! limit, the horizontal force left over from carrying a vertical load. Used to
//! refuse a scenario that asks more of its vehicle than it has (skein-sim's
//! `scenario::envelope`) and printed by `skein vehicles`.
//!
//! With all four rotors at `rotor_speed_max_radps` the thrust is
//! T_max = 4 b ω_max². Carrying a vertical load T_z, the thrust vector may lean
//! until it meets either limit: `F_h = min(T_z tan θ_max, √(T_max² − T_z²))`.
//! Against the drag of Eq 2 (K1 along x) that force holds a level airspeed
//! `F_h / K1`.

use crate::VehicleParams;

/// A vehicle's force limits in hover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// All four rotors at `rotor_speed_max_radps` (N).
    pub max_thrust_n: f64,
    /// m g (N).
    pub weight_n: f64,
    pub max_tilt_deg: f64,
    /// The horizontal force in hover (N).
    pub max_horizontal_force_n: f64,
    /// The same over the mass (m/s²).
    pub max_horizontal_accel_mps2: f64,
    /// The steady level airspeed that force holds against the drag (m/s).
    pub max_airspeed_mps: f64,
}

impl VehicleParams {
    /// All four rotors at their top speed (N).
    pub fn max_thrust_n(&self) -> f64 {
        4.0 * self.thrust_coeff_n_per_radps2
            * self.rotor_speed_max_radps
            * self.rotor_speed_max_radps
    }

    /// The horizontal force left while the thrust carries `vertical_n` (N): zero
    /// when the rotors cannot carry it at all.
    pub fn available_horizontal_force_n(&self, vertical_n: f64) -> f64 {
        let t_max = self.max_thrust_n();
        if vertical_n >= t_max {
            return 0.0;
        }
        let by_tilt = vertical_n.max(0.0) * self.max_tilt_deg.to_radians().tan();
        by_tilt.min((t_max * t_max - vertical_n * vertical_n).sqrt())
    }

    /// The force limits while hovering under `gravity_mps2`.
    pub fn envelope(&self, gravity_mps2: f64) -> Envelope {
        let weight_n = self.mass_kg * gravity_mps2;
        let max_horizontal_force_n = self.available_horizontal_force_n(weight_n);
        Envelope {
            max_thrust_n: self.max_thrust_n(),
            weight_n,
            max_tilt_deg: self.max_tilt_deg,
            max_horizontal_force_n,
            max_horizontal_accel_mps2: max_horizontal_force_n / self.mass_kg,
            max_airspeed_mps: max_horizontal_force_n / self.k1_n_s_per_m.max(self.k2_n_s_per_m),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::Preset;

    #[test]
    fn the_tilt_limit_binds_on_every_preset_and_the_numbers_are_the_force_balance() {
        for preset in Preset::ALL {
            let p = preset.params();
            let e = p.envelope(9.80665);
            let by_tilt = p.mass_kg * 9.80665 * p.max_tilt_deg.to_radians().tan();
            assert!(
                (e.max_horizontal_force_n - by_tilt).abs() < 1e-12 * by_tilt,
                "{preset:?}"
            );
            assert!(e.max_thrust_n > e.weight_n / p.max_tilt_deg.to_radians().cos());
            assert!((e.max_airspeed_mps * p.k1_n_s_per_m - by_tilt).abs() < 1e-9);
        }
        let iris = Preset::Iris.params().envelope(9.80665);
        // 4 × 5.84e-6 × 1100² = 28.27 N; 1.52 kg × g × tan 35° / 0.26 = 40.1 m/s.
        assert!((iris.max_thrust_n - 28.2656).abs() < 1e-3, "{iris:?}");
        assert!((iris.max_airspeed_mps - 40.14).abs() < 0.01, "{iris:?}");
    }

    #[test]
    fn a_load_the_rotors_barely_carry_leaves_the_thrust_circle_binding() {
        let p = Preset::Iris.params();
        let t_max = p.max_thrust_n();
        let tz = 0.95 * t_max;
        let f = p.available_horizontal_force_n(tz);
        assert!((f - (t_max * t_max - tz * tz).sqrt()).abs() < 1e-12);
        assert_eq!(p.available_horizontal_force_n(t_max), 0.0);
        assert_eq!(p.available_horizontal_force_n(2.0 * t_max), 0.0);
    }
}
