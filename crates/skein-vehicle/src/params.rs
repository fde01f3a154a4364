//! Vehicle constants. Every field carries its unit in its name; every preset value
//! carries its source in [`Preset::sources`].
//!
//! Symbols follow the paper's Eqs 7–8: `b` thrust coefficient, `C` reaction-torque
//! coefficient, `l` arm length, `I1..I3` principal inertias, `K1..K6` drag
//! coefficients.

use crate::VehicleError;

/// Rotor layout in the body frame (x forward, y left, z up).
///
/// Rotors are numbered clockwise seen from above, starting at the front (`Plus`) or
/// front-right (`X`) rotor; odd rotors spin clockwise and even rotors
/// counter-clockwise, per the paper's assumption (8). See `docs/model.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameLayout {
    /// Rotors on the body axes: 1 front (+x), 2 right (−y), 3 back (−x), 4 left (+y).
    Plus,
    /// Rotors on the diagonals: 1 front-right, 2 back-right, 3 back-left, 4 front-left.
    X,
}

impl FrameLayout {
    pub fn name(self) -> &'static str {
        match self {
            FrameLayout::Plus => "plus",
            FrameLayout::X => "x",
        }
    }
}

/// How the mixer keeps the roll and pitch torque when the rotors saturate: PX4's
/// `MC_AIRMODE` (src/lib/mixer_module/params.c).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Airmode {
    /// PX4's default (`MC_AIRMODE` = 0), every preset's: the collective is never
    /// raised to make room for roll and pitch; at the bottom of the rotors'
    /// range the torque gives way, at the top the collective may still be
    /// lowered (docs/vehicles.md, "Mixer saturation").
    Off,
    /// `MC_AIRMODE` = 1: the collective moves either way to keep the whole roll
    /// and pitch torque (at low thrust the vehicle climbs while it holds its
    /// attitude, and a vehicle braking hard at low collective loses the
    /// vertical control its braking needs).
    RollPitch,
}

impl Airmode {
    pub fn name(self) -> &'static str {
        match self {
            Airmode::Off => "off",
            Airmode::RollPitch => "roll-pitch",
        }
    }

    /// The mode named `name` ("off" or "roll-pitch").
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "off" => Some(Airmode::Off),
            "roll-pitch" => Some(Airmode::RollPitch),
            _ => None,
        }
    }
}

/// The constants of one quadrotor.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    /// Total mass m.
    pub mass_kg: f64,
    /// Principal moment of inertia I1 about body x.
    pub ixx_kg_m2: f64,
    /// Principal moment of inertia I2 about body y.
    pub iyy_kg_m2: f64,
    /// Principal moment of inertia I3 about body z.
    pub izz_kg_m2: f64,
    pub frame: FrameLayout,
    /// The mixer's saturation policy ([`Airmode`]).
    pub airmode: Airmode,
    /// l: distance from the centre of mass to each rotor axis.
    pub arm_length_m: f64,
    /// For `X` frames: angle between body +x and the arm of rotor 1 (45° for a
    /// symmetric frame). Ignored for `Plus`.
    pub arm_angle_deg: f64,
    /// b: rotor thrust = b ω².
    pub thrust_coeff_n_per_radps2: f64,
    /// C: rotor reaction torque = C ω².
    pub torque_coeff_nm_per_radps2: f64,
    /// J_r: inertia of one rotor (propeller and motor bell) about its spin axis.
    pub rotor_inertia_kg_m2: f64,
    /// First-order motor lag while spinning up.
    pub motor_time_constant_up_s: f64,
    /// First-order motor lag while spinning down.
    pub motor_time_constant_down_s: f64,
    /// Lowest commanded rotor speed while armed (idle).
    pub rotor_speed_min_radps: f64,
    pub rotor_speed_max_radps: f64,
    /// K1: translational drag along world x, force = −K1 (ẋ − wind_x).
    pub k1_n_s_per_m: f64,
    /// K2: translational drag along world y.
    pub k2_n_s_per_m: f64,
    /// K3: translational drag along world z.
    pub k3_n_s_per_m: f64,
    /// K4: roll damping, torque = −l K4 p.
    pub k4_n_s_per_rad: f64,
    /// K5: pitch damping, torque = −l K5 q.
    pub k5_n_s_per_rad: f64,
    /// K6: yaw damping, torque = −K6 r.
    pub k6_n_m_s_per_rad: f64,
    /// Radius of the sphere that encloses the vehicle with its propellers (collisions).
    pub body_radius_m: f64,
    /// Largest tilt the inner loop commands.
    pub max_tilt_deg: f64,
    /// Natural frequency of the roll/pitch attitude loop.
    pub attitude_natural_freq_radps: f64,
    /// Natural frequency of the yaw loop.
    pub yaw_natural_freq_radps: f64,
    /// Damping ratio of the attitude loops.
    pub attitude_damping_ratio: f64,
}

