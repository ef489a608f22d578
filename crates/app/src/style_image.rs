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

/// Decodes a style image from a file, naming the file in any error. PNG, JPEG, GIF, BMP,
/// WebP and TIFF hold display-encoded (sRGB) values and are taken as they are; OpenEXR holds
/// scene-linear ones, which are clamped to [0, 1] and sRGB-encoded, as VGG16 saw its images.
/// Transparent pixels are composited over white, the renders' background (EXR's colours are
/// premultiplied by their alpha, the others' are not). A greyscale EXR's `Y` is grey RGB.
pub fn load_style(path: &Path) -> Result<RgbImage> {
    let read = || -> image::ImageResult<(image::DynamicImage, Option<image::ImageFormat>)> {
        let reader = image::ImageReader::open(path)?.with_guessed_format()?;
        let format = reader.format();
        Ok((reader.decode()?, format))
    };
    let (image, format) = read()
        .or_else(|e| match e {
            // Only an OpenEXR that the decoder refused for want of R, G and B.
            image::ImageError::Decoding(_) => greyscale_exr(path).ok_or(e),
            e => Err(e),
        })
        .map_err(|e| too_large(path, e))
        .with_context(|| format!("cannot read the style image {}", path.display()))?;
    let linear = format == Some(image::ImageFormat::OpenExr);
    if (false, false) == (image.color().has_alpha(), linear) {
        return Ok(image.to_rgb8());
    }
    let rgba = image.to_rgba32f();
    if let Some(at) = rgba.pixels().position(|p| p.0.iter().any(|c| c.is_nan())) {
        bail!(
            "the style image {} has a NaN (not a number) at pixel {}, {}: it is damaged",
            path.display(),
            at % rgba.width() as usize,
            at / rgba.width() as usize
        );
    }
    Ok(over_white(&rgba, linear))
}

/// The most pixels a greyscale OpenEXR style may have: `image`'s decoder, which refuses it,
/// would have held it to its memory limit, and the `exr` crate reads it whole.
const MAX_GREYSCALE_EXR_PIXELS: usize = 1 << 26;

/// An OpenEXR of luminance `Y` (and alpha `A`) as RGBA, which `image`'s decoder refuses for
/// want of R, G and B channels; `None` where the file is no such image (no `Y`, chroma `RY` `BY`
/// beside it, channels of other sizes, or more than [`MAX_GREYSCALE_EXR_PIXELS`]).
fn greyscale_exr(path: &Path) -> Option<(image::DynamicImage, Option<image::ImageFormat>)> {
    let meta = exr::meta::MetaData::read_from_file(path, false).ok()?;
    let header = meta.headers.first()?;
    let names: Vec<String> = (header.channels.list.iter())
        .map(|c| c.name.to_string())
        .collect();
    let pixels = header.layer_size.area();
    if !names.iter().any(|n| n == "Y")
        || names.iter().any(|n| n == "RY" || n == "BY")
        || pixels > MAX_GREYSCALE_EXR_PIXELS
    {
        return None;
    }
    let exr = exr::prelude::read_first_flat_layer_from_file(path).ok()?;
    let layer = &exr.layer_data;
    let channel = |name: &str| {
        let found = layer.channel_data.list.iter().find(|c| c.name.eq(name))?;
        let values: Vec<f32> = found.sample_data.values_as_f32().collect();
        (values.len() == pixels).then_some(values)
    };
    let luminance = channel("Y")?;
    let alpha = match names.iter().any(|n| n == "A") {
        true => Some(channel("A")?),
        false => None,
    };
    let (width, height) = (layer.size.width() as u32, layer.size.height() as u32);
    let pixels: Vec<f32> = (0..luminance.len())
        .flat_map(|i| {
            let y = luminance[i];
            [y, y, y, alpha.as_ref().map_or(1.0, |a| a[i])]
        })
        .collect();
    let rgba = image::Rgba32FImage::from_raw(width, height, pixels)?;
    Some((rgba.into(), Some(image::ImageFormat::OpenExr)))
}

