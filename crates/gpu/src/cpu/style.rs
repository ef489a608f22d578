//! The style losses on the CPU: the cosine nearest-neighbour search as blocked GEMMs (faer) with
//! a column-wise argmax, the neural-neighbour and Gram losses per layer with their gradients,
//! and the whole L_s(I) → ∂L_s/∂I through VGG16.

use std::ops::Range;

use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

use crate::GpuError;
use crate::cpu::lanes::{LANES, has_avx2};
use crate::cpu::vgg::{self, CpuVgg};
use crate::style::{
    COSINE_EPS, LayerTarget, LossKind, LossValue, PixelWeights, StyleBackend, StyleTarget,
    Subsample, check_style_inputs, gram_difference, gram_pixel_weights, gram_weight_total,
    neighbour_loss, render_columns,
};
use crate::vgg::{FeatureMap, VggWeights};

/// Render columns per block of the search: bounds the block's score matrix to 256 · M floats.
const SEARCH_BLOCK: usize = 256;

/// For each column i of `queries` (`channels × n`, row-major), the index j in `range` of the
/// column of `normalised` (`channels × columns`, row-major) with the largest dot product, and that
/// dot product; the first index wins a tie. Blocks of render columns run in parallel, each one
/// GEMM: scores (|range| × block) = Ŝ_rangeᵀ · Q_block.
pub fn nearest_neighbours(
    queries: &[f32],
    n: usize,
    normalised: &[f32],
    columns: usize,
    range: Range<usize>,
) -> (Vec<u32>, Vec<f32>) {
    let channels = queries.len() / n.max(1);
    let style = MatRef::from_column_major_slice(normalised, columns, channels)
        .subrows(range.start, range.len());
    let queries = MatRef::from_column_major_slice(queries, n, channels);
    let blocks: Vec<(Vec<u32>, Vec<f32>)> = (0..n.div_ceil(SEARCH_BLOCK))
        .into_par_iter()
        .map(|b| {
            let start = b * SEARCH_BLOCK;
            let len = SEARCH_BLOCK.min(n - start);
            let mut scores = vec![0.0f32; range.len() * len];
            let dst = MatMut::from_column_major_slice_mut(&mut scores, range.len(), len);
            let rhs = queries.subrows(start, len).transpose();
            faer::linalg::matmul::matmul(dst, Accum::Replace, style, rhs, 1.0, Par::Seq);
            scores
                .chunks_exact(range.len().max(1))
                .map(|column| {
                    let (best, value) = first_maximum(column);
                    ((range.start + best) as u32, value)
                })
                .unzip()
        })
        .collect();
    let mut indices = Vec::with_capacity(n);
    let mut dots = Vec::with_capacity(n);
    for (i, d) in blocks {
        indices.extend(i);
        dots.extend(d);
    }
    (indices, dots)
}

/// The index of the first largest value of `values` and that value; (0, −∞) where no value
/// exceeds −∞ (NaN never wins).
fn first_maximum(values: &[f32]) -> (usize, f32) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has AVX2 and FMA (checked by `has_avx2`).
        return unsafe { first_maximum_avx2(values) };
    }
    first_maximum_in_lanes(values)
}

/// [`first_maximum_in_lanes`] compiled for AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn first_maximum_avx2(values: &[f32]) -> (usize, f32) {
    first_maximum_in_lanes(values)
}

/// [`first_maximum`] with eight lanes, each keeping its largest value and the first block of
/// eight that holds it (select, not branch, so that the loop vectorises); the lanes' results
/// and the values after the last whole block then give the first overall.
#[inline(always)]
fn first_maximum_in_lanes(values: &[f32]) -> (usize, f32) {
    let mut best = [f32::NEG_INFINITY; LANES];
    let mut block = [0u32; LANES];
    let mut blocks = values.chunks_exact(LANES);
    for (b, chunk) in blocks.by_ref().enumerate() {
        let chunk: &[f32; LANES] = chunk.try_into().expect("a whole block");
        for l in 0..LANES {
            let better = chunk[l] > best[l];
            best[l] = if better { chunk[l] } else { best[l] };
            block[l] = if better { b as u32 } else { block[l] };
        }
    }
    let tail = values.len() - blocks.remainder().len();
    let lanes = (0..LANES).map(|l| (block[l] as usize * LANES + l, best[l]));
    let rest = (tail..values.len()).map(|j| (j, values[j]));
    lanes
        .chain(rest)
        .fold((0, f32::NEG_INFINITY), |(bj, bv), (j, v)| {
            if v > bv || (v == bv && v > f32::NEG_INFINITY && j < bj) {
                (j, v)
            } else {
                (bj, bv)
            }
        })
}

