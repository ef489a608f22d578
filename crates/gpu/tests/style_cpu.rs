//! The style losses on the CPU: the fixtures (NN, rotation-union NN, Gram), central finite
//! differences of the loss w.r.t. the input pixels (plain, with per-pixel rotation weights, at
//! an odd size), and the subsampling and weighting rules.

mod common;

use common::style_checks::check_loss_fixtures;
use common::{noise_image, random_pixel_weights};
use meshstyle_gpu::cpu::style::{
    CpuStyle, gram_layer, neural_neighbour_layer, style_loss, style_target,
};
use meshstyle_gpu::cpu::vgg::CpuVgg;
use meshstyle_gpu::style::{LossKind, PixelWeights, StyleTarget, Subsample, rotate90};
use meshstyle_gpu::vgg::{FeatureMap, VggWeights};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn backend() -> CpuStyle {
    CpuStyle::new(&VggWeights::embedded())
}

#[test]
fn neural_neighbour_loss_matches_the_fixtures() {
    check_loss_fixtures(&backend(), LossKind::NeuralNeighbour, 1e-5);
}

#[test]
fn gram_loss_matches_the_fixtures() {
    check_loss_fixtures(&backend(), LossKind::Gram, 1e-5);
}

/// Central differences of L_s w.r.t. single input pixels, against ∂L/∂I, at the 12 elements of
/// largest gradient (pixels far from any switch carry little signal in f32). L_s is only
/// piecewise smooth: the nearest neighbours switch, and so do VGG's ReLU masks and max-pool
/// routes. An element whose ±h evaluations change any j*, or whose quotients at h and h/2
/// disagree by more than 1% (a kink within ±h), is skipped; the others must agree to 2%. At
/// least 6 must be usable. (Random directions over all pixels do worse: their derivative is a
/// sum of thousands of cancelling terms, and a single ReLU switch within ±h moves it by
/// percents.)
fn check_pixel_derivatives(
    weights: &CpuVgg,
    target: &StyleTarget,
    image: &FeatureMap,
    pixel_weights: Option<&PixelWeights>,
    h: f32,
) {
    let (value, gradient) = style_loss(weights, target, image, pixel_weights, 0);
    let mut order: Vec<usize> = (0..gradient.data.len()).collect();
    order.sort_by(|&a, &b| gradient.data[b].abs().total_cmp(&gradient.data[a].abs()));
    let mut checked = 0;
    for &element in &order[..12] {
        let quotient = |step: f32| {
            let evaluate = |sign: f32| {
                let mut moved = image.clone();
                moved.data[element] += sign * step;
                style_loss(weights, target, &moved, pixel_weights, 0).0
            };
            let (plus, minus) = (evaluate(1.0), evaluate(-1.0));
            let same = plus.indices == value.indices && minus.indices == value.indices;
            (same, (plus.total - minus.total) / (2.0 * step as f64))
        };
        let ((same, coarse), (same_half, fine)) = (quotient(h), quotient(h / 2.0));
        if !same || !same_half || (coarse - fine).abs() > 1e-2 * fine.abs() {
            continue;
        }
        let analytic = gradient.data[element] as f64;
        let error = (fine - analytic).abs() / analytic.abs();
        assert!(
            error < 2e-2,
            "element {element}: numeric {fine}, analytic {analytic} (relative error {error})"
        );
        checked += 1;
    }
    assert!(
        checked >= 6,
        "only {checked} of 12 elements were smooth within ±h"
    );
}

fn random_map(channels: usize, height: usize, width: usize, seed: u64) -> FeatureMap {
    let mut rng = Pcg64::seed_from_u64(seed);
    FeatureMap {
        channels,
        height,
        width,
        data: (0..channels * height * width)
            .map(|_| rng.random_range(0.0f32..2.0).powi(2))
            .collect(),
    }
}

