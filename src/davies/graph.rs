//! Kinematic graphs and Davies' network matrix (seed §2.2, §2.4, Eq. 8–9, 24).
//!
//! Vertices are links, edges are joints, each edge carrying the normalised screw of the
//! relative motion of its `to` link with respect to its `from` link (direct graph notation).
//! A spanning tree is grown in edge order (so add the real mechanism's joints first and the
//! virtual chains last); every edge left out of the tree (a chord) closes one fundamental
//! circuit. Each circuit is oriented so that its chord runs *against* it: for a robot plus
//! virtual chains directed from their base to their end, this gives the robot joints `+` and
//! the virtual joints `−`, the orientation of seed Eq. 24.

use nalgebra::DMatrix;
use thiserror::Error;

use crate::spatial::screw::Screw;

/// Index of an edge (joint) of a [`Graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EdgeId(pub usize);

/// A joint of the graph.
#[derive(Clone, Debug)]
pub struct Edge {
    /// Name, for messages.
    pub name: String,
    /// The link the joint moves relative to.
    pub from: usize,
    /// The link the joint moves.
    pub to: usize,
    /// Normalised screw of the motion of `to` relative to `from`, base frame, `[ω; v]`.
    pub screw: Screw,
}

/// One fundamental circuit: its edges with the sign of each in the circulation law (Eq. 8).
#[derive(Clone, Debug, PartialEq)]
pub struct Circuit {
    /// The chord that closes the circuit.
    pub chord: EdgeId,
    /// Edges in traversal order with `+1.0` (joint runs with the circuit) or `−1.0`.
    pub edges: Vec<(EdgeId, f64)>,
}

impl Circuit {
    /// Sign of `edge` in this circuit, `0.0` if the edge is not in it.
    pub fn sign(&self, edge: EdgeId) -> f64 {
        self.edges
            .iter()
            .find(|(e, _)| *e == edge)
            .map(|(_, s)| *s)
            .unwrap_or(0.0)
    }
}

/// Structural problems of a graph.
#[derive(Debug, Error, PartialEq)]
pub enum GraphError {
    /// An edge names a vertex that does not exist.
    #[error("edge `{edge}` connects vertex {vertex}, but the graph has {vertices} vertices")]
    NoSuchVertex {
        /// Edge name.
        edge: String,
        /// The bad vertex.
        vertex: usize,
        /// Vertex count.
        vertices: usize,
    },
    /// An edge from a vertex to itself.
    #[error("edge `{0}` connects a vertex to itself")]
    SelfLoop(String),
    /// Some vertices cannot be reached from vertex 0.
    #[error("the graph is not connected: vertex {0} cannot be reached from vertex 0")]
    Disconnected(usize),
    /// A screw with NaN or infinite entries.
    #[error("edge `{0}` has a non-finite screw")]
    NonFiniteScrew(String),
}

/// A kinematic graph of links and joints.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    vertices: usize,
    edges: Vec<Edge>,
}

impl Graph {
    /// A graph with `vertices` links and no joints.
    pub fn new(vertices: usize) -> Self {
        Graph {
            vertices,
            edges: Vec::new(),
        }
    }

    /// Adds a link, returning its vertex index.
    pub fn add_vertex(&mut self) -> usize {
        self.vertices += 1;
        self.vertices - 1
    }

    /// Adds a joint moving `to` relative to `from` with normalised screw `screw`.
    pub fn add_edge(
        &mut self,
        name: impl Into<String>,
        from: usize,
        to: usize,
        screw: Screw,
    ) -> Result<EdgeId, GraphError> {
        let name = name.into();
        for v in [from, to] {
            if v >= self.vertices {
                return Err(GraphError::NoSuchVertex {
                    edge: name,
                    vertex: v,
                    vertices: self.vertices,
                });
            }
        }
        if from == to {
            return Err(GraphError::SelfLoop(name));
        }
        if screw.iter().any(|x| !x.is_finite()) {
            return Err(GraphError::NonFiniteScrew(name));
        }
        self.edges.push(Edge {
            name,
            from,
            to,
            screw,
        });
        Ok(EdgeId(self.edges.len() - 1))
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertices
    }

