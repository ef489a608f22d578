//! 1-to-4 triangle subdivision, to give relief vertices at about pixel scale: midpoint
//! subdivision (the surface kept exactly) and Loop's scheme (Loop 1987: the limit surface is C²
//! away from extraordinary vertices). Per-vertex data — colours, velocities, scalar attributes
//! such as user masks — is interpolated linearly onto the new vertices in both.

use std::collections::{HashMap, HashSet};

use glam::Vec3;

use crate::mesh::Mesh;
use crate::topology::{Edge, edges};

/// The topology of one 1-to-4 split: the new triangles and, for every new vertex (numbered
/// after the old ones, in order), the edge it splits.
struct Split {
    triangles: Vec<[u32; 3]>,
    parents: Vec<(u32, u32)>,
}

fn split(vertex_count: usize, triangles: &[[u32; 3]]) -> Split {
    let mut parents: Vec<(u32, u32)> = Vec::new();
    let mut midpoint: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 3 / 2);
    let mut out = Vec::with_capacity(triangles.len() * 4);
    for &[a, b, c] in triangles {
        let mut mid = |i: u32, j: u32| {
            *midpoint.entry((i.min(j), i.max(j))).or_insert_with(|| {
                parents.push((i.min(j), i.max(j)));
                (vertex_count + parents.len() - 1) as u32
            })
        };
        let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
        out.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Split {
        triangles: out,
        parents,
    }
}

/// `values` followed by the mean of each new vertex's two parents (an edge may join new
/// vertices earlier in `parents`).
pub(crate) fn extend_linear<T>(values: &[T], parents: &[(u32, u32)]) -> Vec<T>
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    let mut out = Vec::with_capacity(values.len() + parents.len());
    out.extend_from_slice(values);
    for &(i, j) in parents {
        let mean = (out[i as usize] + out[j as usize]) * 0.5;
        out.push(mean);
    }
    out
}

/// `mesh` with `triangles` and a new vertex at the middle of each edge of `parents`, numbered
/// after its vertices in order: each new vertex's position, colour, velocity and scalar
/// attributes the mean of its edge's two ends.
pub(crate) fn with_new_vertices(
    mesh: &Mesh,
    parents: &[(u32, u32)],
    triangles: Vec<[u32; 3]>,
) -> Mesh {
    Mesh {
        positions: extend_linear(&mesh.positions, parents),
        triangles,
        colors: mesh.colors.as_deref().map(|c| extend_linear(c, parents)),
        velocities: mesh
            .velocities
            .as_deref()
            .map(|v| extend_linear(v, parents)),
        attributes: mesh
            .attributes
            .iter()
            .map(|(name, values)| (name.clone(), extend_linear(values, parents)))
            .collect(),
    }
}

/// Splits every triangle into four at its edge midpoints (shared midpoints are shared vertices),
/// keeping the surface and its orientation.
pub fn midpoint(mesh: &Mesh) -> Mesh {
    let split = split(mesh.positions.len(), &mesh.triangles);
    with_new_vertices(mesh, &split.parents, split.triangles)
}

/// Loop subdivision: the midpoint split, with positions from Loop's masks, keeping the sharp
/// features detected on `mesh` ([`SharpFeatures::of`]).
pub fn loop_subdivide(mesh: &Mesh) -> Mesh {
    loop_subdivide_with(mesh, &SharpFeatures::of(mesh)).0
}

/// `mesh` Loop-subdivided `times` times, keeping `features` (tagged on `mesh` or on another
/// mesh of its topology, such as a sequence's first frame) and carrying them to each level.
pub fn loop_subdivide_times(mesh: &Mesh, times: u32, features: &SharpFeatures) -> Mesh {
    loop_subdivide_times_while(mesh, times, features, || true).expect("never stopped")
}

/// [`loop_subdivide_times`], asking `go_on` before each step; `None` where it says no (a
/// request to stop the run: a step of a large mesh takes seconds).
pub fn loop_subdivide_times_while(
    mesh: &Mesh,
    times: u32,
    features: &SharpFeatures,
    go_on: impl Fn() -> bool,
) -> Option<Mesh> {
    let mut level = (mesh.clone(), features.clone());
    for _ in 0..times {
        if !go_on() {
            return None;
        }
        level = loop_subdivide_with(&level.0, &level.1);
    }
    Some(level.0)
}

