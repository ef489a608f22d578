//! Shape constraints applied after every displacement step, besides the masks of Sec. 3.5:
//! the enclosed volume kept at the input's, and optional bounds on the relief depth and on the
//! change of the shape at large scales.
//!
//! The style loss has a low-frequency component that the Laplacian parametrisation passes on
//! intact while it damps the relief (see the README's measurements): left alone, the mesh
//! flattens into large facets and swells. One scalar constraint removes the swelling mode without
//! restricting the relief, unlike the divergence-free projections that Sec. 3.5 reports to
//! over-constrain.

use glam::Vec3;
use meshstyle_geom::mask::unpin;
use meshstyle_geom::measure::{signed_volume, volume_gradient};
use meshstyle_geom::smoothing::SmoothingOperator;

/// What the displacement stage keeps.
pub struct ShapeConstraints<'a> {
    pub triangles: &'a [[u32; 3]],
    /// The input positions x₀ of the frame.
    pub input: &'a [Vec3],
    /// The volume to keep (the input's), if any.
    pub volume: Option<VolumeConstraint>,
    /// Per vertex, the largest distance |x − x₀| from its input position, if any.
    pub depth: Option<Vec<f32>>,
    /// A bound on the displacement's smooth part, if any.
    pub shape: Option<ShapeBound<'a>>,
    /// The user mask's weights w, if any: x = x₀ + (1 − w)(M⁻¹u − x₀), so that the
    /// constraints hold on the positions as blended.
    pub user: Option<&'a [f32]>,
}

impl ShapeConstraints<'_> {
    /// Projects (u, x = M⁻¹u) onto the constraints, leaving the pinned parameters (`mask` = 1)
    /// where they are. One set of constraints serves one level, whose `mask` is fixed.
    ///
    /// Shape (where `shape_due`; it costs a solve): see [`ShapeBound::apply`].
    /// Volume: see [`VolumeConstraint::project`].
    /// Depth: x clamped to the ball of radius `depth[i]` about x₀ (times 1 − w under a user
    /// mask, which bounds the unblended displacement by `depth[i]`), then u = M x.
    pub fn project(
        &mut self,
        operator: &SmoothingOperator,
        mask: &[f32],
        u: &mut [Vec3],
        x: &mut [Vec3],
        shape_due: bool,
    ) {
        if let Some(shape) = &self.shape
            && shape_due
            && shape.apply(self.input, x)
        {
            u.copy_from_slice(&self.param_of(operator, x));
        }
        if let Some(volume) = &mut self.volume {
            volume.project(self.triangles, operator, (mask, self.user), u, x);
        }
        if let Some(depth) = &self.depth {
            let mut clamped = false;
            for (i, ((x, x0), &depth)) in x.iter_mut().zip(self.input).zip(depth).enumerate() {
                // Bounds the unblended displacement, so that u cannot grow without bound where
                // the blend hides it (it creased the surface beside fully kept vertices).
                let depth = self.user.map_or(depth, |user| depth * (1.0 - user[i]));
                let d = *x - *x0;
                if d.length() > depth {
                    *x = *x0 + d * (depth / d.length());
                    clamped = true;
                }
            }
            if clamped {
                u.copy_from_slice(&self.param_of(operator, x));
            }
        }
    }

    /// The u of blended positions x: M applied to x with the user mask's blend undone
    /// ([`unpin`]), so that a fully kept vertex (w = 1, pinned in u) stays at x₀.
    fn param_of(&self, operator: &SmoothingOperator, x: &[Vec3]) -> Vec<Vec3> {
        match self.user {
            Some(user) => operator.to_param(&unpin(x, self.input, user)),
            None => operator.to_param(x),
        }
    }
}

/// The shape at scales over λ_s's reach kept within `bound` of the input's.
pub struct ShapeBound<'a> {
    /// S = (I + λ_s L)⁻¹.
    pub smoothing: &'a SmoothingOperator,
    /// The largest |S(x − x₀)| left at a vertex (world units; 0 removes it all).
    pub bound: f32,
}

