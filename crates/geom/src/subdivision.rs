//! 1-to-4 triangle subdivision, to give relief vertices at about pixel scale: midpoint
//! subdivision (the surface kept exactly) and Loop's scheme (Loop 1987: the limit surface is C²
//! away from extraordinary vertices). Per-vertex data — colours, velocities, scalar attributes
//! such as user masks — is interpolated linearly onto the new vertices in both.

use std::collections::HashMap;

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

/// `values` followed by the mean of each new vertex's two parents.
fn extend_linear<T>(values: &[T], parents: &[(u32, u32)]) -> Vec<T>
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    let mut out = values.to_vec();
    out.extend(
        parents
            .iter()
            .map(|&(i, j)| (values[i as usize] + values[j as usize]) * 0.5),
    );
    out
}

fn refined(mesh: &Mesh, split: Split, positions: Vec<Vec3>) -> Mesh {
    let parents = &split.parents;
    Mesh {
        positions,
        triangles: split.triangles,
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
    let positions = extend_linear(&mesh.positions, &split.parents);
    refined(mesh, split, positions)
}

/// Loop subdivision: the midpoint split, with positions from Loop's masks. A new vertex on an
/// interior edge ab with opposite vertices c, d goes to 3/8 (a + b) + 1/8 (c + d); an old
/// interior vertex of valence n to (1 − nβ) v + β Σ neighbours, β = 3/(8n) (Warren's weights;
/// 3/16 for n = 3). Boundary, non-manifold and sharp edges (faces folded by more than
/// [`SHARP_FOLD`]) are creases, as in Hoppe et al.'s piecewise smooth subdivision (1994): their
/// new vertices are midpoints, and a vertex on them moves by the 1D rule 3/4 v + 1/8 (a + b)
/// when it has exactly two crease neighbours meeting at 150° or more, and stays otherwise
/// (corners, junctions). So a cube or a tetrahedron keeps its shape, where the smooth rule alone
/// would round it into a blob of a fraction of its volume.
pub fn loop_subdivide(mesh: &Mesh) -> Mesh {
    let n = mesh.positions.len();
    let p = &mesh.positions;
    let split = split(n, &mesh.triangles);
    let edge_list = edges(&mesh.triangles);
    let crease: Vec<bool> = edge_list.iter().map(|e| is_crease(p, e)).collect();
    let edge_point: HashMap<(u32, u32), Vec3> = edge_list
        .iter()
        .zip(&crease)
        .map(|(e, &crease)| {
            let [a, b] = e.vertices.map(|i| p[i as usize]);
            let point = match e.opposite[..] {
                [c, d] if !crease => (a + b) * 0.375 + (p[c as usize] + p[d as usize]) * 0.125,
                _ => (a + b) * 0.5,
            };
            ((e.vertices[0], e.vertices[1]), point)
        })
        .collect();
    let mut positions = old_vertex_points(p, &edge_list, &crease);
    positions.extend(split.parents.iter().map(|key| edge_point[key]));
    refined(mesh, split, positions)
}

/// A crease vertex whose two crease edges meet at less than this angle (radians; 150°) is a
/// corner and keeps its position.
const CORNER_ANGLE: f32 = 2.618;

/// An interior edge whose two faces' normals differ by more than this angle (radians; 60°) is a
/// sharp feature and subdivided as a crease. Smooth but coarse meshes stay under it (of bob's
/// 750 edges, 2 fold by more than 60° and none by more than 66°; a cube's edges fold by 90°).
pub const SHARP_FOLD: f32 = std::f32::consts::FRAC_PI_3;

/// Whether Loop subdivision treats `e` as a crease: a boundary, a non-manifold edge, or one
/// whose faces abc and bad fold by more than [`SHARP_FOLD`] (the angle between their normals).
fn is_crease(p: &[Vec3], e: &Edge) -> bool {
    let [c, d] = match e.opposite[..] {
        [c, d] => [c, d].map(|i| p[i as usize]),
        _ => return true,
    };
    let [a, b] = e.vertices.map(|i| p[i as usize]);
    let first = (b - a).cross(c - a);
    let second = (d - a).cross(b - a);
    first.angle_between(second) > SHARP_FOLD
}

/// Loop's rule for the old vertices (see [`loop_subdivide`]).
fn old_vertex_points(p: &[Vec3], edge_list: &[Edge], crease: &[bool]) -> Vec<Vec3> {
    let n = p.len();
    let mut ring_sum = vec![Vec3::ZERO; n];
    let mut valence = vec![0u32; n];
    let mut crease_neighbours: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (e, &is_crease) in edge_list.iter().zip(crease) {
        let [a, b] = e.vertices.map(|i| i as usize);
        ring_sum[a] += p[b];
        ring_sum[b] += p[a];
        valence[a] += 1;
        valence[b] += 1;
        if is_crease {
            crease_neighbours[a].push(b);
            crease_neighbours[b].push(a);
        }
    }
    (0..n)
        .map(|v| match (&crease_neighbours[v][..], valence[v]) {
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
            (&[a, b], _) if (p[a] - p[v]).angle_between(p[b] - p[v]) >= CORNER_ANGLE => {
                p[v] * 0.75 + (p[a] + p[b]) * 0.125
            }
            _ => p[v],
        })
        .collect()
}

/// The mean edge length of `mesh`.
pub fn mean_edge_length(mesh: &Mesh) -> f32 {
    let list = edges(&mesh.triangles);
    let total: f64 = list
        .iter()
        .map(|e| {
            let [a, b] = e.vertices.map(|i| mesh.positions[i as usize]);
            a.distance(b) as f64
        })
        .sum();
    (total / list.len().max(1) as f64) as f32
}