/// Where a preset constant comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamSource {
    pub field: &'static str,
    pub unit: &'static str,
    pub source: &'static str,
}

/// A named vehicle preset with the provenance of every constant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Gazebo iris (PX4 SITL), ≈ 1.5 kg.
    Iris,
    /// DJI Matrice 300 RTK class, ≈ 6.3 kg, 895 mm wheelbase.
    M300,
    /// Bitcraze Crazyflie 2.1, ≈ 30 g with battery, 92 mm motor to motor.
    Crazyflie,
}

/// Names of the numeric fields of [`VehicleParams`], as used in scenario overrides.
pub const NUMERIC_FIELDS: &[&str] = &[
    "mass_kg",
    "ixx_kg_m2",
    "iyy_kg_m2",
    "izz_kg_m2",
    "arm_length_m",
    "arm_angle_deg",
    "thrust_coeff_n_per_radps2",
    "torque_coeff_nm_per_radps2",
    "rotor_inertia_kg_m2",
    "motor_time_constant_up_s",
    "motor_time_constant_down_s",
    "rotor_speed_min_radps",
    "rotor_speed_max_radps",
    "k1_n_s_per_m",
    "k2_n_s_per_m",
    "k3_n_s_per_m",
    "k4_n_s_per_rad",
    "k5_n_s_per_rad",
    "k6_n_m_s_per_rad",
    "body_radius_m",
    "max_tilt_deg",
    "attitude_natural_freq_radps",
    "yaw_natural_freq_radps",
    "attitude_damping_ratio",
];

const PX4_IRIS: &str = "PX4-SITL_gazebo models/iris/iris.sdf";

/// Every preset's mixer policy and why (the same for the three).
const AIRMODE_SOURCE: &str = "PX4's default MC_AIRMODE = 0 (src/lib/mixer_module/params.c); with MC_AIRMODE = 1 a braking vehicle at low collective has it raised for torque, climbs and loses its braking: in the paper's field the iris at mass 0.8 collided in 9–12 of 20 seeds, the M300 at mass 0.8 in a cross wind in 17 of 32 runs (docs/vehicles.md, \"Mixer saturation\")";

