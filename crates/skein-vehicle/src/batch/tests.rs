//! The batched plant and the single plant's one-lane kernel held to each other
//! bit for bit on every compilation, and to the reference step (nalgebra's RK4
//! on the derivative, as the plant was first written) within a bound.

use super::*;
use crate::params::Preset;
use nalgebra::{Quaternion, UnitQuaternion};
use proptest::prelude::*;
use skein_math::STANDARD_GRAVITY_MPS2 as G;

fn state_strategy() -> impl Strategy<Value = QuadState> {
    (
        prop::array::uniform3(-50.0..50.0f64),
        prop::array::uniform3(-10.0..10.0f64),
        prop::array::uniform4(-1.0..1.0f64),
        prop::array::uniform3(-6.0..6.0f64),
        prop::array::uniform4(0.0..1500.0f64),
    )
        .prop_map(|(p, v, q, w, r)| QuadState {
            position_m: Vector3::from(p),
            velocity_mps: Vector3::from(v),
            world_from_body: UnitQuaternion::from_quaternion(Quaternion::new(
                q[0] + 1.5,
                q[1],
                q[2],
                q[3],
            )),
            body_rates_radps: Vector3::from(w),
            rotor_speeds_radps: r,
        })
}

fn input_strategy() -> impl Strategy<Value = PlantInput> {
    (
        prop::array::uniform4(-100.0..2000.0f64),
        prop::array::uniform3(-15.0..15.0f64),
        prop::array::uniform3(-3.0..3.0f64),
    )
        .prop_map(|(c, w, a)| PlantInput {
            rotor_speed_cmd_radps: c,
            wind_world_mps: Vector3::from(w),
            accel_disturbance_mps2: Vector3::from(a),
        })
}

fn bits(s: &QuadState) -> [u64; 17] {
    packed(s).map(f64::to_bits)
}

/// The largest difference of `got` from `want`, component by component, each
/// relative to the larger of 1 and the component's size before and after the
/// step (a rotor speed of 1 000 rad/s, a position of 50 m, a body rate near 0).
fn relative_gap(from: &QuadState, got: &QuadState, want: &QuadState) -> f64 {
    let (x0, g, w) = (packed(from), packed(got), packed(want));
    (0..x0.len())
        .map(|c| (g[c] - w[c]).abs() / x0[c].abs().max(w[c].abs()).max(1.0))
        .fold(0.0, f64::max)
}

/// The same contact, an impact's speed within [`REFERENCE_GAP`] (it is the
/// step's vertical speed).
fn same_contact(got: GroundContact, want: GroundContact) -> bool {
    match (got, want) {
        (
            GroundContact::Impact {
                vertical_speed_mps: a,
            },
            GroundContact::Impact {
                vertical_speed_mps: b,
            },
        ) => (a - b).abs() <= REFERENCE_GAP * b.abs().max(1.0),
        _ => got == want,
    }
}

/// How far a kernel step may fall from the reference: the kernel fuses its
/// products and drops the zero ones, so it rounds differently. The largest gap
/// measured, over 2 000 cases of the test below (24 000 steps), is 5.9e-16
/// (docs/performance.md); the bound is 3× that.
const REFERENCE_GAP: f64 = 1.8e-15;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every kernel gives, lane by lane, the single plant's state bit for bit
    /// and its contact, the same on every compilation; and a step within
    /// [`REFERENCE_GAP`] of the reference's, with the same contact.
    #[test]
    fn batched_step_is_the_single_step_bit_for_bit(
        preset in prop::sample::select(Preset::ALL.to_vec()),
        lanes in prop::collection::vec((state_strategy(), input_strategy()), LANES),
        dt_s in prop::sample::select(vec![0.0005, 0.001, 0.002, 0.004]),
    ) {
        let plant = QuadrotorPlant::new(preset.params(), G).unwrap();
        let baseline = BatchPlant::new(plant.clone()).with_kernel(Kernel::Baseline).kernel();
        for kernel in [Kernel::Avx512, Kernel::Avx2, Kernel::Baseline] {
            let batch = BatchPlant::new(plant.clone()).with_kernel(kernel);
            let mut sb = StateBlock::splat(&lanes[0].0);
            let mut ub = InputBlock::default();
            for (l, (s, u)) in lanes.iter().enumerate() {
                sb.set(l, s);
                ub.set(l, u);
            }
            let mut contacts = [GroundContact::Airborne; LANES];
            batch.step(&mut sb, &ub, dt_s, &mut contacts);
            for (l, (s, u)) in lanes.iter().enumerate() {
                let (want, contact) = plant.step_on(baseline, s, u, dt_s);
                prop_assert_eq!(bits(&sb.get(l)), bits(&want), "lane {} {:?}", l, kernel);
                let mut into = lanes[(l + 1) % LANES].0;
                sb.get_into(l, &mut into);
                prop_assert_eq!(bits(&into), bits(&want), "get_into, lane {}", l);
                prop_assert_eq!(contacts[l], contact);
            }
        }
        // The single plant's own step, the kernel on one lane, each compilation,
        // against the reference.
        for kernel in [Kernel::Avx512, Kernel::Avx2, Kernel::Baseline] {
            let isa = BatchPlant::new(plant.clone()).with_kernel(kernel).kernel();
            for (s, u) in &lanes {
                let (got, got_contact) = plant.step_on(isa, s, u, dt_s);
                prop_assert_eq!(bits(&got), bits(&plant.step_on(baseline, s, u, dt_s).0));
                let (want, contact) = plant.step_reference(s, u, dt_s);
                let gap = relative_gap(s, &got, &want);
                prop_assert!(gap <= REFERENCE_GAP, "{:?}: {:e} from the reference", isa, gap);
                prop_assert!(same_contact(got_contact, contact), "{:?} {:?}", got_contact, contact);
            }
        }
    }
}