/// One layer's loss and its gradient w.r.t. the layer's features.
#[derive(Clone, Debug)]
pub struct LayerLoss {
    pub loss: f64,
    pub gradient: FeatureMap,
    pub indices: Vec<Vec<u32>>,
    pub cosines: Vec<Vec<f32>>,
}

/// The neural-neighbour loss of one layer (Eq. 2, DESIGN.md): over the render columns `rows`,
/// loss = (1/R) Σ_i Σ_k w_ik (1 − cos(F̃_i, S̃_{k, j*_k(i)})) with F̃ = F − μ and, per rotation
/// group k, j*_k the cosine nearest neighbour; w_ik = 1 with a single group. The gradient holds
/// j* fixed: ∂cos/∂F̃_i = (ŝ − cos · F̃_i/|F̃_i|) / |F̃_i| (ŝ/ε where |F̃_i| ≤ ε).
pub fn neural_neighbour_layer(
    target: &LayerTarget,
    features: &FeatureMap,
    weights: Option<&PixelWeights>,
    rows: &[usize],
) -> LayerLoss {
    let (c, n) = (features.channels, features.pixels());
    assert_eq!(
        c, target.channels,
        "channels of the render and the style differ"
    );
    let (centred, norms) = centred_columns(target, features, rows);
    let searches: Vec<(Vec<u32>, Vec<f32>)> = target
        .groups
        .iter()
        .map(|range| {
            let r = rows.len();
            nearest_neighbours(
                &centred,
                r,
                &target.normalised,
                target.columns,
                range.clone(),
            )
        })
        .collect();
    let (indices, dots): (Vec<Vec<u32>>, Vec<Vec<f32>>) = searches.into_iter().unzip();
    let weight = |k: usize, q: usize| weights.map_or(1.0, |w| w.data[k * n + rows[q]]);
    let (loss, cosines) = neighbour_loss(&dots, &norms, weight);
    let mut gradient = FeatureMap::zeros(c, features.height, features.width);
    for (k, (indices, cosines)) in indices.iter().zip(&cosines).enumerate() {
        let matches = Matched {
            centred: &centred,
            norms: &norms,
            indices,
            cosines,
        };
        matches.add_gradient(target, rows, |q| weight(k, q), &mut gradient);
    }
    LayerLoss {
        loss,
        gradient,
        indices,
        cosines,
    }
}

/// F̃ = F[:, rows] − μ (C × R, row-major, channels in parallel) and |F̃| per row.
fn centred_columns(
    target: &LayerTarget,
    features: &FeatureMap,
    rows: &[usize],
) -> (Vec<f32>, Vec<f32>) {
    let (c, n, r) = (features.channels, features.pixels(), rows.len());
    let mut centred = vec![0.0f32; c * r];
    centred
        .par_chunks_mut(r.max(1))
        .zip(features.data.par_chunks(n.max(1)))
        .zip(&target.mean)
        .for_each(|((row, plane), &mean)| {
            for (value, &i) in row.iter_mut().zip(rows) {
                *value = plane[i] - mean;
            }
        });
    let mut squares = vec![0.0f32; r];
    for row in centred.chunks_exact(r.max(1)) {
        for (sum, value) in squares.iter_mut().zip(row) {
            *sum += value * value;
        }
    }
    let norms = squares.into_iter().map(f32::sqrt).collect();
    (centred, norms)
}

/// One rotation group's matches: the centred render columns and their norms, and per row the
/// matched style column and its cosine.
struct Matched<'a> {
    centred: &'a [f32],
    norms: &'a [f32],
    indices: &'a [u32],
    cosines: &'a [f32],
}

impl Matched<'_> {
    /// Adds −w_q/R · ∂cos/∂F̃_q = −w_q/R · (ŝ − cos · F̃_q/|F̃_q|) / |F̃_q| at each row's render
    /// column of `gradient`, the match held fixed; channels in parallel, so that each reads
    /// one row of the style's columns.
    fn add_gradient(
        &self,
        target: &LayerTarget,
        rows: &[usize],
        weight: impl Fn(usize) -> f32,
        gradient: &mut FeatureMap,
    ) {
        let (n, r) = (gradient.pixels(), rows.len());
        let factors: Vec<(f32, f32)> = (0..r)
            .map(|q| {
                let norm = self.norms[q];
                let scale = -weight(q) / r as f32 / norm.max(COSINE_EPS);
                let along = if norm > COSINE_EPS {
                    self.cosines[q] / norm
                } else {
                    0.0
                };
                (scale, along)
            })
            .collect();
        gradient
            .data
            .par_chunks_mut(n.max(1))
            .zip(target.normalised.par_chunks(target.columns.max(1)))
            .zip(self.centred.par_chunks(r.max(1)))
            .for_each(|((plane, style), centred)| {
                for (q, &i) in rows.iter().enumerate() {
                    let (scale, along) = factors[q];
                    let s = style[self.indices[q] as usize];
                    plane[i] += scale * (s - along * centred[q]);
                }
            });
    }
}