const IRIS_SOURCES: &[ParamSource] = &[
    ParamSource { field: "mass_kg", unit: "kg", source: "PX4-SITL_gazebo iris.sdf: base_link 1.5 kg + 4 rotors × 0.005 kg" },
    ParamSource { field: "ixx_kg_m2", unit: "kg m²", source: "PX4-SITL_gazebo iris.sdf base_link ixx (rotor links neglected)" },
    ParamSource { field: "iyy_kg_m2", unit: "kg m²", source: "PX4-SITL_gazebo iris.sdf base_link iyy" },
    ParamSource { field: "izz_kg_m2", unit: "kg m²", source: "PX4-SITL_gazebo iris.sdf base_link izz" },
    ParamSource { field: "frame", unit: "-", source: "iris.sdf rotor poses (±0.13, ±0.22/0.20) m: an X layout" },
    ParamSource { field: "airmode", unit: "-", source: AIRMODE_SOURCE },
    ParamSource { field: "arm_length_m", unit: "m", source: "iris.sdf front rotor pose (0.13, 0.22): √(0.13² + 0.22²); rear arms (0.20 m lateral) averaged to the front geometry" },
    ParamSource { field: "arm_angle_deg", unit: "deg", source: "atan2(0.22, 0.13) from the iris.sdf rotor poses" },
    ParamSource { field: "thrust_coeff_n_per_radps2", unit: "N/(rad/s)²", source: "iris.sdf motorConstant 5.84e-06" },
    ParamSource { field: "torque_coeff_nm_per_radps2", unit: "N m/(rad/s)²", source: "shaft power of a 10-inch rotor at the hover thrust 3.73 N: momentum theory with figure of merit 0.6, P = T^1.5/(FM √(2ρA)) = 34 W at 799 rad/s, C = P/ω³ (iris.sdf's momentConstant 0.06 × motorConstant would give 4× that power: 715 W to hover 1.5 kg; docs/vehicles.md)" },
    ParamSource { field: "rotor_inertia_kg_m2", unit: "kg m²", source: "iris.sdf rotor link: its 0.005 kg as a rod across the 0.256 m propeller, m d²/12 = 2.73e-5 (the link's izz 0.000274004 is ten times that, a 51 g rod, and makes the spin-up reaction 200× the drag torque in yaw; docs/robustness.md)" },
    ParamSource { field: "motor_time_constant_up_s", unit: "s", source: "iris.sdf timeConstantUp 0.0125" },
    ParamSource { field: "motor_time_constant_down_s", unit: "s", source: "iris.sdf timeConstantDown 0.025" },
    ParamSource { field: "rotor_speed_min_radps", unit: "rad/s", source: "iris.sdf mavlink interface zero_position_armed 100 (armed idle)" },
    ParamSource { field: "rotor_speed_max_radps", unit: "rad/s", source: "iris.sdf maxRotVelocity 1100" },
    ParamSource { field: "k1_n_s_per_m", unit: "N s/m", source: "RotorS rotor_drag_coefficient 8.06428e-05 N s/(m rad) × hover speed 799 rad/s × 4 rotors (PX4's 1.75e-04 would give 0.56)" },
    ParamSource { field: "k2_n_s_per_m", unit: "N s/m", source: "as k1 (symmetric rotor drag)" },
    ParamSource { field: "k3_n_s_per_m", unit: "N s/m", source: "assumed equal to k1: the Gazebo motor model has no axial drag term" },
    ParamSource { field: "k4_n_s_per_rad", unit: "N s/rad", source: "Zuo 2010 (IET CTA 4(11)), the model of the paper's Eq 8: K4 = 0.012" },
    ParamSource { field: "k5_n_s_per_rad", unit: "N s/rad", source: "Zuo 2010: K5 = 0.012" },
    ParamSource { field: "k6_n_m_s_per_rad", unit: "N m s/rad", source: "Zuo 2010: K6 = 0.012" },
    ParamSource { field: "body_radius_m", unit: "m", source: "arm length 0.255 m + 10-inch propeller radius 0.127 m" },
    ParamSource { field: "max_tilt_deg", unit: "deg", source: "design choice below PX4's MPC_TILTMAX_AIR 45° default, keeps vertical authority at T/W 1.9" },
    ParamSource { field: "attitude_natural_freq_radps", unit: "rad/s", source: "design: 26 rad/s with the lag-aware attitude law (third pole at 4/τ) gives the realised speed the formation designs were tuned on (tracking pair 0.043 m; 22 rad/s gave 0.050 m); Fig 6 roll/pitch settle 0.42–0.49 s over 0.8–1.25× inertia; docs/robustness.md" },
    ParamSource { field: "yaw_natural_freq_radps", unit: "rad/s", source: "design: the slowest that settles the Fig 6 60° yaw step within 2 s at 1.25× inertia (1.76 s; 4 rad/s took 2.1 s)" },
    ParamSource { field: "attitude_damping_ratio", unit: "-", source: "design: 0.8, small overshoot with the motor lag" },
];