proptest! {
    /// The padding of a partly filled block: lanes `n..` become copies of lane
    /// 0, state and input, and lanes below `n` keep theirs.
    #[test]
    fn padding_lanes_are_copies_of_lane_zero(
        lanes in prop::collection::vec((state_strategy(), input_strategy()), LANES),
        n in 1..LANES,
    ) {
        let mut sb = StateBlock::splat(&lanes[0].0);
        let mut ub = InputBlock::default();
        for (l, (s, u)) in lanes.iter().enumerate() {
            sb.set(l, s);
            ub.set(l, u);
        }
        sb.fill_from_lane0(n);
        ub.fill_from_lane0(n);
        for (l, (s, u)) in lanes.iter().enumerate() {
            let (want_s, want_u) = if l < n { (s, u) } else { (&lanes[0].0, &lanes[0].1) };
            prop_assert_eq!(bits(&sb.get(l)), bits(want_s), "state, lane {}", l);
            prop_assert_eq!(ub.get(l), *want_u, "input, lane {}", l);
        }
    }
}

/// A component for the screen: ordinary, zero, or at a bound.
fn screened_component() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -300.0..300.0f64,
        2 => Just(0.0),
        1 => Just(400.0),
        1 => Just(500.0),
    ]
}

/// A lane of the screen's test: 17 components (the quaternion's replaced by
/// `q`), one of which may be made infinite or NaN.
type ScreenedLane = ([f64; 17], [f64; 4], Option<(usize, f64)>);

fn screened_lane() -> impl Strategy<Value = ScreenedLane> {
    let poison = prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)];
    (
        prop::array::uniform17(screened_component()),
        prop::array::uniform4(-1.0..1.0f64),
        prop::option::of((0..17usize, poison)),
    )
}

proptest! {
    /// The screen gives the same lanes on every compilation, and the lanes a
    /// component-by-component reading of its rule gives; one state screened
    /// alone gets its lane's answer.
    #[test]
    fn the_screen_is_its_rule_on_every_kernel(
        lanes in prop::collection::vec(screened_lane(), LANES),
    ) {
        let bounds = PlainBounds { position_sq_m2: 500.0 * 500.0, speed_sq_m2ps2: 400.0 * 400.0 };
        let mut sb = StateBlock::default();
        let states: Vec<[f64; 17]> = lanes
            .iter()
            .map(|(x, q, poison)| {
                let mut x = *x;
                x[6..10].copy_from_slice(q);
                if let Some((c, v)) = poison {
                    x[*c] = *v;
                }
                x
            })
            .collect();
        for (l, x) in states.iter().enumerate() {
            sb.x.iter_mut().zip(x).for_each(|(row, v)| row[l] = *v);
        }
        let rule: Vec<bool> = states
            .iter()
            .map(|x| {
                let (w, i, j, k) = (x[6], x[7], x[8], x[9]);
                let norm_sq = |v: &[f64]| v.iter().map(|c| c * c).sum::<f64>();
                x.iter().all(|v| v.is_finite())
                    && norm_sq(&x[0..3]) <= bounds.position_sq_m2
                    && norm_sq(&x[3..6]) <= bounds.speed_sq_m2ps2
                    && 1.0 - 2.0 * (i * i + j * j) > 0.1
                    && (2.0 * (i * k - w * j)).abs() < 0.9
            })
            .collect();
        prop_assert_eq!(sb.plainly_within(&bounds).to_vec(), rule.clone());
        // One state alone (the single plant's screen): the same answer.
        for (x, &want) in states.iter().zip(&rule) {
            let x: [f64; STATE] = x.as_slice().try_into().unwrap();
            prop_assert_eq!(unpacked(&x).plainly_within(&bounds), want, "{:?}", x);
        }
        let plant = QuadrotorPlant::new(Preset::ALL[0].params(), G).unwrap();
        for kernel in [Kernel::Avx512, Kernel::Avx2, Kernel::Baseline] {
            let batch = BatchPlant::new(plant.clone()).with_kernel(kernel);
            prop_assert_eq!(batch.plainly_within(&sb, &bounds).to_vec(), rule.clone(), "{:?}", kernel);
        }
    }
}

