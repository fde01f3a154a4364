//! Who is near whom: the truth the simulator checks collisions against, and the
//! UAVs each avoider senses.
//!
//! Collisions are checked on the true geometry after every plant step. Checking
//! every pair and every obstacle at every step would cost O(N²) per step, so a
//! broad phase lists the pairs and obstacles within `BROADPHASE_MARGIN_M` of
//! touching and stays valid for as long as nothing can close that margin: with
//! speeds at most `v` and accelerations at most `A`, two bodies close at most
//! `2 (v T + A T² / 2)` in a time `T ≤ 1 s`.

use nalgebra::Vector3;
use skein_avoid::ObstacleMap;

/// Candidates are what can touch within this margin (m).
pub const BROADPHASE_MARGIN_M: f64 = 1.0;
/// Bound on any UAV's acceleration (m/s²) used to size the broad phase's validity:
/// about 2.5 g, beyond anything the airframes here can produce.
const ACCEL_BOUND_MPS2: f64 = 25.0;
/// Up to this many UAVs, pairs are found by checking all of them.
const BRUTE_FORCE_MAX: usize = 64;

/// From this many points on, the grid's sort and queries run in parallel: each
/// query reads the sorted list and writes only its own pairs, and the keys and
/// the pairs are distinct, so both sorts give one order: the same list.
pub const PARALLEL_MIN_POINTS: usize = 2048;

/// Every pair (i < j) whose centres are closer than `reach_m`, sorted.
pub fn pairs_within(positions: &[Vector3<f64>], reach_m: f64) -> Vec<(usize, usize)> {
    let n = positions.len();
    if n <= BRUTE_FORCE_MAX {
        let mut out = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if (positions[i] - positions[j]).norm() < reach_m {
                    out.push((i, j));
                }
            }
        }
        return out;
    }
    grid_pairs_within(positions, reach_m, n >= PARALLEL_MIN_POINTS)
}

/// [`pairs_within`] on a grid of square cells of side `reach_m` in x and y:
/// every pair within reach lies in the same or neighbouring cells. The points
/// sorted by cell (x, then y, then index), the three cells of a neighbouring
/// column are one run of the sorted list, found by two binary searches: no
/// hashing, no list per cell.
fn grid_pairs_within(
    positions: &[Vector3<f64>],
    reach_m: f64,
    parallel: bool,
) -> Vec<(usize, usize)> {
    use rayon::prelude::*;
    let cell = reach_m.max(1e-3);
    let mut sorted: Vec<((i64, i64), usize)> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| (cell_of(p, cell), i))
        .collect();
    if parallel {
        sorted.par_sort_unstable();
    } else {
        sorted.sort_unstable();
    }
    let near = |mut out: Vec<(usize, usize)>, (i, p)| {
        push_near_pairs(&mut out, i, p, positions, &sorted, cell, reach_m);
        out
    };
    let mut out: Vec<(usize, usize)>;
    if parallel {
        out = (positions.par_iter().enumerate())
            .fold(Vec::new, near)
            .reduce(Vec::new, |mut a, b| {
                a.extend(b);
                a
            });
        out.par_sort_unstable();
    } else {
        out = positions.iter().enumerate().fold(Vec::new(), near);
        out.sort_unstable();
    }
    out
}

/// The grid cell (x, y) of side `cell_m` holding `p`.
fn cell_of(p: &Vector3<f64>, cell_m: f64) -> (i64, i64) {
    ((p.x / cell_m).floor() as i64, (p.y / cell_m).floor() as i64)
}

/// The pairs (i, j > i) of point `i` at `p` within `reach_m`, from the three
/// columns of cells around it in the sorted list, pushed onto `out`.
fn push_near_pairs(
    out: &mut Vec<(usize, usize)>,
    i: usize,
    p: &Vector3<f64>,
    positions: &[Vector3<f64>],
    sorted: &[((i64, i64), usize)],
    cell_m: f64,
    reach_m: f64,
) {
    let (cx, cy) = cell_of(p, cell_m);
    for column in cx.saturating_sub(1)..=cx.saturating_add(1) {
        let from = sorted.partition_point(|&(k, _)| k < (column, cy.saturating_sub(1)));
        let to = sorted.partition_point(|&(k, _)| k <= (column, cy.saturating_add(1)));
        for &(_, j) in &sorted[from..to] {
            if j > i && (p - positions[j]).norm() < reach_m {
                out.push((i, j));
            }
        }
    }
}

