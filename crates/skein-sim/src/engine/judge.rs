//! What the UAVs do not see, judged against the truth only the simulator has: the
//! h1 oracle, the leader's reachability during radio outages, whether a detected
//! denial belongs to an attack, and true geometry (bodies against obstacles and
//! each other). None of it feeds back into the controllers.

use super::uav::{each_uav, Airframe, Uav};
use super::{FormationRuntime, Simulation};
use crate::status::{describe_obstacle, CollisionWith, DivergedBecause, RunStatus};
use crate::vehicle_link::VehicleMode;
use nalgebra::{Vector3, Vector6};
use skein_law::EventState;

/// Above this many UAVs, the smallest separation is only measured between UAVs
/// the collision check's broad phase lists (pairs within two radii + 1 m).
const ALL_PAIRS_MAX_UAVS: usize = 64;

/// Range of the sampled (not exact) obstacle clearance when nothing is near (m).
const FAR_CLEARANCE_RANGE_M: f64 = 5.0;

/// A detection up to this long after an attack window ended still belongs to it
/// (s): detection waits for a promised message plus the margin, so it lags the
/// start of an attack and can outlast a short one.
pub(super) const DETECTION_WINDOW_S: f64 = 1.0;

/// Slack on the trigger floor in the h1 oracle, so that a UAV that holds exactly at
/// the floor is not counted as a violation by rounding.
const H1_FLOOR_SLACK: f64 = 1e-9;

/// Start of the attack a detection at `t_s` belongs to: the window under way, or one
/// that ended less than [`DETECTION_WINDOW_S`] before.
pub(super) fn attack_under_way(schedule: &skein_net::AttackSchedule, t_s: f64) -> Option<f64> {
    schedule
        .windows()
        .iter()
        .rev()
        .find(|w| w.0 <= t_s && t_s < w.1 + DETECTION_WINDOW_S)
        .map(|w| w.0)
}

/// The UAV's own view of the network, judged: a denial it detects now is matched to
/// the attack under way, and time without the leader is split by whether its own
/// radio was dead.
#[inline]
pub(super) fn judge_detection(
    a: &mut Uav,
    formation: Option<&FormationRuntime>,
    node: usize,
    t_s: f64,
    dt_s: f64,
) {
    let denied = a.outer.is_denied();
    if denied && !a.denied {
        let start = formation.and_then(|f| attack_under_way(f.network.attack(), t_s));
        a.metrics.on_detection(t_s, start);
    }
    a.denied = denied;
    if a.outer.has_lost_leader() {
        let own_radio_dead = formation.is_some_and(|f| f.network.is_silent(node, t_s));
        a.metrics.on_lost_leader(t_s, dt_s, own_radio_dead);
    }
}

/// Whether `a` is still judged for divergence: flown by the scenario's own
/// controller throughout (see [`Simulation::divergence_check`]).
#[inline]
pub(super) fn update_divergence_judging(a: &mut Uav) {
    a.track.judged_for_divergence &=
        a.link.mode == VehicleMode::Auto && !matches!(a.airframe, Airframe::External { .. });
}

/// `a` judged and further from its slot than `bound_m` at its newest sample.
#[inline]
pub(super) fn is_diverged(a: &Uav, bound_m: f64) -> bool {
    a.track.judged_for_divergence && a.track.slot_error_m > bound_m
}

impl Simulation {
    /// Which UAVs the leader cannot reach while radios are dead (recorded for the
    /// summary). Needs the whole formation.
    pub(super) fn check_reachability(&mut self, t: f64) {
        let Some(f) = self.formation.as_ref() else {
            return;
        };
        if !self.fleet.is_whole() || self.scenario.attack.silences.is_empty() {
            return;
        }
        let removed: Vec<bool> = (0..f.graph.len())
            .map(|i| f.network.is_silent(i, t))
            .collect();
        for id in f.graph.unreachable_without(&removed) {
            if !self.unreachable.contains(&id) {
                self.unreachable.push(id);
            }
        }
    }

