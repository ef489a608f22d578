//! VGG16 on the CPU: preprocessing, 3×3 convolution + ReLU by Winograd F(4×4, 3×3) (36 faer
//! GEMMs per layer, [`super::winograd`]), 2×2 max-pooling (floor), up to any requested ReLU
//! output, and the input gradient, whose convolutions are Winograd convolutions too (with the
//! adjoint kernels, the ReLU mask fused into the input transform).

use rayon::prelude::*;

use super::winograd::{Epilogue, WinogradKernels, convolve};
use crate::vgg::{BGR_MEAN, FeatureMap, LAYERS, VggWeights, pool_after};

/// Caffe preprocessing of an RGB [0, 1] image (CHW): BGR order, × 255, minus the ImageNet mean.
pub fn preprocess(rgb: &FeatureMap) -> FeatureMap {
    assert_eq!(rgb.channels, 3, "an RGB image");
    let n = rgb.pixels();
    let mut out = FeatureMap::zeros(3, rgb.height, rgb.width);
    for (c, mean) in BGR_MEAN.iter().enumerate() {
        let source = &rgb.data[(2 - c) * n..(3 - c) * n];
        for (o, &v) in out.data[c * n..(c + 1) * n].iter_mut().zip(source) {
            *o = 255.0 * v - mean;
        }
    }
    out
}

/// 2×2 max-pooling with stride 2 (floor: an odd last row or column is dropped), channels in
/// parallel.
pub fn max_pool(x: &FeatureMap) -> FeatureMap {
    let (h, w) = (x.height / 2, x.width / 2);
    let mut out = FeatureMap::zeros(x.channels, h, w);
    out.data
        .par_chunks_mut(h * w)
        .zip(x.data.par_chunks(x.pixels()))
        .for_each(|(pooled, plane)| {
            for y in 0..h {
                for xx in 0..w {
                    let at = |dy: usize, dx: usize| plane[(2 * y + dy) * x.width + 2 * xx + dx];
                    pooled[y * w + xx] = at(0, 0).max(at(0, 1)).max(at(1, 0)).max(at(1, 1));
                }
            }
        });
    out
}

/// What the forward pass keeps for the backward pass: each convolution's ReLU output.
#[derive(Clone, Debug)]
pub struct Tape {
    outputs: Vec<FeatureMap>,
}

impl Tape {
    /// A tape of given ReLU outputs (network order from relu1_1, as [`CpuVgg::forward_with_tape`]
    /// keeps them), such as a reference implementation's, to run the backward pass alone.
    pub fn from_outputs(outputs: Vec<FeatureMap>) -> Self {
        Self { outputs }
    }

    /// The ReLU output of layer `index` (position in [`LAYERS`]).
    pub fn output(&self, index: usize) -> &FeatureMap {
        &self.outputs[index]
    }
}

/// One convolution, prepared: its kernels and their adjoints in the Winograd domain.
#[derive(Clone, Debug)]
struct PreparedConvolution {
    kernels: WinogradKernels,
    adjoint: WinogradKernels,
    bias: Vec<f32>,
}

/// VGG16 ready to run on the CPU: the weights transformed once, for the forward pass and for
/// the input gradient.
#[derive(Clone, Debug)]
pub struct CpuVgg {
    convolutions: Vec<PreparedConvolution>,
}

impl CpuVgg {
    pub fn new(weights: &VggWeights) -> Self {
        let convolutions = weights
            .convolutions
            .iter()
            .map(|conv| PreparedConvolution {
                kernels: WinogradKernels::new(&conv.weight, conv.in_channels, conv.out_channels),
                adjoint: WinogradKernels::adjoint(
                    &conv.weight,
                    conv.in_channels,
                    conv.out_channels,
                ),
                bias: conv.bias.clone(),
            })
            .collect();
        Self { convolutions }
    }

    /// y = max(W ∗ x + b, 0) for convolution `index`.
    fn conv_relu(&self, index: usize, x: &FeatureMap) -> FeatureMap {
        let conv = &self.convolutions[index];
        convolve(x, None, &conv.kernels, Epilogue::BiasRelu(&conv.bias))
    }

