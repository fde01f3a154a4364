use super::*;
use crate::design::FormationGains;
use crate::graph::Graph;

/// The model rule's default dwell: the longest for the pairs' 13.2 rad/s
/// design, shortened for the commanded ring's 22.7 rad/s below the 0.08 s it
/// was measured to hold (0.1 s lost it), never below the other rules' default,
/// the longest where no mode was computed.
#[test]
fn the_model_dwell_spans_a_bounded_phase_of_the_fastest_mode() {
    assert_eq!(model_min_dwell_s(Some(13.226)), DEFAULT_MODEL_MIN_DWELL_S);
    let ring = model_min_dwell_s(Some(22.723));
    assert!((ring - MODEL_DWELL_PHASE_RAD / 22.723).abs() < 1e-15);
    assert!(ring < 0.08 && ring > 0.05, "{ring}");
    assert_eq!(model_min_dwell_s(Some(1e6)), DEFAULT_MIN_DWELL_S);
    for none in [None, Some(f64::NAN), Some(0.0), Some(-1.0)] {
        assert_eq!(model_min_dwell_s(none), DEFAULT_MODEL_MIN_DWELL_S);
    }
}

#[test]
fn prediction_is_exact_for_the_double_integrator() {
    let z0 = Vector6::new(1.0, -2.0, 0.5, 0.3, 0.1, -0.2);
    let g = Vector3::new(0.2, -0.4, 1.0);
    // Integrate ż = A z + B g with small steps and compare.
    let mut z = z0;
    let dt = 1e-4;
    for _ in 0..10_000 {
        let zv = z.fixed_rows::<3>(3).into_owned();
        let dp = zv * dt + g * (0.5 * dt * dt);
        z[0] += dp.x;
        z[1] += dp.y;
        z[2] += dp.z;
        z[3] += g.x * dt;
        z[4] += g.y * dt;
        z[5] += g.z * dt;
    }
    assert!((z - predict_z(&z0, &g, 1.0)).norm() < 1e-9);
}

#[test]
fn the_predictive_delay_is_the_first_h1_crossing() {
    let z0 = Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    let g = Vector3::new(-1.0, 0.0, 0.0);
    let d = predictive_delay_s(&z0, &z0, &g, 0.2, 0.0, 0.001, 0.0, 2.0, None);
    // Just before: no trip; at d: trip.
    assert!(!h1_trips(&z0, &predict_z(&z0, &g, d - 0.001), 0.2, 0.0));
    assert!(h1_trips(&z0, &predict_z(&z0, &g, d), 0.2, 0.0));
    assert!(d > 0.05 && d < 1.0, "{d}");
}

