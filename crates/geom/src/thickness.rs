//! Local thickness: how far the surface behind a vertex is, through the shape. A relief bound
//! scaled by it keeps thin parts (ears, legs, horns) from being carved through or merged.

use std::collections::HashSet;

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use crate::normals::vertex_normals;
use crate::shepard::kd_tree;
use crate::{GeomError, Result};

/// Vertex normals at least this opposed (n_i · n_j below it) face the other side of a thin part.
const OPPOSED: f32 = -0.5;

/// Per vertex i, the depth d_j = (x_i − x_j) · n_i of the vertex j nearest the inward ray
/// x_i − s n_i (least lateral distance |x_i − x_j − d_j n_i|) among the vertices within
/// `radius` that face the other way (n_i · n_j < −½) and lie behind x_i (d_j > 0): the
/// distance through the shape to the opposite surface, up to the vertex spacing. Where there is
/// none that near (a thick part, or an open sheet), `radius`. Vertices in front of x_i (the
/// other wall of a groove) lie outside the shape and do not count.
///
/// The vertices j searched are thinned to one per cube of side `spacing` (0: all of them), so
/// the depth is found up to about `spacing`: on a mesh much finer than that, the search then
/// visits (spacing / h)² times fewer vertices per query for a vertex spacing h.
pub fn local_thickness(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    radius: f32,
    spacing: f32,
) -> Result<Vec<f32>> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(GeomError::InvalidArgument(format!(
            "the thickness search radius must be positive, got {radius}"
        )));
    }
    if !(spacing.is_finite() && spacing >= 0.0) {
        return Err(GeomError::InvalidArgument(format!(
            "the thickness search's spacing must be zero or positive, got {spacing}"
        )));
    }
    if positions.is_empty() {
        return Ok(Vec::new());
    }
    let normals = vertex_normals(positions, triangles);
    let bins = NormalBins::of(positions, &normals, spacing)?;
    Ok(positions
        .par_iter()
        .zip(&normals)
        .map(|(x, n)| {
            let behind = |j: usize| {
                let offset = *x - positions[j];
                let depth = offset.dot(*n);
                (normals[j].dot(*n) < OPPOSED && depth > 0.0)
                    .then(|| (offset - depth * *n).length_squared())
                    .map(|lateral| (lateral, depth))
            };
            bins.within(*x, *n, radius)
                .filter_map(behind)
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(radius, |(_, depth)| depth.min(radius))
        })
        .collect())
}

/// The vertices sorted into six bins by their normal's dominant axis and sign, a k-d tree
/// each, so that a search for opposed normals skips the bins that cannot hold one: on a thick
/// part, the many vertices around x_i on its own side (at 600K vertices, thousands within the
/// radius of each) are never visited. The result is the same as a search of every vertex
/// (of every vertex a bin keeps, see [`thinned`]).
struct NormalBins {
    /// Per non-empty bin: its axis, its k-d tree and the vertex index of each of its points.
    bins: Vec<(Vec3, ImmutableKdTree<f32, 3>, Vec<u32>)>,
    /// A bin is skipped for n_i when n_i · axis ≥ this (see [`NormalBins::of`]).
    skip_above: f32,
}

/// The bins' axes: +x, −x, +y, −y, +z, −z.
const AXES: [Vec3; 6] = [
    Vec3::X,
    Vec3::NEG_X,
    Vec3::Y,
    Vec3::NEG_Y,
    Vec3::Z,
    Vec3::NEG_Z,
];

/// The first of `vertices` in each cube of side `spacing` (all of them for 0).
fn thinned(vertices: Vec<u32>, positions: &[Vec3], spacing: f32) -> Vec<u32> {
    if spacing == 0.0 {
        return vertices;
    }
    let mut taken = HashSet::with_capacity(vertices.len());
    vertices
        .into_iter()
        .filter(|&v| taken.insert((positions[v as usize] / spacing).floor().as_i64vec3()))
        .collect()
}

impl NormalBins {
    fn of(positions: &[Vec3], normals: &[Vec3], spacing: f32) -> Result<Self> {
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); AXES.len()];
        for (v, n) in normals.iter().enumerate() {
            let axis = n.abs().max_position();
            members[2 * axis + usize::from(n[axis] < 0.0)].push(v as u32);
        }
        let bins = members
            .into_iter()
            .zip(AXES)
            .filter(|(vertices, _)| !vertices.is_empty())
            .map(|(vertices, axis)| {
                let vertices = thinned(vertices, positions, spacing);
                let points: Vec<Vec3> = vertices.iter().map(|&v| positions[v as usize]).collect();
                Ok((axis, kd_tree(&points)?, vertices))
            })
            .collect::<Result<_>>()?;
        // A bin's unit normals lie within θ = acos(1/√3) of its axis, so n_i · n_j ≥ cos(φ + θ)
        // for φ the angle between n_i and the axis: none is opposed (< OPPOSED) when
        // φ + θ ≤ acos(OPPOSED). A thousandth of margin keeps rounding on the safe side.
        let spread = (1.0f32 / 3.0f32.sqrt()).acos();
        let skip_above = (OPPOSED.acos() - spread).cos() + 1e-3;
        Ok(Self { bins, skip_above })
    }

    /// The vertices within `radius` of `x` in the bins that may hold a normal opposed to `n`.
    fn within(&self, x: Vec3, n: Vec3, radius: f32) -> impl Iterator<Item = usize> + '_ {
        self.bins
            .iter()
            .filter(move |(axis, _, _)| n.dot(*axis) < self.skip_above)
            .flat_map(move |(_, tree, vertices)| {
                tree.query(&x.to_array())
                    .within::<SquaredEuclidean<f32>>(radius * radius)
                    .unsorted()
                    .execute()
                    .into_iter()
                    .map(|found| vertices[found.item as usize] as usize)
            })
    }
}