    /// Counts, for every UAV that did not trigger now, whether the event condition
    /// h1 holds on the true current information of its neighbours (an oracle only
    /// the simulator has). Cost: one pass over the links. Needs the whole formation.
    /// With `taken`, the snapshot of every law's event state is already in
    /// `h1_states` (a large formation's control step takes it as it goes).
    #[inline]
    pub(super) fn check_h1(&mut self, taken: bool) {
        let t = self.time_s();
        let parallel = self.parallel();
        let Some(f) = self.formation.as_ref() else {
            return;
        };
        if !self.fleet.is_whole() {
            return;
        }
        // The snapshot in a buffer kept between control steps (no allocation),
        // taken in parallel for a large formation (each read touches one UAV's
        // law).
        let mut states = std::mem::take(&mut self.h1_states);
        let snapshot = |a: &Uav| a.outer.event_state();
        if taken {
            debug_assert_eq!(states.len(), self.uavs.len());
        } else if parallel {
            use rayon::prelude::*;
            self.uavs
                .par_iter()
                .map(snapshot)
                .collect_into_vec(&mut states);
        } else {
            states.clear();
            states.extend(self.uavs.iter().map(snapshot));
        }
        let delta = |s: &Option<EventState>| s.map_or(Vector6::zeros(), |s| s.delta_hat);
        // Each UAV's check reads the snapshot and writes only its own metrics.
        let check = |(i, a): (usize, &mut Uav)| {
            let Some(state) = states[i] else {
                return;
            };
            if a.triggered_now {
                return;
            }
            let mut z = delta(&states[i]) * f.graph.leader_gain(i);
            for &j in f.graph.neighbours(i) {
                z += delta(&states[i]) - delta(&states[j]);
            }
            if skein_formation::trigger::h1_trips(
                &state.held_z,
                &z,
                f.xi1,
                f.floor + H1_FLOOR_SLACK,
            ) {
                a.metrics.on_h1_violation(t);
            }
        };
        if parallel {
            use rayon::prelude::*;
            self.uavs.par_iter_mut().enumerate().for_each(check);
        } else {
            self.uavs.iter_mut().enumerate().for_each(check);
        }
        self.h1_states = states;
    }

    /// True geometry after a plant step: bodies against obstacles and each other.
    /// A simulated UAV further from its slot than the divergence bound at the
    /// newest metric sample. Only a UAV the scenario's own controller has flown
    /// throughout is judged: not an external vehicle (the caller flies it), nor
    /// one a ground station has put in another mode (`skein serve`: a mission or
    /// offboard flight goes where it is told, not to the slot).
    #[inline]
    pub(super) fn divergence_check(&mut self, t_s: f64) -> Option<RunStatus> {
        let bound_m = self.divergence.bound_m();
        let parallel = self.parallel();
        each_uav(&mut self.uavs, parallel, |a| {
            update_divergence_judging(a);
        });
        let first = if parallel {
            use rayon::prelude::*;
            self.uavs
                .par_iter()
                .position_first(|a| is_diverged(a, bound_m))
        } else {
            self.uavs.iter().position(|a| is_diverged(a, bound_m))
        };
        first.map(|index| self.diverged_status(index, t_s))
    }

    /// The status of a run that UAV `index` ended by diverging.
    pub(super) fn diverged_status(&self, index: usize, t_s: f64) -> RunStatus {
        let a = &self.uavs[index];
        RunStatus::Diverged {
            uav: a.id,
            t_s,
            reason: DivergedBecause::FormationError {
                error_m: a.track.slot_error_m,
                bound: self.divergence,
            },
        }
    }

