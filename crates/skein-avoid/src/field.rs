//! Seeded random obstacle fields ("forests" of columns) for campaigns.
//!
//! Columns are drawn uniformly in a rectangle with radii uniform in a range, and a
//! draw is rejected when it comes closer than `min_gap_m` (surface to surface) to a
//! column already placed or reaches into a keep-clear disc (start and goal slots).
//! The minimum gap is what makes a field passable: with it at least a UAV's width
//! plus its clearances, there is always a way between two columns.

use crate::world::Obstacle;
use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The description of a random field (scenario `[field]`).
#[derive(Debug, Clone, PartialEq)]
pub struct RandomField {
    pub count: usize,
    pub region_min_m: Vector2<f64>,
    pub region_max_m: Vector2<f64>,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    /// Column height (`None`: unbounded).
    pub height_m: Option<f64>,
    pub min_gap_m: f64,
    /// Discs (centre, radius) no column may reach into.
    pub keep_clear: Vec<(Vector2<f64>, f64)>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RandomFieldError {
    #[error("`{field}` is invalid: {reason}")]
    Invalid { field: &'static str, reason: String },
    #[error("placed only {placed} of {count} columns with a gap of {min_gap_m} m in the region: make the region larger, the gap smaller or the count lower")]
    TooDense {
        placed: usize,
        count: usize,
        min_gap_m: f64,
    },
}

/// Attempts per column before the field counts as too dense.
const ATTEMPTS_PER_COLUMN: usize = 2000;

impl RandomField {
    /// Draws the field for `seed`; the same seed gives the same field.
    pub fn generate(&self, seed: u64) -> Result<Vec<Obstacle>, RandomFieldError> {
        let bad = |field, reason: String| Err(RandomFieldError::Invalid { field, reason });
        if !(self.radius_min_m > 0.0 && self.radius_min_m <= self.radius_max_m) {
            return bad(
                "radius_m",
                format!(
                    "needs 0 < min ≤ max, got [{}, {}]",
                    self.radius_min_m, self.radius_max_m
                ),
            );
        }
        if !(self.region_min_m.x < self.region_max_m.x && self.region_min_m.y < self.region_max_m.y)
        {
            return bad("region_m", "min must be below max on both axes".into());
        }
        if !(self.min_gap_m >= 0.0 && self.min_gap_m.is_finite()) {
            return bad("min_gap_m", format!("must be ≥ 0, got {}", self.min_gap_m));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0x0066_6965_6c64);
        let mut placed: Vec<(Vector2<f64>, f64)> = Vec::with_capacity(self.count);
        let mut attempts = 0;
        while placed.len() < self.count {
            if attempts >= ATTEMPTS_PER_COLUMN * self.count.max(1) {
                return Err(RandomFieldError::TooDense {
                    placed: placed.len(),
                    count: self.count,
                    min_gap_m: self.min_gap_m,
                });
            }
            attempts += 1;
            let c = Vector2::new(
                rng.random_range(self.region_min_m.x..self.region_max_m.x),
                rng.random_range(self.region_min_m.y..self.region_max_m.y),
            );
            let r = if self.radius_max_m > self.radius_min_m {
                rng.random_range(self.radius_min_m..self.radius_max_m)
            } else {
                self.radius_min_m
            };
            let clear_of_columns = placed
                .iter()
                .all(|(c2, r2)| (c - c2).norm() - r - r2 >= self.min_gap_m);
            let clear_of_zones = self
                .keep_clear
                .iter()
                .all(|(z, zr)| (c - z).norm() - r >= *zr);
            if clear_of_columns && clear_of_zones {
                placed.push((c, r));
            }
        }
        Ok(placed
            .into_iter()
            .map(|(center_m, radius_m)| Obstacle::Column {
                center_m,
                radius_m,
                height_m: self.height_m,
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> RandomField {
        RandomField {
            count: 30,
            region_min_m: Vector2::new(0.0, 0.0),
            region_max_m: Vector2::new(10.0, 10.0),
            radius_min_m: 0.1,
            radius_max_m: 0.3,
            height_m: None,
            min_gap_m: 1.0,
            keep_clear: vec![(Vector2::new(0.0, 0.0), 1.5)],
        }
    }

    #[test]
    fn same_seed_same_field_and_gaps_hold() {
        let a = spec().generate(5).unwrap();
        assert_eq!(a, spec().generate(5).unwrap());
        assert_ne!(a, spec().generate(6).unwrap());
        assert_eq!(a.len(), 30);
        let cols: Vec<(Vector2<f64>, f64)> = a
            .iter()
            .map(|o| match o {
                Obstacle::Column {
                    center_m, radius_m, ..
                } => (*center_m, *radius_m),
                _ => unreachable!(),
            })
            .collect();
        for (i, (c, r)) in cols.iter().enumerate() {
            assert!(c.norm() - r >= 1.5);
            for (c2, r2) in &cols[i + 1..] {
                assert!((c - c2).norm() - r - r2 >= 1.0);
            }
        }
    }

    #[test]
    fn impossible_density_is_an_error() {
        let mut s = spec();
        s.count = 500;
        let e = s.generate(1).unwrap_err();
        assert!(matches!(e, RandomFieldError::TooDense { .. }), "{e}");
    }
}
