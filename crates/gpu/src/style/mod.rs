//! The style losses L_s of Eq. 2 (Sec. 3.1; DESIGN.md "Neural-neighbour style loss"): the
//! neural-neighbour loss after Kolkin et al. 2022 (default) and the Gram loss of Gatys et al.
//! (for Fig. 4's comparison and to emulate Paparazzi), over VGG16 ReLU outputs.
//!
//! This module holds the backend-neutral part: the style side computed once per level
//! ([`StyleTarget`]: the style mean μ, the centred and normalised style columns, the style Gram),
//! rotations of the style image (Sec. 3.3), per-pixel weights over rotation groups and the
//! subsampling options. The searches, losses and gradients are in [`crate::cpu::style`] and
//! [`crate::wgpu_backend::style`].

use std::ops::Range;

use rand::SeedableRng;
use rand::seq::index::sample;
use rand_pcg::Pcg64;

use crate::vgg::{FeatureMap, LAYERS};

/// The ε of the cosine: cos(a, b) = a·b / (max(|a|, ε) · max(|b|, ε)).
pub const COSINE_EPS: f32 = 1e-8;

/// Which style loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LossKind {
    /// mean_i (1 − cos(F̃_i, S̃_{j*(i)})) with j* the cosine nearest neighbour (Eq. 2).
    NeuralNeighbour,
    /// Σ (G(F) − G(S))² / C² with G(F) = F W Fᵀ / Σ w, W = diag(w) the pixel weights (F Fᵀ / N
    /// without weights).
    Gram,
}

/// Seeded subsampling of feature columns, for large images.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Subsample {
    /// Keep at most this many style columns per layer (the union over all style images; each
    /// rotation group its share, and at least one).
    pub max_style_columns: Option<usize>,
    /// Evaluate the loss on at most this many render columns per layer.
    pub max_render_columns: Option<usize>,
    pub seed: u64,
}

/// `count` sorted distinct indices below `n` (all of them when `count ≥ n`), seeded.
pub fn subsample_indices(n: usize, count: Option<usize>, seed: u64) -> Vec<usize> {
    match count {
        Some(count) if count < n => {
            let mut picked = sample(&mut Pcg64::seed_from_u64(seed), n, count).into_vec();
            picked.sort_unstable();
            picked
        }
        _ => (0..n).collect(),
    }
}

/// The render columns a layer's loss is evaluated on (all, or a seeded subset).
pub fn render_columns(n: usize, subsample: Subsample, layer: usize, seed: u64) -> Vec<usize> {
    let seed = subsample.seed ^ seed.rotate_left(17) ^ layer as u64;
    subsample_indices(n, subsample.max_render_columns, seed)
}

/// The neural-neighbour loss of one layer from its search results (Eq. 2): cos_qk = dot_qk /
/// max(|F̃_q|, ε) and (1/R) Σ_q Σ_k w_qk (1 − cos_qk), with `dots[k][q]` = F̃_q · ŝ_{j*_k(q)} and
/// `weight(k, q)` = w_qk. Returns the loss and the cosines.
pub fn neighbour_loss(
    dots: &[Vec<f32>],
    norms: &[f32],
    weight: impl Fn(usize, usize) -> f32,
) -> (f64, Vec<Vec<f32>>) {
    let mut loss = 0.0f64;
    let cosines: Vec<Vec<f32>> = dots
        .iter()
        .enumerate()
        .map(|(k, dots)| {
            dots.iter()
                .zip(norms)
                .enumerate()
                .map(|(q, (dot, norm))| {
                    let cos = dot / norm.max(COSINE_EPS);
                    loss += (weight(k, q) * (1.0 - cos)) as f64;
                    cos
                })
                .collect()
        })
        .collect();
    (loss / norms.len().max(1) as f64, cosines)
}

