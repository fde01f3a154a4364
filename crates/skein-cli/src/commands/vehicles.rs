//! `skein vehicles`: the presets with every constant, its unit and its source.

use anyhow::Result;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        vehicles();
        Ok(ExitCode::SUCCESS)
    }
}

/// Prints every preset (what docs/vehicles.md is generated from).
pub fn vehicles() {
    for preset in skein_vehicle::Preset::ALL {
        let params = preset.params();
        println!("{} — {}", preset.name(), preset.description());
        println!("  reference: {}", preset.reference());
        let values = params.numeric_fields();
        for src in preset.sources() {
            let value = if src.field == "frame" {
                params.frame.name().to_string()
            } else {
                values
                    .iter()
                    .find(|(n, _)| *n == src.field)
                    .map_or_else(String::new, |(_, v)| format!("{v}"))
            };
            println!(
                "  {:<28} {:>12} {:<13} {}",
                src.field, value, src.unit, src.source
            );
        }
        let e = skein_vehicle::energy::EnergyParams::for_preset(preset);
        let values = [
            ("motor_efficiency", e.motor_efficiency),
            ("esc_efficiency", e.esc_efficiency),
            ("avionics_power_w", e.avionics_power_w),
            ("radio_tx_j_per_message", e.radio_tx_j_per_message),
            ("radio_rx_j_per_message", e.radio_rx_j_per_message),
            ("battery_capacity_wh", e.battery_capacity_wh),
            ("published_hover_power_w", e.published_hover_power_w),
        ];
        println!("  energy (docs/energy.md):");
        for src in skein_vehicle::energy::EnergyParams::sources(preset) {
            let value =
                values
                    .iter()
                    .find(|(n, _)| *n == src.field)
                    .map_or_else(String::new, |(_, v)| {
                        format!("{v:.6}")
                            .trim_end_matches('0')
                            .trim_end_matches('.')
                            .to_string()
                    });
            println!(
                "  {:<28} {:>12} {:<13} {}",
                src.field, value, src.unit, src.source
            );
        }
        let g = skein_math::STANDARD_GRAVITY_MPS2;
        println!(
            "  model hover power: {:.0} W electrical ({:.0} W at the rotor shafts); published for the class: {:.0} W",
            e.hover_power_w(&params, g),
            4.0 * params.torque_coeff_nm_per_radps2 * params.hover_rotor_speed_radps(g).powi(3),
            e.published_hover_power_w
        );
        println!();
    }
}
