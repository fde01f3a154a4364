//! A roadmap over the free space, for fields a potential field cannot cross alone.
//!
//! A potential field is a local method: where two obstacles stand closer than the
//! vehicle can pass between, or where the repulsions of a pocket's sides balance
//! the slot's pull, it stalls, and the stall's escape only follows one boundary.
//! The roadmap is the global part: every obstacle's horizontal footprint, grown by
//! the vehicle's body radius and a margin (a configuration space), is circled by a
//! polygon of nodes that circumscribes it; nodes that see each other past every
//! grown footprint are joined (a visibility graph, Lozano-Pérez and Wesley 1979).
//! A query from the UAV to its slot joins both ends to the nodes they see and runs
//! Dijkstra's search; the first node of the shortest way is where the UAV heads.
//!
//! Two margins are planned with (`AvoidanceConfig::roadmap`): the avoider's
//! influence range (a way that keeps out of the repulsion entirely) and twice its
//! barrier clearance (a narrow way that leaves the barrier room for the tracking
//! error). The wide way is taken unless it is more than [`WIDE_DETOUR_RATIO`]
//! times as long as the narrow one. Where [`PlannerMode::Auto`] plans at all is
//! decided with the barrier clearance itself (the vehicle's passage width).
//!
//! Footprints ignore heights (a column is planned around even where the UAV could
//! climb over it): conservative, and the field's 3-D shape is still avoided by the
//! potential field and the barrier. Ends that stand inside a grown footprint (a
//! slot beside a column) are joined with that footprint's margin cut to the end's
//! own clearance, so a way may leave or reach it but never cross it.

use crate::world::{Obstacle, ObstacleMap};
use nalgebra::Vector2;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Whether the avoider plans (scenario `avoidance.planner`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlannerMode {
    /// Plan where the map has two obstacles closer than the vehicle can pass
    /// between (2 × (body radius + `min_clearance_m`)); elsewhere the potential
    /// field alone.
    #[default]
    Auto,
    /// Always plan.
    Roadmap,
    /// Never plan (the potential field and the escape alone).
    None,
}

impl PlannerMode {
    pub fn name(self) -> &'static str {
        match self {
            PlannerMode::Auto => "auto",
            PlannerMode::Roadmap => "roadmap",
            PlannerMode::None => "none",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "auto" => PlannerMode::Auto,
            "roadmap" => PlannerMode::Roadmap,
            "none" => PlannerMode::None,
            _ => return None,
        })
    }
}

/// Nodes around each grown disc.
const DISC_NODES: usize = 12;
/// Nodes stand this fraction outside the polygon that circumscribes the grown
/// footprint, so a way along the polygon keeps the margin despite rounding.
const NODE_SLACK: f64 = 0.02;
/// The first leg of a way, from where the UAV is, may keep this fraction less
/// than the margin.
const START_SLACK: f64 = 0.15;
/// Rounds of pushing a point out of the grown footprints before it counts as
/// enclosed.
const FREE_POINT_ROUNDS: usize = 4;
/// The wide way is preferred while it is at most this many times as long as the
/// narrow one.
pub const WIDE_DETOUR_RATIO: f64 = 1.5;

/// An obstacle's horizontal footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Footprint {
    Disc {
        center_m: Vector2<f64>,
        radius_m: f64,
    },
    Rect {
        min_m: Vector2<f64>,
        max_m: Vector2<f64>,
    },
}

impl Footprint {
    fn of(o: &Obstacle) -> Self {
        match *o {
            Obstacle::Column {
                center_m, radius_m, ..
            } => Footprint::Disc { center_m, radius_m },
            Obstacle::Sphere { center_m, radius_m } => Footprint::Disc {
                center_m: center_m.xy(),
                radius_m,
            },
            Obstacle::Box { min_m, max_m } => Footprint::Rect {
                min_m: min_m.xy(),
                max_m: max_m.xy(),
            },
        }
    }