/// One Loop step with the sharp features given, and the features of the refined mesh. A new
/// vertex on an interior smooth edge ab with opposite vertices c, d goes to 3/8 (a + b) +
/// 1/8 (c + d), one on a crease to its midpoint; an old vertex of valence n with fewer than two
/// crease edges to (1 − nβ) v + β Σ neighbours, β = 3/(8n) (Warren's weights; 3/16 for n = 3);
/// one with two crease edges a, b (not a corner) by the 1D rule 3/4 v + 1/8 (a + b); a corner
/// stays. So a cube or a tetrahedron keeps its shape, where the smooth rule alone would round it
/// into a blob of a fraction of its volume.
///
/// Panics when `features` were tagged on a mesh with another vertex count.
pub fn loop_subdivide_with(mesh: &Mesh, features: &SharpFeatures) -> (Mesh, SharpFeatures) {
    let p = &mesh.positions;
    assert_eq!(
        features.corners.len(),
        p.len(),
        "sharp features tagged on a mesh of another topology"
    );
    let split = split(p.len(), &mesh.triangles);
    let edge_list = edges(&mesh.triangles);
    let edge_point: HashMap<(u32, u32), Vec3> = edge_list
        .iter()
        .map(|e| {
            let [a, b] = e.vertices.map(|i| p[i as usize]);
            let point = match e.opposite[..] {
                [c, d] if !features.is_crease(e) => {
                    (a + b) * 0.375 + (p[c as usize] + p[d as usize]) * 0.125
                }
                _ => (a + b) * 0.5,
            };
            ((e.vertices[0], e.vertices[1]), point)
        })
        .collect();
    let mut positions = old_vertex_points(p, &edge_list, features);
    positions.extend(split.parents.iter().map(|key| edge_point[key]));
    let children = features.refined(&split);
    let refined = Mesh {
        positions,
        ..with_new_vertices(mesh, &split.parents, split.triangles)
    };
    (refined, children)
}

/// A crease vertex whose two crease edges meet at less than this angle (radians; 150°) is a
/// corner and keeps its position.
const CORNER_ANGLE: f32 = 2.618;

/// An interior edge whose two faces' normals differ by more than this angle (radians; 60°) is a
/// sharp feature and subdivided as a crease. Smooth but coarse meshes stay under it (of bob's
/// 750 edges, 2 fold by more than 60° and none by more than 66°; a cube's edges fold by 90°).
pub const SHARP_FOLD: f32 = std::f32::consts::FRAC_PI_3;

/// The features Loop subdivision keeps sharp, as in Hoppe et al.'s piecewise smooth
/// subdivision (1994): crease edges and corner vertices, tagged once on a control mesh and
/// carried to the children at each step (a crease's two halves are creases; the new vertices
/// are never corners). Tagging once keeps the rules of every frame of a sequence the same,
/// whatever its folds do from frame to frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SharpFeatures {
    /// Crease edges, smaller index first.
    creases: HashSet<(u32, u32)>,
    /// Per vertex: whether it is a corner.
    corners: Vec<bool>,
}

impl SharpFeatures {
    /// The features of `mesh`: its boundary and non-manifold edges, the edges whose faces fold
    /// by more than [`SHARP_FOLD`], and as corners the vertices on three or more creases or on
    /// two that meet at less than 150°.
    pub fn of(mesh: &Mesh) -> Self {
        let p = &mesh.positions;
        let creases: HashSet<(u32, u32)> = edges(&mesh.triangles)
            .iter()
            .filter(|e| folds_sharply(p, e))
            .map(|e| (e.vertices[0], e.vertices[1]))
            .collect();
        let corners = crease_neighbours(p.len(), &creases)
            .iter()
            .enumerate()
            .map(|(v, around)| match around[..] {
                [] | [_] => false,
                [a, b] => (p[a] - p[v]).angle_between(p[b] - p[v]) < CORNER_ANGLE,
                _ => true,
            })
            .collect();
        Self { creases, corners }
    }

