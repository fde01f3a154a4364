//! Where a UAV's energy goes (§3.2.3): rotor shaft power from the motor model
//! (aerodynamic drag torque × speed, Q = C ω² per rotor, so P = C ω³), the losses of
//! the motors and their controllers, the avionics, and the radio per message sent and
//! received. Pure: the engine feeds rotor speeds and message counts in.

use crate::params::{Preset, VehicleParams};

/// Electrical constants of one vehicle class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyParams {
    /// Motor efficiency (shaft power / electrical power into the motor).
    pub motor_efficiency: f64,
    /// ESC efficiency.
    pub esc_efficiency: f64,
    /// Flight controller, sensors, receivers, companion computer (W).
    pub avionics_power_w: f64,
    /// Radio energy per transmitted message (J).
    pub radio_tx_j_per_message: f64,
    /// Radio energy per received message (J).
    pub radio_rx_j_per_message: f64,
    /// What each byte more or less than [`MESSAGE_BYTES`] costs to send and to
    /// receive (J): a law's own message is charged its real size.
    pub radio_tx_j_per_byte: f64,
    pub radio_rx_j_per_byte: f64,
    /// Usable battery energy (Wh), for the state of charge.
    pub battery_capacity_wh: f64,
    /// Published hover (or endurance) power of the class, for the check (W).
    pub published_hover_power_w: f64,
}

/// Where a constant of [`EnergyParams`] comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnergySource {
    pub field: &'static str,
    pub unit: &'static str,
    pub source: &'static str,
}

/// Bytes of one state message on the air (docs/wire.md layout; the radio figures
/// are per message of this size).
pub const MESSAGE_BYTES: f64 = 214.0;

/// Feeney & Nilsson (IEEE INFOCOM 2001), 802.11 broadcast: E = m · bytes + b, with
/// m = 1.9 µJ/byte, b = 266 µJ to send; m = 0.50 µJ/byte, b = 56 µJ to receive.
const FEENEY_TX_J: f64 = 1.9e-6 * MESSAGE_BYTES + 266e-6;
const FEENEY_RX_J: f64 = 0.5e-6 * MESSAGE_BYTES + 56e-6;
const FEENEY_TX_J_PER_BYTE: f64 = 1.9e-6;
const FEENEY_RX_J_PER_BYTE: f64 = 0.5e-6;

const IRIS_ENERGY_SOURCES: &[EnergySource] = &[
    EnergySource { field: "motor_efficiency", unit: "-", source: "estimate: small outrunner (T-Motor/3DR 880 kV class) near hover load, 0.80" },
    EnergySource { field: "esc_efficiency", unit: "-", source: "estimate: 20 A-class ESC, 0.95" },
    EnergySource { field: "avionics_power_w", unit: "W", source: "Pixhawk 1 ≈ 2.5 W + GPS 0.5 W + 915 MHz telemetry 1 W + RC receiver 0.5 W + margin: 5 W" },
    EnergySource { field: "radio_tx_j_per_message", unit: "J", source: "Feeney & Nilsson 2001, 802.11 broadcast send: 1.9 µJ/byte × 214 B + 266 µJ" },
    EnergySource { field: "radio_rx_j_per_message", unit: "J", source: "Feeney & Nilsson 2001, broadcast receive: 0.50 µJ/byte × 214 B + 56 µJ" },
    EnergySource { field: "radio_tx_j_per_byte", unit: "J", source: "Feeney & Nilsson 2001, 802.11 broadcast send: 1.9 µJ/byte" },
    EnergySource { field: "radio_rx_j_per_byte", unit: "J", source: "Feeney & Nilsson 2001, broadcast receive: 0.50 µJ/byte" },
    EnergySource { field: "battery_capacity_wh", unit: "Wh", source: "3DR Iris+ 3S 5100 mAh × 11.1 V = 56.6 Wh, 80 % usable" },
    EnergySource { field: "published_hover_power_w", unit: "W", source: "3DR Iris+ flight time 16–22 min on 56.6 Wh: 154–212 W; midpoint 183 W" },
];