    /// The edges.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// The edge `id`.
    pub fn edge(&self, id: EdgeId) -> &Edge {
        &self.edges[id.0]
    }

    /// Replaces the screw of `id` (joint screws change with the posture).
    pub fn set_screw(&mut self, id: EdgeId, screw: Screw) {
        self.edges[id.0].screw = screw;
    }

    /// The fundamental circuits of the spanning tree grown in edge order, oriented against
    /// their chords (module docs). Their number is `edges − vertices + 1`.
    pub fn circuits(&self) -> Result<Vec<Circuit>, GraphError> {
        // Union–find over vertices; edges that join two components are tree edges.
        let mut parent: Vec<usize> = (0..self.vertices).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        let mut tree_adj: Vec<Vec<(usize, EdgeId)>> = vec![Vec::new(); self.vertices];
        let mut chords = Vec::new();
        for (i, e) in self.edges.iter().enumerate() {
            let (a, b) = (find(&mut parent, e.from), find(&mut parent, e.to));
            if a == b {
                chords.push(EdgeId(i));
            } else {
                parent[a] = b;
                tree_adj[e.from].push((e.to, EdgeId(i)));
                tree_adj[e.to].push((e.from, EdgeId(i)));
            }
        }
        let root = find(&mut parent, 0);
        if let Some(v) = (0..self.vertices).find(|&v| find(&mut parent, v) != root) {
            return Err(GraphError::Disconnected(v));
        }
        Ok(chords
            .into_iter()
            .map(|c| self.circuit_of(c, &tree_adj))
            .collect())
    }

    /// The circuit of chord `c = (a → b)`: `b → a` along the chord (sign −), then the tree
    /// path from `a` back to `b`.
    fn circuit_of(&self, c: EdgeId, tree_adj: &[Vec<(usize, EdgeId)>]) -> Circuit {
        let chord = &self.edges[c.0];
        // Breadth-first search from `a` to `b` through the tree.
        let mut came: Vec<Option<(usize, EdgeId)>> = vec![None; self.vertices];
        let mut seen = vec![false; self.vertices];
        let mut queue = std::collections::VecDeque::from([chord.from]);
        seen[chord.from] = true;
        while let Some(v) = queue.pop_front() {
            if v == chord.to {
                break;
            }
            for &(w, e) in &tree_adj[v] {
                if !seen[w] {
                    seen[w] = true;
                    came[w] = Some((v, e));
                    queue.push_back(w);
                }
            }
        }
        let mut path = Vec::new();
        let mut at = chord.to;
        while let Some((prev, e)) = came[at] {
            // Traversal prev → at: + if the edge is directed that way.
            let sign = if self.edges[e.0].from == prev { 1.0 } else { -1.0 };
            path.push((e, sign));
            at = prev;
        }
        path.reverse();
        let mut edges = vec![(c, -1.0)];
        edges.extend(path);
        Circuit { chord: c, edges }
    }

    /// Davies' network matrix N (Eq. 9, 24): 6 rows per circuit, one column per edge; the
    /// block of circuit `k` and edge `j` is `±$_j` by the edge's sign in the circuit.
    pub fn network_matrix(&self, circuits: &[Circuit]) -> DMatrix<f64> {
        let mut n = DMatrix::zeros(6 * circuits.len(), self.edges.len());
        self.network_matrix_into(circuits, &mut n);
        n
    }

    /// [`Graph::network_matrix`] into a preallocated matrix of the right shape.
    pub fn network_matrix_into(&self, circuits: &[Circuit], n: &mut DMatrix<f64>) {
        n.fill(0.0);
        for (k, c) in circuits.iter().enumerate() {
            for &(e, sign) in &c.edges {
                let s = self.edges[e.0].screw * sign;
                n.fixed_view_mut::<6, 1>(6 * k, e.0).copy_from(&s);
            }
        }
    }
}
