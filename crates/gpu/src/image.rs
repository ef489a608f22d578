//! Linear RGB images in row-major order, row 0 at the top.

use glam::Vec3;

use crate::vgg::FeatureMap;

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

    /// 8-bit RGB, row-major, each value clamped to [0, 1] and rounded (as PNGs are written).
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.pixels
            .iter()
            .flat_map(|c| {
                c.to_array()
                    .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            })
            .collect()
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

    /// The image as a 3-channel CHW map (the layout VGG16 takes).
    pub fn to_feature_map(&self) -> FeatureMap {
        let n = self.pixels.len();
        let mut map = FeatureMap::zeros(3, self.height as usize, self.width as usize);
        for (i, p) in self.pixels.iter().enumerate() {
            for c in 0..3 {
                map.data[c * n + i] = p[c];
            }
        }
        map
    }

    /// A 3-channel CHW map (e.g. a gradient w.r.t. the image) as an image.
    pub fn from_feature_map(map: &FeatureMap) -> Self {
        assert_eq!(map.channels, 3, "an RGB map");
        let n = map.pixels();
        Self {
            width: map.width as u32,
            height: map.height as u32,
            pixels: (0..n)
                .map(|i| Vec3::new(map.data[i], map.data[n + i], map.data[2 * n + i]))
                .collect(),
        }
    }
}
