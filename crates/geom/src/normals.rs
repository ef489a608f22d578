//! Area-weighted vertex normals and their vector–Jacobian product.
//!
//! n_v = m_v / ‖m_v‖ with m_v = Σ_{t ∋ v} (b − a) × (c − a): each face's cross product is twice
//! its area times its unit normal, so larger faces weigh more. The renderer shades with these
//! normals, so its backward pass needs ∂n/∂x, given here as a VJP.

use glam::Vec3;

use crate::corner_sum::sum_at_corners;

/// Unnormalised vertex normals m_v (sum of incident face cross products).
fn summed_face_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    sum_at_corners(positions.len(), triangles, |tri| {
        let [a, b, c] = tri.map(|i| positions[i as usize]);
        [(b - a).cross(c - a); 3]
    })
}

/// Area-weighted unit vertex normals; zero for a vertex whose incident faces cancel or vanish.
pub fn vertex_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    summed_face_normals(positions, triangles)
        .into_iter()
        .map(Vec3::normalize_or_zero)
        .collect()
}

/// Vector–Jacobian product of [`vertex_normals`]: given ∂f/∂n_v for every vertex, returns
/// ∂f/∂x_v.
///
/// Chain rule: ∂f/∂m = (I − n nᵀ) ∂f/∂n / ‖m‖; for a face with cross product
/// c = (b − a) × (c − a) and upstream g = Σ_{corners} ∂f/∂m, ∂f/∂b = e₂ × g, ∂f/∂c = g × e₁ and
/// ∂f/∂a = −(∂f/∂b + ∂f/∂c), with e₁ = b − a, e₂ = c − a.
pub fn vertex_normals_vjp(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    grad_normals: &[Vec3],
) -> Vec<Vec3> {
    let sums = summed_face_normals(positions, triangles);
    let grad_sums: Vec<Vec3> = sums
        .iter()
        .zip(grad_normals)
        .map(|(&m, &g)| {
            let length = m.length();
            if length <= f32::MIN_POSITIVE {
                return Vec3::ZERO;
            }
            let n = m / length;
            (g - n * n.dot(g)) / length
        })
        .collect();
    sum_at_corners(positions.len(), triangles, |tri| {
        let [a, b, c] = tri.map(|i| positions[i as usize]);
        let g = tri.iter().map(|&v| grad_sums[v as usize]).sum::<Vec3>();
        let (e1, e2) = (b - a, c - a);
        let grad_b = e2.cross(g);
        let grad_c = g.cross(e1);
        [-(grad_b + grad_c), grad_b, grad_c]
    })
}
