//! The control-barrier-function safety filter of the avoider (see [`super`]):
//! the command projected onto the vehicle's acceleration envelope and one
//! second-order barrier per sensed obstacle and UAV.

use super::{AccelLimits, AvoidanceConfig, AvoidanceOutput, Sensed};
use crate::qp::{self, HalfSpace};
use nalgebra::Vector3;
use skein_vehicle::position::saturate_accel;

const ENVELOPE_SIDES: usize = 16;
const QP_TOLERANCE: f64 = 1e-6;
const QP_MAX_SWEEPS: usize = 1000;
/// Cost of a barrier's slack relative to the command's deviation, when the
/// barriers conflict: other UAVs', and (if even the obstacles cannot all be kept)
/// obstacles'.
const UAV_SLACK_WEIGHT: f64 = 100.0;
const OBSTACLE_SLACK_WEIGHT: f64 = 1.0e4;
/// Largest barrier violation accepted from an unconverged QP (m/s²).
const QP_ACCEPT_MPS2: f64 = 0.01;

/// The control-barrier-function filter: `a` projected onto the envelope and
/// every barrier; where no command meets them all, the inter-UAV barriers give
/// first, then (at a far higher cost) the obstacles'.
pub(crate) fn filter(
    cfg: &AvoidanceConfig,
    limits: &AccelLimits,
    a: Vector3<f64>,
    v: Vector3<f64>,
    near: &Sensed,
    out: &mut AvoidanceOutput,
) -> Vector3<f64> {
    let mut cons = envelope(limits);
    let alpha = cfg.cbf_rate_per_s;
    for q in &near.obstacles {
        let h = q.clearance_m - cfg.min_clearance_m;
        let hdot = q.normal.dot(&v);
        cons.push(HalfSpace {
            normal: -q.normal,
            bound: alpha * alpha * h + 2.0 * alpha * hdot,
        });
    }
    for &(n, gap, closing) in &near.uavs {
        let h = gap - cfg.min_clearance_m;
        cons.push(HalfSpace {
            normal: -n,
            bound: 0.5 * (alpha * alpha * h + 2.0 * alpha * closing),
        });
    }
    let sol = qp::project(&a, &cons, QP_TOLERANCE, QP_MAX_SWEEPS);
    // Hildreth converges linearly: slowly where constraints are nearly
    // parallel. A remaining violation below QP_ACCEPT_MPS2 is accepted.
    let filtered = if sol.converged || sol.max_violation <= QP_ACCEPT_MPS2 {
        sol.u
    } else {
        // No command within the envelope meets every barrier. Obstacles do
        // not move out of the way and the other UAVs also avoid, so: keep
        // the envelope and the obstacle barriers, let the inter-UAV ones
        // give; if even that fails, let everything but the envelope give,
        // obstacles at a far higher cost. (A hard projection onto
        // conflicting barriers would run away.)
        out.infeasible = true;
        let n_obstacles = near.obstacles.len();
        let (hard, uavs) = cons.split_at(ENVELOPE_SIDES + 2 + n_obstacles);
        let uav_soft: Vec<(HalfSpace, f64)> = uavs.iter().map(|c| (*c, UAV_SLACK_WEIGHT)).collect();
        let first = qp::project_soft(&a, hard, &uav_soft, QP_TOLERANCE, QP_MAX_SWEEPS);
        if first.converged {
            first.u
        } else {
            let (envelope, barriers) = cons.split_at(ENVELOPE_SIDES + 2);
            let soft: Vec<(HalfSpace, f64)> = barriers
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let w = if k < n_obstacles {
                        OBSTACLE_SLACK_WEIGHT
                    } else {
                        UAV_SLACK_WEIGHT
                    };
                    (*c, w)
                })
                .collect();
            let soft = qp::project_soft(&a, envelope, &soft, QP_TOLERANCE, QP_MAX_SWEEPS);
            saturate_accel(soft.u, limits.horizontal_mps2, limits.vertical_mps2)
        }
    };
    out.filtered = (filtered - a).norm() > 1e-9;
    out.engaged |= out.filtered;
    filtered
}

/// The vehicle's acceleration envelope: the horizontal circle as an inscribed
/// regular polygon, and the vertical bounds.
fn envelope(limits: &AccelLimits) -> Vec<HalfSpace> {
    let inscribed = limits.horizontal_mps2 * (std::f64::consts::PI / ENVELOPE_SIDES as f64).cos();
    let mut cons: Vec<HalfSpace> = (0..ENVELOPE_SIDES)
        .map(|k| {
            let th = 2.0 * std::f64::consts::PI * k as f64 / ENVELOPE_SIDES as f64;
            HalfSpace {
                normal: Vector3::new(th.cos(), th.sin(), 0.0),
                bound: inscribed,
            }
        })
        .collect();
    cons.push(HalfSpace {
        normal: Vector3::z(),
        bound: limits.vertical_mps2,
    });
    cons.push(HalfSpace {
        normal: -Vector3::z(),
        bound: limits.vertical_mps2,
    });
    cons
}
