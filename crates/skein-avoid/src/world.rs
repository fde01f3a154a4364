//! Obstacles and the map that indexes them.
//!
//! Every obstacle is a convex solid. Its clearance from a UAV, modelled as a sphere
//! of radius `body_radius_m`, is the signed surface-to-surface distance: positive
//! outside, negative when the bodies overlap. The clearance's gradient (the unit
//! normal from the obstacle's nearest point to the UAV) is what the potential field
//! and the barrier function need. Because the solids are convex the distance to
//! them is a convex function, which the barrier filter relies on (docs/avoidance.md).

use nalgebra::{Vector2, Vector3};
use std::collections::HashMap;

/// A convex solid obstacle, in the world frame (z up, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obstacle {
    /// A vertical cylinder standing on the ground (z = 0) up to `height_m`
    /// (`None`: unbounded above). The paper's "multi-column obstacle map".
    Column {
        center_m: Vector2<f64>,
        radius_m: f64,
        height_m: Option<f64>,
    },
    Sphere {
        center_m: Vector3<f64>,
        radius_m: f64,
    },
    /// An axis-aligned box.
    Box {
        min_m: Vector3<f64>,
        max_m: Vector3<f64>,
    },
}

/// Why an obstacle is not a valid solid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObstacleError {
    #[error("`{field}` must be finite and positive, got {value}")]
    NotPositive { field: &'static str, value: f64 },
    #[error("`{field}` must be finite")]
    NotFinite { field: &'static str },
    #[error("box `min_m` must be below `max_m` on every axis")]
    EmptyBox,
}

/// The nearest point of an obstacle as seen from a UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Index of the obstacle in its map.
    pub index: usize,
    /// Surface-to-surface distance from the UAV's body sphere (negative: overlap).
    pub clearance_m: f64,
    /// Unit vector from the obstacle towards the UAV (the clearance's gradient).
    pub normal: Vector3<f64>,
}

fn positive(field: &'static str, value: f64) -> Result<(), ObstacleError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ObstacleError::NotPositive { field, value })
    }
}

fn finite(field: &'static str, v: &[f64]) -> Result<(), ObstacleError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ObstacleError::NotFinite { field })
    }
}

impl Obstacle {
    /// Checks that the solid is well formed.
    pub fn validate(&self) -> Result<(), ObstacleError> {
        match self {
            Obstacle::Column {
                center_m,
                radius_m,
                height_m,
            } => {
                finite("center_m", center_m.as_slice())?;
                positive("radius_m", *radius_m)?;
                if let Some(h) = height_m {
                    positive("height_m", *h)?;
                }
            }
            Obstacle::Sphere { center_m, radius_m } => {
                finite("center_m", center_m.as_slice())?;
                positive("radius_m", *radius_m)?;
            }
            Obstacle::Box { min_m, max_m } => {
                finite("min_m", min_m.as_slice())?;
                finite("max_m", max_m.as_slice())?;
                if (0..3).any(|k| min_m[k] >= max_m[k]) {
                    return Err(ObstacleError::EmptyBox);
                }
            }
        }
        Ok(())
    }