impl ShapeBound<'_> {
    /// With c = S(x − x₀), x ← x − c (1 − bound / |c|) at every vertex where |c| > bound, so
    /// the smooth part of the displacement is shortened to `bound` and finer relief is kept.
    /// Returns whether any vertex moved.
    pub fn apply(&self, input: &[Vec3], x: &mut [Vec3]) -> bool {
        let displacement: Vec<Vec3> = x.iter().zip(input).map(|(x, x0)| *x - *x0).collect();
        let smooth = self.smoothing.solve(&displacement);
        let mut moved = false;
        for (x, c) in x.iter_mut().zip(&smooth) {
            let length = c.length();
            if length > self.bound {
                *x -= *c * (1.0 - self.bound / length);
                moved = true;
            }
        }
        moved
    }
}

/// The enclosed volume V₀ to keep, with the direction of its last Newton step.
pub struct VolumeConstraint {
    target: f64,
    direction: Option<VolumeDirection>,
}

/// A step direction g in u-space and its image M⁻¹g in x, with the projections it has served.
struct VolumeDirection {
    in_param: Vec<Vec3>,
    in_positions: Vec<Vec3>,
    uses: usize,
}

impl VolumeConstraint {
    /// Projections that share one solved direction. The surface moves a fraction of a pixel per
    /// iteration, so ∂V/∂x turns little between solves, while each solve costs as much as the
    /// step's own two; the step size is always computed from the current ∂V/∂x, so V = V₀ holds
    /// to first order whichever direction is used.
    const DIRECTION_USES: usize = 8;

    pub fn new(target: f64) -> Self {
        Self {
            target,
            direction: None,
        }
    }

    /// One Newton step along the free part of ∂V/∂x in u-space, g = (1 − w) ⊙ ∂V/∂x
    /// (w: the pinned parameters' `masks.0`): u ← u + s g and x ← x + s (1 − w_u) ⊙ M⁻¹g,
    /// where w_u is the user mask's blend (`masks.1`), with s = (V₀ − V(x)) / (∂V/∂x · that). g is the gradient
    /// at the latest of every [`Self::DIRECTION_USES`] steps, or at x where the current one no
    /// longer changes the volume.
    fn project(
        &mut self,
        triangles: &[[u32; 3]],
        operator: &SmoothingOperator,
        (mask, user): (&[f32], Option<&[f32]>),
        u: &mut [Vec3],
        x: &mut [Vec3],
    ) {
        let gradient = volume_gradient(x, triangles);
        let rate_along = |d: &VolumeDirection| -> f64 {
            gradient
                .iter()
                .zip(&d.in_positions)
                .map(|(g, d)| g.dot(*d) as f64)
                .sum()
        };
        let current = self
            .direction
            .take()
            .filter(|d| d.uses < Self::DIRECTION_USES)
            .map(|d| (rate_along(&d), d))
            .filter(|(rate, _)| *rate > 0.0);
        let (rate, mut direction) = current.unwrap_or_else(|| {
            let in_param: Vec<Vec3> = gradient
                .iter()
                .zip(mask)
                .map(|(g, w)| *g * (1.0 - w))
                .collect();
            let mut in_positions = operator.solve(&in_param);
            if let Some(user) = user {
                in_positions
                    .iter_mut()
                    .zip(user)
                    .for_each(|(d, w)| *d *= 1.0 - w);
            }
            let fresh = VolumeDirection {
                in_param,
                in_positions,
                uses: 0,
            };
            (rate_along(&fresh), fresh)
        });
        direction.uses += 1;
        if rate > 0.0 {
            let s = ((self.target - signed_volume(x, triangles)) / rate) as f32;
            u.iter_mut()
                .zip(&direction.in_param)
                .for_each(|(u, g)| *u += s * *g);
            x.iter_mut()
                .zip(&direction.in_positions)
                .for_each(|(x, d)| *x += s * *d);
        }
        self.direction = Some(direction);
    }
}