/// A decoding error, said in the image's size where the decoder's memory limit refused it.
fn too_large(path: &Path, error: image::ImageError) -> anyhow::Error {
    let size = image::ImageReader::open(path)
        .and_then(|reader| reader.with_guessed_format())
        .ok()
        .and_then(|reader| reader.into_dimensions().ok());
    match (&error, size) {
        (image::ImageError::Limits(_), Some((w, h))) => anyhow::anyhow!(
            "it is {w}×{h} px, more than the image decoder's memory limit allows: use a smaller \
             image (a style is resized to the render size at every level anyway)"
        ),
        _ => error.into(),
    }
}

/// RGBA composited over white, in 8-bit sRGB. `linear`: OpenEXR's premultiplied linear light,
/// encoded by IEC 61966-2-1's transfer function after clamping to [0, 1]; else straight alpha
/// over display values, quantised as they are.
fn over_white(rgba: &image::Rgba32FImage, linear: bool) -> RgbImage {
    let encode = |v: f32| {
        let v = v.clamp(0.0, 1.0);
        let e = match linear {
            false => v,
            true if v <= 0.003_130_8 => 12.92 * v,
            true => 1.055 * v.powf(1.0 / 2.4) - 0.055,
        };
        (e * 255.0).round() as u8
    };
    RgbImage::from_fn(rgba.width(), rgba.height(), |x, y| {
        let [r, g, b, a] = rgba.get_pixel(x, y).0;
        let a = a.clamp(0.0, 1.0);
        let weight = if linear { 1.0 } else { a };
        image::Rgb([r, g, b].map(|c| encode(weight * c + (1.0 - a))))
    })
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

/// The side of the windows [`flat_share`] measures.
pub const FLAT_WINDOW: usize = 9;
/// A window is flat when its luminance's standard deviation (on [0, 1]) is under this.
pub const FLAT_WINDOW_DEVIATION: f32 = 0.03;

/// The share of the image's [`FLAT_WINDOW`]² windows whose luminance (ITU-R 601 weights) is
/// flat: the regions of plain colour (sky, paper) that flat facets match. At 128 px: the Great
/// Wave 0.23, Kandinsky 0.10; gravel, grass, brick and van Gogh's *Auvers* 0.00–0.01.
/// An image smaller than a window counts as one window.
pub fn flat_share(image: &RgbImage) -> f32 {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let luma: Vec<f32> = image
        .pixels()
        .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0)
        .collect();
    let (kx, ky) = (FLAT_WINDOW.min(w), FLAT_WINDOW.min(h));
    let origins: Vec<(usize, usize)> = (0..=h - ky)
        .flat_map(|y| (0..=w - kx).map(move |x| (x, y)))
        .collect();
    let flat = origins
        .iter()
        .filter(|&&(x, y)| {
            let window = (y..y + ky).flat_map(|row| &luma[row * w + x..row * w + x + kx]);
            standard_deviation(window) < FLAT_WINDOW_DEVIATION
        })
        .count();
    flat as f32 / origins.len() as f32
}

/// The population standard deviation of the values.
fn standard_deviation<'a>(values: impl Iterator<Item = &'a f32> + Clone) -> f32 {
    let n = values.clone().count() as f32;
    let mean = values.clone().sum::<f32>() / n;
    (values.map(|v| (v - mean).powi(2)).sum::<f32>() / n).sqrt()
}

/// The size of a `w` × `h` image scaled (aspect kept) to a longer side of `long_side` pixels.
fn scaled_size((w, h): (u32, u32), long_side: u32) -> (u32, u32) {
    let scale = long_side as f64 / w.max(h) as f64;
    let size = |v: u32| ((v as f64 * scale).round() as u32).max(1);
    (size(w), size(h))
}

/// How many times the largest long side any level uses a style image is kept at: a larger
/// image is reduced to that once, and each level resizes the reduction. Lanczos-3 from 8× the
/// size differs from resizing the original by rounding.
pub const KEPT_OVERSAMPLING: u32 = 8;

/// The long side under which a style image is never reduced, whatever the levels use: the
/// Great Wave's 665 px and other ordinary images are resized from their own pixels, as ever.
pub const KEPT_AT_LEAST: u32 = 2048;

