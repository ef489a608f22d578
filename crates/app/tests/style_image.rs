//! Style images: resizing per level, rotations and their errors.

use std::path::Path;

use meshstyle_app::style_image::{
    FLAT_WINDOW, KEPT_AT_LEAST, KEPT_OVERSAMPLING, default_style, flat_share, load_style,
    reduced_for_levels, resized, rotate_valid, style_set, to_feature_map,
};
use meshstyle_app::stylize::config::{apply_toml, preset};
use meshstyle_gpu::style::rotate90;
use meshstyle_gpu::vgg::FeatureMap;

#[test]
fn the_default_style_resizes_keeping_its_aspect() {
    let wave = default_style();
    assert_eq!(wave.dimensions(), (665, 450));
    let small = resized(&wave, 133);
    assert_eq!(small.dimensions(), (133, 90));
    // A good filter keeps the mean colour.
    let mean =
        |m: &meshstyle_gpu::vgg::FeatureMap| m.data.iter().sum::<f32>() / m.data.len() as f32;
    let (full, reduced) = (to_feature_map(&wave), to_feature_map(&small));
    assert!((mean(&full) - mean(&reduced)).abs() < 0.01);
}

/// A style image far larger than any level uses is reduced once, to KEPT_OVERSAMPLING × the
/// largest level's size (at least KEPT_AT_LEAST), and each level's style from it is as from
/// the original (within a level of rounding); the Great Wave at every preset's sizes (tiny's
/// 64 px too) is kept as it is.
#[test]
fn huge_style_images_are_reduced_once_for_the_levels() {
    let wave = default_style();
    for largest in [32, 64, 128] {
        assert_eq!(
            reduced_for_levels(wave.clone(), largest),
            wave,
            "{largest} px"
        );
    }
    let huge = resized(&wave, 8000);
    let reduced = reduced_for_levels(huge.clone(), 300);
    assert_eq!(
        reduced.width().max(reduced.height()),
        300 * KEPT_OVERSAMPLING
    );
    let floor = reduced_for_levels(huge.clone(), 100);
    assert_eq!(floor.width().max(floor.height()), KEPT_AT_LEAST);
    let (direct, through) = (resized(&huge, 300), resized(&reduced, 300));
    assert_eq!(direct.dimensions(), through.dimensions());
    let largest = direct
        .as_raw()
        .iter()
        .zip(through.as_raw())
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(largest <= 8, "a channel differs by {largest} of 255");
}

#[test]
fn style_sets_hold_rotations_in_groups() {
    let wave = default_style();
    let (images, groups) = style_set(&wave, 64, 4, true).unwrap();
    assert_eq!(groups, vec![0, 1, 2, 3]);
    assert_eq!((images[0].width, images[0].height), (64, 43));
    assert_eq!((images[1].width, images[1].height), (43, 64));
    assert_eq!(images[2], rotate90(&images[0], 2));
    let (images, groups) = style_set(&wave, 64, 2, false).unwrap();
    assert_eq!(groups, vec![0, 0]);
    assert_eq!(images[1], rotate90(&images[0], 2));
}

/// A style image reads the same from PNG and from the lossless formats users bring (BMP,
/// lossless WebP), and JPEG within its compression; RGBA and greyscale become RGB.
#[test]
fn style_images_read_from_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let wave = resized(&default_style(), 96);
    for name in ["wave.png", "wave.bmp", "wave.webp", "wave.tif", "wave.jpg"] {
        let path = dir.path().join(name);
        wave.save(&path).unwrap();
        let read = load_style(&path).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(read.dimensions(), wave.dimensions(), "{name}");
        let largest = read
            .pixels()
            .zip(wave.pixels())
            .flat_map(|(a, b)| (0..3).map(move |k| a[k].abs_diff(b[k])))
            .max()
            .unwrap();
        let allowed = if name.ends_with(".jpg") { 64 } else { 0 };
        assert!(largest <= allowed, "{name}: differs by {largest}");
    }
    let grey = image::DynamicImage::ImageRgb8(wave.clone()).into_luma8();
    let path = dir.path().join("grey.png");
    grey.save(&path).unwrap();
    let read = load_style(&path).unwrap();
    assert!(read.pixels().all(|p| p[0] == p[1] && p[1] == p[2]));
}