/// The layer losses alone are smooth away from argmax switches: their gradients w.r.t. the
/// features must match central differences along random directions to 1e-3.
#[test]
fn layer_losses_match_central_differences_in_feature_space() {
    let style = random_map(16, 9, 7, 20);
    let mut rng = Pcg64::seed_from_u64(23);
    let pixel_weights: Vec<f32> = (0..30).map(|_| rng.random_range(0.0f32..1.0)).collect();
    for (kind, weighted) in [
        (LossKind::NeuralNeighbour, false),
        (LossKind::Gram, false),
        (LossKind::Gram, true),
    ] {
        let target = StyleTarget::new(
            kind,
            &[4],
            &[vec![style.clone()]],
            &[0],
            Subsample::default(),
        );
        let layer = &target.layers[0];
        let features = random_map(16, 5, 6, 21);
        let rows: Vec<usize> = (0..30).collect();
        let evaluate = |map: &FeatureMap| match kind {
            LossKind::Gram => gram_layer(layer, map, weighted.then_some(&pixel_weights[..])),
            LossKind::NeuralNeighbour => neural_neighbour_layer(layer, map, None, &rows),
        };
        let base = evaluate(&features);
        let mut rng = Pcg64::seed_from_u64(22);
        for _ in 0..4 {
            let direction: Vec<f32> = (0..features.data.len())
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect();
            let h = 3e-2;
            let moved = |sign: f32| {
                let mut map = features.clone();
                map.data
                    .iter_mut()
                    .zip(&direction)
                    .for_each(|(v, d)| *v += sign * h * d);
                evaluate(&map)
            };
            let (plus, minus) = (moved(1.0), moved(-1.0));
            assert_eq!(plus.indices, base.indices, "no switch within ±h");
            assert_eq!(minus.indices, base.indices, "no switch within ±h");
            let numeric = (plus.loss - minus.loss) / (2.0 * h as f64);
            let analytic: f64 = base
                .gradient
                .data
                .iter()
                .zip(&direction)
                .map(|(g, d)| (*g * *d) as f64)
                .sum();
            assert!(
                (numeric - analytic).abs() <= 1e-3 * analytic.abs(),
                "{kind:?} (weighted: {weighted}): numeric {numeric}, analytic {analytic}"
            );
        }
    }
}

#[test]
fn neural_neighbour_gradient_matches_central_differences() {
    let weights = CpuVgg::new(&VggWeights::embedded());
    let style = noise_image(24, 24, 1);
    let target = style_target(
        &weights,
        LossKind::NeuralNeighbour,
        &[0, 1, 2],
        &[style],
        &[0],
        Subsample::default(),
    );
    check_pixel_derivatives(&weights, &target, &noise_image(12, 12, 2), None, 3e-3);
}

#[test]
fn gram_gradient_matches_central_differences() {
    let weights = CpuVgg::new(&VggWeights::embedded());
    let target = style_target(
        &weights,
        LossKind::Gram,
        &[1, 3],
        &[noise_image(20, 20, 3)],
        &[0],
        Subsample::default(),
    );
    let image = noise_image(16, 16, 4);
    check_pixel_derivatives(&weights, &target, &image, None, 1e-2);
    let coverage = random_pixel_weights(1, 16, 16, 5);
    check_pixel_derivatives(&weights, &target, &image, Some(&coverage), 1e-2);
}

