//! `skein vehicles`: the presets with every constant, its unit and its source.

use anyhow::Result;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Print the presets as JSON (what `skein.vehicles()` returns in Python).
    #[arg(long)]
    pub json: bool,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        if self.json {
            skein_io::say!("{}", serde_json::to_string_pretty(&preset_tables())?);
        } else {
            vehicles();
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// What a preset can give in hover (`skein_vehicle::envelope`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct EnvelopeRow {
    pub max_thrust_n: f64,
    pub thrust_to_weight: f64,
    pub max_tilt_deg: f64,
    pub max_horizontal_force_n: f64,
    pub max_horizontal_accel_mps2: f64,
    pub max_airspeed_mps: f64,
}

/// One constant of a preset: its value as printed, its unit and its source.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Constant {
    pub field: &'static str,
    /// The number (None for a name, such as the frame).
    pub value: Option<f64>,
    /// As `skein vehicles` prints it.
    pub text: String,
    pub unit: &'static str,
    pub source: &'static str,
}

/// A preset as `skein vehicles` prints it (and `skein.vehicles()` returns it).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PresetTable {
    pub name: &'static str,
    pub description: &'static str,
    pub reference: &'static str,
    pub constants: Vec<Constant>,
    /// The energy model's constants (docs/energy.md).
    pub energy: Vec<Constant>,
    pub model_hover_power_w: f64,
    pub rotor_shaft_hover_power_w: f64,
    pub published_hover_power_w: f64,
    /// The force limits in hover: what a scenario may ask (docs/robustness.md).
    pub envelope: EnvelopeRow,
}

/// Every preset with its constants.
pub fn preset_tables() -> Vec<PresetTable> {
    skein_vehicle::Preset::ALL
        .iter()
        .map(|&p| preset_table(p))
        .collect()
}

/// The value named `field` in a preset's (name, value) list.
fn lookup(values: &[(&str, f64)], field: &str) -> Option<f64> {
    values.iter().find(|(n, _)| *n == field).map(|(_, v)| *v)
}

fn preset_table(preset: skein_vehicle::Preset) -> PresetTable {
    let params = preset.params();
    let values = params.numeric_fields();
    let constants = preset
        .sources()
        .iter()
        .map(|src| {
            let value = lookup(&values, src.field);
            let text = match src.field {
                "frame" => params.frame.name().to_string(),
                "airmode" => params.airmode.name().to_string(),
                _ => value.map_or_else(String::new, |v| format!("{v}")),
            };
            Constant {
                field: src.field,
                value: if matches!(src.field, "frame" | "airmode") {
                    None
                } else {
                    value
                },
                text,
                unit: src.unit,
                source: src.source,
            }
        })
        .collect();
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
    let energy = skein_vehicle::energy::EnergyParams::sources(preset)
        .iter()
        .map(|src| {
            let value = lookup(&values, src.field);
            Constant {
                field: src.field,
                value,
                text: value.map_or_else(String::new, |v| {
                    format!("{v:.6}")
                        .trim_end_matches('0')
                        .trim_end_matches('.')
                        .to_string()
                }),
                unit: src.unit,
                source: src.source,
            }
        })
        .collect();
    let g = skein_math::STANDARD_GRAVITY_MPS2;
    PresetTable {
        name: preset.name(),
        description: preset.description(),
        reference: preset.reference(),
        constants,
        energy,
        model_hover_power_w: e.hover_power_w(&params, g),
        rotor_shaft_hover_power_w: 4.0
            * params.torque_coeff_nm_per_radps2
            * params.hover_rotor_speed_radps(g).powi(3),
        published_hover_power_w: e.published_hover_power_w,
        envelope: {
            let env = params.envelope(g);
            EnvelopeRow {
                max_thrust_n: env.max_thrust_n,
                thrust_to_weight: env.max_thrust_n / env.weight_n,
                max_tilt_deg: env.max_tilt_deg,
                max_horizontal_force_n: env.max_horizontal_force_n,
                max_horizontal_accel_mps2: env.max_horizontal_accel_mps2,
                max_airspeed_mps: env.max_airspeed_mps,
            }
        },
    }
}

/// Prints every preset (what docs/vehicles.md is generated from).
pub fn vehicles() {
    for t in preset_tables() {
        skein_io::say!("{} — {}", t.name, t.description);
        skein_io::say!("  reference: {}", t.reference);
        for c in &t.constants {
            skein_io::say!(
                "  {:<28} {:>12} {:<13} {}",
                c.field,
                c.text,
                c.unit,
                c.source
            );
        }
        skein_io::say!("  energy (docs/energy.md):");
        for c in &t.energy {
            skein_io::say!(
                "  {:<28} {:>12} {:<13} {}",
                c.field,
                c.text,
                c.unit,
                c.source
            );
        }
        skein_io::say!(
            "  model hover power: {:.0} W electrical ({:.0} W at the rotor shafts); published for the class: {:.0} W",
            t.model_hover_power_w, t.rotor_shaft_hover_power_w, t.published_hover_power_w
        );
        let env = &t.envelope;
        skein_io::say!(
            "  envelope: thrust {:.2} N (T/W {:.2}); at the {:.0}° tilt limit {:.3} N horizontal ({:.2} m/s²), a level airspeed of {:.1} m/s against the drag",
            env.max_thrust_n,
            env.thrust_to_weight,
            env.max_tilt_deg,
            env.max_horizontal_force_n,
            env.max_horizontal_accel_mps2,
            env.max_airspeed_mps
        );
        skein_io::say!();
    }
}
