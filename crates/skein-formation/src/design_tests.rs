//! Unit tests of the formation design, the loop analyses and the chooser.

use super::*;

#[test]
fn unit_weight_gives_the_closed_form_of_the_notes() {
    let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
    let gains = FormationGains {
        q_weight: 1.0,
        ..Default::default()
    };
    let d = FormationDesign::new(gains, &g).unwrap();
    // P = [[√2, 1], [1, √2]] ⊗ I3, K1 = −[1, √2] ⊗ I3.
    assert!((d.p[(0, 0)] - 2f64.sqrt()).abs() < 1e-10);
    assert!((d.p[(0, 3)] - 1.0).abs() < 1e-10);
    assert!((d.p[(4, 4)] - 2f64.sqrt()).abs() < 1e-10);
    assert!((d.kp - 1.0).abs() < 1e-10 && (d.kv - 2f64.sqrt()).abs() < 1e-10);
    // η1 ≥ 1/(2 · 0.382) = 1.31.
    assert!((d.eta1_min.unwrap() - 1.0 / (3.0 - 5f64.sqrt())).abs() < 1e-9);
    assert!(d.gain_condition_holds());
    assert!(d.closed_loop_max_real_eig.unwrap() < 0.0);
    assert!(d.riccati_residual < 1e-10);
    // Fastest mode: λ_max = (3 + √5)/2, η1 = 2, s² + 2λ√2 s + 2λ = 0.
    let g = 2.0 * (3.0 + 5f64.sqrt()) / 2.0;
    let fast = (g * 2f64.sqrt() + (2.0 * g * g - 4.0 * g).sqrt()) / 2.0;
    assert!((d.fastest_mode_radps.unwrap() - fast).abs() < 1e-9);
}

#[test]
fn closed_loop_eigenvalues_match_the_full_matrix() {
    let ids: Vec<u32> = (1..=4).collect();
    let links = [[1, 2], [2, 3], [3, 4], [4, 1], [2, 1]];
    let g = Graph::new(&ids, &links, &[1.0, 0.0, 0.5, 0.0]).unwrap();
    let d = FormationDesign::new(FormationGains::default(), &g).unwrap();
    let i3 = DMatrix::<f64>::identity(3, 3);
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]).kronecker(&i3);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]).kronecker(&i3);
    let n = g.len();
    let full = DMatrix::<f64>::identity(n, n).kronecker(&a)
        + g.m_matrix().kronecker(&(&b * &d.k1 * d.gains.eta1));
    // Independent check on the full 24×24 matrix (bounded Schur iteration).
    let eig = crate::graph::eigenvalues(full).expect("converges");
    let max_re = eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (max_re - d.closed_loop_max_real_eig.unwrap()).abs() < 1e-6,
        "{max_re} vs {:?}",
        d.closed_loop_max_real_eig
    );
}

#[test]
fn tau2_is_the_solution_of_eq_26() {
    let g = Graph::new(&[1], &[], &[1.0]).unwrap();
    let d = FormationDesign::new(FormationGains::default(), &g).unwrap();
    // ∫ ‖A − HC‖ ‖z‖ dt = ξ2/(1 + ξ2) ‖z‖ at t = τ2.
    let lhs = d.norm_a_minus_hc * d.tau2_s;
    assert!((lhs - 0.5 / 1.5).abs() < 1e-12);
}

#[test]
fn with_a_fast_inner_loop_the_damping_is_that_of_the_ideal_consensus_loop() {
    // Independent reference: the roots of s² + η1 λ kv s + η1 λ kp per λ.
    let graph = Graph::new(
        &[1, 2, 3, 4, 5],
        &[[1, 2], [2, 3], [3, 4], [4, 5], [5, 1]],
        &[1.0, 0.0, 0.0, 0.0, 0.0],
    )
    .unwrap();
    let gains = FormationGains {
        eta1: 4.0,
        q_weight: 2.0,
        ..FormationGains::default()
    };
    let d = FormationDesign::new(gains, &graph).unwrap();
    let mut ideal = f64::INFINITY;
    for l in &d.eig_m {
        let b = *l * (gains.eta1 * d.kv);
        let c = *l * (gains.eta1 * d.kp);
        let disc = (b * b - c * 4.0).sqrt();
        for s in [(-b + disc) * 0.5, (-b - disc) * 0.5] {
            ideal = ideal.min(-s.re / s.norm());
        }
    }
    let fast = ActuationLag {
        attitude_natural_freq_radps: 2000.0,
        attitude_damping_ratio: 0.8,
        motor_lag_s: 1e-4,
    };
    let got = d.min_damping_with_lag(&fast).unwrap();
    assert!((got - ideal).abs() < 5e-3, "{got} vs {ideal}");
    // A slow inner loop costs damping.
    let slow = ActuationLag {
        attitude_natural_freq_radps: 9.0,
        attitude_damping_ratio: 0.8,
        motor_lag_s: 0.06,
    };
    assert!(d.min_damping_with_lag(&slow).unwrap() < got - 0.05);
}