    /// Distance from `p` to the footprint (negative inside a disc, 0 inside a
    /// rectangle).
    fn distance(&self, p: &Vector2<f64>) -> f64 {
        match self {
            Footprint::Disc { center_m, radius_m } => (p - center_m).norm() - radius_m,
            Footprint::Rect { min_m, max_m } => {
                let q = Vector2::new(p.x.clamp(min_m.x, max_m.x), p.y.clamp(min_m.y, max_m.y));
                (p - q).norm()
            }
        }
    }

    /// Smallest distance from the segment a–b to the footprint.
    fn segment_distance(&self, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
        match self {
            Footprint::Disc { center_m, radius_m } => {
                point_segment_distance(center_m, a, b) - radius_m
            }
            Footprint::Rect { min_m, max_m } => {
                if segment_meets_rect(a, b, min_m, max_m) {
                    return 0.0;
                }
                let corners = rect_corners(min_m, max_m);
                let to_corners = corners
                    .iter()
                    .map(|c| point_segment_distance(c, a, b))
                    .fold(f64::INFINITY, f64::min);
                to_corners.min(self.distance(a)).min(self.distance(b))
            }
        }
    }

    /// `p` moved straight out to `grow_m` from the footprint (through the
    /// nearest side from inside a rectangle).
    fn push_out(&self, p: &Vector2<f64>, grow_m: f64) -> Vector2<f64> {
        match self {
            Footprint::Disc { center_m, radius_m } => {
                let d = p - center_m;
                let dir = if d.norm() > 1e-12 {
                    d.normalize()
                } else {
                    Vector2::x()
                };
                center_m + dir * (radius_m + grow_m)
            }
            Footprint::Rect { min_m, max_m } => {
                let q = Vector2::new(p.x.clamp(min_m.x, max_m.x), p.y.clamp(min_m.y, max_m.y));
                let d = p - q;
                if d.norm() > 1e-12 {
                    return q + d.normalize() * grow_m;
                }
                // Inside: out through the nearest side.
                let sides = [
                    (p.x - min_m.x, Vector2::new(min_m.x - grow_m, p.y)),
                    (max_m.x - p.x, Vector2::new(max_m.x + grow_m, p.y)),
                    (p.y - min_m.y, Vector2::new(p.x, min_m.y - grow_m)),
                    (max_m.y - p.y, Vector2::new(p.x, max_m.y + grow_m)),
                ];
                sides
                    .iter()
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map_or(*p, |s| s.1)
            }
        }
    }

    /// Nodes around the footprint grown by `grow_m`.
    fn nodes(&self, grow_m: f64) -> Vec<Vector2<f64>> {
        match self {
            Footprint::Disc { center_m, radius_m } => {
                let half = std::f64::consts::PI / DISC_NODES as f64;
                let r = (radius_m + grow_m) / half.cos() * (1.0 + NODE_SLACK);
                (0..DISC_NODES)
                    .map(|k| {
                        let th = 2.0 * half * k as f64;
                        center_m + Vector2::new(th.cos(), th.sin()) * r
                    })
                    .collect()
            }
            Footprint::Rect { min_m, max_m } => {
                let g = grow_m * (1.0 + NODE_SLACK);
                vec![
                    min_m - Vector2::repeat(g),
                    Vector2::new(max_m.x + g, min_m.y - g),
                    max_m + Vector2::repeat(g),
                    Vector2::new(min_m.x - g, max_m.y + g),
                ]
            }
        }
    }
}

/// A rectangle's corners, counter-clockwise from `min_m`.
fn rect_corners(min_m: &Vector2<f64>, max_m: &Vector2<f64>) -> [Vector2<f64>; 4] {
    [
        *min_m,
        Vector2::new(max_m.x, min_m.y),
        *max_m,
        Vector2::new(min_m.x, max_m.y),
    ]
}

fn point_segment_distance(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let s = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * s)).norm()
}

