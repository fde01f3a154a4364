//! The sections of a scenario file built into the typed scenario: avoidance,
//! attack, network (with its links and bursts) and vehicle.

use crate::IoError;
use nalgebra::Vector3;
use skein_avoid::{AvoidanceMethod, Obstacle, PlannerMode};
use skein_formation::agent::DenialEstimator;
use skein_formation::Graph;
use skein_net::{AttackModel, GilbertElliott, LinkModel};
use skein_sim::scenario::keys;
use skein_sim::{AttackSpec, AvoidanceSpec, FieldSpec, NetworkSpec, UavSpec};
use skein_vehicle::params::{Airmode, FrameLayout, NUMERIC_FIELDS};
use skein_vehicle::Preset;
use std::path::Path;

use super::raw::*;
use super::{invalid, v3};

pub(super) fn build_avoidance(raw: &RawScenario, path: &Path) -> Result<AvoidanceSpec, IoError> {
    let mut spec = AvoidanceSpec::default();
    if let Some(a) = &raw.avoidance {
        spec.declared = true;
        let c = &mut spec.config;
        c.method = AvoidanceMethod::parse(&a.method).ok_or_else(|| {
            invalid(
                path,
                keys::AVOIDANCE_METHOD,
                format!(
                    "unknown method {:?}: use none, apf, cbf or apf+cbf",
                    a.method
                ),
            )
        })?;
        for (slot, value) in [
            (&mut c.influence_range_m, a.influence_range_m),
            (&mut c.safety_distance_m, a.safety_distance_m),
            (&mut c.repulsion_gain, a.repulsion_gain),
            (&mut c.inter_uav_gain, a.inter_uav_gain),
            (&mut c.braking_accel_mps2, a.braking_accel_mps2),
            (&mut c.braking_gain_per_s, a.braking_gain_per_s),
            (&mut c.min_clearance_m, a.min_clearance_m),
            (&mut c.cbf_rate_per_s, a.cbf_rate_per_s),
            (&mut c.sensing_range_m, a.sensing_range_m),
            (&mut c.stall_time_s, a.stall_time_s),
            (&mut c.stall_speed_mps, a.stall_speed_mps),
            (&mut c.stall_distance_m, a.stall_distance_m),
            (&mut c.escape_accel_mps2, a.escape_accel_mps2),
            (&mut c.escape_timeout_s, a.escape_timeout_s),
            (&mut c.escape_progress_m, a.escape_progress_m),
            (&mut c.max_speed_near_mps, a.max_speed_near_mps),
            (&mut spec.reform_error_m, a.reform_error_m),
            (&mut spec.goal_tolerance_m, a.goal_tolerance_m),
        ] {
            if let Some(v) = value {
                *slot = v;
            }
        }
        if let Some(e) = a.escape {
            c.escape = e;
        }
        if let Some(mode) = &a.planner {
            c.planner = PlannerMode::parse(mode).ok_or_else(|| {
                invalid(
                    path,
                    keys::AVOIDANCE_PLANNER,
                    format!("unknown planner {mode:?}: use auto, roadmap or none"),
                )
            })?;
        }
    }
    for (i, o) in raw.obstacles.iter().enumerate() {
        spec.obstacles.push(build_obstacle(i, o, path)?);
    }
    if let Some(f) = &raw.field {
        spec.field = Some(FieldSpec {
            count: f.count,
            region_min_m: nalgebra::Vector2::from(f.region_min_m),
            region_max_m: nalgebra::Vector2::from(f.region_max_m),
            radius_min_m: f.radius_m[0],
            radius_max_m: f.radius_m[1],
            height_m: f.height_m,
            min_gap_m: f.min_gap_m,
            clear_radius_m: f.clear_radius_m.unwrap_or(1.0),
        });
    }
    Ok(spec)
}