/// The pair on an M300-like inner loop (realised-input observer).
fn m300_like_pair() -> (Graph, LoopModel) {
    let graph = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
    let vehicle = LoopModel {
        lag: ActuationLag {
            attitude_natural_freq_radps: 9.0,
            attitude_damping_ratio: 0.8,
            motor_lag_s: 0.06,
        },
        observer: LoopObserver::Realised,
        disturbance_compensation: true,
    };
    (graph, vehicle)
}

/// The chooser's gains for it, the steady-state window opening at `settle_by_s`.
fn chosen_for(graph: &Graph, vehicle: &LoopModel, settle_by_s: Option<f64>) -> FormationGains {
    let choose = GainChoice {
        q_weight: true,
        eta1: true,
        ..Default::default()
    };
    choose_gains(
        FormationGains::default(),
        graph,
        Some(vehicle),
        choose,
        true,
        false,
        settle_by_s,
    )
    .unwrap()
}

#[test]
fn the_chosen_q_is_the_largest_that_keeps_the_aimed_damping() {
    let (graph, vehicle) = m300_like_pair();
    let g = chosen_for(&graph, &vehicle, None);
    assert!(g.q_weight > MIN_CHOSEN_Q && g.q_weight < MAX_CHOSEN_Q);
    let z = |q: f64| {
        vehicle
            .min_damping(
                &FormationDesign::new(FormationGains { q_weight: q, ..g }, &graph).unwrap(),
            )
            .unwrap()
    };
    assert!(z(g.q_weight) >= CHOSEN_DAMPING);
    assert!(z(g.q_weight * 1.02) < CHOSEN_DAMPING);
    // A gain the scenario set is kept.
    let kept = choose_gains(
        FormationGains::default(),
        &graph,
        Some(&vehicle),
        GainChoice::default(),
        true,
        false,
        None,
    )
    .unwrap();
    assert_eq!(kept.q_weight, FormationGains::default().q_weight);
}

/// The aimed damping slows the loop; where that design would settle after the
/// steady-state window opens, the chooser takes the slowest q towards the
/// floor's that settles in time, and the floor's when none does.
#[test]
fn a_window_that_opens_early_moves_the_chosen_q_towards_the_floor() {
    let (graph, vehicle) = m300_like_pair();
    let chosen = |settle_by_s: Option<f64>| chosen_for(&graph, &vehicle, settle_by_s);
    let at = |g: FormationGains| {
        let (z, decay) = vehicle
            .damping_and_decay(&FormationDesign::new(g, &graph).unwrap())
            .unwrap();
        (z, SETTLING_DECAYS / decay)
    };
    let aimed = chosen(None);
    let (z_aimed, t_aimed) = at(aimed);
    assert!(z_aimed >= CHOSEN_DAMPING);
    // A window after the aimed design settles keeps it.
    assert_eq!(chosen(Some(t_aimed + 0.5)).q_weight, aimed.q_weight);
    // One that opens earlier: a faster design, in time, still above the floor.
    let by_s = 0.9 * t_aimed;
    let hurried = chosen(Some(by_s));
    let (z, t) = at(hurried);
    assert!(hurried.q_weight > aimed.q_weight, "{hurried:?}");
    assert!(
        t <= by_s && t > 0.97 * by_s,
        "settles at {t} s against {by_s} s"
    );
    assert!((MIN_DAMPING..CHOSEN_DAMPING).contains(&z), "damping {z}");
    // One no admissible design meets: the floor's (validation refuses it).
    let floor = chosen(Some(0.01));
    assert!(floor.q_weight > hurried.q_weight);
    assert!(at(floor).0 >= MIN_DAMPING);
    let faster = FormationGains {
        q_weight: floor.q_weight * 1.02,
        ..floor
    };
    assert!(at(faster).0 < MIN_DAMPING);
}

