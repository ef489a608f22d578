//! Combinatorial structure of a triangle mesh: undirected edges with their opposite vertices,
//! connected components, and the defects `meshstyle info` reports.

use std::collections::HashMap;

use glam::Vec3;
use rayon::slice::ParallelSliceMut;

use crate::mesh::Mesh;

/// An undirected edge `(a, b)` with `a < b`, and the third vertex of each incident triangle.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Edge {
    /// The endpoints, smaller index first.
    pub vertices: [u32; 2],
    /// The vertex opposite the edge in each incident triangle, in triangle order.
    /// One entry on a boundary, two on a manifold interior edge, more on a non-manifold edge.
    pub opposite: Vec<u32>,
}

impl Edge {
    /// Whether exactly one triangle touches this edge.
    pub fn is_boundary(&self) -> bool {
        self.opposite.len() == 1
    }

    /// Whether more than two triangles touch this edge.
    pub fn is_non_manifold(&self) -> bool {
        self.opposite.len() > 2
    }
}

/// One side of an undirected edge: the edge's endpoints (smaller first), the triangle it
/// belongs to, and the triangle's corner opposite it (the edge is (v[k+1], v[k+2])).
pub(crate) type HalfEdge = ([u32; 2], u32, u8);

/// Every triangle's three edges, sorted by endpoints and then by triangle, so that each edge's
/// triangles sit together in triangle order. A sort rather than a map of lists: one flat
/// allocation, sorted in parallel, several times faster on meshes of a million triangles.
pub(crate) fn sorted_half_edges(triangles: &[[u32; 3]]) -> Vec<HalfEdge> {
    let mut halves: Vec<HalfEdge> = triangles
        .iter()
        .enumerate()
        .flat_map(|(t, tri)| {
            (0..3u8).map(move |k| {
                let (a, b) = (tri[(k as usize + 1) % 3], tri[(k as usize + 2) % 3]);
                ([a.min(b), a.max(b)], t as u32, k)
            })
        })
        .collect();
    halves.par_sort_unstable();
    halves
}

/// Every undirected edge of `triangles` with its opposite vertices, sorted by endpoints.
///
/// This is the edge topology the renderer's analytic antialiasing needs: an edge is a
/// silhouette candidate when it has one opposite vertex, or when the other one folds behind.
/// Degenerate triangles with a repeated index contribute no edge between equal vertices.
pub fn edges(triangles: &[[u32; 3]]) -> Vec<Edge> {
    sorted_half_edges(triangles)
        .chunk_by(|a, b| a.0 == b.0)
        .filter(|side| side[0].0[0] != side[0].0[1])
        .map(|side| Edge {
            vertices: side[0].0,
            opposite: side
                .iter()
                .map(|&(_, t, k)| triangles[t as usize][k as usize])
                .collect(),
        })
        .collect()
}

/// For each triangle and each of its edges, the vertex opposite that edge in the neighbouring
/// triangle: entry `k` is for the edge (v[k+1], v[k+2]) opposite corner k, `None` on a boundary.
/// On a non-manifold edge the first other incident triangle is taken.
pub fn opposite_across_edges(triangles: &[[u32; 3]]) -> Vec<[Option<u32>; 3]> {
    let mut across = vec![[None; 3]; triangles.len()];
    for side in sorted_half_edges(triangles).chunk_by(|a, b| a.0 == b.0) {
        for &(_, t, k) in side {
            if let Some(&(_, other, corner)) = side.iter().find(|(_, o, _)| *o != t) {
                across[t as usize][k as usize] = Some(triangles[other as usize][corner as usize]);
            }
        }
    }
    across
}

/// For each vertex, its distinct neighbours along triangle edges, sorted.
pub fn vertex_neighbours(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut adjacency = vec![Vec::new(); vertex_count];
    for tri in triangles {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            if a != b {
                adjacency[a as usize].push(b);
                adjacency[b as usize].push(a);
            }
        }
    }
    for list in &mut adjacency {
        list.sort_unstable();
        list.dedup();
    }
    adjacency
}

/// Connected-component label of every vertex (through shared triangles), and the number of
/// components. Vertices no triangle uses get no label (`None`) and count for nothing.
pub fn connected_components(
    vertex_count: usize,
    triangles: &[[u32; 3]],
) -> (Vec<Option<u32>>, usize) {
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    fn find(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let grand = parent[parent[v as usize] as usize];
            parent[v as usize] = grand;
            v = grand;
        }
        v
    }
    let mut used = vec![false; vertex_count];
    for tri in triangles {
        for &v in tri {
            used[v as usize] = true;
        }
        let root = find(&mut parent, tri[0]);
        for &v in &tri[1..] {
            let other = find(&mut parent, v);
            parent[other as usize] = root;
        }
    }
    let mut label_of_root = HashMap::new();
    let labels = (0..vertex_count as u32)
        .map(|v| {
            used[v as usize].then(|| {
                let root = find(&mut parent, v);
                let next = label_of_root.len() as u32;
                *label_of_root.entry(root).or_insert(next)
            })
        })
        .collect();
    (labels, label_of_root.len())
}

/// A triangle of area at most this share of its longest edge squared is degenerate: corners
/// collinear to within float32 rounding, whatever the mesh's size or its parts' distance.
const DEGENERATE_AREA_SHARE: f64 = 1e-6;

/// Indices of triangles that are degenerate: a repeated vertex index, or an area at most
/// [`DEGENERATE_AREA_SHARE`] · ℓ², ℓ the triangle's longest edge (collinear corners).
pub fn degenerate_triangles(mesh: &Mesh) -> Vec<usize> {
    (0..mesh.triangles.len())
        .filter(|&t| {
            let [a, b, c] = mesh.triangles[t];
            let corners = mesh.corners(t);
            let longest = (0..3)
                .map(|k| f64::from(corners[k].distance_squared(corners[(k + 1) % 3])))
                .fold(0.0, f64::max);
            a == b
                || b == c
                || a == c
                || crate::measure::triangle_area(corners) <= DEGENERATE_AREA_SHARE * longest
        })
        .collect()
}

/// Number of vertices whose position exactly equals that of an earlier vertex.
pub fn duplicate_vertex_count(positions: &[Vec3]) -> usize {
    let mut seen = std::collections::HashSet::with_capacity(positions.len());
    positions
        .iter()
        .filter(|p| !seen.insert(p.to_array().map(f32::to_bits)))
        .count()
}