/// Whether the segment a–b meets the closed rectangle (Liang–Barsky clipping).
fn segment_meets_rect(
    a: &Vector2<f64>,
    b: &Vector2<f64>,
    min_m: &Vector2<f64>,
    max_m: &Vector2<f64>,
) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..2 {
        if d[k].abs() < 1e-15 {
            if a[k] < min_m[k] || a[k] > max_m[k] {
                return false;
            }
            continue;
        }
        let (mut lo, mut hi) = ((min_m[k] - a[k]) / d[k], (max_m[k] - a[k]) / d[k]);
        if lo > hi {
            std::mem::swap(&mut lo, &mut hi);
        }
        t0 = t0.max(lo);
        t1 = t1.min(hi);
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// The visibility graph for one margin.
#[derive(Debug, Clone, PartialEq)]
struct Layer {
    grow_m: f64,
    nodes: Vec<Vector2<f64>>,
    /// Per node: (neighbour, length).
    edges: Vec<Vec<(usize, f64)>>,
}

/// Where a query's way goes first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Route {
    /// The straight way to the slot keeps the widest margin, or no way was found
    /// on any margin: fly the formation's command.
    Direct,
    /// Head for `waypoint_m`; the whole way is `length_m` long and keeps
    /// `margin_m` (body radius and clearance) from every footprint.
    Via {
        waypoint_m: Vector2<f64>,
        length_m: f64,
        margin_m: f64,
    },
}

/// The roadmap of one obstacle map for one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Roadmap {
    footprints: Vec<Footprint>,
    /// Wide margin first, then narrow.
    layers: Vec<Layer>,
}

impl Roadmap {
    /// Whether a UAV of `body_radius_m` keeping `clearance_m` needs the roadmap in
    /// `map` under `mode`: some two footprints stand closer than it can pass
    /// between ([`PlannerMode::Auto`]).
    pub fn wanted(
        mode: PlannerMode,
        map: &ObstacleMap,
        body_radius_m: f64,
        clearance_m: f64,
    ) -> bool {
        match mode {
            PlannerMode::None => false,
            PlannerMode::Roadmap => !map.is_empty(),
            PlannerMode::Auto => {
                let width_m = 2.0 * (body_radius_m + clearance_m);
                !narrow_pairs(map.obstacles(), width_m).is_empty()
            }
        }
    }

    /// The roadmap of `map` for the margins `grow_m` (each the body radius plus a
    /// clearance; planned with in this order of preference).
    pub fn new(map: &ObstacleMap, grow_m: &[f64]) -> Self {
        let footprints: Vec<Footprint> = map.obstacles().iter().map(Footprint::of).collect();
        let layers = grow_m.iter().map(|&g| Layer::new(&footprints, g)).collect();
        Self { footprints, layers }
    }

    /// Where the UAV at `from` should head for its slot at `to`. A slot inside a
    /// grown footprint (the formation's slot sweeping through a column) is
    /// replaced by the nearest point outside: the UAV waits there, at the
    /// margin, until its slot comes out on a side it can reach.
    pub fn route(&self, from: &Vector2<f64>, to: &Vector2<f64>) -> Route {
        let mut best: Option<(f64, Route)> = None;
        for (k, layer) in self.layers.iter().enumerate() {
            let Some(target) = layer.free_point(&self.footprints, to) else {
                continue;
            };
            let Some((length_m, mut route)) = layer.shortest(&self.footprints, from, &target)
            else {
                continue;
            };
            // Straight to a point moved out of a footprint, or straight past
            // footprints closer than the widest margin: flown as a way (at the
            // way's speed), not by the formation's command.
            if route == Route::Direct && (target != *to || k > 0) {
                route = Route::Via {
                    waypoint_m: target,
                    length_m,
                    margin_m: layer.grow_m,
                };
            }
            best = match best {
                // The wider way stands unless this narrower one is far shorter.
                Some((wide_m, wide)) if k > 0 && wide_m <= WIDE_DETOUR_RATIO * length_m => {
                    Some((wide_m, wide))
                }
                _ => Some((length_m, route)),
            };
        }
        best.map_or(Route::Direct, |(_, r)| r)
    }
}

