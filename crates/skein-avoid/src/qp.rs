//! The safety filter's quadratic program: the point nearest to a nominal command
//! inside an intersection of half-spaces,
//!
//! ```text
//! minimise ½‖u − u₀‖²  subject to  gₖ·u ≤ hₖ,  k = 1…m,   u ∈ ℝ³
//! ```
//!
//! solved with Hildreth's dual coordinate ascent (Hildreth 1957; Luenberger & Ye,
//! *Linear and Nonlinear Programming*, §14.4). Three unknowns and a few dozen
//! constraints: a dense general-purpose solver would spend more time setting up
//! than this spends solving. Tested against an exhaustive active-set enumeration.

use nalgebra::Vector3;

/// `normal · u ≤ bound`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfSpace {
    pub normal: Vector3<f64>,
    pub bound: f64,
}

/// Result of [`project`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    pub u: Vector3<f64>,
    /// Whether the iteration met the tolerance; `false` for an infeasible or
    /// extremely ill-conditioned set of constraints.
    pub converged: bool,
    /// Largest remaining violation `gₖ·u − hₖ` (≤ 0 when every constraint holds).
    pub max_violation: f64,
    pub sweeps: usize,
}

fn max_violation(u: &Vector3<f64>, cons: &[HalfSpace]) -> f64 {
    cons.iter()
        .map(|c| c.normal.dot(u) - c.bound)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Projects `u0` onto `{u : gₖ·u ≤ hₖ}`; `tol` is the accepted violation.
pub fn project(u0: &Vector3<f64>, cons: &[HalfSpace], tol: f64, max_sweeps: usize) -> Projection {
    let v0 = max_violation(u0, cons);
    if cons.is_empty() || v0 <= tol {
        return Projection {
            u: *u0,
            converged: true,
            max_violation: v0.max(f64::NEG_INFINITY),
            sweeps: 0,
        };
    }
    let norms2: Vec<f64> = cons.iter().map(|c| c.normal.norm_squared()).collect();
    let mut lambda = vec![0.0; cons.len()];
    let mut u = *u0;
    for sweep in 1..=max_sweeps {
        let mut largest_step = 0.0f64;
        for (k, c) in cons.iter().enumerate() {
            if norms2[k] <= 0.0 {
                continue;
            }
            let w = (c.normal.dot(&u) - c.bound) / norms2[k];
            let next = (lambda[k] + w).max(0.0);
            let step = next - lambda[k];
            if step != 0.0 {
                u -= c.normal * step;
                lambda[k] = next;
                largest_step = largest_step.max(step.abs() * norms2[k].sqrt());
            }
        }
        let v = max_violation(&u, cons);
        if v <= tol && largest_step <= tol {
            return Projection {
                u,
                converged: true,
                max_violation: v,
                sweeps: sweep,
            };
        }
    }
    Projection {
        u,
        converged: false,
        max_violation: max_violation(&u, cons),
        sweeps: max_sweeps,
    }
}

/// The same projection with the `soft` constraints allowed to give, at a cost:
///
/// ```text
/// minimise ½‖u − u₀‖² + ½ Σ wⱼ sⱼ²  subject to  hard: gₖ·u ≤ hₖ,  soft: gⱼ·u ≤ hⱼ + sⱼ
/// ```
///
/// Always feasible when the hard set is (the slacks absorb any conflict), so the
/// iteration converges and the command stays bounded: the fallback when the hard
/// problem has no solution. Hildreth on the augmented variable (u, √w s); each
/// soft constraint comes with its weight wⱼ.
pub fn project_soft(
    u0: &Vector3<f64>,
    hard: &[HalfSpace],
    soft_weighted: &[(HalfSpace, f64)],
    tol: f64,
    max_sweeps: usize,
) -> Projection {
    let soft: Vec<HalfSpace> = soft_weighted.iter().map(|(c, _)| *c).collect();
    let scale: Vec<f64> = soft_weighted.iter().map(|(_, w)| 1.0 / w.sqrt()).collect();
    let soft = soft.as_slice();
    let mut u = *u0;
    let mut slack = vec![0.0; soft.len()];
    let mut lambda_hard = vec![0.0; hard.len()];
    let mut lambda_soft = vec![0.0; soft.len()];
    let violation = |u: &Vector3<f64>, slack: &[f64]| {
        let h = hard.iter().map(|k| k.normal.dot(u) - k.bound);
        let s = soft
            .iter()
            .zip(slack)
            .zip(&scale)
            .map(|((k, s), c)| k.normal.dot(u) - c * s - k.bound);
        h.chain(s).fold(f64::NEG_INFINITY, f64::max)
    };
    for sweep in 1..=max_sweeps {
        let mut largest_step = 0.0f64;
        for (k, con) in hard.iter().enumerate() {
            let n2 = con.normal.norm_squared();
            if n2 <= 0.0 {
                continue;
            }
            let next = (lambda_hard[k] + (con.normal.dot(&u) - con.bound) / n2).max(0.0);
            let step = next - lambda_hard[k];
            u -= con.normal * step;
            lambda_hard[k] = next;
            largest_step = largest_step.max(step.abs() * n2.sqrt());
        }
        for (k, con) in soft.iter().enumerate() {
            let c = scale[k];
            let n2 = con.normal.norm_squared() + c * c;
            let r = con.normal.dot(&u) - c * slack[k] - con.bound;
            let next = (lambda_soft[k] + r / n2).max(0.0);
            let step = next - lambda_soft[k];
            u -= con.normal * step;
            slack[k] += c * step;
            lambda_soft[k] = next;
            largest_step = largest_step.max(step.abs() * n2.sqrt());
        }
        if largest_step <= tol && violation(&u, &slack) <= tol {
            return Projection {
                u,
                converged: true,
                max_violation: max_violation(&u, soft).max(max_violation(&u, hard)),
                sweeps: sweep,
            };
        }
    }
    Projection {
        u,
        converged: false,
        max_violation: max_violation(&u, soft).max(max_violation(&u, hard)),
        sweeps: max_sweeps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use proptest::prelude::*;

    /// Independent reference: the optimum is the projection of `u0` onto the affine
    /// set of some active subset of at most three constraints; enumerate them all
    /// and keep the nearest feasible candidate.
    fn brute_force(u0: &Vector3<f64>, cons: &[HalfSpace]) -> Option<Vector3<f64>> {
        let m = cons.len();
        let mut best: Option<Vector3<f64>> = None;
        let mut consider = |u: Vector3<f64>| {
            if cons.iter().all(|c| c.normal.dot(&u) - c.bound <= 1e-9)
                && best.is_none_or(|b| (u - u0).norm() < (b - u0).norm())
            {
                best = Some(u);
            }
        };
        consider(*u0);
        for a in 0..m {
            let ga = cons[a].normal;
            consider(u0 - ga * ((ga.dot(u0) - cons[a].bound) / ga.norm_squared()));
            for b in a + 1..m {
                for c in std::iter::once(None).chain((b + 1..m).map(Some)) {
                    let rows: Vec<&HalfSpace> = [Some(a), Some(b), c]
                        .iter()
                        .flatten()
                        .map(|&i| &cons[i])
                        .collect();
                    // u = u0 − Gᵀμ with G u = h: (G Gᵀ) μ = G u0 − h.
                    let n = rows.len();
                    let mut gram = Matrix3::identity();
                    let mut rhs = Vector3::zeros();
                    for i in 0..n {
                        for j in 0..n {
                            gram[(i, j)] = rows[i].normal.dot(&rows[j].normal);
                        }
                        rhs[i] = rows[i].normal.dot(u0) - rows[i].bound;
                    }
                    let Some(inv) = gram.try_inverse() else {
                        continue;
                    };
                    let mu = inv * rhs;
                    let mut u = *u0;
                    for i in 0..n {
                        u -= rows[i].normal * mu[i];
                    }
                    consider(u);
                }
            }
        }
        best
    }

    fn unit(a: f64, b: f64) -> Vector3<f64> {
        Vector3::new(a.cos() * b.cos(), a.sin() * b.cos(), b.sin())
    }

    #[test]
    fn inactive_constraints_leave_the_command_alone() {
        let cons = [HalfSpace {
            normal: Vector3::x(),
            bound: 1.0,
        }];
        let p = project(&Vector3::new(0.5, 2.0, 0.0), &cons, 1e-9, 100);
        assert_eq!(p.u, Vector3::new(0.5, 2.0, 0.0));
        assert_eq!(p.sweeps, 0);
    }

    #[test]
    fn infeasible_sets_are_reported() {
        let cons = [
            HalfSpace {
                normal: Vector3::x(),
                bound: -1.0,
            },
            HalfSpace {
                normal: -Vector3::x(),
                bound: -1.0,
            },
        ];
        let p = project(&Vector3::zeros(), &cons, 1e-9, 200);
        assert!(!p.converged);
        assert!(p.max_violation > 0.5);
    }

    #[test]
    fn soft_constraints_give_way_inside_the_hard_ones() {
        // Two barriers that cannot both hold, inside a box |u_i| ≤ 1.
        let mut hard = Vec::new();
        for e in [Vector3::x(), Vector3::y(), Vector3::z()] {
            hard.push(HalfSpace {
                normal: e,
                bound: 1.0,
            });
            hard.push(HalfSpace {
                normal: -e,
                bound: 1.0,
            });
        }
        let soft = [
            HalfSpace {
                normal: Vector3::new(1.0, 0.0, 1e-3),
                bound: -2.0,
            },
            HalfSpace {
                normal: Vector3::new(-1.0, 0.0, 1e-3),
                bound: -2.0,
            },
        ];
        let hard_only: Vec<HalfSpace> = hard.iter().chain(soft.iter()).copied().collect();
        assert!(!project(&Vector3::zeros(), &hard_only, 1e-9, 2000).converged);
        let soft: Vec<(HalfSpace, f64)> = soft.iter().map(|c| (*c, 100.0)).collect();
        let p = project_soft(&Vector3::zeros(), &hard, &soft, 1e-9, 20_000);
        assert!(p.converged);
        assert!(p.u.iter().all(|x| x.abs() <= 1.0 + 1e-9), "{:?}", p.u);
        // Symmetric conflict: the compromise is the middle in x, and along z the
        // analytic optimum of ½z² + ½w Σ(10⁻³z + 2)² (no runaway): z = −0.4/(1 + 2·10⁻⁴).
        assert!(p.u.x.abs() < 1e-6 && p.u.y.abs() < 1e-9, "{:?}", p.u);
        assert!((p.u.z + 0.4 / (1.0 + 2e-4)).abs() < 1e-6, "{:?}", p.u);
    }

    proptest! {
        /// With a heavy weight on feasible problems the soft projection approaches
        /// the hard one.
        #[test]
        fn heavy_soft_constraints_approach_hard_ones(
            u0 in prop::array::uniform3(-5.0..5.0f64),
            feasible in prop::array::uniform3(-1.0..1.0f64),
            dirs in prop::collection::vec((0.0..std::f64::consts::TAU, -1.5..1.5f64, 0.0..2.0f64), 1..6),
        ) {
            let u0 = Vector3::from(u0);
            let f = Vector3::from(feasible);
            let cons: Vec<HalfSpace> = dirs.iter().map(|&(a, b, slack)| {
                let n = unit(a, b);
                HalfSpace { normal: n, bound: n.dot(&f) + slack }
            }).collect();
            let hard = project(&u0, &cons, 1e-10, 20_000);
            let weighted: Vec<(HalfSpace, f64)> = cons.iter().map(|c| (*c, 1e8)).collect();
            let soft = project_soft(&u0, &[], &weighted, 1e-10, 200_000);
            prop_assert!((hard.u - soft.u).norm() < 1e-2, "{:?} {:?}", hard.u, soft.u);
        }

        #[test]
        fn hildreth_matches_exhaustive_active_sets(
            u0 in prop::array::uniform3(-5.0..5.0f64),
            feasible in prop::array::uniform3(-1.0..1.0f64),
            dirs in prop::collection::vec((0.0..std::f64::consts::TAU, -1.5..1.5f64, 0.0..2.0f64, 0.2..3.0f64), 1..8),
        ) {
            let u0 = Vector3::from(u0);
            let f = Vector3::from(feasible);
            let cons: Vec<HalfSpace> = dirs.iter().map(|&(a, b, slack, scale)| {
                let n = unit(a, b) * scale;
                HalfSpace { normal: n, bound: n.dot(&f) + slack }
            }).collect();
            let got = project(&u0, &cons, 1e-10, 20_000);
            let want = brute_force(&u0, &cons).expect("feasible by construction");
            prop_assert!(got.converged);
            prop_assert!(got.max_violation <= 1e-8);
            prop_assert!(((got.u - u0).norm() - (want - u0).norm()).abs() < 1e-6,
                "hildreth {:?} reference {:?}", got.u, want);
            prop_assert!((got.u - want).norm() < 1e-4);
        }
    }
}