/// Rotates a CHW map by k · 90° counter-clockwise as displayed (row 0 at the top): numpy's
/// `rot90(x, k, axes=(H, W))`. For k = 1, `out[i][j] = x[j][W − 1 − i]` and the map becomes W × H.
pub fn rotate90(map: &FeatureMap, k: usize) -> FeatureMap {
    let (h, w) = (map.height, map.width);
    let (oh, ow) = if k % 2 == 1 { (w, h) } else { (h, w) };
    let mut out = FeatureMap::zeros(map.channels, oh, ow);
    for c in 0..map.channels {
        let plane = &map.data[c * h * w..(c + 1) * h * w];
        let target = &mut out.data[c * oh * ow..(c + 1) * oh * ow];
        for i in 0..oh {
            for j in 0..ow {
                let (y, x) = match k % 4 {
                    0 => (i, j),
                    1 => (j, w - 1 - i),
                    2 => (h - 1 - i, w - 1 - j),
                    _ => (h - 1 - j, i),
                };
                target[i * ow + j] = plane[y * w + x];
            }
        }
    }
    out
}

/// Per-pixel weights over K rotation groups: the loss of render pixel i is
/// Σ_k w_ik · (1 − cos(F̃_i, S̃_{k, j*_k(i)})), each group searched on its own, and the layer's
/// loss their mean over the pixels. The orientation stage of Sec. 3.3 supplies weights that
/// sum to 1 over k at each pixel it covers; with one group they weigh pixels, e.g. a
/// coverage mask that leaves the background out of the loss. The Gram loss has no matches to
/// steer: it weighs pixel i by Σ_k w_ik ([`gram_pixel_weights`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PixelWeights {
    pub groups: usize,
    pub height: usize,
    pub width: usize,
    /// `groups × height × width`, group-major.
    pub data: Vec<f32>,
}

impl PixelWeights {
    /// The weights on a layer's grid: halved (2×2 box mean, floor, as VGG's max-pool) for each
    /// pool before `layer`.
    pub fn at_layer(&self, layer: usize) -> Self {
        let pools = (0..layer).filter(|&i| crate::vgg::pool_after(i)).count();
        let mut weights = self.clone();
        for _ in 0..pools {
            let (h, w) = (weights.height / 2, weights.width / 2);
            let n = weights.height * weights.width;
            let mut data = Vec::with_capacity(weights.groups * h * w);
            for k in 0..weights.groups {
                let plane = &weights.data[k * n..(k + 1) * n];
                for y in 0..h {
                    for x in 0..w {
                        let at =
                            |dy: usize, dx: usize| plane[(2 * y + dy) * weights.width + 2 * x + dx];
                        data.push(0.25 * (at(0, 0) + at(0, 1) + at(1, 0) + at(1, 1)));
                    }
                }
            }
            weights = Self {
                groups: weights.groups,
                height: h,
                width: w,
                data,
            };
        }
        weights
    }
}

/// The style side of one layer, computed once per level.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerTarget {
    /// Position in [`LAYERS`].
    pub layer: usize,
    pub channels: usize,
    /// μ: the mean of the style columns (of the union of all style images, before subsampling).
    pub mean: Vec<f32>,
    /// (S_j − μ) / max(|S_j − μ|, ε) for the kept columns: `channels × columns`, row-major
    /// (neural neighbour only).
    pub normalised: Vec<f32>,
    pub columns: usize,
    /// The column range of each rotation group in `normalised`.
    pub groups: Vec<Range<usize>>,
    /// G(S) = S Sᵀ / M over all style columns: `channels × channels` (Gram only).
    pub gram: Vec<f32>,
}

/// Everything the loss needs of the style images, per layer of Λ.
#[derive(Clone, Debug, PartialEq)]
pub struct StyleTarget {
    pub kind: LossKind,
    pub layers: Vec<LayerTarget>,
    pub subsample: Subsample,
}

/// The value of a style loss, with what the neural-neighbour search found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LossValue {
    /// L = mean over Λ of `per_layer`.
    pub total: f64,
    pub per_layer: Vec<f64>,
    /// Per layer and group: j*(i) for each evaluated render column (NN only).
    pub indices: Vec<Vec<Vec<u32>>>,
    /// Per layer and group: cos(F̃_i, S̃_{j*(i)}) (NN only).
    pub cosines: Vec<Vec<Vec<f32>>>,
}

impl LossValue {
    /// `per_layer`'s mean as the total L (Eq. 2's mean over Λ).
    pub fn averaged(mut self) -> Self {
        self.total = self.per_layer.iter().sum::<f64>() / self.per_layer.len().max(1) as f64;
        self
    }
}

