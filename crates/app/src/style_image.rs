//! Style images: loading, per-level resizing (scale_ℓ of Table 1, Lanczos-3 filtered) and the
//! rotated copies of Sec. 3.3, as the RGB [0, 1] maps the style losses take.

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::RgbImage;
use image::imageops::{FilterType, resize};
use meshstyle_gpu::style::rotate90;
use meshstyle_gpu::vgg::FeatureMap;

/// The embedded default style: Hokusai's *Great Wave* (assets/styles, public domain).
pub const DEFAULT_STYLE: &[u8] = include_bytes!("../../../assets/styles/great_wave.png");

/// Decodes a style image from a file, naming the file in any error.
pub fn load_style(path: &Path) -> Result<RgbImage> {
    let image = image::open(path)
        .with_context(|| format!("cannot read the style image {}", path.display()))?;
    Ok(image.to_rgb8())
}

/// The embedded default style image.
pub fn default_style() -> RgbImage {
    image::load_from_memory(DEFAULT_STYLE)
        .expect("the embedded style image is a valid PNG")
        .to_rgb8()
}

/// The image as an RGB [0, 1] map (CHW).
pub fn to_feature_map(image: &RgbImage) -> FeatureMap {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let mut map = FeatureMap::zeros(3, h, w);
    for (x, y, pixel) in image.enumerate_pixels() {
        for c in 0..3 {
            map.data[(c * h + y as usize) * w + x as usize] = pixel[c] as f32 / 255.0;
        }
    }
    map
}

/// The size of a `w` × `h` image scaled (aspect kept) to a longer side of `long_side` pixels.
fn scaled_size((w, h): (u32, u32), long_side: u32) -> (u32, u32) {
    let scale = long_side as f64 / w.max(h) as f64;
    let size = |v: u32| ((v as f64 * scale).round() as u32).max(1);
    (size(w), size(h))
}

/// The image resized (Lanczos-3, aspect kept) so that its longer side is `long_side` pixels.
pub fn resized(image: &RgbImage, long_side: u32) -> RgbImage {
    let (w, h) = scaled_size(image.dimensions(), long_side);
    resize(image, w, h, FilterType::Lanczos3)
}

/// The smallest side a style image may have at a level: relu4_x needs a 4 × 4 grid at least
/// (three 2 × 2 pools).
pub const MIN_STYLE_SIDE: u32 = 32;

/// The largest upscaling of a style image: beyond it, the style's features would be those of
/// interpolation blur, so a level whose renders are larger uses the style at this size.
pub const MAX_UPSCALE: u32 = 2;

/// The long side a style image takes at a level whose renders are `render_size` px: the render
/// size, capped at [`MAX_UPSCALE`]× the image's own long side (Table 1's 1500 px renders of
/// Spot with the 665 px Great Wave use it at 1330 px).
pub fn style_long_side(image: &RgbImage, render_size: u32) -> u32 {
    let (w, h) = image.dimensions();
    render_size.min(MAX_UPSCALE * w.max(h))
}

/// Checks, without resizing, that `image` can make a style set for renders of `render_size`
/// px with `rotations` copies: 1, 2 or 4 rotations, and a short side of at least
/// [`MIN_STYLE_SIDE`] at [`style_long_side`].
pub fn check_style_size(image: &RgbImage, render_size: u32, rotations: usize) -> Result<()> {
    if ![1, 2, 4].contains(&rotations) {
        bail!("style rotations must be 1, 2 or 4 (multiples of 90°), not {rotations}");
    }
    let long_side = style_long_side(image, render_size);
    let (sw, sh) = scaled_size(image.dimensions(), long_side);
    if sw.min(sh) < MIN_STYLE_SIDE {
        bail!(
            "the style image resized to a long side of {long_side} px is {sw}×{sh}, under the \
             {MIN_STYLE_SIDE} px that VGG16's relu4 layers need; use a larger style image or a \
             larger first-level scale"
        );
    }
    Ok(())
}

/// The style set of one level: the image resized to [`style_long_side`] and its `rotations` rotated
/// copies (1, 2 or 4: multiples of 90°, exactly as `np.rot90`), with each copy's rotation
/// group: all 0 for a plain union (Sec. 3.3 without a field), k for rotation k when the
/// orientation stage weights them per pixel.
pub fn style_set(
    image: &RgbImage,
    render_size: u32,
    rotations: usize,
    per_rotation_groups: bool,
) -> Result<(Vec<FeatureMap>, Vec<usize>)> {
    check_style_size(image, render_size, rotations)?;
    let scaled = resized(image, style_long_side(image, render_size));
    let base = to_feature_map(&scaled);
    let step = 4 / rotations;
    let images: Vec<FeatureMap> = (0..rotations).map(|k| rotate90(&base, k * step)).collect();
    let groups = (0..rotations)
        .map(|k| if per_rotation_groups { k } else { 0 })
        .collect();
    Ok((images, groups))
}
