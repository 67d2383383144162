//! Spanning forests of the sensor graph: which registrations to trust first, how the graph falls
//! apart into components, and a first guess of every pose by composition along the forest.
//!
//! Inputs: `n` sensors (nodes `0..n`) and pairwise [`Edge`]s, each with `from_to` = sensor `to`'s
//! pose in sensor `from`'s frame. Outputs: edge indices, a component id per node, and
//! `world_from_sensor` guesses, where the world frame is the root sensor's frame.
//!
//! 1. [`max_confidence_spanning_forest`]: Kruskal's algorithm \[Kruskal 1956\] on descending
//!    confidence (ties: lower edge index first); an edge is taken when it joins two different sets
//!    of a union-find (union by size, path halving). The forest maximises Σ confidence, and every
//!    edge left out has a confidence no higher than any forest edge on the path it closes.
//! 2. [`components`]: a union-find over the chosen edges; ids 0, 1, … in the order of each
//!    component's smallest node.
//! 3. [`initial_poses`]: breadth-first from the root with world_from_root = I and
//!    world_from_b = world_from_a · a_from_b, where a_from_b is `from_to` when the edge is walked
//!    from `from` to `to` and `from_to⁻¹` when walked backwards.
//!
//! Malformed edges (see [`Edge::check`]) are never used; indices past the end of `edges` are
//! ignored. Complexity: O(E log E) for the sort, O(E·α(n)) for the unions, O(n + E) for a walk.
//!
//! \[Kruskal 1956\] J. B. Kruskal, "On the shortest spanning subtree of a graph and the travelling
//! salesman problem", Proc. AMS 7(1), 1956.

use super::pose_graph::Edge;
use crate::geometry::Pose2;
use std::collections::VecDeque;

/// The indices (ascending) of a spanning forest of maximum total confidence over the well-formed
/// edges: one tree per connected component, `n − components` edges in all.
pub fn max_confidence_spanning_forest(n: usize, edges: &[Edge]) -> Vec<usize> {
    let usable: Vec<usize> = (0..edges.len())
        .filter(|&k| edges[k].check(n).is_ok())
        .collect();
    spanning_forest(n, edges, usable)
}

/// Kruskal over `candidates`, which must be well-formed edges of an `n`-node graph.
pub(crate) fn spanning_forest(n: usize, edges: &[Edge], mut candidates: Vec<usize>) -> Vec<usize> {
    candidates.sort_by(|&a, &b| {
        edges[b]
            .confidence
            .total_cmp(&edges[a].confidence)
            .then(a.cmp(&b))
    });
    let mut sets = UnionFind::new(n);
    let mut forest: Vec<usize> = candidates
        .into_iter()
        .filter(|&k| sets.union(edges[k].from, edges[k].to))
        .collect();
    forest.sort_unstable();
    forest
}

/// The connected component of every node over the edges `used` (indices into `edges`; malformed
/// or out-of-range ones are ignored): ids 0, 1, … in the order of each component's smallest node.
pub fn components(n: usize, edges: &[Edge], used: &[usize]) -> Vec<usize> {
    let mut sets = UnionFind::new(n);
    for edge in used.iter().filter_map(|&k| edges.get(k)) {
        if edge.check(n).is_ok() {
            sets.union(edge.from, edge.to);
        }
    }
    let mut id_of_set = vec![usize::MAX; n];
    let mut next = 0;
    (0..n)
        .map(|node| {
            let set = sets.find(node);
            if id_of_set[set] == usize::MAX {
                id_of_set[set] = next;
                next += 1;
            }
            id_of_set[set]
        })
        .collect()
}

/// `world_from_sensor` of every node reached from `root` over the edges `tree`, composed along a
/// breadth-first walk with world_from_root = I; `None` for nodes not reached (and for all nodes
/// when `root ≥ n`). When `tree` holds a cycle, the walk uses the first path it finds.
pub fn initial_poses(n: usize, edges: &[Edge], tree: &[usize], root: usize) -> Vec<Option<Pose2>> {
    let mut world_from = vec![None; n];
    if root >= n {
        return world_from;
    }
    let forest = RootedForest::new(n, edges, tree, root);
    world_from[root] = Some(Pose2::IDENTITY);
    for &node in &forest.order {
        if let Some((parent, k)) = forest.parent[node] {
            world_from[node] = world_from[parent].map(|w| w * step(&edges[k], parent));
        }
    }
    world_from
}

/// `a_from_b` for walking `edge` from node `a` to its other end.
pub(crate) fn step(edge: &Edge, a: usize) -> Pose2 {
    if edge.from == a {
        edge.from_to
    } else {
        edge.from_to.inverse()
    }
}

