//! Style images: resizing per level, rotations and their errors.

use std::path::Path;

use meshstyle_app::style_image::{default_style, load_style, resized, style_set, to_feature_map};
use meshstyle_gpu::style::rotate90;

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
    let too_small = style_set(&default_style(), 40, 1, false)
        .unwrap_err()
        .to_string();
    assert!(too_small.contains("40×27"), "{too_small}");
    // Renders larger than twice the image use it at twice its size, not blurrier.
    let (large, _) = style_set(&default_style(), 1500, 1, false).unwrap();
    assert_eq!((large[0].width, large[0].height), (1330, 900));
    let rotations = style_set(&default_style(), 64, 3, false)
        .unwrap_err()
        .to_string();
    assert!(rotations.contains("1, 2 or 4"), "{rotations}");
}