/// A layer's Gram loss from its Gram matrix G and the style's S (both C×C): the difference
/// D = G − S, which the gradient 4 D F W / (C² Σ w) takes, and ‖D‖² / C².
pub fn gram_difference(gram: &[f32], style: &[f32]) -> (Vec<f32>, f64) {
    let difference: Vec<f32> = gram.iter().zip(style).map(|(g, s)| g - s).collect();
    let loss = difference
        .iter()
        .map(|d| f64::from(*d).powi(2))
        .sum::<f64>()
        / gram.len() as f64;
    (difference, loss)
}

/// The Gram loss's weight of each pixel on `layer`'s grid: its weights summed over the rotation
/// groups (the coverage, for weights normalised over the groups); `None` weighs every pixel 1.
pub fn gram_pixel_weights(weights: Option<&PixelWeights>, layer: usize) -> Option<Vec<f32>> {
    let weights = weights?.at_layer(layer);
    let n = weights.height * weights.width;
    Some(
        (0..n)
            .map(|i| (0..weights.groups).map(|k| weights.data[k * n + i]).sum())
            .collect(),
    )
}

/// Σ w, the weighted Gram matrix's normaliser in G(F) = F W Fᵀ / Σ w (W = diag(w); N without
/// weights), kept above zero: with no weight anywhere G(F) = 0 and the gradient vanishes.
pub fn gram_weight_total(weights: Option<&[f32]>, pixels: usize) -> f32 {
    weights
        .map_or(pixels as f32, |w| w.iter().sum())
        .max(f32::MIN_POSITIVE)
}

/// The position of a layer name in [`LAYERS`], or an error naming it.
pub fn layer_index(name: &str) -> Result<usize, String> {
    LAYERS.iter().position(|l| *l == name).ok_or_else(|| {
        format!(
            "unknown VGG layer {name:?} (expected one of {})",
            LAYERS.join(", ")
        )
    })
}

impl StyleTarget {
    /// The target of `kind` at `layers` (positions in [`LAYERS`]) from the style images' ReLU
    /// outputs: `features[image][n]` is image `image`'s output at `layers[n]`, and `groups[image]`
    /// its rotation group (all 0 for a plain union: Sec. 3.3 "without a field, rotations simply
    /// enlarge S"). Columns are taken image by image, each row-major (column = h·W + w).
    pub fn new(
        kind: LossKind,
        layers: &[usize],
        features: &[Vec<FeatureMap>],
        groups: &[usize],
        subsample: Subsample,
    ) -> Self {
        assert_eq!(features.len(), groups.len(), "one group per style image");
        let group_count = groups.iter().max().map_or(0, |g| g + 1);
        let layers = layers
            .iter()
            .enumerate()
            .map(|(n, &layer)| {
                let maps: Vec<&FeatureMap> = features.iter().map(|f| &f[n]).collect();
                layer_target(kind, layer, &maps, groups, group_count, subsample, n as u64)
            })
            .collect();
        Self {
            kind,
            layers,
            subsample,
        }
    }

    /// The number of rotation groups.
    pub fn groups(&self) -> usize {
        self.layers.first().map_or(0, |l| l.groups.len())
    }

    /// Checks that a render `rgb` and its `weights` fit this target: an RGB image large
    /// enough for the deepest layer ([`check_rgb`]), and one weight plane per rotation group
    /// (or one for all), of the render's size.
    pub fn check_render(
        &self,
        rgb: &FeatureMap,
        weights: Option<&PixelWeights>,
    ) -> Result<(), crate::GpuError> {
        check_rgb(rgb, self.deepest(), "the render")?;
        let Some(w) = weights else { return Ok(()) };
        if w.groups != self.groups() || (w.height, w.width) != (rgb.height, rgb.width) {
            return Err(crate::GpuError::Mismatch(format!(
                "pixel weights of {} groups at {}×{} against a target of {} groups and a \
                 {}×{} render",
                w.groups,
                w.width,
                w.height,
                self.groups(),
                rgb.width,
                rgb.height
            )));
        }
        Ok(())
    }

    /// The deepest layer of Λ.
    pub fn deepest(&self) -> usize {
        self.layers.iter().map(|l| l.layer).max().unwrap_or(0)
    }
}