/// The whole loop in the UAVs' own coordinates (not per eigenvalue of M), for a
/// directed ring of three (complex λ(M)): every UAV's plant, lag, observer and
/// command coupled through M, its eigenvalues by the independent bounded Schur
/// iteration of the graph module. The per-λ analysis must give the same least
/// damping.
#[test]
fn the_whole_loop_per_eigenvalue_matches_the_full_matrix() {
    let g = Graph::new(&[1, 2, 3], &[[1, 2], [2, 3], [3, 1]], &[1.0, 0.0, 0.0]).unwrap();
    let lag = ActuationLag {
        attitude_natural_freq_radps: 14.0,
        attitude_damping_ratio: 0.8,
        motor_lag_s: 0.03,
    };
    let d = FormationDesign::new(
        FormationGains {
            q_weight: 2.0,
            eta1: 3.0,
            ..Default::default()
        },
        &g,
    )
    .unwrap();
    let (wn, z, p) = (14.0, 0.8, MOTOR_POLE_RATIO / 0.03);
    let (wo, zo) = (d.gains.observer_omega_radps, d.gains.observer_damping);
    let (l1, l2, l3) = (
        2.0 * zo * wo + wo,
        wo * wo + 2.0 * zo * wo * wo,
        wo * wo * wo,
    );
    let m = g.m_matrix();
    let n = 3;
    let mut big = DMatrix::<f64>::zeros(8 * n, 8 * n);
    for i in 0..n {
        let o = 8 * i;
        big[(o, o + 1)] = 1.0;
        big[(o + 1, o + 3)] = 1.0;
        big[(o + 2, o + 2)] = -p;
        big[(o + 3, o + 4)] = 1.0;
        big[(o + 4, o + 2)] = wn * wn;
        big[(o + 4, o + 3)] = -wn * wn;
        big[(o + 4, o + 4)] = -2.0 * z * wn;
        for (row, gain) in [(5, l1), (6, l2), (7, l3)] {
            big[(o + row, o)] += gain;
            big[(o + row, o + 5)] -= gain;
        }
        big[(o + 5, o + 6)] += 1.0;
        big[(o + 6, o + 7)] += 1.0;
        // U_i = −η1 Σ_j M_ij (kp p̂_j + kv v̂_j) − d̂_i, into the lag (× p) and,
        // commanded, into the observer's velocity.
        for (row, w) in [(2, p), (6, 1.0)] {
            for j in 0..n {
                let k = d.gains.eta1 * m[(i, j)];
                big[(o + row, 8 * j + 5)] -= w * k * d.kp;
                big[(o + row, 8 * j + 6)] -= w * k * d.kv;
            }
            big[(o + row, o + 7)] -= w;
        }
    }
    let eig = crate::graph::eigenvalues(big).expect("converges");
    let full = eig
        .iter()
        .filter(|s| s.norm() > 1e-9)
        .map(|s| -s.re / s.norm())
        .fold(f64::INFINITY, f64::min);
    let modal = d
        .min_damping_full_loop(&lag, LoopObserver::Commanded, true)
        .unwrap();
    assert!((full - modal).abs() < 1e-6, "{full} vs {modal}");
    // And the slowest decay rate, what the settling check reads.
    let slowest = eig
        .iter()
        .filter(|s| s.norm() > 1e-9)
        .map(|s| -s.re)
        .fold(f64::INFINITY, f64::min);
    let modal = d
        .slowest_decay_full_loop_per_s(&lag, LoopObserver::Commanded, true)
        .unwrap();
    assert!(
        slowest > 0.0 && (slowest - modal).abs() < 1e-6 * slowest.max(1.0),
        "{slowest} vs {modal}"
    );
    // Both from one decomposition, as DesignMargins reads them: the same numbers.
    let both = LoopModel {
        lag,
        observer: LoopObserver::Commanded,
        disturbance_compensation: true,
    }
    .damping_and_decay(&d)
    .unwrap();
    let damping = d
        .min_damping_full_loop(&lag, LoopObserver::Commanded, true)
        .unwrap();
    assert_eq!(both, (damping, modal));
}

/// With the realised input and an exact lag model the observer separates: the
/// whole loop's least damping is the consensus loop's through the lag, or the
/// observer's or the attitude loop's own, whichever is least.
#[test]
fn with_the_realised_input_the_observer_separates() {
    let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
    for (q, wn) in [(16.0, 25.0), (4.0, 12.0), (1.0, 9.0)] {
        let lag = ActuationLag {
            attitude_natural_freq_radps: wn,
            attitude_damping_ratio: 0.8,
            motor_lag_s: 0.05,
        };
        let d = FormationDesign::new(
            FormationGains {
                q_weight: q,
                ..Default::default()
            },
            &g,
        )
        .unwrap();
        let want = d
            .min_damping_with_lag(&lag)
            .unwrap()
            .min(d.gains.observer_damping)
            .min(0.8);
        let got = d
            .min_damping_full_loop(&lag, LoopObserver::Realised, true)
            .unwrap();
        assert!(
            (got - want).abs() < 1e-6,
            "q {q}, ω_n {wn}: {got} vs {want}"
        );
    }
}