    /// How many edges are creases.
    pub fn crease_count(&self) -> usize {
        self.creases.len()
    }

    fn is_crease(&self, e: &Edge) -> bool {
        self.creases.contains(&(e.vertices[0], e.vertices[1]))
    }

    /// The features after `split`: each crease's two halves, and no new corners.
    fn refined(&self, split: &Split) -> Self {
        let old = self.corners.len() as u32;
        let ordered = |i: u32, j: u32| (i.min(j), i.max(j));
        let creases = split
            .parents
            .iter()
            .enumerate()
            .filter(|(_, parent)| self.creases.contains(parent))
            .flat_map(|(k, &(a, b))| {
                let mid = old + k as u32;
                [ordered(a, mid), ordered(mid, b)]
            })
            .collect();
        let mut corners = self.corners.clone();
        corners.resize(self.corners.len() + split.parents.len(), false);
        Self { creases, corners }
    }
}

/// Whether `e` is sharp by its geometry: a boundary, a non-manifold edge, or one whose faces
/// abc and bad fold by more than [`SHARP_FOLD`] (the angle between their normals).
fn folds_sharply(p: &[Vec3], e: &Edge) -> bool {
    let [c, d] = match e.opposite[..] {
        [c, d] => [c, d].map(|i| p[i as usize]),
        _ => return true,
    };
    let [a, b] = e.vertices.map(|i| p[i as usize]);
    let first = (b - a).cross(c - a);
    let second = (d - a).cross(b - a);
    first.angle_between(second) > SHARP_FOLD
}

/// Each vertex's neighbours across crease edges.
fn crease_neighbours(n: usize, creases: &HashSet<(u32, u32)>) -> Vec<Vec<usize>> {
    let mut around: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b) in creases {
        around[a as usize].push(b as usize);
        around[b as usize].push(a as usize);
    }
    around
}

/// Loop's rule for the old vertices (see [`loop_subdivide_with`]).
fn old_vertex_points(p: &[Vec3], edge_list: &[Edge], features: &SharpFeatures) -> Vec<Vec3> {
    let n = p.len();
    let mut ring_sum = vec![Vec3::ZERO; n];
    let mut valence = vec![0u32; n];
    for e in edge_list {
        let [a, b] = e.vertices.map(|i| i as usize);
        ring_sum[a] += p[b];
        ring_sum[b] += p[a];
        valence[a] += 1;
        valence[b] += 1;
    }
    let around = crease_neighbours(n, &features.creases);
    (0..n)
        .map(|v| match (&around[v][..], valence[v]) {
            _ if features.corners[v] => p[v],
            ([], 0) => p[v],
            // Smooth, or a dart (one crease ending here): Loop's smooth rule.
            ([] | [_], k) => {
                let beta = if k == 3 {
                    3.0 / 16.0
                } else {
                    3.0 / (8.0 * k as f32)
                };
                p[v] * (1.0 - k as f32 * beta) + ring_sum[v] * beta
            }
            (&[a, b], _) => p[v] * 0.75 + (p[a] + p[b]) * 0.125,
            _ => p[v],
        })
        .collect()
}

/// The length of each edge of `mesh`.
fn edge_lengths(mesh: &Mesh) -> impl Iterator<Item = f32> + '_ {
    edges(&mesh.triangles).into_iter().map(|e| {
        let [a, b] = e.vertices.map(|i| mesh.positions[i as usize]);
        a.distance(b)
    })
}

/// The mean edge length of `mesh`.
pub fn mean_edge_length(mesh: &Mesh) -> f32 {
    let (total, count) = edge_lengths(mesh).fold((0.0f64, 0usize), |(total, count), length| {
        (total + length as f64, count + 1)
    });
    (total / count.max(1) as f64) as f32
}

/// The longest edge length of `mesh` (0 without edges).
pub fn longest_edge_length(mesh: &Mesh) -> f32 {
    edge_lengths(mesh).fold(0.0, f32::max)
}
