//! The communication graph. `a_ij = 1` when UAV i receives from UAV j; `c_i > 0`
//! when UAV i receives the (virtual) leader. `L = diag(Σ_j a_ij) − [a_ij]`,
//! `M = L + diag(c)`. All eigenvalues of M have positive real part exactly when the
//! leader roots a spanning tree of the directed graph (the paper's Lemma 1 gives M
//! the zero eigenvalue; that one is L's).

use nalgebra::{Complex, DMatrix};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Errors in a communication graph.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("link [{from}, {to}] names UAV {missing}, which the scenario does not define")]
    UnknownUav { from: u32, to: u32, missing: u32 },
    #[error("link [{0}, {0}] connects a UAV to itself")]
    SelfLoop(u32),
    #[error("no UAV receives the leader: give at least one UAV a positive leader_gain")]
    NoLeaderLink,
    #[error("the leader cannot reach UAV(s) {}: add links from a UAV that hears the leader", list(.0))]
    Unreachable(Vec<u32>),
    #[error("leader gain of UAV {uav} is {gain}: it must be a finite number ≥ 0")]
    BadLeaderGain { uav: u32, gain: f64 },
    #[error("random topology: {0}")]
    Topology(String),
}

fn list(ids: &[u32]) -> String {
    ids.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A directed communication graph over UAVs identified by their ids.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    ids: Vec<u32>,
    /// `neighbours[i]`: indices j with a_ij = 1 (UAV i receives from UAV j), sorted.
    neighbours: Vec<Vec<usize>>,
    /// `receivers[j]`: indices i that receive what UAV j sends, sorted.
    receivers: Vec<Vec<usize>>,
    leader_gains: Vec<f64>,
}

impl Graph {
    /// `links` are `[from, to]` pairs of UAV ids: `to` receives what `from` sends.
    pub fn new(ids: &[u32], links: &[[u32; 2]], leader_gains: &[f64]) -> Result<Self, GraphError> {
        let lookup: std::collections::HashMap<u32, usize> =
            ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let index = |id: u32| lookup.get(&id).copied();
        let n = ids.len();
        let mut neighbours = vec![Vec::new(); n];
        let mut receivers = vec![Vec::new(); n];
        for &[from, to] in links {
            if from == to {
                return Err(GraphError::SelfLoop(from));
            }
            let j = index(from).ok_or(GraphError::UnknownUav {
                from,
                to,
                missing: from,
            })?;
            let i = index(to).ok_or(GraphError::UnknownUav {
                from,
                to,
                missing: to,
            })?;
            neighbours[i].push(j);
            receivers[j].push(i);
        }
        for v in neighbours.iter_mut().chain(receivers.iter_mut()) {
            v.sort_unstable();
            v.dedup();
        }
        for (k, &g) in leader_gains.iter().enumerate() {
            if !(g.is_finite() && g >= 0.0) {
                return Err(GraphError::BadLeaderGain {
                    uav: ids[k],
                    gain: g,
                });
            }
        }
        let graph = Self {
            ids: ids.to_vec(),
            neighbours,
            receivers,
            leader_gains: leader_gains.to_vec(),
        };
        let unreachable = graph.unreachable_from_leader();
        if graph.leader_gains.iter().all(|&g| g == 0.0) {
            return Err(GraphError::NoLeaderLink);
        }
        if !unreachable.is_empty() {
            return Err(GraphError::Unreachable(unreachable));
        }
        Ok(graph)
    }

    /// Links of a ring over `ids` in order: k → k+1 (and back when bidirectional).
    pub fn ring_links(ids: &[u32], bidirectional: bool) -> Vec<[u32; 2]> {
        let n = ids.len();
        let mut links: Vec<[u32; 2]> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        let mut push = |l: [u32; 2]| {
            if l[0] != l[1] && seen.insert(l) {
                links.push(l);
            }
        };
        for k in 0..n {
            let (a, b) = (ids[k], ids[(k + 1) % n]);
            push([a, b]);
            if bidirectional {
                push([b, a]);
            }
        }
        links
    }