/// OpenEXR holds linear light: the Wave decoded to linear and written as EXR reads back as
/// the Wave (sRGB-encoded again, within a level's rounding), and light over 1 as white.
#[test]
fn an_exr_style_is_linear_light_encoded_as_srgb() {
    let dir = tempfile::tempdir().unwrap();
    let wave = resized(&default_style(), 64);
    let decode = |v: u8| {
        let v = v as f32 / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    let mut linear = image::Rgb32FImage::from_fn(wave.width(), wave.height(), |x, y| {
        image::Rgb(wave.get_pixel(x, y).0.map(decode))
    });
    linear.put_pixel(0, 0, image::Rgb([4.0, 1.5, 1.0]));
    let path = dir.path().join("wave.exr");
    linear.save(&path).unwrap();
    let read = load_style(&path).unwrap();
    assert_eq!(read.get_pixel(0, 0).0, [255, 255, 255]);
    let largest = read
        .pixels()
        .zip(wave.pixels())
        .skip(1)
        .flat_map(|(a, b)| (0..3).map(move |k| a[k].abs_diff(b[k])))
        .max()
        .unwrap();
    assert!(largest <= 1, "differs by {largest}");
}

/// A greyscale OpenEXR (one luminance channel, Y) reads as the same grey in R, G and B, as an
/// RGB one does: image's decoder refused it for want of R, G and B.
#[test]
fn a_greyscale_exr_style_reads_as_grey() {
    use exr::prelude::{AnyChannel, AnyChannels, FlatSamples, Image, WritableImage};
    let dir = tempfile::tempdir().unwrap();
    let (width, height) = (40usize, 36usize);
    let values: Vec<f32> = (0..width * height)
        .map(|i| (i % width) as f32 / width as f32)
        .collect();
    let channels =
        AnyChannels::sort(vec![AnyChannel::new("Y", FlatSamples::F32(values.clone()))].into());
    let grey = dir.path().join("grey.exr");
    Image::from_channels((width, height), channels)
        .write()
        .to_file(&grey)
        .unwrap();
    let rgb = image::Rgb32FImage::from_fn(width as u32, height as u32, |x, y| {
        image::Rgb([values[y as usize * width + x as usize]; 3])
    });
    let colour = dir.path().join("rgb.exr");
    rgb.save(&colour).unwrap();
    assert_eq!(load_style(&grey).unwrap(), load_style(&colour).unwrap());
    // Luminance with chroma beside it is not a grey image: the decoder's refusal stands.
    let chroma = dir.path().join("chroma.exr");
    let channel = |name: &str| AnyChannel::new(name, FlatSamples::F32(values.clone()));
    let channels = AnyChannels::sort(vec![channel("BY"), channel("RY"), channel("Y")].into());
    Image::from_channels((width, height), channels)
        .write()
        .to_file(&chroma)
        .unwrap();
    let error = format!("{:#}", load_style(&chroma).unwrap_err());
    assert!(
        error.contains("cannot read the style image") && error.contains("chroma.exr"),
        "{error}"
    );
}

#[test]
fn bad_style_inputs_are_clear_errors() {
    let missing = load_style(Path::new("/no/style.png")).unwrap_err();
    assert!(
        format!("{missing:#}").contains("/no/style.png"),
        "{missing:#}"
    );
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    let error = load_style(&junk).unwrap_err();
    assert!(format!("{error:#}").contains("junk.png"), "{error:#}");
    // A BMP whose header claims 30000 × 30000 px (2.7 GB decoded): its size, not the
    // decoder's "Memory limit exceeded".
    let huge = dir.path().join("huge.bmp");
    std::fs::write(&huge, bmp_header(30_000, 30_000)).unwrap();
    let error = format!("{:#}", load_style(&huge).unwrap_err());
    assert!(
        error.contains("huge.bmp") && error.contains("30000×30000 px") && error.contains("smaller"),
        "{error}"
    );
    // An image is upscaled at most twice: 12 × 12 px gives 24 × 24, too small for relu4.
    let tiny = resized(&default_style(), 12);
    let tiny = image::imageops::resize(&tiny, 12, 12, image::imageops::FilterType::Triangle);
    let too_small = style_set(&tiny, 64, 1, false).unwrap_err().to_string();
    assert!(too_small.contains("24×24"), "{too_small}");
    // Renders larger than twice the image use it at twice its size, not blurrier.
    let (large, _) = style_set(&default_style(), 1500, 1, false).unwrap();
    assert_eq!((large[0].width, large[0].height), (1330, 900));
    let rotations = style_set(&default_style(), 64, 0, false)
        .unwrap_err()
        .to_string();
    assert!(rotations.contains("between 1 and"), "{rotations}");
    // A 45° copy of a 64-px-long style keeps only 64/(1 + 43/64)·… px: too small for relu4.
    let rotated = style_set(&default_style(), 64, 8, false)
        .unwrap_err()
        .to_string();
    assert!(
        rotated.contains("where rotated") && rotated.contains("orientation_rotations = 4"),
        "{rotated}"
    );
}

/// The 54 bytes of a 24-bit BMP's headers for a `width` × `height` image, without its pixels.
fn bmp_header(width: i32, height: i32) -> Vec<u8> {
    let mut bytes = b"BM".to_vec();
    for word in [0u32, 0, 54, 40] {
        bytes.extend_from_slice(&word.to_le_bytes());
    }
    bytes.extend_from_slice(&width.to_le_bytes());
    bytes.extend_from_slice(&height.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes());
    bytes.extend_from_slice(&24u16.to_le_bytes());
    bytes.extend_from_slice(&[0; 24]);
    bytes
}

#[test]
fn a_narrow_style_keeps_a_short_side_that_relu4_can_use() {
    // At 40 px renders the Great Wave (665 × 450) would be 40 × 27; it is used at 48 × 32.
    let (wave, _) = style_set(&default_style(), 40, 1, false).unwrap();
    assert_eq!((wave[0].width, wave[0].height), (48, 32));
    // A 3000 × 200 strip at 64 px renders: 480 × 32, not 64 × 4.
    let strip = image::imageops::resize(
        &default_style(),
        3000,
        200,
        image::imageops::FilterType::Triangle,
    );
    let (strip, _) = style_set(&strip, 64, 1, false).unwrap();
    assert_eq!((strip[0].width, strip[0].height), (480, 32));
}

fn pattern(channels: usize, height: usize, width: usize) -> FeatureMap {
    let mut map = FeatureMap::zeros(channels, height, width);
    for (i, v) in map.data.iter_mut().enumerate() {
        *v = ((i * 7919) % 101) as f32 / 100.0;
    }
    map
}

#[test]
fn any_rotation_keeps_only_the_valid_region_and_turns_counter_clockwise() {
    // Just off a quarter turn, the resampling path agrees with the exact rot90 of a square.
    let square = pattern(2, 40, 40);
    let near = rotate_valid(&square, std::f64::consts::FRAC_PI_2 + 1e-7);
    let exact = rotate90(&square, 1);
    assert_eq!((near.width, near.height), (40, 40));
    let worst = near
        .data
        .iter()
        .zip(&exact.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "differs from rot90 by {worst}");
    // A constant image stays constant: no pixel comes from outside it.
    let mut flat = FeatureMap::zeros(3, 45, 66);
    flat.data.iter_mut().for_each(|v| *v = 0.7);
    for degrees in [10.0f64, 30.0, 45.0, 100.0, 200.0, 315.0] {
        let turned = rotate_valid(&flat, degrees.to_radians());
        assert!(
            turned.data.iter().all(|v| (v - 0.7).abs() < 1e-5),
            "{degrees}°: a pixel from outside the image"
        );
        // The valid rectangle keeps the aspect and is the largest inside: a 45° square of
        // side s holds a square of side s/√2.
        assert!((turned.width as f64 / turned.height as f64 - 66.0 / 45.0).abs() < 0.05);
    }
    let square45 = rotate_valid(&pattern(1, 64, 64), 45f64.to_radians());
    assert_eq!((square45.width, square45.height), (45, 45));
}

#[test]
fn eight_rotations_make_eight_groups() {
    let wave = default_style();
    let (images, groups) = style_set(&wave, 128, 8, true).unwrap();
    assert_eq!(groups, (0..8).collect::<Vec<_>>());
    assert_eq!(images[2], rotate90(&images[0], 1), "90° exactly");
    assert_eq!(images[4], rotate90(&images[0], 2), "180° exactly");
    assert!(
        images[1].width < images[0].width,
        "45°: the valid region is smaller"
    );
}

#[test]
fn flat_share_tells_plain_regions_from_texture() {
    let plain = image::RgbImage::from_pixel(40, 30, image::Rgb([90, 120, 200]));
    assert_eq!(flat_share(&plain), 1.0);
    // Stripes of 2 px, black and white: no window is flat.
    let stripes =
        image::RgbImage::from_fn(40, 30, |x, _| image::Rgb([255 * ((x / 2) % 2) as u8; 3]));
    assert_eq!(flat_share(&stripes), 0.0);
    // A plain left half and a striped right half: the windows wholly on the left are flat.
    let half = image::RgbImage::from_fn(40, 30, |x, y| {
        if x < 20 {
            image::Rgb([128; 3])
        } else {
            *stripes.get_pixel(x, y)
        }
    });
    let windows = (40 - FLAT_WINDOW + 1) as f32;
    let expected = (20 - FLAT_WINDOW + 1) as f32 / windows;
    assert!(
        (flat_share(&half) - expected).abs() < 1e-6,
        "{}",
        flat_share(&half)
    );
    // An image smaller than a window is one window.
    assert_eq!(
        flat_share(&image::RgbImage::from_pixel(3, 2, image::Rgb([7; 3]))),
        1.0
    );
}

#[test]
fn the_great_wave_has_flat_regions_and_gravel_has_none() {
    let gravel = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/styles/gravel.png"
    ));
    let gravel = load_style(gravel).unwrap();
    let (wave, gravel) = (resized(&default_style(), 128), resized(&gravel, 128));
    assert!(flat_share(&wave) > 0.15, "{}", flat_share(&wave));
    assert!(flat_share(&gravel) < 0.02, "{}", flat_share(&gravel));
}

