//! Frames between Skein and an autopilot. Skein's world frame is ENU (x east,
//! y north, z up) with FLU bodies (x forward, y left, z up); PX4 and ArduPilot use
//! NED (x north, y east, z down) with FRD bodies (x forward, y right, z down).
//! Both conversions are rotations (by π about the (1, 1, 0)/√2 axis, and by π
//! about body x), each its own inverse.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// A vector in NED from the same vector in ENU (and back: the map is an involution).
pub fn ned_from_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// A vector in ENU from the same vector in NED.
pub fn enu_from_ned(v: &Vector3<f64>) -> Vector3<f64> {
    ned_from_enu(v)
}

fn ned_from_enu_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, //
        0.0, 0.0, -1.0,
    )))
}

fn flu_from_frd_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// An attitude as an autopilot reports it (NED from FRD) from Skein's (ENU from FLU).
pub fn ned_frd_from_enu_flu(world_from_body: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    ned_from_enu_rotation() * world_from_body * flu_from_frd_rotation()
}

/// Skein's attitude (ENU from FLU) from an autopilot's (NED from FRD).
pub fn enu_flu_from_ned_frd(ned_from_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    ned_from_enu_rotation().inverse() * ned_from_frd * flu_from_frd_rotation().inverse()
}

/// Roll, pitch, yaw (ZYX, NED/FRD, yaw from north towards east) of an autopilot
/// attitude.
pub fn euler_ned(ned_from_frd: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    ned_from_frd.euler_angles()
}

/// A heading in NED (from north, clockwise) from one in ENU (from east,
/// counter-clockwise), wrapped to (−π, π].
pub fn yaw_ned_from_enu(yaw_enu_rad: f64) -> f64 {
    skein_math::rotation::wrap_angle_rad(std::f64::consts::FRAC_PI_2 - yaw_enu_rad)
}

/// The inverse of [`yaw_ned_from_enu`] (the same map).
pub fn yaw_enu_from_ned(yaw_ned_rad: f64) -> f64 {
    yaw_ned_from_enu(yaw_ned_rad)
}

/// Body rates FRD from FLU (p, −q, −r).
pub fn frd_from_flu(rates: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(rates.x, -rates.y, -rates.z)
}

/// WGS-84 equatorial radius \[m\], for the local tangent-plane approximation.
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Where a local frame's origin is on the Earth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Above mean sea level.
    pub alt_m: f64,
}

impl Default for GeoOrigin {
    /// PX4 SITL's default home (Zürich, Irchel park).
    fn default() -> Self {
        Self {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 488.0,
        }
    }
}

impl GeoOrigin {
    /// Latitude, longitude \[deg\] and altitude \[m\] of a point `enu_m` from the
    /// origin, on the tangent plane (good to centimetres within a few kilometres).
    pub fn geodetic(&self, enu_m: &Vector3<f64>) -> (f64, f64, f64) {
        let lat0 = self.lat_deg.to_radians();
        let dlat = enu_m.y / EARTH_RADIUS_M;
        let dlon = enu_m.x / (EARTH_RADIUS_M * lat0.cos());
        (
            self.lat_deg + dlat.to_degrees(),
            self.lon_deg + dlon.to_degrees(),
            self.alt_m + enu_m.z,
        )
    }

    /// The inverse of [`geodetic`](Self::geodetic).
    pub fn local_enu(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
        let lat0 = self.lat_deg.to_radians();
        Vector3::new(
            (lon_deg - self.lon_deg).to_radians() * EARTH_RADIUS_M * lat0.cos(),
            (lat_deg - self.lat_deg).to_radians() * EARTH_RADIUS_M,
            alt_m - self.alt_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn axes_map_as_documented() {
        // East is NED y, north is NED x, up is −z.
        assert_eq!(ned_from_enu(&Vector3::x()), Vector3::y());
        assert_eq!(ned_from_enu(&Vector3::y()), Vector3::x());
        assert_eq!(ned_from_enu(&Vector3::z()), -Vector3::z());
        // Level, facing east in Skein: level, heading 90° in NED.
        let (roll, pitch, yaw) = euler_ned(&ned_frd_from_enu_flu(&UnitQuaternion::identity()));
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12 && (yaw - FRAC_PI_2).abs() < 1e-12);
        // Facing north in Skein (yaw π/2): heading 0 in NED.
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let (_, _, yaw) = euler_ned(&ned_frd_from_enu_flu(&q));
        assert!(yaw.abs() < 1e-12, "{yaw}");
        assert!((yaw_ned_from_enu(FRAC_PI_2)).abs() < 1e-12);
        assert!((yaw_ned_from_enu(PI) + FRAC_PI_2).abs() < 1e-12);
        // Nose up (pitch about FLU y, which points left) is nose up in FRD too.
        let up = UnitQuaternion::from_euler_angles(0.0, -0.3, 0.0);
        let (_, pitch, _) = euler_ned(&ned_frd_from_enu_flu(&up));
        assert!((pitch - 0.3).abs() < 1e-12, "{pitch}");
    }

    #[test]
    fn geodetic_round_trip_and_scale() {
        let o = GeoOrigin::default();
        let p = Vector3::new(100.0, -250.0, 12.5);
        let (lat, lon, alt) = o.geodetic(&p);
        assert!(close(&o.local_enu(lat, lon, alt), &p));
        // One degree of latitude is about 111 km.
        let north = o.local_enu(o.lat_deg + 1.0, o.lon_deg, o.alt_m);
        assert!((north.y - 111_319.5).abs() < 1.0, "{}", north.y);
    }

    proptest! {
        /// Both directions are inverse to each other, and a body vector seen in
        /// the world agrees between the frames.
        #[test]
        fn conversions_are_consistent(
            roll in -1.5f64..1.5, pitch in -1.5f64..1.5, yaw in -3.1f64..3.1,
            v in proptest::array::uniform3(-10.0f64..10.0),
        ) {
            let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            let ned = ned_frd_from_enu_flu(&q);
            prop_assert!(enu_flu_from_ned_frd(&ned).angle_to(&q) < 1e-9);
            let v = Vector3::from(v);
            prop_assert!(close(&enu_from_ned(&ned_from_enu(&v)), &v));
            // A vector fixed in the body (FLU), seen in the world, in both conventions.
            let world_enu = q * v;
            let world_ned = ned * frd_from_flu(&v);
            prop_assert!(close(&ned_from_enu(&world_enu), &world_ned));
            let (_, _, yaw_ned) = euler_ned(&ned);
            let yaw_enu = skein_math::rotation::EulerZyx::from_quaternion(&q).yaw_rad;
            let d = skein_math::rotation::wrap_angle_rad(yaw_ned - yaw_ned_from_enu(yaw_enu));
            prop_assert!(d.abs() < 1e-9 || (pitch.abs() > 1.4), "{} vs {}", yaw_ned, yaw_enu);
            prop_assert!((yaw_enu_from_ned(yaw_ned_from_enu(yaw)) - skein_math::rotation::wrap_angle_rad(yaw)).abs() < 1e-9);
        }
    }
}