const M300_SOURCES: &[ParamSource] = &[
    ParamSource { field: "mass_kg", unit: "kg", source: "DJI M300 RTK specifications: ≈ 6.3 kg with two TB60 batteries" },
    ParamSource { field: "ixx_kg_m2", unit: "kg m²", source: "estimate: lumped model, 4.3 kg core box 0.3×0.3×0.15 m + 4 × 0.5 kg motor/arm masses at 0.4475 m" },
    ParamSource { field: "iyy_kg_m2", unit: "kg m²", source: "as ixx (symmetric X frame)" },
    ParamSource { field: "izz_kg_m2", unit: "kg m²", source: "estimate: same lumped model" },
    ParamSource { field: "frame", unit: "-", source: "DJI M300 RTK: symmetric X quadrotor" },
    ParamSource { field: "airmode", unit: "-", source: AIRMODE_SOURCE },
    ParamSource { field: "arm_length_m", unit: "m", source: "DJI M300 RTK specifications: diagonal wheelbase 895 mm / 2" },
    ParamSource { field: "arm_angle_deg", unit: "deg", source: "symmetric X frame" },
    ParamSource { field: "thrust_coeff_n_per_radps2", unit: "N/(rad/s)²", source: "estimate: 21-inch (2110) propeller, C_T ≈ 0.11 (UIUC database, comparable low-pitch props), T = C_T ρ n² D⁴; hover at ≈ 237 rad/s" },
    ParamSource { field: "torque_coeff_nm_per_radps2", unit: "N m/(rad/s)²", source: "estimate: C_P ≈ 0.045 for the same propeller class, Q = C_P/(2π) ρ n² D⁵; gives ≈ 600 W electrical hover, consistent with 548 Wh / 55 min" },
    ParamSource { field: "rotor_inertia_kg_m2", unit: "kg m²", source: "estimate: 48 g 21-inch blade pair as a rod (m D²/12) + motor bell" },
    ParamSource { field: "motor_time_constant_up_s", unit: "s", source: "estimate: scaled from iris by rotor inertia over available torque; 21-inch class" },
    ParamSource { field: "motor_time_constant_down_s", unit: "s", source: "estimate: twice the spin-up constant, as in the Gazebo models" },
    ParamSource { field: "rotor_speed_min_radps", unit: "rad/s", source: "estimate: armed idle ≈ 15 % of maximum" },
    ParamSource { field: "rotor_speed_max_radps", unit: "rad/s", source: "estimate: T/W ≈ 2.2 at 6.3 kg (≈ 1.55 at the 9 kg maximum take-off weight)" },
    ParamSource { field: "k1_n_s_per_m", unit: "N s/m", source: "estimate: iris per-rotor drag (0.064 N s/m) scaled by per-rotor thrust over hover induced velocity, 2.91/0.68 (momentum theory), × 4 rotors" },
    ParamSource { field: "k2_n_s_per_m", unit: "N s/m", source: "as k1" },
    ParamSource { field: "k3_n_s_per_m", unit: "N s/m", source: "assumed equal to k1" },
    ParamSource { field: "k4_n_s_per_rad", unit: "N s/rad", source: "Zuo 2010 K4 = 0.012 scaled by mass 6.3/2" },
    ParamSource { field: "k5_n_s_per_rad", unit: "N s/rad", source: "as k4" },
    ParamSource { field: "k6_n_m_s_per_rad", unit: "N m s/rad", source: "as k4" },
    ParamSource { field: "body_radius_m", unit: "m", source: "arm length 0.4475 m + 21-inch propeller radius 0.267 m" },
    ParamSource { field: "max_tilt_deg", unit: "deg", source: "design: 30°, below the airframe's sport-mode tilt" },
    ParamSource { field: "attitude_natural_freq_radps", unit: "rad/s", source: "design: with the lag-aware attitude law (third pole at 4/τ) against the 40/80 ms motor lags, a sweep over 9/12/15 rad/s: Fig 6 roll/pitch settle 0.61/0.54/0.47 s, formation pair (chosen design) worst over seeds 0.037/0.029/0.025 m, PID worst over the robustness envelope 0.015/0.020/0.024 m; inner bandwidth 12.8 rad/s at 15 (the plain PD was fastest at 9: 0.78 s); docs/robustness.md" },
    ParamSource { field: "yaw_natural_freq_radps", unit: "rad/s", source: "design: the slowest that settles the Fig 6 60° yaw step within 2 s at 1.25× inertia (1.7 s; 3 rad/s took 2.7 s), torque-authority limited beyond" },
    ParamSource { field: "attitude_damping_ratio", unit: "-", source: "design: 0.8" },
];

