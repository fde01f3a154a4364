//! Skein's values as ROS 2 messages in CDR (the field order of the definitions
//! in [`crate::schema`]). Pure.

use crate::cdr::Cdr;
use nalgebra::{UnitQuaternion, Vector3};
use skein_avoid::Obstacle;

fn header(c: &mut Cdr, t_ns: u64, frame: &str) {
    let sec = (t_ns / 1_000_000_000) as i32;
    let nanosec = (t_ns % 1_000_000_000) as u32;
    c.i32(sec).u32(nanosec).string(frame);
}

fn time(c: &mut Cdr, t_ns: u64) {
    c.i32((t_ns / 1_000_000_000) as i32)
        .u32((t_ns % 1_000_000_000) as u32);
}

fn vector3(c: &mut Cdr, v: &Vector3<f64>) {
    c.f64(v.x).f64(v.y).f64(v.z);
}

fn quaternion(c: &mut Cdr, q: &UnitQuaternion<f64>) {
    c.f64(q.i).f64(q.j).f64(q.k).f64(q.w);
}

fn pose(c: &mut Cdr, p: &Vector3<f64>, q: &UnitQuaternion<f64>) {
    vector3(c, p);
    quaternion(c, q);
}

pub fn pose_stamped(t_ns: u64, frame: &str, p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Vec<u8> {
    let mut c = Cdr::new();
    header(&mut c, t_ns, frame);
    pose(&mut c, p, q);
    c.finish()
}

/// nav_msgs/Odometry: the pose in the world frame, the twist in the body frame
/// (`child`), as REP 105 has it. No covariance is known: all zeros.
pub fn odometry(
    t_ns: u64,
    child: &str,
    p: &Vector3<f64>,
    q: &UnitQuaternion<f64>,
    body_velocity_mps: &Vector3<f64>,
    body_rates_radps: &Vector3<f64>,
) -> Vec<u8> {
    let mut c = Cdr::new();
    header(&mut c, t_ns, crate::WORLD_FRAME);
    c.string(child);
    pose(&mut c, p, q);
    c.f64s(&[0.0; 36]);
    vector3(&mut c, body_velocity_mps);
    vector3(&mut c, body_rates_radps);
    c.f64s(&[0.0; 36]);
    c.finish()
}

pub fn accel_stamped(t_ns: u64, frame: &str, linear_mps2: &Vector3<f64>) -> Vec<u8> {
    let mut c = Cdr::new();
    header(&mut c, t_ns, frame);
    vector3(&mut c, linear_mps2);
    vector3(&mut c, &Vector3::zeros());
    c.finish()
}

pub fn vector3_stamped(t_ns: u64, frame: &str, v: &Vector3<f64>) -> Vec<u8> {
    let mut c = Cdr::new();
    header(&mut c, t_ns, frame);
    vector3(&mut c, v);
    c.finish()
}

/// std_msgs/Float64MultiArray of one dimension named `label`.
pub fn float64_array(label: &str, data: &[f64]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.len(1)
        .string(label)
        .u32(data.len() as u32)
        .u32(data.len() as u32);
    c.u32(0); // data_offset
    c.len(data.len()).f64s(data);
    c.finish()
}

pub fn tf_message(
    t_ns: u64,
    parent: &str,
    child: &str,
    p: &Vector3<f64>,
    q: &UnitQuaternion<f64>,
) -> Vec<u8> {
    let mut c = Cdr::new();
    c.len(1);
    header(&mut c, t_ns, parent);
    c.string(child);
    vector3(&mut c, p);
    quaternion(&mut c, q);
    c.finish()
}

pub fn string(s: &str) -> Vec<u8> {
    let mut c = Cdr::new();
    c.string(s);
    c.finish()
}

pub fn transmission(
    t_ns: u64,
    sender: u32,
    kind: &str,
    receivers: &[u32],
    lost: &[u32],
) -> Vec<u8> {
    let mut c = Cdr::new();
    header(&mut c, t_ns, "");
    c.u32(sender).string(kind);
    c.len(receivers.len());
    for r in receivers {
        c.u32(*r);
    }
    c.len(lost.len());
    for l in lost {
        c.u32(*l);
    }
    c.finish()
}

pub fn attack_window(start_ns: u64, end_ns: u64, model: &str) -> Vec<u8> {
    let mut c = Cdr::new();
    header(&mut c, start_ns, "");
    time(&mut c, start_ns);
    time(&mut c, end_ns);
    c.string(model);
    c.finish()
}

/// visualization_msgs/Marker's `type` values used here.
const CUBE: i32 = 1;
const SPHERE: i32 = 2;
const CYLINDER: i32 = 3;

/// A column drawn this tall when it has no top (m).
const UNBOUNDED_COLUMN_M: f64 = 50.0;

struct Shape {
    kind: i32,
    centre_m: Vector3<f64>,
    scale_m: Vector3<f64>,
}

/// An obstacle's solid, grown by `margin_m` on every side.
fn shape(o: &Obstacle, margin_m: f64) -> Shape {
    match *o {
        Obstacle::Column {
            center_m,
            radius_m,
            height_m,
        } => {
            let h = height_m.unwrap_or(UNBOUNDED_COLUMN_M) + margin_m;
            let d = 2.0 * (radius_m + margin_m);
            Shape {
                kind: CYLINDER,
                centre_m: Vector3::new(center_m.x, center_m.y, h / 2.0),
                scale_m: Vector3::new(d, d, h),
            }
        }
        Obstacle::Sphere { center_m, radius_m } => {
            let d = 2.0 * (radius_m + margin_m);
            Shape {
                kind: SPHERE,
                centre_m: center_m,
                scale_m: Vector3::new(d, d, d),
            }
        }
        Obstacle::Box { min_m, max_m } => Shape {
            kind: CUBE,
            centre_m: (min_m + max_m) / 2.0,
            scale_m: (max_m - min_m).add_scalar(2.0 * margin_m),
        },
    }
}

fn marker(c: &mut Cdr, t_ns: u64, ns: &str, id: i32, s: &Shape, rgba: [f32; 4]) {
    header(c, t_ns, crate::WORLD_FRAME);
    c.string(ns).i32(id).i32(s.kind).i32(0); // action ADD
    pose(c, &s.centre_m, &UnitQuaternion::identity());
    vector3(c, &s.scale_m);
    for v in rgba {
        c.f32(v);
    }
    c.i32(0).u32(0); // lifetime: forever
    c.bool(false); // frame_locked
    c.len(0); // points
    c.len(0); // colors
    c.string(""); // texture_resource
    header(c, t_ns, ""); // texture (sensor_msgs/CompressedImage)
    c.string("").len(0);
    c.len(0); // uv_coordinates
    c.string(""); // text
    c.string(""); // mesh_resource
    c.string("").len(0); // mesh_file
    c.bool(false); // mesh_use_embedded_materials
}

/// Every obstacle as a solid marker (namespace `obstacles`) and its influence
/// range as a translucent one (`influence`), ids the obstacle's index.
pub fn obstacle_markers(t_ns: u64, obstacles: &[Obstacle], influence_range_m: f64) -> Vec<u8> {
    let mut c = Cdr::new();
    c.len(2 * obstacles.len());
    for (i, o) in obstacles.iter().enumerate() {
        let id = i as i32;
        marker(
            &mut c,
            t_ns,
            "obstacles",
            id,
            &shape(o, 0.0),
            [0.45, 0.45, 0.5, 1.0],
        );
        let grown = shape(o, influence_range_m);
        marker(&mut c, t_ns, "influence", id, &grown, [1.0, 0.6, 0.1, 0.2]);
    }
    c.finish()
}