/// Obstacle `i` of the file, checked: the fields its kind needs, none it does not.
fn build_obstacle(i: usize, o: &RawObstacle, path: &Path) -> Result<Obstacle, IoError> {
    let at = |f: &str| format!("obstacle[{i}].{f}");
    let need = |v: Option<f64>, f: &str| v.ok_or_else(|| invalid(path, &at(f), "is required"));
    let reject = |present: bool, f: &str, kind: &str| {
        if present {
            Err(invalid(path, &at(f), format!("does not apply to a {kind}")))
        } else {
            Ok(())
        }
    };
    let center = o.center_m.as_deref();
    // The centre of a column or a sphere: present, with `n` coordinates.
    let center_of = |n: usize, kind: &str, form: &str| match center {
        Some(c) if c.len() == n => Ok(c),
        Some(c) => Err(invalid(
            path,
            &at("center_m"),
            format!("a {kind}'s centre is {form}, got {} values", c.len()),
        )),
        None => Err(invalid(path, &at("center_m"), "is required")),
    };
    let obstacle = match o.kind {
        RawObstacleKind::Column => {
            reject(o.min_m.is_some(), "min_m", "column")?;
            reject(o.max_m.is_some(), "max_m", "column")?;
            let c = center_of(2, "column", "[x, y]")?;
            Obstacle::Column {
                center_m: nalgebra::Vector2::new(c[0], c[1]),
                radius_m: need(o.radius_m, "radius_m")?,
                height_m: o.height_m,
            }
        }
        RawObstacleKind::Sphere => {
            reject(o.min_m.is_some(), "min_m", "sphere")?;
            reject(o.max_m.is_some(), "max_m", "sphere")?;
            reject(o.height_m.is_some(), "height_m", "sphere")?;
            let c = center_of(3, "sphere", "[x, y, z]")?;
            Obstacle::Sphere {
                center_m: Vector3::new(c[0], c[1], c[2]),
                radius_m: need(o.radius_m, "radius_m")?,
            }
        }
        RawObstacleKind::Box => {
            reject(center.is_some(), "center_m", "box")?;
            reject(o.radius_m.is_some(), "radius_m", "box")?;
            reject(o.height_m.is_some(), "height_m", "box")?;
            let min_m = o
                .min_m
                .ok_or_else(|| invalid(path, &at("min_m"), "is required"))?;
            let max_m = o
                .max_m
                .ok_or_else(|| invalid(path, &at("max_m"), "is required"))?;
            Obstacle::Box {
                min_m: v3(min_m),
                max_m: v3(max_m),
            }
        }
    };
    obstacle.validate().map_err(|e| {
        let field = match &e {
            skein_avoid::ObstacleError::NotPositive { field, .. }
            | skein_avoid::ObstacleError::NotFinite { field } => at(field),
            skein_avoid::ObstacleError::EmptyBox => at("max_m"),
        };
        invalid(path, &field, e.to_string())
    })?;
    Ok(obstacle)
}