const CRAZYFLIE_SOURCES: &[ParamSource] = &[
    ParamSource { field: "mass_kg", unit: "kg", source: "Bitcraze Crazyflie 2.1 datasheet: 27 g take-off weight; 30 g with a marker deck as in RotorPy's crazyflie parameters (UPenn MEAM 620 flightsim crazyflie_params.py)" },
    ParamSource { field: "ixx_kg_m2", unit: "kg m²", source: "RotorPy / MEAM 620 crazyflie_params.py Ixx 1.43e-5 (Förster 2015, ETH system identification of the Crazyflie 2.0: 1.395e-5)" },
    ParamSource { field: "iyy_kg_m2", unit: "kg m²", source: "RotorPy crazyflie Iyy 1.43e-5 (Förster 2015: 1.436e-5)" },
    ParamSource { field: "izz_kg_m2", unit: "kg m²", source: "RotorPy crazyflie Izz 2.89e-5 (Förster 2015: 2.173e-5)" },
    ParamSource { field: "frame", unit: "-", source: "Crazyflie 2.1: X quadrotor, motors on the diagonals" },
    ParamSource { field: "airmode", unit: "-", source: AIRMODE_SOURCE },
    ParamSource { field: "arm_length_m", unit: "m", source: "Bitcraze: 92 mm motor to motor diagonal / 2 = 0.046 m (RotorPy arm_length 0.046)" },
    ParamSource { field: "arm_angle_deg", unit: "deg", source: "symmetric X frame" },
    ParamSource { field: "thrust_coeff_n_per_radps2", unit: "N/(rad/s)²", source: "RotorPy / MEAM 620 k_thrust 2.3e-8, from 14.5 g thrust per rotor at 2500 rad/s (Bitcraze thrust investigations)" },
    ParamSource { field: "torque_coeff_nm_per_radps2", unit: "N m/(rad/s)²", source: "Förster 2015 torque-to-thrust ratio 0.005964 m × k_thrust 2.3e-8; gives 3.1 W shaft power in hover, 6.9 W electrical with the energy model, against 7.9 W from the published 7 min on 0.925 Wh" },
    ParamSource { field: "rotor_inertia_kg_m2", unit: "kg m²", source: "estimate: 0.3 g 46 mm propeller as a rod (m d²/12 = 5.3e-8) + 7 mm coreless motor rotor ≈ 1e-8" },
    ParamSource { field: "motor_time_constant_up_s", unit: "s", source: "estimate: 7×16 mm coreless motors with 46 mm propellers, first-order thrust response ≈ 20 ms (order of the step responses in Förster 2015 and Bitcraze's thrust stand measurements)" },
    ParamSource { field: "motor_time_constant_down_s", unit: "s", source: "estimate: twice the spin-up constant: the brushed-motor MOSFET driver does not brake" },
    ParamSource { field: "rotor_speed_min_radps", unit: "rad/s", source: "Crazyflie firmware idle thrust 0 (motors stop at zero PWM); RotorPy rotor_speed_min 0" },
    ParamSource { field: "rotor_speed_max_radps", unit: "rad/s", source: "RotorPy / MEAM 620 rotor_speed_max 2500 rad/s (T/W 1.95 at 30 g)" },
    ParamSource { field: "k1_n_s_per_m", unit: "N s/m", source: "Förster 2015 rotor drag K_aero,xy 9.1785e-7 N s/(m rad) × 4 × hover speed 1788 rad/s" },
    ParamSource { field: "k2_n_s_per_m", unit: "N s/m", source: "as k1" },
    ParamSource { field: "k3_n_s_per_m", unit: "N s/m", source: "Förster 2015 K_aero,z 10.311e-7 N s/(m rad) × 4 × 1788 rad/s" },
    ParamSource { field: "k4_n_s_per_rad", unit: "N s/rad", source: "Zuo 2010 K4 = 0.012 scaled by mass 0.03/2" },
    ParamSource { field: "k5_n_s_per_rad", unit: "N s/rad", source: "as k4" },
    ParamSource { field: "k6_n_m_s_per_rad", unit: "N m s/rad", source: "as k4" },
    ParamSource { field: "body_radius_m", unit: "m", source: "arm length 0.046 m + 46 mm propeller radius 0.023 m + guard margin 0.006 m" },
    ParamSource { field: "max_tilt_deg", unit: "deg", source: "design: 30°, within the Crazyflie firmware's default attitude limits for position mode" },
    ParamSource { field: "attitude_natural_freq_radps", unit: "rad/s", source: "design: 22 rad/s against a 30 ms mean motor lag; inner bandwidth 18.9 rad/s with the lag-aware law (third pole at 4/τ)" },
    ParamSource { field: "yaw_natural_freq_radps", unit: "rad/s", source: "design: the Fig 6 60° yaw step within 2 s over 0.8–1.25× inertia (1.3–1.4 s; 5 rad/s took 2.2 s: the spin-up reaction of the rotors is 6× their drag torque)" },
    ParamSource { field: "attitude_damping_ratio", unit: "-", source: "design: 0.8" },
];

