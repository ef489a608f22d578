//! Discrete Laplacians of a triangle mesh, as symmetric sparse matrices (positive
//! semi-definite, zero row sums).
//!
//! - Combinatorial (graph) Laplacian L = D − A (the paper's choice, Sec. 4): L_ij = −1 for
//!   every edge, L_ii = deg(i).
//! - Cotangent Laplacian: L_ij = −½ (cot α_ij + cot β_ij) over the angles opposite the edge,
//!   L_ii = −Σ_j L_ij (unnormalised, no mass matrix, like the combinatorial one).

use faer::sparse::{SparseColMat, Triplet};
use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::topology::vertex_neighbours;

/// Which discrete Laplacian to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LaplacianKind {
    /// L = D − A.
    #[default]
    Combinatorial,
    /// The cotangent weights of the Laplace–Beltrami operator.
    Cotangent,
}

/// A symmetric sparse matrix in compressed-column form (both triangles stored).
pub type SparseMatrix = SparseColMat<usize, f64>;

fn from_triplets(n: usize, triplets: &[Triplet<usize, usize, f64>]) -> Result<SparseMatrix> {
    // Duplicate (row, col) entries are summed, which is what assembly wants.
    SparseColMat::try_new_from_triplets(n, n, triplets)
        .map_err(|e| GeomError::InvalidArgument(format!("cannot assemble the Laplacian: {e:?}")))
}

/// L = D − A over the vertex adjacency of `triangles`.
pub fn combinatorial(vertex_count: usize, triangles: &[[u32; 3]]) -> Result<SparseMatrix> {
    let neighbours = vertex_neighbours(vertex_count, triangles);
    let mut triplets =
        Vec::with_capacity(vertex_count + neighbours.iter().map(Vec::len).sum::<usize>());
    for (i, list) in neighbours.iter().enumerate() {
        triplets.push(Triplet::new(i, i, list.len() as f64));
        triplets.extend(list.iter().map(|&j| Triplet::new(i, j as usize, -1.0)));
    }
    from_triplets(vertex_count, &triplets)
}

/// The largest |cot θ| a corner contributes: that of 1°. A sliver's corner of 10⁻⁷ rad would
/// weigh 10⁷, and M = I + λL would lose its conditioning to one bad triangle.
const MAX_COTANGENT: f64 = 57.289_961_630_759_42;

/// The cotangent Laplacian of the surface `positions`, `triangles`.
///
/// Each triangle corner with angle θ adds ½ cot θ to the weight of the opposite edge, with
/// |cot θ| at most [`MAX_COTANGENT`]. Corners of degenerate triangles (cot undefined)
/// contribute nothing.
pub fn cotangent(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<SparseMatrix> {
    let n = positions.len();
    let mut triplets = Vec::with_capacity(triangles.len() * 12);
    for tri in triangles {
        for k in 0..3 {
            let (o, i, j) = (
                tri[k] as usize,
                tri[(k + 1) % 3] as usize,
                tri[(k + 2) % 3] as usize,
            );
            let (u, v) = (
                (positions[i] - positions[o]).as_dvec3(),
                (positions[j] - positions[o]).as_dvec3(),
            );
            let sine = u.cross(v).length();
            if sine <= f64::EPSILON * u.length() * v.length() || i == j {
                continue;
            }
            let w = 0.5 * (u.dot(v) / sine).clamp(-MAX_COTANGENT, MAX_COTANGENT);
            triplets.extend([
                Triplet::new(i, j, -w),
                Triplet::new(j, i, -w),
                Triplet::new(i, i, w),
                Triplet::new(j, j, w),
            ]);
        }
    }
    from_triplets(n, &triplets)
}

/// The Laplacian of the given kind.
pub fn build(
    kind: LaplacianKind,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
) -> Result<SparseMatrix> {
    match kind {
        LaplacianKind::Combinatorial => combinatorial(positions.len(), triangles),
        LaplacianKind::Cotangent => cotangent(positions, triangles),
    }
}
