//! The parameter protocol of a simulated vehicle: the PX4 parameters its
//! autopilot honours ([`AutopilotParams`]), all REAL32 as in PX4. Reading one
//! reads the vehicle's setting; setting one changes how the vehicle flies.

use mavlink::dialects::common::{MavParamType, PARAM_VALUE_DATA};
use mavlink::types::CharArray;
use skein_sim::AutopilotParams;

type Get = fn(&AutopilotParams) -> f64;
type Set = fn(&mut AutopilotParams, f64);

/// Name, getter, setter, in PX4's alphabetical order.
pub const PARAMS: [(&str, Get, Set); 14] = [
    (
        "COM_DISARM_LAND",
        |p| p.disarm_after_land_s,
        |p, v| p.disarm_after_land_s = v,
    ),
    (
        "COM_DISARM_PRFLT",
        |p| p.disarm_preflight_s,
        |p, v| p.disarm_preflight_s = v,
    ),
    (
        "COM_OF_LOSS_T",
        |p| p.offboard_loss_timeout_s,
        |p, v| p.offboard_loss_timeout_s = v,
    ),
    (
        "MIS_TAKEOFF_ALT",
        |p| p.takeoff_altitude_m,
        |p, v| p.takeoff_altitude_m = v,
    ),
    (
        "MPC_LAND_ALT1",
        |p| p.land_fast_above_m,
        |p, v| p.land_fast_above_m = v,
    ),
    (
        "MPC_LAND_ALT2",
        |p| p.land_slow_below_m,
        |p, v| p.land_slow_below_m = v,
    ),
    (
        "MPC_LAND_SPEED",
        |p| p.land_speed_mps,
        |p, v| p.land_speed_mps = v,
    ),
    (
        "MPC_TKO_SPEED",
        |p| p.takeoff_speed_mps,
        |p, v| p.takeoff_speed_mps = v,
    ),
    (
        "MPC_XY_CRUISE",
        |p| p.cruise_speed_mps,
        |p, v| p.cruise_speed_mps = v,
    ),
    (
        "MPC_XY_VEL_MAX",
        |p| p.max_horizontal_speed_mps,
        |p, v| p.max_horizontal_speed_mps = v,
    ),
    (
        "MPC_Z_VEL_MAX_DN",
        |p| p.max_descent_mps,
        |p, v| p.max_descent_mps = v,
    ),
    (
        "MPC_Z_VEL_MAX_UP",
        |p| p.max_climb_mps,
        |p, v| p.max_climb_mps = v,
    ),
    (
        "NAV_ACC_RAD",
        |p| p.acceptance_radius_m,
        |p, v| p.acceptance_radius_m = v,
    ),
    (
        "RTL_RETURN_ALT",
        |p| p.return_altitude_m,
        |p, v| p.return_altitude_m = v,
    ),
];

/// The index of parameter `name`.
pub fn index_of(name: &str) -> Option<usize> {
    PARAMS.iter().position(|(n, _, _)| *n == name)
}

/// PARAM_VALUE of parameter `index`.
pub fn value(params: &AutopilotParams, index: usize) -> Option<PARAM_VALUE_DATA> {
    let (name, get, _) = PARAMS.get(index)?;
    Some(PARAM_VALUE_DATA {
        param_value: get(params) as f32,
        param_count: PARAMS.len() as u16,
        param_index: index as u16,
        param_id: CharArray::from(*name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// `params` with parameter `index` set to `value`, or why not (the vehicle
/// refuses a speed that is not positive, or anything not finite).
pub fn set(params: &AutopilotParams, index: usize, value: f32) -> Result<AutopilotParams, String> {
    let (name, _, set) = PARAMS.get(index).ok_or("no such parameter")?;
    let mut p = *params;
    set(&mut p, value as f64);
    p.check()
        .map_err(|_| format!("{name} = {value}: out of range"))?;
    Ok(p)
}

/// A PARAM_* message's name field as text.
pub fn name_of(id: &CharArray<16>) -> String {
    id.to_str().unwrap_or("").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_reads_back_what_was_set_and_bad_values_are_refused() {
        let p = AutopilotParams::default();
        for (i, (name, get, _)) in PARAMS.iter().enumerate() {
            assert_eq!(index_of(name), Some(i));
            let v = value(&p, i).unwrap();
            assert_eq!(name_of(&v.param_id), *name);
            assert_eq!(v.param_value, get(&p) as f32);
            let changed = set(&p, i, 4.25).unwrap();
            assert_eq!(get(&changed), 4.25, "{name}");
            assert!(set(&p, i, f32::NAN).is_err(), "{name}");
        }
        assert!(set(&p, index_of("MPC_LAND_SPEED").unwrap(), 0.0).is_err());
        // PX4's names, sorted, no duplicates.
        let names: Vec<&str> = PARAMS.iter().map(|p| p.0).collect();
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(names, sorted);
        assert_eq!(value(&p, PARAMS.len()), None);
    }
}
