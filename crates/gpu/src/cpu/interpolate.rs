//! Stage 2, interpolate: barycentric coordinates recomputed analytically at each pixel centre
//! from the screen-space vertices, so their derivatives w.r.t. the vertices are exact, and
//! per-vertex attributes (normals, colours) interpolated with them.
//!
//! With w₀ = (s₁ − p) × (s₂ − p), w₁ = (s₂ − p) × (s₀ − p), w₂ = (s₀ − p) × (s₁ − p) (2-D cross
//! products) and A = w₀ + w₁ + w₂ (twice the signed area), b_i = w_i / A.

use glam::Vec2;

/// The barycentric coordinates of `p` in the screen triangle `s` (any orientation).
pub fn barycentrics(p: Vec2, s: [Vec2; 3]) -> [f32; 3] {
    let w = numerators(p, s);
    let area = w[0] + w[1] + w[2];
    w.map(|v| v / area)
}

fn numerators(p: Vec2, [s0, s1, s2]: [Vec2; 3]) -> [f32; 3] {
    [
        (s1 - p).perp_dot(s2 - p),
        (s2 - p).perp_dot(s0 - p),
        (s0 - p).perp_dot(s1 - p),
    ]
}

/// Vector–Jacobian product of [`barycentrics`] w.r.t. the screen vertices: given ∂f/∂b,
/// returns ∂f/∂s₀, ∂f/∂s₁, ∂f/∂s₂.
///
/// ∂f/∂w_i = (∂f/∂b_i − Σ_j b_j ∂f/∂b_j) / A, and ∂(u × v)/∂u = (v_y, −v_x),
/// ∂(u × v)/∂v = (−u_y, u_x) for the cross products in each w_i.
pub fn barycentrics_vjp(p: Vec2, s: [Vec2; 3], grad: [f32; 3]) -> [Vec2; 3] {
    let w = numerators(p, s);
    let area = w[0] + w[1] + w[2];
    let b = w.map(|v| v / area);
    let mean = b[0] * grad[0] + b[1] * grad[1] + b[2] * grad[2];
    let g = grad.map(|g| (g - mean) / area);
    let d = s.map(|v| v - p);
    let du = |v: Vec2| Vec2::new(v.y, -v.x); // ∂(u × v)/∂u
    let dv = |u: Vec2| Vec2::new(-u.y, u.x); // ∂(u × v)/∂v
    [
        g[1] * dv(d[2]) + g[2] * du(d[1]),
        g[0] * du(d[2]) + g[2] * dv(d[0]),
        g[0] * dv(d[1]) + g[1] * du(d[0]),
    ]
}