pub(super) fn build_attack(
    raw: &RawAttack,
    duration_s: f64,
    seed: u64,
    path: &Path,
) -> Result<AttackSpec, IoError> {
    let defaults = AttackSpec::default();
    let start_s = raw.start_s.unwrap_or(0.0);
    let end_s = raw.end_s.unwrap_or(duration_s);
    let need = |field: &str, v: Option<f64>| {
        v.ok_or_else(|| invalid(path, &format!("attack.{field}"), "required for this kind"))
    };
    let model = match raw.kind.unwrap_or(RawAttackKind::None) {
        RawAttackKind::None => AttackModel::None,
        RawAttackKind::Periodic => AttackModel::Periodic {
            period_s: need("period_s", raw.period_s)?,
            duty: need("duty", raw.duty)?,
            start_s,
            end_s,
        },
        RawAttackKind::Random => AttackModel::Random {
            tau_d_s: need("tau_d_s", raw.tau_d_s)?,
            t_ratio: need("t_ratio", raw.t_ratio)?,
            start_s,
            end_s,
            seed,
        },
        RawAttackKind::Windows => AttackModel::Windows(
            raw.windows_s
                .as_ref()
                .ok_or_else(|| {
                    invalid(
                        path,
                        keys::ATTACK_WINDOWS_S,
                        "required for kind = \"windows\"",
                    )
                })?
                .iter()
                .map(|w| (w[0], w[1]))
                .collect(),
        ),
    };
    Ok(AttackSpec {
        model,
        links: raw.links.clone(),
        estimator: match raw.estimator {
            None | Some(RawEstimator::Predictive) => DenialEstimator::Predictive,
            Some(RawEstimator::Paper) => DenialEstimator::Paper,
            Some(RawEstimator::Hold) => DenialEstimator::Hold,
            Some(RawEstimator::Zero) => DenialEstimator::Zero,
        },
        detection_margin_s: raw
            .detection_margin_s
            .unwrap_or(defaults.detection_margin_s),
        detection_misses: raw.detection_misses.unwrap_or(defaults.detection_misses),
        recovery_bound_m: raw.recovery_bound_m.unwrap_or(defaults.recovery_bound_m),
        neighbour_timeout_s: raw
            .neighbour_timeout_s
            .unwrap_or(defaults.neighbour_timeout_s),
        silences: Vec::new(),
        departures: Vec::new(),
    })
}

pub(super) fn build_network(
    raw: &RawNetwork,
    uavs: &[UavSpec],
    seed: u64,
    path: &Path,
) -> Result<NetworkSpec, IoError> {
    let mut links = raw.links.clone().unwrap_or_default();
    let ids: Vec<u32> = uavs.iter().map(|u| u.id).collect();
    match raw.topology {
        None => {}
        Some(RawTopology::Ring) => links.extend(Graph::ring_links(&ids, false)),
        Some(RawTopology::BidirectionalRing) => links.extend(Graph::ring_links(&ids, true)),
        Some(RawTopology::Random) => {
            let roots: Vec<u32> = uavs
                .iter()
                .filter(|u| u.leader_gain > 0.0)
                .map(|u| u.id)
                .collect();
            let degree = raw.mean_degree.unwrap_or(2.0);
            let generated = Graph::random_links(&ids, &roots, degree, seed)
                .map_err(|e| invalid(path, keys::NETWORK_TOPOLOGY, e.to_string()))?;
            links.extend(generated);
        }
    }
    if raw.mean_degree.is_some() && !matches!(raw.topology, Some(RawTopology::Random)) {
        return Err(invalid(
            path,
            keys::NETWORK_MEAN_DEGREE,
            "only applies to topology = \"random\"",
        ));
    }
    links.sort_unstable();
    links.dedup();
    let burst = burst_model(
        raw.burst_enter_prob,
        raw.burst_exit_prob,
        raw.burst_loss,
        None,
        "network",
        path,
    )?;
    let spec = NetworkSpec {
        links,
        latency_s: raw.latency_ms.unwrap_or(0.0) / 1000.0,
        loss: raw.loss.unwrap_or(0.0),
        impairments: LinkModel {
            jitter_s: raw.jitter_ms.unwrap_or(0.0) / 1000.0,
            burst,
            duplicate: raw.duplicate.unwrap_or(0.0),
            reorder: raw.reorder.unwrap_or(0.0),
            reorder_delay_s: raw.reorder_delay_ms.unwrap_or(0.0) / 1000.0,
            ..Default::default()
        },
        overrides: Vec::new(),
    };
    with_link_overrides(spec, &raw.link, path)
}