/// `image` reduced once to [`KEPT_OVERSAMPLING`] × `largest` (at least [`KEPT_AT_LEAST`]) on
/// its long side where it is larger (a 20000² image was resized from full size at every level,
/// 17 s each); as it is otherwise.
pub fn reduced_for_levels(image: RgbImage, largest: u32) -> RgbImage {
    let kept = largest.saturating_mul(KEPT_OVERSAMPLING).max(KEPT_AT_LEAST);
    if image.width().max(image.height()) > kept {
        resized(&image, kept)
    } else {
        image
    }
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

/// The long side a style image takes at a level whose style size is `size` px (the render
/// size × `style_scale`, [`crate::stylize::config::Config::style_size`]): that size, or more for a
/// long narrow image whose short side would fall under [`MIN_STYLE_SIDE`] (a 3000 × 200 strip
/// at 64 px is used at 480 × 32, not 64 × 4); capped at [`MAX_UPSCALE`]× the image's own long
/// side (Table 1's 1500 px renders of Spot with the 665 px Great Wave use it at 1330 px).
pub fn style_long_side(image: &RgbImage, size: u32) -> u32 {
    let (w, h) = image.dimensions();
    let (long, short) = (u64::from(w.max(h)), u64::from(w.min(h).max(1)));
    let narrow = (u64::from(MIN_STYLE_SIDE) * long).div_ceil(short);
    let cap = u64::from(MAX_UPSCALE) * long;
    u64::from(size).max(narrow).min(cap) as u32
}

/// The most rotated copies a style set may have.
pub const MAX_ROTATIONS: usize = 36;

/// The scale a ≤ 1 of the largest centred rectangle of the image's own aspect, a·w × a·h, that
/// lies inside the w × h image rotated by `angle`: its corners, turned back, must stay inside,
/// a (w|cos θ| + h|sin θ|) ≤ w and a (w|sin θ| + h|cos θ|) ≤ h.
fn valid_scale(w: f64, h: f64, angle: f64) -> f64 {
    let (c, s) = (angle.cos().abs(), angle.sin().abs());
    (w / (w * c + h * s)).min(h / (w * s + h * c)).min(1.0)
}

/// A side of `side` pixels scaled by `a`, whole pixels (rounding error forgiven), at least 1.
fn valid_side(side: usize, a: f64) -> usize {
    ((side as f64 * a + 1e-3).floor() as usize).max(1)
}

/// Whether `angle` (radians) is a whole number of quarter turns, and which.
fn quarter_turns(angle: f64) -> Option<usize> {
    let quarters = angle / std::f64::consts::FRAC_PI_2;
    ((quarters - quarters.round()).abs() < 1e-9).then(|| quarters.round() as usize % 4)
}

/// The size of rotation k of K of a `w` × `h` image: swapped for odd quarter turns, the valid
/// rectangle ([`valid_scale`]) otherwise.
fn rotated_size((w, h): (u32, u32), k: usize, rotations: usize) -> (u32, u32) {
    let angle = std::f64::consts::TAU * k as f64 / rotations as f64;
    match quarter_turns(angle) {
        Some(q) if q % 2 == 1 => (h, w),
        Some(_) => (w, h),
        None => {
            let a = valid_scale(w as f64, h as f64, angle);
            (
                valid_side(w as usize, a) as u32,
                valid_side(h as usize, a) as u32,
            )
        }
    }
}

/// `map` rotated counter-clockwise as displayed by `angle` radians, keeping only the valid
/// region: quarter turns exactly ([`rotate90`]); other angles by bilinear resampling onto the
/// largest centred rectangle of the map's aspect that lies inside the rotated map, so no pixel
/// comes from outside the image.
pub fn rotate_valid(map: &FeatureMap, angle: f64) -> FeatureMap {
    if let Some(q) = quarter_turns(angle) {
        return rotate90(map, q);
    }
    let (w, h) = (map.width, map.height);
    let a = valid_scale(w as f64, h as f64, angle);
    let (ow, oh) = (valid_side(w, a), valid_side(h, a));
    let mut out = FeatureMap::zeros(map.channels, oh, ow);
    let (cos, sin) = (angle.cos(), angle.sin());
    let (cx, cy, ocx, ocy) = (
        w as f64 / 2.0,
        h as f64 / 2.0,
        ow as f64 / 2.0,
        oh as f64 / 2.0,
    );
    for i in 0..oh {
        for j in 0..ow {
            // Output pixel centre, y up, turned back by −θ into the source (y down again).
            let (x, y) = (j as f64 + 0.5 - ocx, ocy - (i as f64 + 0.5));
            let (sx, sy) = (cos * x + sin * y, -sin * x + cos * y);
            let (px, py) = (cx + sx - 0.5, cy - sy - 0.5);
            for c in 0..map.channels {
                out.data[(c * oh + i) * ow + j] = bilinear(map, c, px, py);
            }
        }
    }
    out
}

/// Channel `c` of `map` at (x, y) in pixel-centre coordinates, clamped at the border.
fn bilinear(map: &FeatureMap, c: usize, x: f64, y: f64) -> f32 {
    let (w, h) = (map.width, map.height);
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let at = |x: usize, y: usize| map.data[(c * h + y) * w + x];
    let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
    let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
    top + (bottom - top) * fy
}

/// Checks, without resizing, that `image` can make a style set of style size `size` px with
/// `rotations` copies: 1 to [`MAX_ROTATIONS`] rotations, and each copy with a short side of
/// at least [`MIN_STYLE_SIDE`] at [`style_long_side`].
pub fn check_style_size(image: &RgbImage, size: u32, rotations: usize) -> Result<()> {
    if !(1..=MAX_ROTATIONS).contains(&rotations) {
        bail!("style rotations must be between 1 and {MAX_ROTATIONS}, not {rotations}");
    }
    let long_side = style_long_side(image, size);
    let scaled = scaled_size(image.dimensions(), long_side);
    let (sw, sh) = (0..rotations)
        .map(|k| rotated_size(scaled, k, rotations))
        .min_by_key(|(w, h)| *w.min(h))
        .expect("at least one rotation");
    if sw.min(sh) < MIN_STYLE_SIDE {
        let turned = (sw, sh) != scaled;
        let (w, h) = image.dimensions();
        let capped = long_side == MAX_UPSCALE * w.max(h);
        bail!(
            "the style image ({w}×{h} px) resized to a long side of {long_side} px{} is \
             {sw}×{sh}{}, under the {MIN_STYLE_SIDE} px that VGG16's relu4 layers need; {}",
            if capped {
                format!(" (at most {MAX_UPSCALE}× its own size)")
            } else {
                String::new()
            },
            if turned {
                " where rotated (the valid region of the turned image)"
            } else {
                ""
            },
            if turned {
                "render larger (a larger resolution or first-level scale), or keep to quarter \
                 turns, which keep the whole image (orientation_rotations = 4)"
            } else if capped {
                "use a larger style image"
            } else {
                "use a larger style image or a larger first-level scale"
            }
        );
    }
    Ok(())
}

/// The style set of one level: the image resized to [`style_long_side`] and its `rotations`
/// copies rotated by 2πk/K ([`rotate_valid`]; multiples of 90° exactly as `np.rot90`), with
/// each copy's rotation group: all 0 for a plain union (Sec. 3.3 without a field), k for
/// rotation k when an orientation field weights them per pixel.
pub fn style_set(
    image: &RgbImage,
    size: u32,
    rotations: usize,
    per_rotation_groups: bool,
) -> Result<(Vec<FeatureMap>, Vec<usize>)> {
    check_style_size(image, size, rotations)?;
    let scaled = resized(image, style_long_side(image, size));
    let base = to_feature_map(&scaled);
    let images: Vec<FeatureMap> = (0..rotations)
        .map(|k| rotate_valid(&base, std::f64::consts::TAU * k as f64 / rotations as f64))
        .collect();
    let groups = (0..rotations)
        .map(|k| if per_rotation_groups { k } else { 0 })
        .collect();
    Ok((images, groups))
}