    pub(super) fn geometry_check(&mut self, t_s: f64) -> Option<RunStatus> {
        if self.broadphase.stale(t_s) {
            self.rebuild_broadphase(t_s);
        }
        let r = self.body_radius_m;
        let mut failure = None;
        let obstacles = self.map.obstacles();
        let near_obstacles = if obstacles.is_empty() {
            &[][..]
        } else {
            &self.broadphase.obstacles[..]
        };
        for (i, list) in near_obstacles.iter().enumerate() {
            let a = &mut self.uavs[i];
            let p = a.airframe.position();
            for &k in list {
                let clearance = obstacles[k].signed_distance(&p).0 - r;
                a.track.min_clearance_m = a.track.min_clearance_m.min(clearance);
                if clearance < 0.0 && failure.is_none() {
                    failure = Some(RunStatus::Collision {
                        uav: a.id,
                        t_s,
                        with: describe_obstacle(k, &obstacles[k]),
                        speed_mps: a.airframe.velocity().norm(),
                    });
                }
            }
        }
        for &(i, j) in &self.broadphase.pairs {
            let (pi, vi) = (
                self.uavs[i].airframe.position(),
                self.uavs[i].airframe.velocity(),
            );
            let (pj, vj) = (
                self.uavs[j].airframe.position(),
                self.uavs[j].airframe.velocity(),
            );
            let d = (pi - pj).norm();
            for k in [i, j] {
                let tr = &mut self.uavs[k].track;
                tr.min_centre_distance_m = tr.min_centre_distance_m.min(d);
            }
            if d < 2.0 * r && failure.is_none() {
                failure = Some(RunStatus::Collision {
                    uav: self.uavs[i].id,
                    t_s,
                    with: CollisionWith::Uav(self.uavs[j].id),
                    speed_mps: (vi - vj).norm(),
                });
            }
        }
        failure
    }

    /// The broad phase rebuilt, with the sampled clearances and (for small
    /// formations) every pair's separation recorded.
    fn rebuild_broadphase(&mut self, t_s: f64) {
        let r = self.body_radius_m;
        let position = |a: &Uav| a.airframe.position();
        let speed = |a: &Uav| a.airframe.velocity().norm();
        // A large formation's read in parallel (each read touches one UAV; a
        // maximum is the same in any order).
        let (positions, vmax): (Vec<Vector3<f64>>, f64) =
            if self.uavs.len() >= crate::proximity::PARALLEL_MIN_POINTS {
                use rayon::prelude::*;
                (
                    self.uavs.par_iter().map(position).collect(),
                    self.uavs.par_iter().map(speed).reduce(|| 0.0, f64::max),
                )
            } else {
                (
                    self.uavs.iter().map(position).collect(),
                    self.uavs.iter().map(speed).fold(0.0, f64::max),
                )
            };
        self.broadphase.rebuild(t_s, &positions, vmax, &self.map, r);
        // Sampled values for what is not near enough to be checked exactly.
        if !self.map.is_empty() {
            for (i, a) in self.uavs.iter_mut().enumerate() {
                if self.broadphase.obstacles[i].is_empty() {
                    if let Some(q) = self.map.nearest(&positions[i], r, FAR_CLEARANCE_RANGE_M) {
                        a.track.min_clearance_m = a.track.min_clearance_m.min(q.clearance_m);
                    }
                }
            }
        }
        if self.uavs.len() <= ALL_PAIRS_MAX_UAVS {
            for i in 0..positions.len() {
                for j in i + 1..positions.len() {
                    let d = (positions[i] - positions[j]).norm();
                    let ti = &mut self.uavs[i].track;
                    ti.min_centre_distance_m = ti.min_centre_distance_m.min(d);
                    let tj = &mut self.uavs[j].track;
                    tj.min_centre_distance_m = tj.min_centre_distance_m.min(d);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_net::{AttackModel, AttackSchedule};

    #[test]
    fn a_detection_belongs_to_the_window_under_way_or_just_ended() {
        let schedule =
            AttackSchedule::new(&AttackModel::Windows(vec![(2.0, 3.0), (10.0, 11.0)]), 20.0)
                .unwrap();
        assert_eq!(attack_under_way(&schedule, 1.9), None);
        assert_eq!(attack_under_way(&schedule, 2.5), Some(2.0));
        assert_eq!(
            attack_under_way(&schedule, 3.0 + DETECTION_WINDOW_S - 0.01),
            Some(2.0)
        );
        assert_eq!(attack_under_way(&schedule, 3.0 + DETECTION_WINDOW_S), None);
        assert_eq!(attack_under_way(&schedule, 10.2), Some(10.0));
    }
}