pub(super) fn burst_model(
    enter: Option<f64>,
    exit: Option<f64>,
    loss: Option<f64>,
    inherited: Option<GilbertElliott>,
    at: &str,
    path: &Path,
) -> Result<Option<GilbertElliott>, IoError> {
    match (enter, exit) {
        (None, None) => Ok(inherited.map(|ge| GilbertElliott {
            loss_bad: loss.unwrap_or(ge.loss_bad),
            ..ge
        })),
        (Some(enter), Some(exit)) => Ok(Some(GilbertElliott {
            p_good_to_bad: enter,
            p_bad_to_good: exit,
            loss_bad: loss.unwrap_or(1.0),
        })),
        _ => Err(invalid(
            path,
            &format!("{at}.burst_exit_prob"),
            "bursty loss needs both burst_enter_prob and burst_exit_prob",
        )),
    }
}

/// Resolves each `[[network.link]]` against the network-wide model.
pub(super) fn with_link_overrides(
    mut spec: NetworkSpec,
    raw: &[RawLinkOverride],
    path: &Path,
) -> Result<NetworkSpec, IoError> {
    let base = LinkModel {
        latency_s: spec.latency_s,
        loss: spec.loss,
        ..spec.impairments
    };
    for (k, o) in raw.iter().enumerate() {
        let at = format!("network.link[{k}]");
        let ms = |v: Option<f64>, d: f64| v.map_or(d, |x| x / 1000.0);
        let model = LinkModel {
            latency_s: ms(o.latency_ms, base.latency_s),
            loss: o.loss.unwrap_or(base.loss),
            jitter_s: ms(o.jitter_ms, base.jitter_s),
            burst: burst_model(
                o.burst_enter_prob,
                o.burst_exit_prob,
                o.burst_loss,
                base.burst,
                &at,
                path,
            )?,
            duplicate: o.duplicate.unwrap_or(base.duplicate),
            reorder: o.reorder.unwrap_or(base.reorder),
            reorder_delay_s: ms(o.reorder_delay_ms, base.reorder_delay_s),
        };
        spec.overrides.push(([o.from, o.to], model));
    }
    Ok(spec)
}

pub(super) fn build_vehicle(
    table: &toml::Table,
    path: &Path,
) -> Result<(Preset, skein_vehicle::VehicleParams), IoError> {
    let preset = match table.get("preset") {
        None => Preset::Iris,
        Some(toml::Value::String(name)) => Preset::from_name(name).ok_or_else(|| {
            let known: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
            invalid(
                path,
                keys::VEHICLE_PRESET,
                format!("unknown preset `{name}`; known: {}", known.join(", ")),
            )
        })?,
        Some(other) => {
            return Err(invalid(
                path,
                keys::VEHICLE_PRESET,
                format!("must be a string, got {other}"),
            ))
        }
    };
    let mut params = preset.params();
    for (key, value) in table {
        let field = format!("vehicle.{key}");
        match key.as_str() {
            "preset" => {}
            "frame" => {
                params.frame = match value.as_str() {
                    Some("x") => FrameLayout::X,
                    Some("plus") => FrameLayout::Plus,
                    _ => {
                        return Err(invalid(
                            path,
                            &field,
                            format!("must be \"x\" or \"plus\", got {value}"),
                        ))
                    }
                }
            }
            "airmode" => {
                params.airmode = value.as_str().and_then(Airmode::named).ok_or_else(|| {
                    invalid(
                        path,
                        &field,
                        format!("must be \"off\" (PX4's default) or \"roll-pitch\", got {value}"),
                    )
                })?
            }
            name => {
                let slot = params.numeric_field_mut(name).ok_or_else(|| {
                    invalid(
                        path,
                        &field,
                        format!(
                            "unknown vehicle field; known: preset, frame, airmode, {}",
                            NUMERIC_FIELDS.join(", ")
                        ),
                    )
                })?;
                *slot = match value {
                    toml::Value::Float(f) => *f,
                    toml::Value::Integer(i) => *i as f64,
                    other => {
                        return Err(invalid(
                            path,
                            &field,
                            format!("must be a number, got {other}"),
                        ))
                    }
                };
            }
        }
    }
    Ok((preset, params))
}
