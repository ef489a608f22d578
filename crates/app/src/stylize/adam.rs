//! AdamW (Loshchilov & Hutter 2019; β1 = 0.9, β2 = 0.999, as in the paper's Sec. 4), on one
//! per-vertex 3-vector parameter.

use glam::Vec3;

/// AdamW state. Its decoupled weight decay acts on the displacement from `origin`. With
/// `uniform`, the second moment normalises by its largest entry instead of per coordinate
/// (Nicolet et al. 2021, "Large Steps"), which keeps the direction of M⁻¹ ∂L/∂x.
pub struct AdamW {
    m: Vec<Vec3>,
    v: Vec<Vec3>,
    step: i32,
    uniform: bool,
    epsilon: f32,
}

/// ε of √v̂ + ε for a parameter of unit scale (PyTorch's default, as the paper used).
pub const EPSILON: f32 = 1e-8;

impl AdamW {
    const BETA1: f32 = 0.9;
    const BETA2: f32 = 0.999;

    /// A fresh state for `n` vertices, with `epsilon` in the gradient's units.
    pub fn new(n: usize, uniform: bool, epsilon: f32) -> Self {
        Self {
            m: vec![Vec3::ZERO; n],
            v: vec![Vec3::ZERO; n],
            step: 0,
            uniform,
            epsilon,
        }
    }

    /// One step: u ← u − η (m̂ / (√v̂ + ε) + decay · (u − origin)).
    pub fn update(
        &mut self,
        u: &mut [Vec3],
        gradient: &[Vec3],
        origin: &[Vec3],
        rate: f32,
        decay: f32,
    ) {
        self.step += 1;
        let c1 = 1.0 - Self::BETA1.powi(self.step);
        let c2 = 1.0 - Self::BETA2.powi(self.step);
        for ((m, v), &g) in self.m.iter_mut().zip(&mut self.v).zip(gradient) {
            *m = Self::BETA1 * *m + (1.0 - Self::BETA1) * g;
            *v = Self::BETA2 * *v + (1.0 - Self::BETA2) * g * g;
        }
        let largest = self.v.iter().fold(0.0f32, |a, v| a.max(v.max_element()));
        for i in 0..u.len() {
            let second = if self.uniform {
                Vec3::splat(largest)
            } else {
                self.v[i]
            };
            let denominator = (second / c2).map(f32::sqrt) + Vec3::splat(self.epsilon);
            u[i] -= rate * (self.m[i] / c1 / denominator + decay * (u[i] - origin[i]));
        }
    }
}
