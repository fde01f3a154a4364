//! 01 — The paper's Fig 6 claim (roll/pitch settle within 3 s, yaw within 2 s) as a
//! library call on both presets, with the inner loop designed from the nominal
//! vehicle and flown on a true vehicle that may differ from it.

use skein_math::STANDARD_GRAVITY_MPS2 as G;
use skein_vehicle::inner::{attitude_step_response, ROLL_PITCH_STEP, YAW_STEP};
use skein_vehicle::Preset;

fn main() -> Result<(), skein_vehicle::VehicleError> {
    println!(
        "{:<6} {:<22} {:>16} {:>10} {:>12}",
        "preset", "true vehicle", "roll/pitch [s]", "overshoot", "yaw [s]"
    );
    for preset in Preset::ALL {
        let nominal = preset.params();
        let mut heavy = nominal.clone();
        heavy.mass_kg *= 1.1;
        heavy.ixx_kg_m2 *= 1.2;
        heavy.iyy_kg_m2 *= 1.2;
        for (label, truth) in [("nominal", &nominal), ("+10 % mass, +20 % I", &heavy)] {
            let rp = attitude_step_response(&nominal, truth, G, ROLL_PITCH_STEP, 1000, 500)?;
            let yaw = attitude_step_response(&nominal, truth, G, YAW_STEP, 1000, 500)?;
            let show = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{t:.3}"));
            println!(
                "{:<6} {:<22} {:>16} {:>9.1}% {:>12}",
                preset.name(),
                label,
                show(rp.settle_s),
                100.0 * rp.roll_overshoot,
                show(yaw.settle_s)
            );
        }
    }
    Ok(())
}