/// The weighted Gram matrix counts each pixel as its weight: under weights of 0 and 1 the loss
/// and gradient are those of the kept columns alone (the Gram matrix does not see where a
/// column lies), the dropped columns get no gradient, and scaling every weight changes nothing.
#[test]
fn the_weighted_gram_loss_counts_each_pixel_as_its_weight() {
    let target = StyleTarget::new(
        LossKind::Gram,
        &[4],
        &[vec![random_map(16, 9, 7, 30)]],
        &[0],
        Subsample::default(),
    );
    let layer = &target.layers[0];
    let features = random_map(16, 5, 6, 31);
    let n = features.pixels();
    let mut rng = Pcg64::seed_from_u64(32);
    let mask: Vec<f32> = (0..n).map(|_| f32::from(rng.random_bool(0.5))).collect();
    let kept_columns: Vec<usize> = (0..n).filter(|&i| mask[i] == 1.0).collect();
    let kept = FeatureMap {
        channels: 16,
        height: 1,
        width: kept_columns.len(),
        data: (0..16)
            .flat_map(|c| kept_columns.iter().map(move |&i| (c, i)))
            .map(|(c, i)| features.data[c * n + i])
            .collect(),
    };
    let masked = gram_layer(layer, &features, Some(&mask));
    let alone = gram_layer(layer, &kept, None);
    assert!((masked.loss - alone.loss).abs() <= 1e-5 * alone.loss);
    for c in 0..16 {
        for i in 0..n {
            let g = masked.gradient.data[c * n + i];
            match kept_columns.iter().position(|&k| k == i) {
                Some(at) => {
                    let expected = alone.gradient.data[c * kept.width + at];
                    assert!((g - expected).abs() <= 1e-5 * expected.abs().max(1e-3));
                }
                None => assert_eq!(g, 0.0, "a dropped column's gradient"),
            }
        }
    }
    let tripled: Vec<f32> = mask.iter().map(|w| 3.0 * w).collect();
    let scaled = gram_layer(layer, &features, Some(&tripled));
    assert!((scaled.loss - masked.loss).abs() <= 1e-5 * masked.loss);
}

/// Odd sizes: every pool floors (37 × 29 → 18 × 14 → 9 × 7 → 4 × 3); the dropped last row and
/// column get no gradient through the pools but do through the layers before them.
#[test]
fn weighted_rotation_groups_at_an_odd_size_match_central_differences() {
    let weights = CpuVgg::new(&VggWeights::embedded());
    let style = noise_image(20, 28, 5);
    let rotations: Vec<FeatureMap> = (0..4).map(|k| rotate90(&style, k)).collect();
    let target = style_target(
        &weights,
        LossKind::NeuralNeighbour,
        &[2, 7],
        &rotations,
        &[0, 1, 2, 3],
        Subsample::default(),
    );
    assert_eq!(target.groups(), 4);
    let image = noise_image(37, 29, 6);
    let pixel_weights = random_pixel_weights(4, 37, 29, 9);
    let at_relu4 = pixel_weights.at_layer(7);
    assert_eq!((at_relu4.height, at_relu4.width), (4, 3));
    let (value, _) = style_loss(&weights, &target, &image, Some(&pixel_weights), 0);
    assert_eq!(value.indices[1][3].len(), 12, "a 4 × 3 grid at relu4_1");
    for (group, indices) in value.indices[0].iter().enumerate() {
        let range = &target.layers[0].groups[group];
        assert!(
            indices.iter().all(|&j| range.contains(&(j as usize))),
            "group {group}"
        );
    }
    check_pixel_derivatives(&weights, &target, &image, Some(&pixel_weights), 3e-3);
}

/// With one group, weights of 1 give the plain loss and weights of 3 three times it.
#[test]
fn uniform_pixel_weights_give_the_plain_loss() {
    let weights = CpuVgg::new(&VggWeights::embedded());
    let target = style_target(
        &weights,
        LossKind::NeuralNeighbour,
        &[0, 4],
        &[noise_image(16, 16, 10)],
        &[0],
        Subsample::default(),
    );
    let image = noise_image(16, 16, 11);
    let threes = PixelWeights {
        groups: 1,
        height: 16,
        width: 16,
        data: vec![3.0; 256],
    };
    let ones = PixelWeights {
        data: vec![1.0; 256],
        ..threes.clone()
    };
    let plain = style_loss(&weights, &target, &image, None, 0);
    let weighted = style_loss(&weights, &target, &image, Some(&ones), 0);
    assert!((plain.0.total - weighted.0.total).abs() < 1e-6 * plain.0.total);
    assert!(common::relative_max_error(&weighted.1.data, &plain.1.data) < 1e-5);
    let tripled = style_loss(&weights, &target, &image, Some(&threes), 0);
    assert!((tripled.0.total - 3.0 * plain.0.total).abs() < 1e-5 * plain.0.total);
}

