//! Orientation control (Sec. 3.3): a per-vertex orientation field chooses, per pixel, which of
//! the style set's K rotated copies the render's features match.
//!
//! Rotation k turns the style counter-clockwise (as displayed) by θ_k = 2πk/K, so its
//! horizontal axis, the direction along which the style's own horizontal patterns run, points
//! at θ_k. At a pixel whose field, rendered flat and projected onto the image, points at φ
//! (counter-clockwise from the image's x axis, y up), rotation k weighs
//!
//!   w_k ∝ max(cos(φ − θ_k), 0)^p,
//!
//! normalised over k, with p chosen so that a neighbouring rotation, 2π/K away, weighs a tenth
//! of an aligned one (p = ln 10 / −ln cos(2π/K); p = 1 for K ≤ 4, whose neighbours are at
//! least 90° away). Where the projected field is short (the field vanishes there, or points
//! along the view) the weights fade to uniform: no preference. Background pixels weigh nothing
//! unless the background enters the loss.

use glam::{Vec2, Vec3};
use meshstyle_gpu::style::PixelWeights;

/// Below this length of the projected unit field, the preference fades towards uniform.
const FULL_PREFERENCE_LENGTH: f32 = 0.25;

/// The field and the style set's rotations, which the loss's pixel weights come from.
pub struct OrientationGuide {
    /// Unit tangent vectors per vertex, zero where there is no preference.
    pub field: Vec<Vec3>,
    rotations: usize,
    sharpness: f32,
}

impl OrientationGuide {
    pub fn new(field: Vec<Vec3>, rotations: usize) -> Self {
        Self {
            field,
            rotations: rotations.max(1),
            sharpness: sharpness(rotations),
        }
    }

    /// K.
    pub fn rotations(&self) -> usize {
        self.rotations
    }

    /// The weights of the K rotation groups at each pixel of a `size`² view whose flat field
    /// render (image axes, y down) is `screen`; `coverage` zeroes the background where given.
    pub fn weights(&self, screen: &[Vec2], coverage: Option<&[bool]>, size: u32) -> PixelWeights {
        let (k, n) = (self.rotations, screen.len());
        let mut data = vec![0.0; k * n];
        let mut pixel = vec![0.0; k];
        for (i, s) in screen.iter().enumerate() {
            if coverage.is_some_and(|c| !c[i]) {
                continue;
            }
            self.pixel(*s, &mut pixel);
            for (group, w) in pixel.iter().enumerate() {
                data[group * n + i] = *w;
            }
        }
        PixelWeights {
            groups: k,
            height: size as usize,
            width: size as usize,
            data,
        }
    }

    /// The normalised weights of one pixel with projected field `s` (y down), one per group
    /// into `weights`.
    fn pixel(&self, s: Vec2, weights: &mut [f32]) {
        let k = self.rotations;
        let uniform = 1.0 / k as f32;
        let preference = (s.length() / FULL_PREFERENCE_LENGTH).min(1.0);
        if preference <= 0.0 {
            weights.fill(uniform);
            return;
        }
        let phi = (-s.y).atan2(s.x);
        for (j, w) in weights.iter_mut().enumerate() {
            let theta = std::f32::consts::TAU * j as f32 / k as f32;
            *w = (phi - theta).cos().max(0.0).powf(self.sharpness);
        }
        let total: f32 = weights.iter().sum();
        if total <= 1e-6 {
            // No rotation within 90° of the field (K ≤ 2): none is preferred.
            weights.fill(uniform);
            return;
        }
        for w in weights.iter_mut() {
            *w = preference * *w / total + (1.0 - preference) * uniform;
        }
    }
}

/// p of the module's weighting: a rotation 2π/K away weighs a tenth of an aligned one.
fn sharpness(rotations: usize) -> f32 {
    let spacing = std::f32::consts::TAU / rotations.max(1) as f32;
    let cos = spacing.cos();
    if rotations <= 1 || cos <= 0.0 {
        1.0
    } else {
        10f32.ln() / -cos.ln()
    }
}