    /// The kind's name as scenario files spell it.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Obstacle::Column { .. } => "column",
            Obstacle::Sphere { .. } => "sphere",
            Obstacle::Box { .. } => "box",
        }
    }

    /// Horizontal bounding rectangle (min, max).
    pub fn xy_bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        match self {
            Obstacle::Column {
                center_m, radius_m, ..
            } => (
                center_m - Vector2::repeat(*radius_m),
                center_m + Vector2::repeat(*radius_m),
            ),
            Obstacle::Sphere { center_m, radius_m } => (
                center_m.xy() - Vector2::repeat(*radius_m),
                center_m.xy() + Vector2::repeat(*radius_m),
            ),
            Obstacle::Box { min_m, max_m } => (min_m.xy(), max_m.xy()),
        }
    }

    /// Signed distance from the point `p` to the solid's surface and the outward unit
    /// normal at the nearest point (the distance's gradient).
    pub fn signed_distance(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        match self {
            Obstacle::Sphere { center_m, radius_m } => {
                let d = p - center_m;
                let n = d.norm();
                let normal = if n > 1e-12 { d / n } else { Vector3::z() };
                (n - radius_m, normal)
            }
            Obstacle::Column {
                center_m,
                radius_m,
                height_m,
            } => {
                let dxy = p.xy() - center_m;
                let rho = dxy.norm();
                let radial = if rho > 1e-12 { dxy / rho } else { Vector2::x() };
                let top = height_m.unwrap_or(f64::INFINITY);
                // Signed distance along the vertical to the solid's extent [0, top],
                // and the direction of the nearer cap.
                let out_r = rho - radius_m;
                let (out_z, up) = if p.z > top {
                    (p.z - top, 1.0)
                } else if p.z < 0.0 {
                    (-p.z, -1.0)
                } else if top - p.z < p.z {
                    (-(top - p.z), 1.0)
                } else {
                    (-p.z, -1.0)
                };
                let radial3 = Vector3::new(radial.x, radial.y, 0.0);
                if out_r > 0.0 && out_z > 0.0 {
                    // Outside both: nearest point on the rim.
                    let d = Vector3::new(radial.x * out_r, radial.y * out_r, up * out_z);
                    let n = d.norm();
                    (n, d / n)
                } else if out_r >= out_z {
                    (out_r, radial3)
                } else {
                    (out_z, Vector3::new(0.0, 0.0, up))
                }
            }
            Obstacle::Box { min_m, max_m } => {
                let q = Vector3::new(
                    p.x.clamp(min_m.x, max_m.x),
                    p.y.clamp(min_m.y, max_m.y),
                    p.z.clamp(min_m.z, max_m.z),
                );
                let d = p - q;
                let n = d.norm();
                if n > 0.0 {
                    return (n, d / n);
                }
                // Inside: the nearest face gives the (negative) depth.
                let mut best = (f64::INFINITY, Vector3::zeros());
                for k in 0..3 {
                    let to_min = p[k] - min_m[k];
                    let to_max = max_m[k] - p[k];
                    let mut e = Vector3::zeros();
                    if to_min < best.0 {
                        e[k] = -1.0;
                        best = (to_min, e);
                    }
                    let mut e = Vector3::zeros();
                    if to_max < best.0 {
                        e[k] = 1.0;
                        best = (to_max, e);
                    }
                }
                (-best.0, best.1)
            }
        }
    }
}

/// Side of one grid cell of the index (m). Obstacles spanning many cells are listed
/// in each; queries visit the cells their disc overlaps.
const CELL_M: f64 = 2.0;

/// Maps with fewer obstacles than this are scanned linearly.
const LINEAR_SCAN_MAX: usize = 24;

/// Queries reaching farther than this scan every obstacle (m).
const LINEAR_SCAN_REACH_M: f64 = 50.0;

/// A set of obstacles with a uniform grid index over the horizontal plane.
#[derive(Debug, Clone, Default)]
pub struct ObstacleMap {
    obstacles: Vec<Obstacle>,
    cells: HashMap<(i64, i64), Vec<u32>>,
}

fn cell_of(v: f64) -> i64 {
    (v / CELL_M).floor() as i64
}