const M300_ENERGY_SOURCES: &[EnergySource] = &[
    EnergySource { field: "motor_efficiency", unit: "-", source: "estimate: large low-kV motors (6010-class) near hover load, 0.88" },
    EnergySource { field: "esc_efficiency", unit: "-", source: "estimate: FOC ESC, 0.97" },
    EnergySource { field: "avionics_power_w", unit: "W", source: "estimate: flight controller, dual IMU/GNSS, OcuSync/1.4 GHz link, vision and ToF sensing: 20 W" },
    EnergySource { field: "radio_tx_j_per_message", unit: "J", source: "Feeney & Nilsson 2001 (as iris): the paper's 1.4 GHz 20 MHz link is of the same order per small message" },
    EnergySource { field: "radio_rx_j_per_message", unit: "J", source: "Feeney & Nilsson 2001 (as iris)" },
    EnergySource { field: "radio_tx_j_per_byte", unit: "J", source: "Feeney & Nilsson 2001 (as iris): 1.9 µJ/byte" },
    EnergySource { field: "radio_rx_j_per_byte", unit: "J", source: "Feeney & Nilsson 2001 (as iris): 0.50 µJ/byte" },
    EnergySource { field: "battery_capacity_wh", unit: "Wh", source: "DJI M300 RTK: 2 × TB60 274 Wh = 548 Wh, 90 % usable" },
    EnergySource { field: "published_hover_power_w", unit: "W", source: "DJI M300 RTK specifications: 55 min maximum flight time (no payload) on 548 Wh: 598 W" },
];

const CRAZYFLIE_ENERGY_SOURCES: &[EnergySource] = &[
    EnergySource { field: "motor_efficiency", unit: "-", source: "estimate: 7×16 mm brushed coreless motors near hover load, 0.50" },
    EnergySource { field: "esc_efficiency", unit: "-", source: "estimate: MOSFET PWM driver, 0.95" },
    EnergySource { field: "avionics_power_w", unit: "W", source: "estimate: STM32F405 + nRF51822 + IMU and barometer ≈ 0.3 W (Bitcraze: ≈ 100 mA at 3.7 V with motors off is the upper end)" },
    EnergySource { field: "radio_tx_j_per_message", unit: "J", source: "estimate: nRF51 at 2 Mbit/s, 214 B in 7 packets ≈ 1.8 ms with ramp-ups at 8 mA × 3 V = 43 µJ" },
    EnergySource { field: "radio_rx_j_per_message", unit: "J", source: "estimate: nRF51 receive 9.7 mA × 3 V over the same 1.8 ms = 52 µJ" },
    EnergySource { field: "radio_tx_j_per_byte", unit: "J", source: "estimate: time on air scales with the bytes, 43 µJ / 214 B" },
    EnergySource { field: "radio_rx_j_per_byte", unit: "J", source: "estimate: time on air scales with the bytes, 52 µJ / 214 B" },
    EnergySource { field: "battery_capacity_wh", unit: "Wh", source: "Crazyflie 2.1 stock LiPo 250 mAh × 3.7 V = 0.925 Wh, 90 % usable" },
    EnergySource { field: "published_hover_power_w", unit: "W", source: "Bitcraze Crazyflie 2.1: flight time 7 min on 0.925 Wh: 7.9 W" },
];

impl EnergyParams {
    pub fn for_preset(preset: Preset) -> Self {
        match preset {
            Preset::Iris => Self {
                motor_efficiency: 0.80,
                esc_efficiency: 0.95,
                avionics_power_w: 5.0,
                radio_tx_j_per_message: FEENEY_TX_J,
                radio_rx_j_per_message: FEENEY_RX_J,
                radio_tx_j_per_byte: FEENEY_TX_J_PER_BYTE,
                radio_rx_j_per_byte: FEENEY_RX_J_PER_BYTE,
                battery_capacity_wh: 56.6 * 0.8,
                published_hover_power_w: 183.0,
            },
            Preset::M300 => Self {
                motor_efficiency: 0.88,
                esc_efficiency: 0.97,
                avionics_power_w: 20.0,
                radio_tx_j_per_message: FEENEY_TX_J,
                radio_rx_j_per_message: FEENEY_RX_J,
                radio_tx_j_per_byte: FEENEY_TX_J_PER_BYTE,
                radio_rx_j_per_byte: FEENEY_RX_J_PER_BYTE,
                battery_capacity_wh: 548.0 * 0.9,
                published_hover_power_w: 598.0,
            },
            Preset::Crazyflie => Self {
                motor_efficiency: 0.50,
                esc_efficiency: 0.95,
                avionics_power_w: 0.3,
                radio_tx_j_per_message: 43e-6,
                radio_rx_j_per_message: 52e-6,
                radio_tx_j_per_byte: 43e-6 / MESSAGE_BYTES,
                radio_rx_j_per_byte: 52e-6 / MESSAGE_BYTES,
                battery_capacity_wh: 0.925 * 0.9,
                published_hover_power_w: 7.9,
            },
        }
    }