    /// A sparse random graph in which the leader reaches everyone: a random
    /// spanning tree grown from `roots` (UAVs that hear the leader), then extra
    /// random links until each UAV receives from about `mean_in_degree` others.
    pub fn random_links(
        ids: &[u32],
        roots: &[u32],
        mean_in_degree: f64,
        seed: u64,
    ) -> Result<Vec<[u32; 2]>, GraphError> {
        if roots.is_empty() {
            return Err(GraphError::NoLeaderLink);
        }
        if !(mean_in_degree >= 1.0 && mean_in_degree.is_finite()) {
            return Err(GraphError::Topology(format!(
                "mean_in_degree must be ≥ 1, got {mean_in_degree}"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_6a7f);
        let mut in_tree: Vec<u32> = roots.to_vec();
        let mut rest: Vec<u32> = ids
            .iter()
            .copied()
            .filter(|id| !roots.contains(id))
            .collect();
        let mut links = Vec::new();
        let mut seen = std::collections::HashSet::new();
        while !rest.is_empty() {
            let pick = rng.random_range(0..rest.len());
            let child = rest.swap_remove(pick);
            let parent = in_tree[rng.random_range(0..in_tree.len())];
            links.push([parent, child]);
            seen.insert([parent, child]);
            in_tree.push(child);
        }
        let n = ids.len();
        let target = ((mean_in_degree * n as f64).round() as usize).min(n * (n - 1));
        let mut attempts = 0;
        while links.len() < target && attempts < 100 * target {
            attempts += 1;
            let from = ids[rng.random_range(0..n)];
            let to = ids[rng.random_range(0..n)];
            if from != to && seen.insert([from, to]) {
                links.push([from, to]);
            }
        }
        Ok(links)
    }

    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// Indices j that UAV `i` receives from.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.neighbours[i]
    }

    /// Indices that receive what UAV `j` sends.
    pub fn receivers(&self, j: usize) -> &[usize] {
        &self.receivers[j]
    }

    pub fn leader_gain(&self, i: usize) -> f64 {
        self.leader_gains[i]
    }

    pub fn link_count(&self) -> usize {
        self.neighbours.iter().map(Vec::len).sum()
    }

    /// Ids of the UAVs the leader cannot reach through the links (breadth-first).
    pub fn unreachable_from_leader(&self) -> Vec<u32> {
        self.unreachable_without(&vec![false; self.len()])
    }

    /// The same with the UAVs marked in `removed` taken out of the graph (their
    /// radios dead); removed UAVs are listed too.
    pub fn unreachable_without(&self, removed: &[bool]) -> Vec<u32> {
        let n = self.len();
        let mut seen = removed.to_vec();
        let mut queue: VecDeque<usize> = (0..n)
            .filter(|&i| self.leader_gains[i] > 0.0 && !removed[i])
            .collect();
        for &i in &queue {
            seen[i] = true;
        }
        while let Some(j) = queue.pop_front() {
            for &i in &self.receivers[j] {
                if !seen[i] {
                    seen[i] = true;
                    queue.push_back(i);
                }
            }
        }
        (0..n)
            .filter(|&i| !seen[i] || removed[i])
            .map(|i| self.ids[i])
            .collect()
    }

    /// `M = L + diag(c)` as a dense matrix.
    pub fn m_matrix(&self) -> DMatrix<f64> {
        let n = self.len();
        let mut m = DMatrix::zeros(n, n);
        for i in 0..n {
            m[(i, i)] = self.neighbours[i].len() as f64 + self.leader_gains[i];
            for &j in &self.neighbours[i] {
                m[(i, j)] -= 1.0;
            }
        }
        m
    }

    /// Eigenvalues of M, sorted by real part then imaginary part; None if the QR
    /// iteration does not converge (it never runs unbounded).
    pub fn m_eigenvalues(&self) -> Option<Vec<Complex<f64>>> {
        eigenvalues(self.m_matrix())
    }
}

/// Eigenvalues of a square matrix by a bounded real Schur decomposition, sorted.
pub fn eigenvalues(m: DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let schur = nalgebra::linalg::Schur::try_new(m, 1e-13, 100_000)?;
    let mut eig: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    eig.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Some(eig)
}

impl Graph {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_pair_has_the_notes_eigenvalues() {
        // Leader → UAV 1, UAV 1 ↔ UAV 2: λ(M) = {0.382, 2.618}.
        let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
        let eig = g.m_eigenvalues().unwrap();
        assert!((eig[0].re - (3.0 - 5f64.sqrt()) / 2.0).abs() < 1e-12);
        assert!((eig[1].re - (3.0 + 5f64.sqrt()) / 2.0).abs() < 1e-12);
        assert_eq!(g.neighbours(1), &[0]);
        assert_eq!(g.receivers(0), &[1]);
    }

    #[test]
    fn unreachable_uavs_are_named() {
        let err = Graph::new(&[1, 2, 3, 4], &[[1, 2], [3, 4]], &[1.0, 0.0, 0.0, 0.0]).unwrap_err();
        assert_eq!(err, GraphError::Unreachable(vec![3, 4]));
        assert!(err.to_string().contains("3, 4"));
        assert_eq!(
            Graph::new(&[1, 2], &[[1, 2]], &[0.0, 0.0]).unwrap_err(),
            GraphError::NoLeaderLink
        );
        assert!(matches!(
            Graph::new(&[1, 2], &[[1, 5]], &[1.0, 0.0]),
            Err(GraphError::UnknownUav { missing: 5, .. })
        ));
    }

    #[test]
    fn rings_and_random_graphs_are_reachable() {
        let ids: Vec<u32> = (1..=5).collect();
        let links = Graph::ring_links(&ids, false);
        assert_eq!(links.len(), 5);
        let g = Graph::new(&ids, &links, &[1.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(g.m_eigenvalues().unwrap().iter().all(|l| l.re > 0.0));
        let ids: Vec<u32> = (1..=20).collect();
        let links = Graph::random_links(&ids, &[1], 2.0, 9).unwrap();
        let mut gains = vec![0.0; 20];
        gains[0] = 1.0;
        let g = Graph::new(&ids, &links, &gains).unwrap();
        assert!(g.link_count() >= 19 && g.link_count() <= 40);
        assert!(g.m_eigenvalues().unwrap().iter().all(|l| l.re > 1e-9));
        assert_eq!(links, Graph::random_links(&ids, &[1], 2.0, 9).unwrap());
    }
}