/// The chooser on `base` with η1 chosen and q chosen where `q_weight` is None
/// (else set to it), the rest of `choice` as given; fast designs allowed.
fn choose_with_q(
    graph: &Graph,
    vehicle: Option<&LoopModel>,
    q_weight: Option<f64>,
    base: FormationGains,
    choice: GainChoice,
) -> FormationGains {
    let base = FormationGains {
        q_weight: q_weight.unwrap_or(16.0),
        ..base
    };
    let choice = GainChoice {
        q_weight: q_weight.is_none(),
        eta1: true,
        ..choice
    };
    choose_gains(base, graph, vehicle, choice, true, true, None).unwrap()
}

/// The predictive trigger's lead is chosen only where the design, chosen or set,
/// is damped less than the chooser's aim on the vehicle; a lead the file sets is
/// kept; one outside 0–1 is refused naming the field.
#[test]
fn the_chooser_leads_the_hold_only_where_the_loop_lacks_phase() {
    let (graph, vehicle) = m300_like_pair();
    let lead_for = |q_weight: Option<f64>, hold_lead: bool| {
        let gains = choose_with_q(
            &graph,
            Some(&vehicle),
            q_weight,
            FormationGains {
                hold_lead: 0.3,
                ..Default::default()
            },
            GainChoice {
                hold_lead,
                ..Default::default()
            },
        );
        let design = FormationDesign::new(gains, &graph).unwrap();
        (gains.hold_lead, vehicle.min_damping(&design).unwrap())
    };
    // The chooser's own design keeps its aim: no lead.
    let (lead, damping) = lead_for(None, true);
    assert!(damping >= CHOSEN_DAMPING && lead == 0.0, "{damping} {lead}");
    // A faster design set by hand, below the aim: the lead.
    let (lead, damping) = lead_for(Some(12.0), true);
    assert!(
        damping < CHOSEN_DAMPING && lead == CHOSEN_HOLD_LEAD,
        "{damping} {lead}"
    );
    // Set by the file: kept, whatever the damping.
    assert_eq!(lead_for(Some(12.0), false).0, 0.3);
    assert_eq!(lead_for(None, false).0, 0.3);
    // Without an inner loop there is no phase to give back.
    let gains = choose_gains(
        FormationGains::default(),
        &graph,
        None,
        GainChoice {
            hold_lead: true,
            ..Default::default()
        },
        true,
        false,
        None,
    )
    .unwrap();
    assert_eq!(gains.hold_lead, 0.0);
    for bad in [-0.1, 1.5, f64::NAN] {
        let e = FormationDesign::new(
            FormationGains {
                hold_lead: bad,
                ..Default::default()
            },
            &graph,
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                DesignError::Invalid {
                    field: "hold_lead",
                    ..
                }
            ),
            "{e}"
        );
    }
}

/// The model rule's ξ1, where the file leaves it out: the chooser's own design
/// keeps its aim and gets [`CHOSEN_MODEL_XI1`]; a faster one set by hand, below
/// the aim, the tighter [`CHOSEN_MODEL_XI1_LIGHT`]; without an inner loop the
/// first; a ξ1 the file sets is kept.
#[test]
fn the_model_rule_s_threshold_is_tighter_where_the_loop_lacks_damping() {
    use super::{CHOSEN_MODEL_XI1, CHOSEN_MODEL_XI1_LIGHT};
    let (graph, vehicle) = m300_like_pair();
    let xi1_for = |q_weight: Option<f64>, model_xi1: bool, vehicle: Option<&LoopModel>| {
        let gains = choose_with_q(
            &graph,
            vehicle,
            q_weight,
            FormationGains {
                xi1: 0.3,
                ..Default::default()
            },
            GainChoice {
                model_xi1,
                ..Default::default()
            },
        );
        let damping =
            vehicle.and_then(|v| v.min_damping(&FormationDesign::new(gains, &graph).unwrap()));
        (gains.xi1, damping)
    };
    let (xi1, damping) = xi1_for(None, true, Some(&vehicle));
    assert!(
        damping.unwrap() >= CHOSEN_DAMPING && xi1 == CHOSEN_MODEL_XI1,
        "{damping:?} {xi1}"
    );
    let (xi1, damping) = xi1_for(Some(12.0), true, Some(&vehicle));
    assert!(
        damping.unwrap() < CHOSEN_DAMPING && xi1 == CHOSEN_MODEL_XI1_LIGHT,
        "{damping:?} {xi1}"
    );
    assert_eq!(xi1_for(Some(12.0), true, None).0, CHOSEN_MODEL_XI1);
    assert_eq!(xi1_for(Some(12.0), false, Some(&vehicle)).0, 0.3);
    assert_eq!(xi1_for(None, false, Some(&vehicle)).0, 0.3);
}