    pub fn sources(preset: Preset) -> &'static [EnergySource] {
        match preset {
            Preset::Iris => IRIS_ENERGY_SOURCES,
            Preset::M300 => M300_ENERGY_SOURCES,
            Preset::Crazyflie => CRAZYFLIE_ENERGY_SOURCES,
        }
    }

    /// Electrical power drawn to hover `vehicle` (rotors at the hover speed).
    pub fn hover_power_w(&self, vehicle: &VehicleParams, gravity_mps2: f64) -> f64 {
        let w = vehicle.hover_rotor_speed_radps(gravity_mps2);
        4.0 * vehicle.torque_coeff_nm_per_radps2 * w.powi(3)
            / (self.motor_efficiency * self.esc_efficiency)
            + self.avionics_power_w
    }
}

/// Cumulative energy of one UAV, by part (J).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyMeter {
    /// Σ C ω³ dt over the rotors: what the propellers take.
    pub rotor_shaft_j: f64,
    /// Motor and ESC losses on top of it.
    pub drive_loss_j: f64,
    pub avionics_j: f64,
    pub radio_tx_j: f64,
    pub radio_rx_j: f64,
}

impl EnergyMeter {
    pub fn total_j(&self) -> f64 {
        self.rotor_shaft_j + self.drive_loss_j + self.avionics_j + self.radio_tx_j + self.radio_rx_j
    }

    /// Adds `dt_s` of flight with these rotor speeds.
    pub fn add_flight(
        &mut self,
        p: &EnergyParams,
        torque_coeff_nm_per_radps2: f64,
        rotor_speeds_radps: &[f64; 4],
        dt_s: f64,
    ) {
        let shaft_w: f64 = rotor_speeds_radps
            .iter()
            .map(|w| torque_coeff_nm_per_radps2 * w.abs().powi(3))
            .sum();
        let electrical_w = shaft_w / (p.motor_efficiency * p.esc_efficiency);
        self.rotor_shaft_j += shaft_w * dt_s;
        self.drive_loss_j += (electrical_w - shaft_w) * dt_s;
        self.avionics_j += p.avionics_power_w * dt_s;
    }

    pub fn add_messages(&mut self, p: &EnergyParams, sent: u64, received: u64) {
        self.radio_tx_j += p.radio_tx_j_per_message * sent as f64;
        self.radio_rx_j += p.radio_rx_j_per_message * received as f64;
    }

    /// One message of `bytes` on the air sent: the per-message figure, moved by
    /// the per-byte one for a size other than [`MESSAGE_BYTES`].
    pub fn add_sent(&mut self, p: &EnergyParams, bytes: usize) {
        self.radio_tx_j +=
            p.radio_tx_j_per_message + p.radio_tx_j_per_byte * (bytes as f64 - MESSAGE_BYTES);
    }

    /// One message of `bytes` received.
    pub fn add_received(&mut self, p: &EnergyParams, bytes: usize) {
        self.radio_rx_j +=
            p.radio_rx_j_per_message + p.radio_rx_j_per_byte * (bytes as f64 - MESSAGE_BYTES);
    }

    /// Remaining battery fraction after this much energy.
    pub fn state_of_charge(&self, p: &EnergyParams) -> f64 {
        (1.0 - self.total_j() / (p.battery_capacity_wh * 3600.0)).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_math::STANDARD_GRAVITY_MPS2;

    /// Each preset's model hover power against the published figure of its class.
    #[test]
    fn hover_power_matches_the_published_figure_of_each_class() {
        for preset in Preset::ALL {
            let e = EnergyParams::for_preset(preset);
            let p = e.hover_power_w(&preset.params(), STANDARD_GRAVITY_MPS2);
            let ratio = p / e.published_hover_power_w;
            assert!(
                (0.8..1.25).contains(&ratio),
                "{preset:?}: {p:.0} W vs {} W",
                e.published_hover_power_w
            );
        }
    }

    #[test]
    fn the_meter_adds_up_its_parts() {
        let e = EnergyParams::for_preset(Preset::Iris);
        let v = Preset::Iris.params();
        let mut m = EnergyMeter::default();
        let w = v.hover_rotor_speed_radps(STANDARD_GRAVITY_MPS2);
        for _ in 0..1000 {
            m.add_flight(&e, v.torque_coeff_nm_per_radps2, &[w; 4], 0.001);
        }
        m.add_messages(&e, 10, 20);
        // One second of hover: the hover power in joules, plus the radio.
        let radio = 10.0 * e.radio_tx_j_per_message + 20.0 * e.radio_rx_j_per_message;
        let hover = e.hover_power_w(&v, STANDARD_GRAVITY_MPS2);
        assert!((m.total_j() - hover - radio).abs() < 1e-9 * hover);
        assert!((m.radio_tx_j - 10.0 * FEENEY_TX_J).abs() < 1e-15);
        assert!(m.state_of_charge(&e) < 1.0 && m.state_of_charge(&e) > 0.99);
    }
}