/// The rule leaves the finiteness of the first ten components to its bounds
/// (`plain_rule`): an infinity or NaN in any component fails the screen, also
/// where it meets a zero (0·∞ in r₂₀ at hover, where i = j = k = 0).
#[test]
fn a_component_not_finite_fails_the_screen_whatever_the_others() {
    let bounds = PlainBounds {
        position_sq_m2: 500.0 * 500.0,
        speed_sq_m2ps2: 400.0 * 400.0,
    };
    let hover = QuadState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0, 400.0);
    let mut moving = QuadState::at_rest(Vector3::new(3.0, -4.0, 5.0), 0.7, 420.0);
    moving.velocity_mps = Vector3::new(1.0, -2.0, 0.5);
    moving.world_from_body = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7);
    moving.body_rates_radps = Vector3::new(0.3, 0.0, -0.2);
    let plant = QuadrotorPlant::new(Preset::ALL[0].params(), G).unwrap();
    for base in [hover, moving] {
        assert!(base.plainly_within(&bounds));
        for c in 0..STATE {
            for poison in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut x = packed(&base);
                x[c] = poison;
                let s = unpacked(&x);
                assert!(!s.plainly_within(&bounds), "component {c} = {poison}");
                let block = StateBlock::splat(&s);
                assert_eq!(block.plainly_within(&bounds), [false; LANES]);
                for kernel in [Kernel::Avx512, Kernel::Avx2, Kernel::Baseline] {
                    let batch = BatchPlant::new(plant.clone()).with_kernel(kernel);
                    assert_eq!(batch.plainly_within(&block, &bounds), [false; LANES]);
                }
            }
        }
    }
}

#[test]
fn a_batch_flies_like_its_vehicles_alone_through_ground_contact() {
    // Mixed vehicles: some hovering, one falling onto the ground, one resting.
    let plant = QuadrotorPlant::new(Preset::Iris.params(), G).unwrap();
    let w = plant.params().hover_rotor_speed_radps(G);
    let mut starts: Vec<QuadState> = (0..11)
        .map(|i| QuadState::at_rest(Vector3::new(i as f64, 0.0, 5.0), 0.1 * i as f64, w))
        .collect();
    starts[3].position_m.z = 0.02;
    starts[3].velocity_mps.z = -1.0;
    starts[7].position_m.z = 0.0;
    let mut batch = QuadBatch::new(plant.clone(), &starts);
    let mut single = starts.clone();
    for k in 0..500 {
        let mut contacts = Vec::new();
        for (i, s) in single.iter_mut().enumerate() {
            let input = PlantInput {
                rotor_speed_cmd_radps: [w * (0.9 + 0.01 * i as f64); 4],
                wind_world_mps: Vector3::new(1.0, 0.0, 0.0) * (k as f64 * 0.01).sin(),
                ..Default::default()
            };
            batch.set_input(i, &input);
            let (next, contact) = plant.step(s, &input, 0.001);
            let (reference, reference_contact) = plant.step_reference(s, &input, 0.001);
            assert!(relative_gap(s, &next, &reference) <= REFERENCE_GAP);
            assert!(same_contact(contact, reference_contact));
            *s = next;
            contacts.push(contact);
        }
        batch.step(0.001);
        for (i, s) in single.iter().enumerate() {
            assert_eq!(bits(&batch.state(i)), bits(s), "vehicle {i} step {k}");
            assert_eq!(batch.contact(i), contacts[i], "vehicle {i} step {k}");
        }
    }
    assert_eq!(batch.len(), 11);
    assert_eq!(batch.contact(7), GroundContact::OnGround);
}