/// Every pair of `obstacles` whose horizontal footprints stand less than
/// `width_m` apart (surface to surface; touching and overlapping ones too), as
/// (their indices, the gap), in index order.
pub fn narrow_pairs(obstacles: &[Obstacle], width_m: f64) -> Vec<([usize; 2], f64)> {
    let prints: Vec<Footprint> = obstacles.iter().map(Footprint::of).collect();
    let mut pairs = Vec::new();
    for (i, a) in prints.iter().enumerate() {
        for (j, b) in prints.iter().enumerate().skip(i + 1) {
            let gap_m = footprint_gap(a, b);
            if gap_m < width_m {
                pairs.push(([i, j], gap_m));
            }
        }
    }
    pairs
}

fn footprint_gap(a: &Footprint, b: &Footprint) -> f64 {
    match (a, b) {
        (
            Footprint::Disc {
                center_m: c1,
                radius_m: r1,
            },
            Footprint::Disc {
                center_m: c2,
                radius_m: r2,
            },
        ) => (c1 - c2).norm() - r1 - r2,
        // A rectangle against anything: the distance from its nearest point to the
        // other (exact for a disc, a bound from the corners for two rectangles).
        (Footprint::Rect { min_m, max_m }, other) | (other, Footprint::Rect { min_m, max_m }) => {
            let corners = rect_corners(min_m, max_m);
            let edges = (0..4).map(|i| (corners[i], corners[(i + 1) % 4]));
            edges
                .map(|(p, q)| other.segment_distance(&p, &q))
                .fold(f64::INFINITY, f64::min)
        }
    }
}