/// The Gram loss of one layer: Σ (G(F) − G(S))² / C² with G(F) = F W Fᵀ / Σ w, W = diag(w)
/// the pixels' `weights` on the layer's grid (all 1 without: F Fᵀ / N), and its gradient
/// 4 (G(F) − G(S)) F W / (C² Σ w).
pub fn gram_layer(
    target: &LayerTarget,
    features: &FeatureMap,
    weights: Option<&[f32]>,
) -> LayerLoss {
    let (c, n) = (features.channels, features.pixels());
    assert_eq!(
        c, target.channels,
        "channels of the render and the style differ"
    );
    let weighted = weights.map(|w| {
        assert_eq!(w.len(), n, "one weight per pixel");
        let mut data = features.data.clone();
        data.par_chunks_mut(n.max(1))
            .for_each(|row| row.iter_mut().zip(w).for_each(|(v, w)| *v *= w));
        data
    });
    let total = gram_weight_total(weights, n);
    // Row-major C×N is column-major N×C: G = (N×C F W)ᵀ (N×C F).
    let f = MatRef::from_column_major_slice(&features.data, n, c);
    let fw = MatRef::from_column_major_slice(weighted.as_deref().unwrap_or(&features.data), n, c);
    let mut gram = vec![0.0f32; c * c];
    faer::linalg::matmul::matmul(
        MatMut::from_column_major_slice_mut(&mut gram, c, c),
        Accum::Replace,
        fw.transpose(),
        f,
        1.0 / total,
        Par::rayon(0),
    );
    let (difference, loss) = gram_difference(&gram, &target.gram);
    let mut gradient = FeatureMap::zeros(c, features.height, features.width);
    // ∂/∂F (row-major C×N) = k D F W: as column-major N×C, (F W)ᵀ-view · Dᵀ (D is symmetric).
    faer::linalg::matmul::matmul(
        MatMut::from_column_major_slice_mut(&mut gradient.data, n, c),
        Accum::Replace,
        fw,
        MatRef::from_column_major_slice(&difference, c, c),
        4.0 / ((c * c) as f32 * total),
        Par::rayon(0),
    );
    LayerLoss {
        loss,
        gradient,
        indices: Vec::new(),
        cosines: Vec::new(),
    }
}

/// One layer's loss of either kind, on the columns chosen by the target's subsampling.
pub fn layer_loss(
    target: &StyleTarget,
    position: usize,
    features: &FeatureMap,
    weights: Option<&PixelWeights>,
    seed: u64,
) -> LayerLoss {
    let layer = &target.layers[position];
    match target.kind {
        LossKind::Gram => gram_layer(
            layer,
            features,
            gram_pixel_weights(weights, layer.layer).as_deref(),
        ),
        LossKind::NeuralNeighbour => {
            let rows = render_columns(features.pixels(), target.subsample, layer.layer, seed);
            let weights = weights.map(|w| w.at_layer(layer.layer));
            neural_neighbour_layer(layer, features, weights.as_ref(), &rows)
        }
    }
}

/// The style target of `kind` at `layers` from RGB [0, 1] style images (CHW), each in its
/// rotation group: VGG16 runs once per image.
pub fn style_target(
    net: &CpuVgg,
    kind: LossKind,
    layers: &[usize],
    images: &[FeatureMap],
    groups: &[usize],
    subsample: Subsample,
) -> StyleTarget {
    let names: Vec<&str> = layers.iter().map(|&l| crate::vgg::LAYERS[l]).collect();
    let features: Vec<Vec<FeatureMap>> = images
        .iter()
        .map(|image| net.forward(image, &names))
        .collect();
    StyleTarget::new(kind, layers, &features, groups, subsample)
}