#[test]
fn the_paper_rule_solves_eq_25() {
    let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
    let design = FormationDesign::new(FormationGains::default(), &g).unwrap();
    let z = Vector6::new(0.3, -0.1, 0.05, 0.02, 0.0, 0.01);
    let y = Vector3::new(0.001, 0.0, -0.002);
    let nb = [NeighbourReport {
        z: z * 1.5,
        output_error: y * 0.5,
    }];
    let tau = paper_interval_s(&design, &z, &y, 1.0, &nb, 2.0, 1e-6);
    let tau1_root = |theta: f64| -> f64 {
        // Numerical root of Θ (e^t − 1) − s1 ‖z‖ = 0 by bisection.
        let s1 = 0.2 / 1.2;
        let (mut lo, mut hi) = (0.0f64, 10.0f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if theta * (mid.exp() - 1.0) - s1 * z.norm() > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        lo
    };
    let bbtp = 2.0 * design.norm_bbt_p;
    let zj = z * 1.5;
    let theta = z.norm()
        + bbtp * (zj - z).norm()
        + design.norm_h * (y * 0.5 - y).norm()
        + (bbtp * z.norm() + design.norm_h * y.norm());
    let expected = tau1_root(theta).min(design.tau2_s);
    assert!((tau - expected).abs() < 1e-9, "{tau} vs {expected}");
}

/// A UAV whose held command has just changed: its estimate (realised-input
/// observer) moves through the inner loop. The first h1 crossing predicted
/// through the transient against the crossing on the estimate stepped with the
/// inner loop's own discrete model; the double integrator alone predicts it
/// early.
#[test]
fn through_the_inner_loop_the_predicted_crossing_is_the_realised_one() {
    use skein_vehicle::actuation::{ActuationLag, RealisedAccelModel};
    use skein_vehicle::params::Preset;
    let dt = 1e-3;
    let lag = ActuationLag::of_vehicle(&Preset::M300.params());
    let prop = TransientPropagator::new(&lag, dt).unwrap();
    let mut model = RealisedAccelModel::new(&lag, dt).unwrap();
    model.reset_to(&Vector3::new(-0.3, 0.1, 0.0));
    let w = Vector3::new(0.4, -0.2, 0.05);
    let z0 = Vector6::new(0.02, -0.01, 0.0, 0.0, 0.01, 0.0);
    let (xi1, floor) = (0.2, 0.015);
    let e = model.transient(&w);
    let with = predictive_delay_s(&z0, &z0, &w, xi1, floor, dt, 0.0, 2.0, Some((&prop, &e)));
    let without = predictive_delay_s(&z0, &z0, &w, xi1, floor, dt, 0.0, 2.0, None);
    // The reference: the estimate stepped with what the model realises.
    let (mut p, mut v) = (
        z0.fixed_rows::<3>(0).into_owned(),
        z0.fixed_rows::<3>(3).into_owned(),
    );
    let mut crossing = None;
    for k in 1..=2000 {
        let a = model.step(&w);
        p += v * dt + a * (0.5 * dt * dt);
        v += a * dt;
        let z = Vector6::new(p.x, p.y, p.z, v.x, v.y, v.z);
        if h1_trips(&z0, &z, xi1, floor) {
            crossing = Some(k as f64 * dt);
            break;
        }
    }
    let crossing = crossing.expect("it crosses");
    assert!((with - crossing).abs() <= 1.5 * dt, "{with} vs {crossing}");
    // Measured: 0.246 s through the inner loop and on the model, 0.047 s without.
    assert!(
        crossing - without > 0.1,
        "the lag must matter: {without} vs {crossing}"
    );
}

/// The model rule's promise against the same model stepped independently:
/// each neighbour and the own message extrapolated on their own with the
/// matrix exponential of the double integrator, the own UAV under Eq 18's
/// feedback on the live z, and the first step at which the broadcast error
/// trips.
#[test]
fn the_model_promise_is_the_first_crossing_of_the_stepped_model() {
    use nalgebra::{Matrix2, Vector2};
    let dt = 1e-3;
    // Per axis: [p; v]' = Φ [p; v] + Γ u over one step.
    let phi = Matrix2::new(1.0, dt, 0.0, 1.0);
    let gamma = Vector2::new(0.5 * dt * dt, dt);
    let axis = |d: &Vector6<f64>, k: usize| Vector2::new(d[k], d[k + 3]);
    let own0 = Vector6::new(0.2, -0.1, 0.05, 0.0, 0.1, 0.0);
    let feedback = Vector3::new(-0.3, 0.2, 0.0);
    let neighbours = [
        (
            Vector6::new(0.1, 0.0, 0.0, -0.05, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
        ),
        (
            Vector6::new(-0.1, 0.2, 0.0, 0.0, 0.0, 0.02),
            Vector3::new(0.0, -0.1, 0.05),
        ),
    ];
    let (kp, kv, eta1, c) = (1.0, 1.7, 2.0, 1.0);
    let plan = ModelPlan {
        own: own0,
        feedback,
        neighbours: &neighbours,
        leader_gain: c,
        kp,
        kv,
        eta1,
        xi: 0.4,
        floor: 0.005,
    };
    let promise = model_delay_s(&plan, dt, 1.0);
    let mut own = [0, 1, 2].map(|k| axis(&own0, k));
    let mut sent = own;
    let mut nb = neighbours.map(|(d, _)| [0, 1, 2].map(|k| axis(&d, k)));
    let mut crossing = None;
    for step in 1..=1000 {
        let mut e = Vector6::zeros();
        let mut z = Vector6::zeros();
        for k in 0..3 {
            let mut zk = own[k] * (c + 2.0);
            for n in &nb {
                zk -= n[k];
            }
            let u = -eta1 * (kp * zk[0] + kv * zk[1]);
            own[k] = phi * own[k] + gamma * u;
            sent[k] = phi * sent[k] + gamma * feedback[k];
            for (n, (_, w)) in nb.iter_mut().zip(&neighbours) {
                n[k] = phi * n[k] + gamma * w[k];
            }
            let mut zk = own[k] * (c + 2.0);
            for n in &nb {
                zk -= n[k];
            }
            (z[k], z[k + 3]) = (zk[0], zk[1]);
            (e[k], e[k + 3]) = (own[k][0] - sent[k][0], own[k][1] - sent[k][1]);
        }
        if e.norm() >= (0.4 * z.norm()).min(MODEL_RELATIVE_CAP) + 0.005 {
            crossing = Some(step as f64 * dt);
            break;
        }
    }
    let crossing = crossing.expect("the model crosses within 1 s");
    assert!(
        (promise - crossing).abs() < 0.5 * dt,
        "{promise} vs {crossing}"
    );
    assert!(promise > 5.0 * dt, "a promise of {promise} s says nothing");
    // Where nothing moves the extrapolation stays exact: the promise is the cap.
    let still = ModelPlan {
        own: Vector6::zeros(),
        feedback: Vector3::zeros(),
        neighbours: &[],
        ..plan
    };
    assert_eq!(model_delay_s(&still, dt, 1.0), 1.0);
}

/// The iris's transient propagator at `dt_s` and a transient drawn from
/// `transient` (the second horizontal axis −½ the first, a tenth of its z
/// vertically), for the search's property tests.
fn iris_transient(transient: [f64; 3], dt_s: f64) -> (TransientPropagator, LagTransient) {
    use skein_vehicle::actuation::ActuationLag;
    use skein_vehicle::params::Preset;
    let prop =
        TransientPropagator::new(&ActuationLag::of_vehicle(&Preset::Iris.params()), dt_s).unwrap();
    let e = LagTransient {
        horizontal: [Vector3::from(transient), Vector3::from(transient) * -0.5],
        vertical: transient[2] * 0.1,
    };
    (prop, e)
}

proptest::proptest! {
    /// A re-plan that stops at `before_s` finds the same delay as the whole
    /// search whenever that delay is at most `before_s`, and says "later"
    /// (None) exactly when it is not; with and without the inner loop.
    #[test]
    fn the_search_stopped_at_a_deadline_agrees_with_the_whole_search(
        held in proptest::array::uniform6(-0.3f64..0.3),
        now in proptest::array::uniform6(-0.3f64..0.3),
        g in proptest::array::uniform3(-2.0f64..2.0),
        transient in proptest::array::uniform3(-1.0f64..1.0),
        elapsed_s in 0.0f64..0.9,
        before_s in -0.05f64..1.2,
        through_lag in proptest::bool::ANY,
    ) {
        let dt = 1e-3;
        let (prop, e) = iris_transient(transient, dt);
        let lag = through_lag.then_some((&prop, &e));
        let (held, now, g) = (
            Vector6::from(held),
            Vector6::from(now),
            Vector3::from(g),
        );
        let whole = predictive_delay_s(&held, &now, &g, 0.2, 0.015, dt, elapsed_s, 1.0, lag);
        let stopped = predictive_delay_before_s(
            &held, &now, &g, 0.2, 0.015, dt, elapsed_s, 1.0, lag, before_s,
        );
        match stopped {
            Some(d) => proptest::prop_assert_eq!(d, whole),
            None => proptest::prop_assert!(whole > before_s, "{whole} <= {before_s}"),
        }
        if whole <= before_s {
            proptest::prop_assert_eq!(stopped, Some(whole));
        }
    }
}

/// The search as it was before the screen: h1 with its square roots at every
/// step (the reference the screened search must agree with bit for bit).
fn first_crossing_unscreened(p: &Prediction<'_>, steps: usize) -> Option<f64> {
    let mut transient = p.lag.map(|(prop, e)| (prop, TransientPropagator::start(e)));
    for k in 1..=steps {
        let s = k as f64 * p.dt_s;
        let mut z = predict_z(p.z_now, p.g, s);
        if let Some((prop, st)) = &mut transient {
            prop.advance(st);
            z += st.position_velocity();
        }
        if h1_trips(p.held_z, &z, p.xi1, p.floor) {
            return Some(s);
        }
    }
    None
}

/// A vector of length `length` along `direction` (or along x if that is zero).
fn of_length(direction: [f64; 6], length: f64) -> Vector6<f64> {
    let d = Vector6::from(direction);
    d.try_normalize(0.0).unwrap_or_else(Vector6::x) * length
}

proptest::proptest! {
    /// The screen says "no trip" only where h1 is false, also a hair either
    /// side of the threshold (the relative offset `hair` down to 10⁻¹⁶) and
    /// with ξ1 = 0, where the threshold is the floor alone; and it does say it
    /// well below the threshold (so that the search gains something).
    #[test]
    fn the_h1_screen_rules_out_only_what_h1_rules_out(
        z in proptest::array::uniform6(-3.0f64..3.0),
        direction in proptest::array::uniform6(-1.0f64..1.0),
        xi1_zero in proptest::bool::ANY,
        xi1 in 0.0f64..2.0,
        floor in 1e-6f64..0.5,
        hair_exponent in -16.0f64..-1.0,
        hair_sign in proptest::bool::ANY,
        far_below in 0.0f64..0.7,
    ) {
        let xi1 = if xi1_zero { 0.0 } else { xi1 };
        let z = Vector6::from(z);
        let screen = H1Screen::new(xi1, floor).expect("usable settings");
        let threshold = xi1 * z.norm() + floor;
        let hair = 10f64.powf(hair_exponent) * if hair_sign { 1.0 } else { -1.0 };
        for length in [threshold * (1.0 + hair), threshold, threshold * (1.0 - f64::EPSILON)] {
            let held = z + of_length(direction, length);
            if screen.rules_out(&held, &z) {
                proptest::prop_assert!(
                    !h1_trips(&held, &z, xi1, floor),
                    "ruled out a trip: |d| {length}, threshold {threshold}"
                );
            }
        }
        // Well inside ξ1²‖z‖² + floor² the screen answers.
        let inside = far_below * (xi1 * xi1 * z.norm_squared() + floor * floor).sqrt();
        let held = z + of_length(direction, inside);
        proptest::prop_assert!(screen.rules_out(&held, &z), "{inside} not ruled out");
    }

    /// The screened search finds the very step the search with h1's square
    /// roots at every step finds, with and without the inner loop, on settings
    /// that put many crossings near the threshold; in its baseline and its AVX2
    /// compilation alike.
    #[test]
    fn the_screened_search_is_the_unscreened_one(
        held in proptest::array::uniform6(-0.3f64..0.3),
        now in proptest::array::uniform6(-0.3f64..0.3),
        g in proptest::array::uniform3(-2.0f64..2.0),
        transient in proptest::array::uniform3(-1.0f64..1.0),
        xi1 in 0.0f64..0.5,
        floor in 1e-4f64..0.05,
        through_lag in proptest::bool::ANY,
    ) {
        let dt = 1e-3;
        let (prop, e) = iris_transient(transient, dt);
        let (held, now, g) = (Vector6::from(held), Vector6::from(now), Vector3::from(g));
        let prediction = Prediction {
            held_z: &held,
            z_now: &now,
            g: &g,
            xi1,
            floor,
            dt_s: dt,
            lag: through_lag.then_some((&prop, &e)),
        };
        let unscreened = first_crossing_unscreened(&prediction, 1000);
        proptest::prop_assert_eq!(prediction.first_crossing_s(1000), unscreened);
        // Both compilations, whichever the processor picks.
        proptest::prop_assert_eq!(prediction.first_crossing_baseline_s(1000), unscreened);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, checked just above.
            let avx2 = unsafe { prediction.first_crossing_avx2_s(1000) };
            proptest::prop_assert_eq!(avx2, unscreened);
        }
    }
}

/// Settings the screen's argument does not cover get no screen, and a bound
/// that overflows or a NaN falls through to h1.
#[test]
fn the_h1_screen_stands_aside_where_its_argument_does_not_hold() {
    for (xi1, floor) in [
        (-0.1, 0.01),
        (0.2, 0.0),
        (0.2, -0.01),
        (f64::NAN, 0.01),
        (0.2, f64::NAN),
        (f64::INFINITY, 0.01),
        (0.2, 1e-200),
        (1e200, 0.01),
    ] {
        assert!(H1Screen::new(xi1, floor).is_none(), "{xi1} {floor}");
    }
    let screen = H1Screen::new(0.2, 0.015).unwrap();
    let huge = Vector6::repeat(1e160);
    assert!(!screen.rules_out(&Vector6::zeros(), &huge));
    let nan = Vector6::repeat(f64::NAN);
    assert!(!screen.rules_out(&nan, &Vector6::zeros()));
    assert!(!screen.rules_out(&Vector6::zeros(), &nan));
}