/// Dijkstra's queue entry, smallest distance first (ties: lower node).
#[derive(Debug, PartialEq)]
struct Entry(f64, usize);

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .0
            .total_cmp(&self.0)
            .then_with(|| other.1.cmp(&self.1))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Layer {
    fn new(footprints: &[Footprint], grow_m: f64) -> Self {
        let clear = |p: &Vector2<f64>| footprints.iter().all(|f| f.distance(p) >= grow_m);
        let nodes: Vec<Vector2<f64>> = footprints
            .iter()
            .flat_map(|f| f.nodes(grow_m))
            .filter(|p| clear(p))
            .collect();
        let mut edges = vec![Vec::new(); nodes.len()];
        for i in 0..nodes.len() {
            for j in i + 1..nodes.len() {
                let (a, b) = (&nodes[i], &nodes[j]);
                if footprints
                    .iter()
                    .all(|f| f.segment_distance(a, b) >= grow_m)
                {
                    let d = (a - b).norm();
                    edges[i].push((j, d));
                    edges[j].push((i, d));
                }
            }
        }
        Self {
            grow_m,
            nodes,
            edges,
        }
    }

    /// `p`, or where it is inside grown footprints, the nearest point found
    /// outside them all (pushed out of each in turn, a few rounds); `None` where
    /// the footprints close round it.
    fn free_point(&self, footprints: &[Footprint], p: &Vector2<f64>) -> Option<Vector2<f64>> {
        let mut q = *p;
        for _ in 0..FREE_POINT_ROUNDS {
            let mut moved = false;
            for f in footprints {
                if f.distance(&q) < self.grow_m {
                    q = f.push_out(&q, self.grow_m * (1.0 + NODE_SLACK));
                    moved = true;
                }
            }
            if !moved {
                return Some(q);
            }
        }
        None
    }

    /// Whether the segment a–b keeps this layer's margin from every footprint;
    /// from one that an end already stands closer to, it keeps that end's
    /// clearance (it may leave or reach it, not cross it).
    fn sees(&self, footprints: &[Footprint], a: &Vector2<f64>, b: &Vector2<f64>) -> bool {
        self.sees_within(footprints, a, b, self.grow_m)
    }

    /// [`Self::sees`] with the margin `grow_m`.
    fn sees_within(
        &self,
        footprints: &[Footprint],
        a: &Vector2<f64>,
        b: &Vector2<f64>,
        grow_m: f64,
    ) -> bool {
        footprints.iter().all(|f| {
            let need = grow_m.min(f.distance(a)).min(f.distance(b)) - 1e-9;
            f.segment_distance(a, b) >= need
        })
    }

    /// The shortest way from `from` to `to` on this layer, with where it goes
    /// first; `None` when the layer holds no way.
    fn shortest(
        &self,
        footprints: &[Footprint],
        from: &Vector2<f64>,
        to: &Vector2<f64>,
    ) -> Option<(f64, Route)> {
        if self.sees(footprints, from, to) {
            return Some(((to - from).norm(), Route::Direct));
        }
        let n = self.nodes.len();
        // Node n is `to`; the start's edges are searched first.
        let to_goal: Vec<Option<f64>> = (self.nodes.iter())
            .map(|p| self.sees(footprints, p, to).then(|| (to - p).norm()))
            .collect();
        let mut dist = vec![f64::INFINITY; n + 1];
        let mut first = vec![usize::MAX; n + 1];
        let mut heap = BinaryHeap::new();
        // A UAV flying a way strays inside its polygons' chords; from there the
        // next node must still be in sight, or it turns back to the last one.
        let start_grow_m = self.grow_m * (1.0 - START_SLACK);
        for (i, p) in self.nodes.iter().enumerate() {
            if self.sees_within(footprints, from, p, start_grow_m) {
                dist[i] = (p - from).norm();
                first[i] = i;
                heap.push(Entry(dist[i], i));
            }
        }
        while let Some(Entry(d, i)) = heap.pop() {
            if i == n {
                break;
            }
            if d > dist[i] {
                continue;
            }
            let mut relax = |j: usize, len: f64, heap: &mut BinaryHeap<Entry>| {
                if d + len < dist[j] {
                    dist[j] = d + len;
                    first[j] = first[i];
                    heap.push(Entry(dist[j], j));
                }
            };
            for &(j, len) in &self.edges[i] {
                relax(j, len, &mut heap);
            }
            if let Some(len) = to_goal[i] {
                relax(n, len, &mut heap);
            }
        }
        (dist[n].is_finite()).then(|| {
            (
                dist[n],
                Route::Via {
                    waypoint_m: self.nodes[first[n]],
                    length_m: dist[n],
                    margin_m: self.grow_m,
                },
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column(x: f64, y: f64, r: f64) -> Obstacle {
        Obstacle::Column {
            center_m: Vector2::new(x, y),
            radius_m: r,
            height_m: None,
        }
    }

    fn map(obs: Vec<Obstacle>) -> ObstacleMap {
        ObstacleMap::new(obs).unwrap()
    }

    #[test]
    fn a_free_line_is_direct() {
        let m = map(vec![column(0.0, 5.0, 0.2)]);
        let r = Roadmap::new(&m, &[0.5]);
        let route = r.route(&Vector2::new(0.0, 0.0), &Vector2::new(3.0, 0.0));
        assert_eq!(route, Route::Direct);
    }

    #[test]
    fn a_column_in_the_way_is_rounded_at_its_margin() {
        let m = map(vec![column(0.0, 0.0, 0.3)]);
        let r = Roadmap::new(&m, &[0.5]);
        let (from, to) = (Vector2::new(-3.0, 0.0), Vector2::new(3.0, 0.0));
        let Route::Via {
            waypoint_m,
            length_m,
            ..
        } = r.route(&from, &to)
        else {
            panic!("expected a detour");
        };
        // The waypoint keeps the margin; the way is longer than the line but
        // shorter than going round at twice the margin.
        assert!((waypoint_m.norm() - 0.8) > 0.0);
        assert!(length_m > 6.0 && length_m < 6.0 + 2.0 * std::f64::consts::PI * 0.8);
    }

    #[test]
    fn a_gap_narrower_than_the_margin_is_not_taken() {
        // A wall of columns 1 m apart (0.8 m gaps) from y = -5 to 5, open beyond;
        // the line crosses it through the middle of a gap.
        let obs: Vec<Obstacle> = (-5..=5).map(|k| column(0.0, k as f64, 0.1)).collect();
        let m = map(obs);
        let (from, to) = (Vector2::new(-2.0, 0.5), Vector2::new(2.0, 0.5));
        // A 0.3 m margin passes between (0.8 > 0.6)...
        let thin = Roadmap::new(&m, &[0.3]);
        assert_eq!(thin.route(&from, &to), Route::Direct);
        // ...a 0.5 m one must go round the end of the wall.
        let thick = Roadmap::new(&m, &[0.5]);
        let Route::Via {
            waypoint_m,
            length_m,
            ..
        } = thick.route(&from, &to)
        else {
            panic!("expected a detour");
        };
        assert!(waypoint_m.y.abs() > 5.0, "{waypoint_m}");
        assert!(length_m > 2.0 * (5.6f64 - 0.5).hypot(2.0), "{length_m}");
    }

    #[test]
    fn the_wide_way_gives_way_to_a_far_shorter_narrow_one() {
        let obs: Vec<Obstacle> = (-5..=5).map(|k| column(0.0, k as f64, 0.1)).collect();
        let m = map(obs);
        let (from, to) = (Vector2::new(-2.0, 0.5), Vector2::new(2.0, 0.5));
        // Straight through the gap, flown as a way at the narrow margin.
        assert_eq!(
            Roadmap::new(&m, &[0.5, 0.3]).route(&from, &to),
            Route::Via {
                waypoint_m: to,
                length_m: 4.0,
                margin_m: 0.3
            }
        );
    }

    #[test]
    fn a_slot_beside_a_column_is_reached_without_crossing_it() {
        let m = map(vec![column(0.0, 0.0, 0.3)]);
        let r = Roadmap::new(&m, &[0.5]);
        // The slot is 0.2 m from the column's surface, on the far side.
        let (from, to) = (Vector2::new(-3.0, 0.0), Vector2::new(0.5, 0.0));
        match r.route(&from, &to) {
            Route::Via { waypoint_m, .. } => assert!(waypoint_m.y.abs() > 0.3),
            Route::Direct => panic!("the straight way crosses the column"),
        }
    }

    #[test]
    fn a_slot_inside_a_column_is_waited_for_at_the_margin() {
        let m = map(vec![column(0.0, 0.0, 0.3)]);
        let r = Roadmap::new(&m, &[0.5]);
        // The slot sweeps through the column; the UAV is on its near side.
        let (from, to) = (Vector2::new(-2.0, 0.0), Vector2::new(0.1, 0.0));
        let Route::Via {
            waypoint_m,
            length_m,
            margin_m,
        } = r.route(&from, &to)
        else {
            panic!("expected the margin's point");
        };
        assert_eq!(margin_m, 0.5);
        assert!((waypoint_m - Vector2::new(0.8 * 1.02, 0.0)).norm() < 1e-9 || waypoint_m.x < 0.0);
        assert!(length_m > 1.0, "{length_m}");
    }

    #[test]
    fn boxes_are_planned_around() {
        let m = map(vec![Obstacle::Box {
            min_m: nalgebra::Vector3::new(-0.5, -2.0, 0.0),
            max_m: nalgebra::Vector3::new(0.5, 2.0, 3.0),
        }]);
        let r = Roadmap::new(&m, &[0.4]);
        let (from, to) = (Vector2::new(-3.0, 0.0), Vector2::new(3.0, 0.0));
        let Route::Via { waypoint_m, .. } = r.route(&from, &to) else {
            panic!("expected a detour");
        };
        assert!(
            waypoint_m.y.abs() >= 2.4 && waypoint_m.x.abs() >= 0.9,
            "{waypoint_m}"
        );
    }

    #[test]
    fn auto_wants_the_roadmap_only_for_a_gap_too_narrow() {
        let m = map(vec![column(0.0, 0.0, 0.1), column(1.5, 0.0, 0.1)]);
        // Gap 1.3 m: a 0.5 m body with 0.1 m clearance passes (1.2), a 0.6 m one not.
        assert!(!Roadmap::wanted(PlannerMode::Auto, &m, 0.5, 0.1));
        assert!(Roadmap::wanted(PlannerMode::Auto, &m, 0.6, 0.1));
        assert!(Roadmap::wanted(PlannerMode::Roadmap, &m, 0.5, 0.1));
        assert!(!Roadmap::wanted(PlannerMode::None, &m, 0.6, 0.1));
    }
}
