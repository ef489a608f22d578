//! Local thickness: how far the surface behind a vertex is, through the shape. A relief bound
//! scaled by it keeps thin parts (ears, legs, horns) from being carved through or merged.

use glam::Vec3;
use kiddo::SquaredEuclidean;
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
pub fn local_thickness(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    radius: f32,
) -> Result<Vec<f32>> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(GeomError::InvalidArgument(format!(
            "the thickness search radius must be positive, got {radius}"
        )));
    }
    if positions.is_empty() {
        return Ok(Vec::new());
    }
    let normals = vertex_normals(positions, triangles);
    let tree = kd_tree(positions)?;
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
            tree.query(&x.to_array())
                .within::<SquaredEuclidean<f32>>(radius * radius)
                .unsorted()
                .execute()
                .iter()
                .filter_map(|found| behind(found.item as usize))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(radius, |(_, depth)| depth.min(radius))
        })
        .collect())
}