impl ObstacleMap {
    /// Builds the map; fails on the first malformed obstacle with its index.
    pub fn new(obstacles: Vec<Obstacle>) -> Result<Self, (usize, ObstacleError)> {
        for (i, o) in obstacles.iter().enumerate() {
            o.validate().map_err(|e| (i, e))?;
        }
        let mut cells: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        if obstacles.len() > LINEAR_SCAN_MAX {
            for (i, o) in obstacles.iter().enumerate() {
                let (lo, hi) = o.xy_bounds();
                for cx in cell_of(lo.x)..=cell_of(hi.x) {
                    for cy in cell_of(lo.y)..=cell_of(hi.y) {
                        cells.entry((cx, cy)).or_default().push(i as u32);
                    }
                }
            }
        }
        Ok(Self { obstacles, cells })
    }

    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty()
    }

    pub fn len(&self) -> usize {
        self.obstacles.len()
    }

    /// Every obstacle whose clearance from a UAV of radius `body_radius_m` at `p` is
    /// below `range_m`, in index order.
    pub fn within(&self, p: &Vector3<f64>, body_radius_m: f64, range_m: f64) -> Vec<Proximity> {
        let mut out = Vec::new();
        let mut visit = |index: usize| {
            let (d, normal) = self.obstacles[index].signed_distance(p);
            let clearance_m = d - body_radius_m;
            if clearance_m < range_m {
                out.push(Proximity {
                    index,
                    clearance_m,
                    normal,
                });
            }
        };
        let reach = body_radius_m + range_m.max(0.0);
        if self.obstacles.len() <= LINEAR_SCAN_MAX || reach > LINEAR_SCAN_REACH_M {
            (0..self.obstacles.len()).for_each(&mut visit);
            return out;
        }
        let mut candidates: Vec<u32> = Vec::new();
        for cx in cell_of(p.x - reach)..=cell_of(p.x + reach) {
            for cy in cell_of(p.y - reach)..=cell_of(p.y + reach) {
                if let Some(list) = self.cells.get(&(cx, cy)) {
                    candidates.extend_from_slice(list);
                }
            }
        }
        candidates.sort_unstable();
        candidates.dedup();
        for i in candidates {
            visit(i as usize);
        }
        out
    }

    /// The smallest clearance from any obstacle within `range_m`, if any.
    pub fn nearest(&self, p: &Vector3<f64>, body_radius_m: f64, range_m: f64) -> Option<Proximity> {
        self.within(p, body_radius_m, range_m)
            .into_iter()
            .min_by(|a, b| a.clearance_m.total_cmp(&b.clearance_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn column(x: f64, y: f64, r: f64, h: Option<f64>) -> Obstacle {
        Obstacle::Column {
            center_m: Vector2::new(x, y),
            radius_m: r,
            height_m: h,
        }
    }

    #[test]
    fn column_distances_are_exact_in_simple_places() {
        let c = column(1.0, 2.0, 0.5, Some(3.0));
        let (d, n) = c.signed_distance(&Vector3::new(3.0, 2.0, 1.0));
        assert!((d - 1.5).abs() < 1e-12 && (n - Vector3::x()).norm() < 1e-12);
        let (d, n) = c.signed_distance(&Vector3::new(1.0, 2.0, 4.0));
        assert!((d - 1.0).abs() < 1e-12 && (n - Vector3::z()).norm() < 1e-12);
        // Beyond the rim: distance to the circle's edge at the top.
        let (d, _) = c.signed_distance(&Vector3::new(1.0 + 0.5 + 3.0, 2.0, 3.0 + 4.0));
        assert!((d - 5.0).abs() < 1e-12);
        // Inside: negative depth to the side.
        let (d, n) = c.signed_distance(&Vector3::new(1.3, 2.0, 1.5));
        assert!((d + 0.2).abs() < 1e-12 && (n - Vector3::x()).norm() < 1e-12);
        // Unbounded column: height does not matter.
        let (d, _) = column(0.0, 0.0, 0.1, None).signed_distance(&Vector3::new(0.0, 1.1, 500.0));
        assert!((d - 1.0).abs() < 1e-12);
    }

    #[test]
    fn box_inside_and_outside() {
        let b = Obstacle::Box {
            min_m: Vector3::new(0.0, 0.0, 0.0),
            max_m: Vector3::new(2.0, 1.0, 1.0),
        };
        let (d, n) = b.signed_distance(&Vector3::new(1.0, -0.5, 0.5));
        assert!((d - 0.5).abs() < 1e-12 && (n + Vector3::y()).norm() < 1e-12);
        let (d, n) = b.signed_distance(&Vector3::new(1.0, 0.5, 0.9));
        assert!((d + 0.1).abs() < 1e-12 && (n - Vector3::z()).norm() < 1e-12);
        let (d, _) = b.signed_distance(&Vector3::new(3.0, 2.0, 2.0));
        assert!((d - 3f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_field() {
        let e = column(0.0, 0.0, -1.0, None).validate().unwrap_err();
        assert!(e.to_string().contains("radius_m"));
        let e = Obstacle::Box {
            min_m: Vector3::zeros(),
            max_m: Vector3::new(1.0, 0.0, 1.0),
        }
        .validate()
        .unwrap_err();
        assert_eq!(e, ObstacleError::EmptyBox);
        let map = ObstacleMap::new(vec![
            column(0.0, 0.0, 1.0, None),
            column(0.0, 0.0, f64::NAN, None),
        ]);
        assert_eq!(map.unwrap_err().0, 1);
    }

    fn any_obstacle() -> impl Strategy<Value = Obstacle> {
        prop_oneof![
            (
                -5.0..5.0f64,
                -5.0..5.0f64,
                0.05..1.0f64,
                prop::option::of(0.5..4.0f64)
            )
                .prop_map(|(x, y, r, h)| column(x, y, r, h)),
            (-5.0..5.0f64, -5.0..5.0f64, 0.0..3.0f64, 0.05..1.0f64).prop_map(|(x, y, z, r)| {
                Obstacle::Sphere {
                    center_m: Vector3::new(x, y, z),
                    radius_m: r,
                }
            }),
            (
                -5.0..5.0f64,
                -5.0..5.0f64,
                0.0..2.0f64,
                0.1..2.0f64,
                0.1..2.0f64,
                0.1..2.0f64
            )
                .prop_map(|(x, y, z, a, b, c)| Obstacle::Box {
                    min_m: Vector3::new(x, y, z),
                    max_m: Vector3::new(x + a, y + b, z + c),
                }),
        ]
    }

    proptest! {
        /// The normal is the gradient of the signed distance: a small step along it
        /// changes the distance by the step (outside, away from edges in practice).
        #[test]
        fn normal_is_the_gradient(o in any_obstacle(), x in -6.0..6.0f64, y in -6.0..6.0f64, z in -1.0..5.0f64) {
            let p = Vector3::new(x, y, z);
            let (d, n) = o.signed_distance(&p);
            prop_assert!((n.norm() - 1.0).abs() < 1e-9);
            if d > 1e-3 {
                let h = 1e-6;
                let (d2, _) = o.signed_distance(&(p + n * h));
                prop_assert!(((d2 - d) / h - 1.0).abs() < 1e-3, "d {} d2 {}", d, d2);
                // Distance is 1-Lipschitz in every direction.
                for e in [Vector3::x(), Vector3::y(), Vector3::z()] {
                    let (d3, _) = o.signed_distance(&(p + e * 1e-3));
                    prop_assert!((d3 - d).abs() <= 1e-3 + 1e-12);
                }
            }
        }

        /// The grid index returns exactly what a linear scan returns.
        #[test]
        fn grid_matches_linear_scan(obs in prop::collection::vec(any_obstacle(), 25..80), x in -6.0..6.0f64, y in -6.0..6.0f64, z in 0.0..3.0f64, range in 0.0..2.0f64) {
            let map = ObstacleMap::new(obs.clone()).unwrap();
            let p = Vector3::new(x, y, z);
            let got: Vec<usize> = map.within(&p, 0.3, range).iter().map(|q| q.index).collect();
            let want: Vec<usize> = obs.iter().enumerate()
                .filter(|(_, o)| o.signed_distance(&p).0 - 0.3 < range)
                .map(|(i, _)| i).collect();
            prop_assert_eq!(got, want);
        }
    }
}