impl Preset {
    pub const ALL: [Preset; 3] = [Preset::Iris, Preset::M300, Preset::Crazyflie];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Iris => "iris",
            Preset::M300 => "m300",
            Preset::Crazyflie => "crazyflie",
        }
    }

    pub fn from_name(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }

    pub fn description(self) -> &'static str {
        match self {
            Preset::Iris => "Gazebo iris (PX4 SITL) class quadrotor, 1.52 kg, X frame",
            Preset::M300 => "DJI Matrice 300 RTK class quadrotor, 6.3 kg, 895 mm wheelbase",
            Preset::Crazyflie => {
                "Bitcraze Crazyflie 2.1 nano quadrotor, 30 g, 92 mm motor to motor"
            }
        }
    }

    pub fn sources(self) -> &'static [ParamSource] {
        match self {
            Preset::Iris => IRIS_SOURCES,
            Preset::M300 => M300_SOURCES,
            Preset::Crazyflie => CRAZYFLIE_SOURCES,
        }
    }

    /// Short provenance tag of the preset's main reference.
    pub fn reference(self) -> &'static str {
        match self {
            Preset::Iris => PX4_IRIS,
            Preset::M300 => "DJI M300 RTK specifications and propeller-theory estimates",
            Preset::Crazyflie => "RotorPy / UPenn MEAM 620 Crazyflie parameters and Förster 2015 (ETH) system identification",
        }
    }

    pub fn params(self) -> VehicleParams {
        match self {
            Preset::Iris => VehicleParams {
                mass_kg: 1.52,
                ixx_kg_m2: 0.029125,
                iyy_kg_m2: 0.029125,
                izz_kg_m2: 0.055225,
                frame: FrameLayout::X,
                airmode: Airmode::Off,
                arm_length_m: 0.2555,
                arm_angle_deg: 59.42,
                thrust_coeff_n_per_radps2: 5.84e-6,
                torque_coeff_nm_per_radps2: 6.7e-8,
                rotor_inertia_kg_m2: 2.73e-5,
                motor_time_constant_up_s: 0.0125,
                motor_time_constant_down_s: 0.025,
                rotor_speed_min_radps: 100.0,
                rotor_speed_max_radps: 1100.0,
                k1_n_s_per_m: 0.26,
                k2_n_s_per_m: 0.26,
                k3_n_s_per_m: 0.26,
                k4_n_s_per_rad: 0.012,
                k5_n_s_per_rad: 0.012,
                k6_n_m_s_per_rad: 0.012,
                body_radius_m: 0.38,
                max_tilt_deg: 35.0,
                attitude_natural_freq_radps: 26.0,
                yaw_natural_freq_radps: 5.0,
                attitude_damping_ratio: 0.8,
            },
            Preset::M300 => VehicleParams {
                mass_kg: 6.3,
                ixx_kg_m2: 0.24,
                iyy_kg_m2: 0.24,
                izz_kg_m2: 0.465,
                frame: FrameLayout::X,
                airmode: Airmode::Off,
                arm_length_m: 0.4475,
                arm_angle_deg: 45.0,
                thrust_coeff_n_per_radps2: 2.76e-4,
                torque_coeff_nm_per_radps2: 9.6e-6,
                rotor_inertia_kg_m2: 1.3e-3,
                motor_time_constant_up_s: 0.04,
                motor_time_constant_down_s: 0.08,
                rotor_speed_min_radps: 50.0,
                rotor_speed_max_radps: 350.0,
                k1_n_s_per_m: 1.1,
                k2_n_s_per_m: 1.1,
                k3_n_s_per_m: 1.1,
                k4_n_s_per_rad: 0.038,
                k5_n_s_per_rad: 0.038,
                k6_n_m_s_per_rad: 0.038,
                body_radius_m: 0.715,
                max_tilt_deg: 30.0,
                attitude_natural_freq_radps: 15.0,
                yaw_natural_freq_radps: 5.0,
                attitude_damping_ratio: 0.8,
            },
            Preset::Crazyflie => VehicleParams {
                mass_kg: 0.03,
                ixx_kg_m2: 1.43e-5,
                iyy_kg_m2: 1.43e-5,
                izz_kg_m2: 2.89e-5,
                frame: FrameLayout::X,
                airmode: Airmode::Off,
                arm_length_m: 0.046,
                arm_angle_deg: 45.0,
                thrust_coeff_n_per_radps2: 2.3e-8,
                torque_coeff_nm_per_radps2: 1.372e-10,
                rotor_inertia_kg_m2: 6.3e-8,
                motor_time_constant_up_s: 0.02,
                motor_time_constant_down_s: 0.04,
                rotor_speed_min_radps: 0.0,
                rotor_speed_max_radps: 2500.0,
                k1_n_s_per_m: 6.56e-3,
                k2_n_s_per_m: 6.56e-3,
                k3_n_s_per_m: 7.37e-3,
                k4_n_s_per_rad: 1.8e-4,
                k5_n_s_per_rad: 1.8e-4,
                k6_n_m_s_per_rad: 1.8e-4,
                body_radius_m: 0.075,
                max_tilt_deg: 30.0,
                attitude_natural_freq_radps: 22.0,
                yaw_natural_freq_radps: 7.0,
                attitude_damping_ratio: 0.8,
            },
        }
    }
}