/// A forest with every tree hung from a root, for paths between nodes.
pub(crate) struct RootedForest {
    /// (parent node, edge index) of every non-root node reached.
    pub parent: Vec<Option<(usize, usize)>>,
    /// Edges from the node's root.
    depth: Vec<usize>,
    /// The root of every node's tree.
    root_of: Vec<usize>,
    /// Every node in breadth-first order, the first root's tree first.
    pub order: Vec<usize>,
}

impl RootedForest {
    /// Hangs the well-formed edges `tree` from `first_root`, then from the smallest node of every
    /// other tree. Edges that would close a cycle are skipped.
    pub fn new(n: usize, edges: &[Edge], tree: &[usize], first_root: usize) -> Self {
        let mut adjacent: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for &k in tree {
            if let Some(edge) = edges.get(k).filter(|e| e.check(n).is_ok()) {
                adjacent[edge.from].push((edge.to, k));
                adjacent[edge.to].push((edge.from, k));
            }
        }
        let mut forest = Self {
            parent: vec![None; n],
            depth: vec![0; n],
            root_of: vec![usize::MAX; n],
            order: Vec::with_capacity(n),
        };
        let roots = std::iter::once(first_root).chain(0..n).filter(|&r| r < n);
        for root in roots {
            if forest.root_of[root] == usize::MAX {
                forest.hang(root, &adjacent);
            }
        }
        forest
    }

    /// Breadth-first walk of one tree from `root`.
    fn hang(&mut self, root: usize, adjacent: &[Vec<(usize, usize)>]) {
        self.root_of[root] = root;
        let mut queue = VecDeque::from([root]);
        while let Some(a) = queue.pop_front() {
            self.order.push(a);
            for &(b, k) in &adjacent[a] {
                if self.root_of[b] == usize::MAX {
                    self.root_of[b] = root;
                    self.parent[b] = Some((a, k));
                    self.depth[b] = self.depth[a] + 1;
                    queue.push_back(b);
                }
            }
        }
    }

    /// The root of the tree `a` hangs in.
    pub fn root(&self, a: usize) -> usize {
        self.root_of[a]
    }

    /// True when `a` and `b` hang in one tree.
    pub fn connected(&self, a: usize, b: usize) -> bool {
        self.root_of[a] == self.root_of[b]
    }

    /// The forest path from `a` to `b` as (node left, edge index) steps; `None` when they lie in
    /// different trees.
    pub fn path(&self, a: usize, b: usize) -> Option<Vec<(usize, usize)>> {
        if !self.connected(a, b) {
            return None;
        }
        let (mut x, mut y) = (a, b);
        let mut up = Vec::new();
        let mut down = Vec::new();
        while x != y {
            if self.depth[x] >= self.depth[y] {
                let (p, k) = self.parent[x]?;
                up.push((x, k));
                x = p;
            } else {
                let (p, k) = self.parent[y]?;
                down.push((p, k));
                y = p;
            }
        }
        up.extend(down.into_iter().rev());
        Some(up)
    }
}

/// Disjoint sets with union by size and path halving.
struct UnionFind {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    /// Merges the sets of `a` and `b`; false when they were one already.
    fn union(&mut self, a: usize, b: usize) -> bool {
        let (mut ra, mut rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        if self.size[ra] < self.size[rb] {
            std::mem::swap(&mut ra, &mut rb);
        }
        self.parent[rb] = ra;
        self.size[ra] += self.size[rb];
        true
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::Matrix3;

    /// An edge 1 m along x with a tight covariance.
    pub(crate) fn edge(from: usize, to: usize, confidence: f64) -> Edge {
        Edge {
            from,
            to,
            from_to: Pose2::new(1.0, 0.0, 0.0),
            covariance: Matrix3::identity() * 1e-4,
            confidence,
        }
    }

    #[test]
    fn union_find_merges_and_reports() {
        let mut sets = UnionFind::new(4);
        assert!(sets.union(0, 1));
        assert!(sets.union(2, 3));
        assert!(!sets.union(1, 0));
        assert!(sets.union(1, 3));
        assert_eq!(sets.find(0), sets.find(2));
    }

    #[test]
    fn path_walks_up_then_down() {
        // 0 — 1 — 2 and 1 — 3: the path 2 → 3 leaves 2 by edge 1, then 1 by edge 2.
        let edges = [edge(0, 1, 1.0), edge(1, 2, 1.0), edge(3, 1, 1.0)];
        let forest = RootedForest::new(4, &edges, &[0, 1, 2], 0);
        assert_eq!(forest.path(2, 3), Some(vec![(2, 1), (1, 2)]));
        assert_eq!(forest.path(3, 3), Some(vec![]));
    }

    #[test]
    fn forest_skips_malformed_edges() {
        let mut bad = edge(0, 1, 9.0);
        bad.from_to.x = f64::NAN;
        let edges = [bad, edge(1, 1, 9.0), edge(0, 7, 9.0), edge(1, 0, 0.5)];
        assert_eq!(max_confidence_spanning_forest(2, &edges), vec![3]);
    }
}