/// For each UAV, the others within `reach_m` (ascending).
pub fn neighbour_lists(positions: &[Vector3<f64>], reach_m: f64) -> Vec<Vec<usize>> {
    let mut lists = vec![Vec::new(); positions.len()];
    for (i, j) in pairs_within(positions, reach_m) {
        lists[i].push(j);
        lists[j].push(i);
    }
    for l in &mut lists {
        l.sort_unstable();
    }
    lists
}

/// The broad phase of the collision check.
#[derive(Debug, Clone, Default)]
pub struct Broadphase {
    valid_until_s: f64,
    built: bool,
    pub pairs: Vec<(usize, usize)>,
    pub obstacles: Vec<Vec<usize>>,
}

impl Broadphase {
    /// Whether it must be rebuilt before checking the state at `t_s`.
    pub fn stale(&self, t_s: f64) -> bool {
        !self.built || t_s >= self.valid_until_s
    }

    pub fn rebuild(
        &mut self,
        t_s: f64,
        positions: &[Vector3<f64>],
        max_speed_mps: f64,
        map: &ObstacleMap,
        body_radius_m: f64,
    ) {
        let m = BROADPHASE_MARGIN_M;
        self.pairs = pairs_within(positions, 2.0 * body_radius_m + m);
        let near_obstacles = |p: &Vector3<f64>| -> Vec<usize> {
            if map.is_empty() {
                Vec::new()
            } else {
                map.within(p, body_radius_m, m)
                    .into_iter()
                    .map(|q| q.index)
                    .collect()
            }
        };
        self.obstacles = if positions.len() >= PARALLEL_MIN_POINTS {
            use rayon::prelude::*;
            positions.par_iter().map(near_obstacles).collect()
        } else {
            positions.iter().map(near_obstacles).collect()
        };
        // 2 (v T + A T²/2) ≤ m with T ≤ 1 s holds for T = m / (2 (v + A/2)).
        let valid_s = (m / (2.0 * (max_speed_mps + 0.5 * ACCEL_BOUND_MPS2))).min(1.0);
        self.valid_until_s = t_s + valid_s;
        self.built = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn grid_pairs_equal_brute_force(pts in prop::collection::vec(prop::array::uniform3(-20.0..20.0f64), 65..150), reach in 0.5..5.0f64) {
            let positions: Vec<Vector3<f64>> = pts.into_iter().map(Vector3::from).collect();
            let got = pairs_within(&positions, reach);
            prop_assert_eq!(&grid_pairs_within(&positions, reach, true), &got);
            let mut want = Vec::new();
            for i in 0..positions.len() {
                for j in i + 1..positions.len() {
                    if (positions[i] - positions[j]).norm() < reach {
                        want.push((i, j));
                    }
                }
            }
            prop_assert_eq!(got, want);
        }
    }

    /// Points at the edge of the grid's range (cells at i64's limits) and points
    /// sharing a cell: each pair once, as the brute force finds them.
    #[test]
    fn grid_pairs_at_the_limits_are_found_once() {
        let mut positions: Vec<Vector3<f64>> = (0..70)
            .map(|i| Vector3::new(0.3 * (i % 7) as f64, 0.3 * (i / 7) as f64, 0.0))
            .collect();
        positions.push(Vector3::new(-1e300, -1e300, 0.0));
        positions.push(Vector3::new(-1e300, -1e300, 0.5));
        positions.push(Vector3::new(1e300, 1e300, 0.0));
        positions.push(Vector3::new(1e300, 1e300, 0.25));
        let got = pairs_within(&positions, 1.0);
        let mut want = Vec::new();
        for i in 0..positions.len() {
            for j in i + 1..positions.len() {
                if (positions[i] - positions[j]).norm() < 1.0 {
                    want.push((i, j));
                }
            }
        }
        assert_eq!(got, want);
        assert!(want.contains(&(70, 71)) && want.contains(&(72, 73)));
    }
}