#[test]
fn subsampling_is_seeded_and_bounded() {
    let weights = CpuVgg::new(&VggWeights::embedded());
    let styles = [noise_image(32, 32, 12), noise_image(24, 40, 13)];
    let build = |seed: u64| {
        let subsample = Subsample {
            max_style_columns: Some(300),
            max_render_columns: Some(100),
            seed,
        };
        style_target(
            &weights,
            LossKind::NeuralNeighbour,
            &[0, 2],
            &styles,
            &[0, 0],
            subsample,
        )
    };
    let (a, b, c) = (build(1), build(1), build(2));
    assert_eq!(a, b, "same seed, same target");
    assert_ne!(
        a.layers[0].normalised, c.layers[0].normalised,
        "another seed"
    );
    assert_eq!(a.layers[0].columns, 300, "relu1_1 has 1024 + 960 columns");
    assert_eq!(a.layers[1].columns, 300, "relu2_1 has 256 + 240 columns");
    // The mean stays that of every column; every kept column has unit length.
    let full = style_target(
        &weights,
        LossKind::NeuralNeighbour,
        &[0, 2],
        &styles,
        &[0, 0],
        Subsample::default(),
    );
    assert_eq!(full.layers[0].mean, a.layers[0].mean);
    assert_eq!(full.layers[0].columns, 1984);
    let image = noise_image(32, 32, 14);
    let (value, gradient) = style_loss(&weights, &a, &image, None, 5);
    assert_eq!(value.indices[0][0].len(), 100, "100 of 1024 render columns");
    assert_eq!(value.indices[1][0].len(), 100, "100 of 256 render columns");
    let again = style_loss(&weights, &a, &image, None, 5);
    assert_eq!(value, again.0);
    assert_eq!(gradient, again.1);
    assert_ne!(
        value,
        style_loss(&weights, &a, &image, None, 6).0,
        "the call seed varies it"
    );
}

#[test]
fn rotations_follow_numpy_rot90() {
    let map = FeatureMap {
        channels: 1,
        height: 2,
        width: 3,
        data: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
    };
    // np.rot90([[1,2,3],[4,5,6]], 1) == [[3,6],[2,5],[1,4]]
    assert_eq!(rotate90(&map, 1).data, vec![3.0, 6.0, 2.0, 5.0, 1.0, 4.0]);
    assert_eq!(rotate90(&map, 2).data, vec![6.0, 5.0, 4.0, 3.0, 2.0, 1.0]);
    assert_eq!(rotate90(&map, 3).data, vec![4.0, 1.0, 5.0, 2.0, 6.0, 3.0]);
    assert_eq!(rotate90(&rotate90(&map, 1), 3), map);
}

/// `max_style_columns` bounds the columns of all rotation groups together: three groups of 100
/// under a budget of 200 keep 66 each (each share rounded up would keep 201).
#[test]
fn the_style_column_budget_holds_across_rotation_groups() {
    let features: Vec<Vec<FeatureMap>> = (0..3)
        .map(|i| vec![random_map(4, 10, 10, 40 + i)])
        .collect();
    let subsample = Subsample {
        max_style_columns: Some(200),
        ..Subsample::default()
    };
    let target = StyleTarget::new(
        LossKind::NeuralNeighbour,
        &[0],
        &features,
        &[0, 1, 2],
        subsample,
    );
    let layer = &target.layers[0];
    assert_eq!(layer.columns, 198);
    assert_eq!(layer.groups, [0..66, 66..132, 132..198]);
}