/// Refuses style inputs a target cannot be built from: no layers or one past relu4_3, no
/// images, a group per image missing, a rotation group with no image (groups are numbered 0 to
/// K − 1), or an image [`check_rgb`] refuses.
pub fn check_style_inputs(
    layers: &[usize],
    images: &[FeatureMap],
    groups: &[usize],
) -> Result<(), crate::GpuError> {
    let mismatch = |message: String| Err(crate::GpuError::Mismatch(message));
    if layers.is_empty() {
        return mismatch("the style loss has no VGG16 layers".into());
    }
    if let Some(&layer) = layers.iter().find(|&&l| l >= LAYERS.len()) {
        return mismatch(format!(
            "layer position {layer} is past VGG16's {} layers",
            LAYERS.len()
        ));
    }
    if images.is_empty() || groups.len() != images.len() {
        return mismatch(format!(
            "{} style images in {} rotation groups: it takes at least one image, each with \
             its group",
            images.len(),
            groups.len()
        ));
    }
    let count = groups.iter().max().map_or(0, |g| g + 1);
    if let Some(empty) = (0..count).find(|g| !groups.contains(g)) {
        return mismatch(format!(
            "rotation group {empty} has no style image (groups are numbered 0 to K − 1)"
        ));
    }
    let deepest = layers.iter().copied().max().unwrap_or(0);
    for (i, image) in images.iter().enumerate() {
        check_rgb(image, deepest, &format!("style image {i}"))?;
    }
    Ok(())
}

/// Refuses an image VGG16 cannot take to layer `deepest` (`what` names it): not three
/// channels of `height × width` values, or smaller than one pixel after the pools before
/// `deepest`.
pub fn check_rgb(image: &FeatureMap, deepest: usize, what: &str) -> Result<(), crate::GpuError> {
    let side = 1usize << (0..deepest).filter(|&i| crate::vgg::pool_after(i)).count();
    if image.channels != 3 || image.data.len() != 3 * image.pixels() {
        return Err(crate::GpuError::Mismatch(format!(
            "{what} has {} channels and {} values for {}×{} pixels: it takes RGB (3 values a \
             pixel)",
            image.channels,
            image.data.len(),
            image.width,
            image.height
        )));
    }
    if image.height < side || image.width < side {
        return Err(crate::GpuError::Mismatch(format!(
            "{what} is {}×{} px: {} needs at least {side}×{side}",
            image.width, image.height, LAYERS[deepest]
        )));
    }
    Ok(())
}

/// One layer's target over the union of the style images' `maps`: the union's mean μ, and
/// for the neural-neighbour loss its columns centred by μ and normalised, grouped by rotation
/// group and subsampled; for the Gram loss G(S).
fn layer_target(
    kind: LossKind,
    layer: usize,
    maps: &[&FeatureMap],
    groups: &[usize],
    group_count: usize,
    subsample: Subsample,
    stream: u64,
) -> LayerTarget {
    let channels = maps[0].channels;
    assert!(maps.iter().all(|m| m.channels == channels));
    let mean = union_mean(maps, channels);
    if kind == LossKind::Gram {
        return LayerTarget {
            layer,
            channels,
            mean,
            normalised: Vec::new(),
            columns: 0,
            groups: vec![0..0; group_count],
            gram: union_gram(maps, channels),
        };
    }
    let total: usize = maps.iter().map(|m| m.pixels()).sum();
    let mut normalised_columns: Vec<Vec<f32>> = Vec::new();
    let mut ranges = Vec::with_capacity(group_count);
    for group in 0..group_count {
        let start = normalised_columns.len();
        let columns = group_columns(maps, groups, group);
        let keep = kept_columns(columns.len(), total, subsample.max_style_columns);
        let seed = subsample.seed ^ (stream << 32) ^ group as u64;
        for index in subsample_indices(columns.len(), Some(keep), seed) {
            let (image, j) = columns[index];
            normalised_columns.push(normalised_column(maps[image], j, &mean));
        }
        ranges.push(start..normalised_columns.len());
    }
    let columns = normalised_columns.len();
    let mut normalised = vec![0.0f32; channels * columns];
    for (j, column) in normalised_columns.iter().enumerate() {
        for (c, v) in column.iter().enumerate() {
            normalised[c * columns + j] = *v;
        }
    }
    LayerTarget {
        layer,
        channels,
        mean,
        normalised,
        columns,
        groups: ranges,
        gram: Vec::new(),
    }
}

