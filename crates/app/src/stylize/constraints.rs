//! Shape constraints applied after every displacement step, besides the masks of Sec. 3.5:
//! the enclosed volume kept at the input's, and an optional bound on the relief depth.
//!
//! The style loss has a low-frequency component that the Laplacian parametrisation passes on
//! intact while it damps the relief (see the README's measurements): left alone, the mesh
//! flattens into large facets and swells. One scalar constraint removes the swelling mode without
//! restricting the relief, unlike the divergence-free projections that Sec. 3.5 reports to
//! over-constrain.

use glam::Vec3;
use meshstyle_geom::measure::{signed_volume, volume_gradient};
use meshstyle_geom::smoothing::SmoothingOperator;

/// What the displacement stage keeps.
pub struct ShapeConstraints<'a> {
    pub triangles: &'a [[u32; 3]],
    /// The input positions x₀ of the frame.
    pub input: &'a [Vec3],
    /// The volume to keep (the input's), if any.
    pub volume: Option<f64>,
    /// Per vertex, the largest distance |x − x₀| from its input position, if any.
    pub depth: Option<Vec<f32>>,
    /// A smoothing S = (I + λ_s L)⁻¹ whose part of the displacement is removed: x ← x − S(x − x₀),
    /// so that only relief finer than λ_s's scale remains and the shape at larger scales is the
    /// input's.
    pub detail: Option<&'a SmoothingOperator>,
}

impl ShapeConstraints<'_> {
    /// Projects (u, x = M⁻¹u) onto the constraints, leaving the pinned parameters (`mask` = 1)
    /// where they are.
    ///
    /// Volume: one Newton step along the free part of ∂V/∂x in u-space, g = (1 − w) ⊙ ∂V/∂x:
    /// u ← u + s g and x ← x + s M⁻¹g with s = (V₀ − V(x)) / (∂V/∂x · M⁻¹g).
    /// Depth: x clamped to the ball of radius `depth[i]` about x₀, then u = M x.
    pub fn project(
        &self,
        operator: &SmoothingOperator,
        mask: &[f32],
        u: &mut [Vec3],
        x: &mut [Vec3],
    ) {
        if let Some(smoothing) = self.detail {
            let displacement: Vec<Vec3> =
                x.iter().zip(self.input).map(|(x, x0)| *x - *x0).collect();
            let coarse = smoothing.solve(&displacement);
            x.iter_mut().zip(&coarse).for_each(|(x, c)| *x -= *c);
            u.copy_from_slice(&operator.to_param(x));
        }
        if let Some(target) = self.volume {
            let full = volume_gradient(x, self.triangles);
            let free: Vec<Vec3> = full.iter().zip(mask).map(|(g, w)| *g * (1.0 - w)).collect();
            let moved = operator.solve(&free);
            let rate: f64 = full.iter().zip(&moved).map(|(g, d)| g.dot(*d) as f64).sum();
            if rate > 0.0 {
                let s = ((target - signed_volume(x, self.triangles)) / rate) as f32;
                u.iter_mut().zip(&free).for_each(|(u, g)| *u += s * *g);
                x.iter_mut().zip(&moved).for_each(|(x, d)| *x += s * *d);
            }
        }
        if let Some(depth) = &self.depth {
            let mut clamped = false;
            for ((x, x0), &depth) in x.iter_mut().zip(self.input).zip(depth) {
                let d = *x - *x0;
                if d.length() > depth {
                    *x = *x0 + d * (depth / d.length());
                    clamped = true;
                }
            }
            if clamped {
                u.copy_from_slice(&operator.to_param(x));
            }
        }
    }
}