/// Transparent pixels are the renders' white background: straight alpha in PNG, premultiplied
/// in EXR.
#[test]
fn transparent_style_pixels_are_composited_over_white() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("a.png");
    let pixels = [[200, 0, 0, 0], [0, 0, 0, 255], [0, 100, 200, 102]];
    image::RgbaImage::from_fn(3, 1, |x, _| image::Rgba(pixels[x as usize]))
        .save(&png)
        .unwrap();
    let read = load_style(&png).unwrap();
    assert_eq!(read.get_pixel(0, 0).0, [255, 255, 255]);
    assert_eq!(read.get_pixel(1, 0).0, [0, 0, 0]);
    // 0.4 × (0, 100, 200) + 0.6 × 255
    assert_eq!(read.get_pixel(2, 0).0, [153, 193, 233]);
    let exr = dir.path().join("a.exr");
    image::Rgba32FImage::from_fn(1, 1, |_, _| image::Rgba([0.5, 0.0, 0.0, 0.5]))
        .save(&exr)
        .unwrap();
    // (0.5 + 0.5, 0.5, 0.5) linear, in sRGB.
    assert_eq!(load_style(&exr).unwrap().get_pixel(0, 0).0, [255, 188, 188]);
    // A NaN is damage, not black (a cast to u8 made it 0).
    let damaged = dir.path().join("nan.exr");
    image::Rgba32FImage::from_fn(2, 1, |x, _| {
        image::Rgba([if x == 1 { f32::NAN } else { 0.5 }, 0.0, 0.0, 1.0])
    })
    .save(&damaged)
    .unwrap();
    let error = format!("{:#}", load_style(&damaged).unwrap_err());
    assert!(
        error.contains("nan.exr") && error.contains("NaN") && error.contains("pixel 1, 0"),
        "{error}"
    );
}

#[test]
fn the_style_scale_sizes_the_style_set() {
    let scaled = |scale: f32| {
        let text = format!("style_scale = {scale}");
        apply_toml(&preset("tiny").unwrap(), &text, "scale.toml").unwrap()
    };
    // Twice the 64 px render: the Great Wave (665 × 450) at 128 × 87 instead of 64 × 43.
    let config = scaled(2.0);
    assert_eq!(config.style_size(64), 128);
    let (wave, _) = style_set(&default_style(), config.style_size(64), 1, false).unwrap();
    assert_eq!((wave[0].width, wave[0].height), (128, 87));
    // A quarter: 16 px, raised to the short side relu4 needs, as for a narrow image.
    let (small, _) = style_set(&default_style(), scaled(0.25).style_size(64), 1, false).unwrap();
    assert_eq!((small[0].width, small[0].height), (48, 32));
    for bad in ["0", "-1", "nan"] {
        let error = apply_toml(
            &preset("tiny").unwrap(),
            &format!("style_scale = {bad}"),
            "s.toml",
        )
        .unwrap_err();
        let message = format!("{error:#}");
        assert!(
            message.contains("s.toml") && message.contains("style_scale"),
            "{message}"
        );
    }
}