/// How many of a group's `columns` (of `total` in all groups) to keep under a budget of
/// `most`: the group's share, rounded down, and at least one, so that the groups together keep
/// at most `most` (unless there are more groups than that).
fn kept_columns(columns: usize, total: usize, most: Option<usize>) -> usize {
    match most {
        Some(most) if most < total => {
            ((columns as u128 * most as u128 / total as u128) as usize).max(1)
        }
        _ => columns,
    }
}

/// μ, the mean column of all the maps together, accumulated in f64.
fn union_mean(maps: &[&FeatureMap], channels: usize) -> Vec<f32> {
    let total: usize = maps.iter().map(|m| m.pixels()).sum();
    let mut mean = vec![0.0f64; channels];
    for map in maps {
        let n = map.pixels();
        for (c, sum) in mean.iter_mut().enumerate() {
            *sum += map.data[c * n..(c + 1) * n]
                .iter()
                .map(|&v| v as f64)
                .sum::<f64>();
        }
    }
    mean.iter().map(|m| (m / total as f64) as f32).collect()
}

/// The (image, column) pairs of rotation `group`: its images in their given order, each
/// image's columns in order.
fn group_columns(maps: &[&FeatureMap], groups: &[usize], group: usize) -> Vec<(usize, usize)> {
    (0..maps.len())
        .filter(|&i| groups[i] == group)
        .flat_map(|i| (0..maps[i].pixels()).map(move |j| (i, j)))
        .collect()
}

/// ŝ = (s − μ) / max(|s − μ|, ε) for column `j` of `map`.
fn normalised_column(map: &FeatureMap, j: usize, mean: &[f32]) -> Vec<f32> {
    let n = map.pixels();
    let mut column: Vec<f32> = (0..map.channels)
        .map(|c| map.data[c * n + j] - mean[c])
        .collect();
    let norm = column.iter().map(|v| v * v).sum::<f32>().sqrt();
    let scale = 1.0 / norm.max(COSINE_EPS);
    column.iter_mut().for_each(|v| *v *= scale);
    column
}

/// G(S) = S Sᵀ / M of the union of the maps' columns, accumulated in f64.
fn union_gram(maps: &[&FeatureMap], channels: usize) -> Vec<f32> {
    let total: usize = maps.iter().map(|m| m.pixels()).sum();
    let mut gram = vec![0.0f64; channels * channels];
    for map in maps {
        let n = map.pixels();
        for c in 0..channels {
            let row = &map.data[c * n..(c + 1) * n];
            for d in 0..=c {
                let other = &map.data[d * n..(d + 1) * n];
                gram[c * channels + d] += row
                    .iter()
                    .zip(other)
                    .map(|(a, b)| (a * b) as f64)
                    .sum::<f64>();
            }
        }
    }
    for c in 0..channels {
        for d in 0..c {
            gram[d * channels + c] = gram[c * channels + d];
        }
    }
    gram.iter().map(|g| (g / total as f64) as f32).collect()
}

/// A backend that computes style losses: VGG16 and the losses on the CPU
/// ([`crate::cpu::style::CpuStyle`]) or on wgpu ([`crate::wgpu_backend::style::GpuStyle`]).
pub trait StyleBackend {
    /// The style side, computed once per level and kept where the backend needs it.
    type Target;

    /// The target of `kind` at `layers` (positions in [`LAYERS`]) from RGB [0, 1] style images
    /// (CHW), each in its rotation group (`groups[image]`).
    fn target(
        &self,
        kind: LossKind,
        layers: &[usize],
        images: &[FeatureMap],
        groups: &[usize],
        subsample: Subsample,
    ) -> Result<Self::Target, crate::GpuError>;

    /// L_s(I) and ∂L_s/∂I for an RGB [0, 1] render I (CHW); `seed` varies the render
    /// subsampling between calls.
    fn loss(
        &self,
        target: &Self::Target,
        rgb: &FeatureMap,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<(LossValue, FeatureMap), crate::GpuError>;

    /// L_s(I) alone: [`Self::loss`] without VGG16's backward pass (for measuring).
    fn loss_value(
        &self,
        target: &Self::Target,
        rgb: &FeatureMap,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<LossValue, crate::GpuError>;

    /// The device, for reports.
    fn describe(&self) -> String;
}