/// L_s(I) = mean over Λ of the layers' losses, and ∂L_s/∂I w.r.t. the RGB [0, 1] render I
/// (CHW), through VGG16. `seed` varies the render subsampling between calls.
pub fn style_loss(
    net: &CpuVgg,
    target: &StyleTarget,
    rgb: &FeatureMap,
    pixel_weights: Option<&PixelWeights>,
    seed: u64,
) -> (LossValue, FeatureMap) {
    let tape = net.forward_with_tape(rgb, target.deepest());
    let (value, grads) = layer_losses(target, &tape, pixel_weights, seed);
    (value, net.backward(&tape, &grads))
}

/// L_s(I) alone: [`style_loss`] without VGG16's backward pass.
pub fn style_value(
    net: &CpuVgg,
    target: &StyleTarget,
    rgb: &FeatureMap,
    pixel_weights: Option<&PixelWeights>,
    seed: u64,
) -> LossValue {
    let tape = net.forward_with_tape(rgb, target.deepest());
    layer_losses(target, &tape, pixel_weights, seed).0
}

/// Every layer's loss from VGG16's forward `tape`, and its gradient w.r.t. that layer's
/// features (of the mean over Λ).
fn layer_losses(
    target: &StyleTarget,
    tape: &vgg::Tape,
    pixel_weights: Option<&PixelWeights>,
    seed: u64,
) -> (LossValue, Vec<(usize, FeatureMap)>) {
    let layers = target.layers.len() as f32;
    let mut value = LossValue::default();
    let mut grads = Vec::with_capacity(target.layers.len());
    for (position, layer) in target.layers.iter().enumerate() {
        let mut loss = layer_loss(
            target,
            position,
            tape.output(layer.layer),
            pixel_weights,
            seed,
        );
        loss.gradient.data.iter_mut().for_each(|g| *g /= layers);
        value.per_layer.push(loss.loss);
        value.indices.push(loss.indices);
        value.cosines.push(loss.cosines);
        grads.push((layer.layer, loss.gradient));
    }
    (value.averaged(), grads)
}

/// The style losses on the CPU.
pub struct CpuStyle {
    net: CpuVgg,
}

impl CpuStyle {
    pub fn new(weights: &VggWeights) -> Self {
        Self {
            net: CpuVgg::new(weights),
        }
    }
}

impl StyleBackend for CpuStyle {
    type Target = StyleTarget;

    fn target(
        &self,
        kind: LossKind,
        layers: &[usize],
        images: &[FeatureMap],
        groups: &[usize],
        subsample: Subsample,
    ) -> Result<StyleTarget, GpuError> {
        check_style_inputs(layers, images, groups)?;
        Ok(style_target(
            &self.net, kind, layers, images, groups, subsample,
        ))
    }

    fn loss(
        &self,
        target: &StyleTarget,
        rgb: &FeatureMap,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<(LossValue, FeatureMap), GpuError> {
        target.check_render(rgb, pixel_weights)?;
        Ok(style_loss(&self.net, target, rgb, pixel_weights, seed))
    }

    fn loss_value(
        &self,
        target: &StyleTarget,
        rgb: &FeatureMap,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<LossValue, GpuError> {
        target.check_render(rgb, pixel_weights)?;
        Ok(style_value(&self.net, target, rgb, pixel_weights, seed))
    }

    fn describe(&self) -> String {
        format!("CPU ({} threads)", rayon::current_num_threads())
    }
}

#[cfg(test)]
mod tests {
    use super::{first_maximum, first_maximum_in_lanes};
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// The scan the lanes replace: the first j with a value above all before it.
    fn scanned(values: &[f32]) -> (usize, f32) {
        values
            .iter()
            .enumerate()
            .fold((0, f32::NEG_INFINITY), |(bj, bv), (j, &v)| {
                if v > bv { (j, v) } else { (bj, bv) }
            })
    }

    #[test]
    fn the_lanes_find_the_first_maximum_with_ties_nans_and_tails() {
        let mut rng = Pcg64::seed_from_u64(11);
        for len in [0, 1, 7, 8, 9, 31, 64, 100] {
            for _ in 0..50 {
                // Few distinct values, so that ties are common; some NaN and −∞.
                let values: Vec<f32> = (0..len)
                    .map(|_| match rng.random_range(0..10) {
                        0 => f32::NAN,
                        1 => f32::NEG_INFINITY,
                        k => k as f32,
                    })
                    .collect();
                let expected = scanned(&values);
                for found in [first_maximum(&values), first_maximum_in_lanes(&values)] {
                    assert_eq!(expected.0, found.0, "{values:?}");
                    assert_eq!(expected.1.to_bits(), found.1.to_bits(), "{values:?}");
                }
            }
        }
        assert_eq!(first_maximum(&[f32::NAN; 12]), (0, f32::NEG_INFINITY));
    }
}
