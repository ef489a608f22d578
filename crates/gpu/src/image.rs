//! Linear RGB images in row-major order, row 0 at the top.

use glam::Vec3;

/// A square or rectangular linear-RGB image (one `Vec3` per pixel, row 0 at the top).
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

impl Image {
    /// An image of one colour.
    pub fn filled(width: u32, height: u32, colour: Vec3) -> Self {
        Self {
            width,
            height,
            pixels: vec![colour; width as usize * height as usize],
        }
    }

    /// The pixel at column `x`, row `y`.
    pub fn get(&self, x: u32, y: u32) -> Vec3 {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Σ_p w_p · c_p: a smooth scalar of the image for tests and gradient checks.
    pub fn weighted_sum(&self, weights: &Image) -> f64 {
        self.pixels
            .iter()
            .zip(&weights.pixels)
            .map(|(c, w)| c.as_dvec3().dot(w.as_dvec3()))
            .sum()
    }
}