impl VehicleParams {
    /// Mutable access to a numeric field by its scenario name (for overrides).
    pub fn numeric_field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "mass_kg" => &mut self.mass_kg,
            "ixx_kg_m2" => &mut self.ixx_kg_m2,
            "iyy_kg_m2" => &mut self.iyy_kg_m2,
            "izz_kg_m2" => &mut self.izz_kg_m2,
            "arm_length_m" => &mut self.arm_length_m,
            "arm_angle_deg" => &mut self.arm_angle_deg,
            "thrust_coeff_n_per_radps2" => &mut self.thrust_coeff_n_per_radps2,
            "torque_coeff_nm_per_radps2" => &mut self.torque_coeff_nm_per_radps2,
            "rotor_inertia_kg_m2" => &mut self.rotor_inertia_kg_m2,
            "motor_time_constant_up_s" => &mut self.motor_time_constant_up_s,
            "motor_time_constant_down_s" => &mut self.motor_time_constant_down_s,
            "rotor_speed_min_radps" => &mut self.rotor_speed_min_radps,
            "rotor_speed_max_radps" => &mut self.rotor_speed_max_radps,
            "k1_n_s_per_m" => &mut self.k1_n_s_per_m,
            "k2_n_s_per_m" => &mut self.k2_n_s_per_m,
            "k3_n_s_per_m" => &mut self.k3_n_s_per_m,
            "k4_n_s_per_rad" => &mut self.k4_n_s_per_rad,
            "k5_n_s_per_rad" => &mut self.k5_n_s_per_rad,
            "k6_n_m_s_per_rad" => &mut self.k6_n_m_s_per_rad,
            "body_radius_m" => &mut self.body_radius_m,
            "max_tilt_deg" => &mut self.max_tilt_deg,
            "attitude_natural_freq_radps" => &mut self.attitude_natural_freq_radps,
            "yaw_natural_freq_radps" => &mut self.yaw_natural_freq_radps,
            "attitude_damping_ratio" => &mut self.attitude_damping_ratio,
            _ => return None,
        })
    }

    /// The numeric fields as (name, value) pairs, in [`NUMERIC_FIELDS`] order.
    pub fn numeric_fields(&self) -> Vec<(&'static str, f64)> {
        let mut copy = self.clone();
        NUMERIC_FIELDS
            .iter()
            .map(|&name| (name, *copy.numeric_field_mut(name).expect("listed field")))
            .collect()
    }

    /// Inertia diagonal [I1, I2, I3].
    pub fn inertia_diag_kg_m2(&self) -> [f64; 3] {
        [self.ixx_kg_m2, self.iyy_kg_m2, self.izz_kg_m2]
    }

    /// Translational drag diagonal [K1, K2, K3].
    pub fn drag_diag_n_s_per_m(&self) -> [f64; 3] {
        [self.k1_n_s_per_m, self.k2_n_s_per_m, self.k3_n_s_per_m]
    }

    /// Rotor speed at which four rotors carry the weight.
    pub fn hover_rotor_speed_radps(&self, gravity_mps2: f64) -> f64 {
        (self.mass_kg * gravity_mps2 / (4.0 * self.thrust_coeff_n_per_radps2)).sqrt()
    }

    /// Checks every constant for range and consistency.
    pub fn validate(&self, gravity_mps2: f64) -> Result<(), VehicleError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("ixx_kg_m2", self.ixx_kg_m2),
            ("iyy_kg_m2", self.iyy_kg_m2),
            ("izz_kg_m2", self.izz_kg_m2),
            ("arm_length_m", self.arm_length_m),
            ("thrust_coeff_n_per_radps2", self.thrust_coeff_n_per_radps2),
            (
                "torque_coeff_nm_per_radps2",
                self.torque_coeff_nm_per_radps2,
            ),
            ("motor_time_constant_up_s", self.motor_time_constant_up_s),
            (
                "motor_time_constant_down_s",
                self.motor_time_constant_down_s,
            ),
            ("rotor_speed_max_radps", self.rotor_speed_max_radps),
            ("body_radius_m", self.body_radius_m),
            ("max_tilt_deg", self.max_tilt_deg),
            (
                "attitude_natural_freq_radps",
                self.attitude_natural_freq_radps,
            ),
            ("yaw_natural_freq_radps", self.yaw_natural_freq_radps),
            ("attitude_damping_ratio", self.attitude_damping_ratio),
        ];
        for (field, value) in self.numeric_fields() {
            if !value.is_finite() {
                return Err(VehicleError::InvalidParameter {
                    field,
                    value,
                    reason: "must be a finite number",
                });
            }
        }
        for (field, value) in positive {
            if value <= 0.0 {
                return Err(VehicleError::InvalidParameter {
                    field,
                    value,
                    reason: "must be positive",
                });
            }
        }
        let non_negative = [
            ("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2),
            ("rotor_speed_min_radps", self.rotor_speed_min_radps),
            ("k1_n_s_per_m", self.k1_n_s_per_m),
            ("k2_n_s_per_m", self.k2_n_s_per_m),
            ("k3_n_s_per_m", self.k3_n_s_per_m),
            ("k4_n_s_per_rad", self.k4_n_s_per_rad),
            ("k5_n_s_per_rad", self.k5_n_s_per_rad),
            ("k6_n_m_s_per_rad", self.k6_n_m_s_per_rad),
        ];
        for (field, value) in non_negative {
            if value < 0.0 {
                return Err(VehicleError::InvalidParameter {
                    field,
                    value,
                    reason: "must not be negative",
                });
            }
        }
        if self.rotor_speed_min_radps >= self.rotor_speed_max_radps {
            return Err(VehicleError::InvalidParameter {
                field: "rotor_speed_min_radps",
                value: self.rotor_speed_min_radps,
                reason: "must be below rotor_speed_max_radps",
            });
        }
        if self.max_tilt_deg >= 80.0 {
            return Err(VehicleError::InvalidParameter {
                field: "max_tilt_deg",
                value: self.max_tilt_deg,
                reason: "must be below 80° (assumption (7) keeps |roll|, |pitch| < 90°)",
            });
        }
        if self.frame == FrameLayout::X && !(5.0..=85.0).contains(&self.arm_angle_deg) {
            return Err(VehicleError::InvalidParameter {
                field: "arm_angle_deg",
                value: self.arm_angle_deg,
                reason: "must lie in [5°, 85°] for an X frame",
            });
        }
        let max_thrust_n =
            4.0 * self.thrust_coeff_n_per_radps2 * self.rotor_speed_max_radps.powi(2);
        let weight_n = self.mass_kg * gravity_mps2;
        if max_thrust_n <= 1.05 * weight_n {
            return Err(VehicleError::CannotHover {
                max_thrust_n,
                weight_n,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_math::STANDARD_GRAVITY_MPS2 as G;

    #[test]
    fn every_preset_constant_has_a_source() {
        for preset in Preset::ALL {
            let sources = preset.sources();
            for field in NUMERIC_FIELDS.iter().chain(["frame", "airmode"].iter()) {
                let hits = sources.iter().filter(|s| s.field == *field).count();
                assert_eq!(hits, 1, "{} field {field}", preset.name());
            }
            assert_eq!(sources.len(), NUMERIC_FIELDS.len() + 2);
            assert!(sources
                .iter()
                .all(|s| !s.source.is_empty() && !s.unit.is_empty()));
        }
    }

    #[test]
    fn presets_are_valid_and_can_hover() {
        for preset in Preset::ALL {
            preset.params().validate(G).unwrap();
        }
        let iris = Preset::Iris.params();
        let hover = iris.hover_rotor_speed_radps(G);
        assert!((790.0..810.0).contains(&hover), "iris hover {hover}");
        let m300 = Preset::M300.params();
        let hover = m300.hover_rotor_speed_radps(G);
        assert!((230.0..245.0).contains(&hover), "m300 hover {hover}");
        let cf = Preset::Crazyflie.params();
        let hover = cf.hover_rotor_speed_radps(G);
        assert!((1750.0..1820.0).contains(&hover), "crazyflie hover {hover}");
    }

    #[test]
    fn invalid_parameters_are_named() {
        let mut p = Preset::Iris.params();
        p.mass_kg = f64::NAN;
        let err = p.validate(G).unwrap_err();
        assert!(err.to_string().contains("mass_kg"), "{err}");
        let mut p = Preset::Iris.params();
        p.rotor_speed_max_radps = 500.0;
        assert!(matches!(
            p.validate(G),
            Err(VehicleError::CannotHover { .. })
        ));
    }

    #[test]
    fn numeric_field_names_resolve() {
        let mut p = Preset::Iris.params();
        for name in NUMERIC_FIELDS {
            assert!(p.numeric_field_mut(name).is_some(), "{name}");
        }
        assert!(p.numeric_field_mut("mass").is_none());
    }
}