    /// Runs the network on an RGB [0, 1] image up to the deepest of `layers` (names from
    /// [`LAYERS`]) and returns those ReLU outputs in the order asked.
    pub fn forward(&self, rgb: &FeatureMap, layers: &[&str]) -> Vec<FeatureMap> {
        let positions: Vec<usize> = layers
            .iter()
            .map(|l| {
                LAYERS
                    .iter()
                    .position(|n| n == l)
                    .unwrap_or_else(|| panic!("unknown VGG layer {l}"))
            })
            .collect();
        let deepest = positions.iter().copied().max().unwrap_or(0);
        let mut x = preprocess(rgb);
        let mut outputs: Vec<Option<FeatureMap>> = vec![None; deepest + 1];
        for (index, slot) in outputs.iter_mut().enumerate() {
            let y = self.conv_relu(index, &x);
            let next = pool_after(index).then(|| max_pool(&y));
            if positions.contains(&index) {
                *slot = Some(y.clone());
            }
            x = next.unwrap_or(y);
        }
        positions
            .iter()
            .map(|&p| outputs[p].clone().expect("computed"))
            .collect()
    }

    /// The forward pass up to layer `deepest` (position in [`LAYERS`]), keeping what the
    /// backward pass needs.
    pub fn forward_with_tape(&self, rgb: &FeatureMap, deepest: usize) -> Tape {
        let mut outputs: Vec<FeatureMap> = Vec::with_capacity(deepest + 1);
        // The next convolution's input where it is not the previous ReLU output itself.
        let mut pooled = preprocess(rgb);
        for index in 0..=deepest {
            let input = match index.checked_sub(1) {
                Some(previous) if !pool_after(previous) => &outputs[previous],
                _ => &pooled,
            };
            let y = self.conv_relu(index, input);
            if pool_after(index) {
                pooled = max_pool(&y);
            }
            outputs.push(y);
        }
        Tape { outputs }
    }

    /// The gradient w.r.t. the RGB [0, 1] input of Σ_l ⟨grads_l, relu_l⟩, given ∂f/∂relu for
    /// some layers (`(position in LAYERS, gradient)`), through ReLU masks, the adjoint
    /// convolutions, max-pool routing and the preprocessing (× 255, BGR → RGB). Weights are
    /// frozen.
    pub fn backward(&self, tape: &Tape, grads: &[(usize, FeatureMap)]) -> FeatureMap {
        let mut grad_y: Option<FeatureMap> = None;
        for index in (0..tape.outputs.len()).rev() {
            let y = &tape.outputs[index];
            let mut g = grad_y
                .take()
                .unwrap_or_else(|| FeatureMap::zeros(y.channels, y.height, y.width));
            for (_, direct) in grads.iter().filter(|(l, _)| *l == index) {
                g.data
                    .iter_mut()
                    .zip(&direct.data)
                    .for_each(|(a, b)| *a += b);
            }
            let adjoint = &self.convolutions[index].adjoint;
            let grad_x = convolve(&g, Some(y), adjoint, Epilogue::Identity);
            if index == 0 {
                return preprocess_vjp(&grad_x);
            }
            grad_y = Some(if pool_after(index - 1) {
                max_pool_vjp(&tape.outputs[index - 1], &grad_x)
            } else {
                grad_x
            });
        }
        panic!("backward through an empty tape")
    }
}

/// Backward of [`preprocess`]: × 255 and BGR → RGB.
fn preprocess_vjp(grad: &FeatureMap) -> FeatureMap {
    let n = grad.pixels();
    let mut rgb = FeatureMap::zeros(3, grad.height, grad.width);
    for c in 0..3 {
        for (o, g) in rgb.data[c * n..(c + 1) * n]
            .iter_mut()
            .zip(&grad.data[(2 - c) * n..(3 - c) * n])
        {
            *o = 255.0 * g;
        }
    }
    rgb
}

/// Backward of [`max_pool`]: each window's gradient goes to its maximum (the first of equal
/// maxima in reading order), channels in parallel.
pub fn max_pool_vjp(x: &FeatureMap, grad: &FeatureMap) -> FeatureMap {
    let mut out = FeatureMap::zeros(x.channels, x.height, x.width);
    let (h, w) = (grad.height, grad.width);
    out.data
        .par_chunks_mut(x.pixels())
        .zip(x.data.par_chunks(x.pixels()))
        .zip(grad.data.par_chunks(h * w))
        .for_each(|((routed, plane), pooled)| {
            for y in 0..h {
                for xx in 0..w {
                    let candidates = [(0, 0), (0, 1), (1, 0), (1, 1)]
                        .map(|(dy, dx)| (2 * y + dy) * x.width + 2 * xx + dx);
                    let best = candidates.iter().copied().fold(candidates[0], |b, i| {
                        if plane[i] > plane[b] { i } else { b }
                    });
                    routed[best] += pooled[y * w + xx];
                }
            }
        });
    out
}
