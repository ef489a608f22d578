//! VGG16 forward on the CPU: preprocessing, 3×3 convolution + ReLU as a GEMM (im2col, faer's
//! matrix product), and 2×2 max-pooling (floor), up to any requested ReLU output.

use faer::{Accum, MatMut, MatRef, Par};

use crate::vgg::{BGR_MEAN, CONVOLUTIONS, FeatureMap, LAYERS, VggWeights, pool_after};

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

/// Calls `visit(row, column, source)` for every in-bounds tap of the zero-padded 3×3
/// neighbourhoods of a `channels`×`h`×`w` map: row (c·9 + 3i + j) and column (y·w + x) of the
/// im2col matrix read pixel `source` = (c, y + i − 1, x + j − 1).
fn for_each_tap(channels: usize, h: usize, w: usize, mut visit: impl FnMut(usize, usize, usize)) {
    let n = h * w;
    for c in 0..channels {
        for i in 0..3 {
            for j in 0..3 {
                let row = c * 9 + 3 * i + j;
                for y in 0..h {
                    let sy = y as isize + i as isize - 1;
                    if sy < 0 || sy >= h as isize {
                        continue;
                    }
                    for x in 0..w {
                        let sx = x as isize + j as isize - 1;
                        if sx >= 0 && sx < w as isize {
                            visit(row, y * w + x, c * n + sy as usize * w + sx as usize);
                        }
                    }
                }
            }
        }
    }
}

/// The im2col matrix (row-major, 9C × HW) of a map: see [`for_each_tap`].
fn im2col(x: &FeatureMap) -> Vec<f32> {
    let n = x.pixels();
    let mut columns = vec![0.0f32; x.channels * 9 * n];
    for_each_tap(x.channels, x.height, x.width, |row, column, source| {
        columns[row * n + column] = x.data[source]
    });
    columns
}

/// y = max(W ∗ x + b, 0): 3×3 cross-correlation with zero padding 1, as the product of the
/// O × 9C weight matrix with the 9C × HW im2col matrix.
pub fn conv3x3_relu(
    x: &FeatureMap,
    weight: &[f32],
    bias: &[f32],
    out_channels: usize,
) -> FeatureMap {
    let k = x.channels * 9;
    let n = x.pixels();
    let columns = im2col(x);
    let mut out = FeatureMap::zeros(out_channels, x.height, x.width);
    // Row-major O×K times row-major K×N into row-major O×N, as faer column-major views of the
    // transposes: outᵀ (N×O) = colsᵀ (N×K) · Wᵀ (K×O).
    let lhs = MatRef::from_column_major_slice(&columns, n, k);
    let rhs = MatRef::from_column_major_slice(weight, k, out_channels);
    let dst = MatMut::from_column_major_slice_mut(&mut out.data, n, out_channels);
    faer::linalg::matmul::matmul(dst, Accum::Replace, lhs, rhs, 1.0, Par::rayon(0));
    for (o, plane) in out.data.chunks_exact_mut(n).enumerate() {
        for v in plane {
            *v = (*v + bias[o]).max(0.0);
        }
    }
    out
}

/// 2×2 max-pooling with stride 2 (floor: an odd last row or column is dropped).
pub fn max_pool(x: &FeatureMap) -> FeatureMap {
    let (h, w) = (x.height / 2, x.width / 2);
    let mut out = FeatureMap::zeros(x.channels, h, w);
    for c in 0..x.channels {
        let plane = &x.data[c * x.pixels()..(c + 1) * x.pixels()];
        for y in 0..h {
            for xx in 0..w {
                let at = |dy: usize, dx: usize| plane[(2 * y + dy) * x.width + 2 * xx + dx];
                out.data[c * h * w + y * w + xx] =
                    at(0, 0).max(at(0, 1)).max(at(1, 0)).max(at(1, 1));
            }
        }
    }
    out
}

/// Runs the network on an RGB [0, 1] image up to the deepest of `layers` (names from
/// [`LAYERS`]) and returns those ReLU outputs in the order asked.
pub fn forward(weights: &VggWeights, rgb: &FeatureMap, layers: &[&str]) -> Vec<FeatureMap> {
    let deepest = layers
        .iter()
        .map(|l| {
            LAYERS
                .iter()
                .position(|n| n == l)
                .unwrap_or_else(|| panic!("unknown VGG layer {l}"))
        })
        .max()
        .unwrap_or(0);
    let wanted = |index: usize| layers.contains(&LAYERS[index]);
    let mut x = preprocess(rgb);
    let mut outputs: Vec<Option<FeatureMap>> = vec![None; LAYERS.len()];
    for (index, conv) in weights.convolutions.iter().enumerate().take(deepest + 1) {
        debug_assert_eq!(conv.in_channels, CONVOLUTIONS[index].1);
        let y = conv3x3_relu(&x, &conv.weight, &conv.bias, conv.out_channels);
        x = match (pool_after(index), wanted(index)) {
            (true, true) => max_pool(outputs[index].insert(y)),
            (true, false) => max_pool(&y),
            (false, true) => outputs[index].insert(y).clone(),
            (false, false) => y,
        };
    }
    layers
        .iter()
        .map(|l| {
            outputs[LAYERS.iter().position(|n| n == l).expect("checked")]
                .clone()
                .expect("computed")
        })
        .collect()
}

/// What the forward pass keeps for the backward pass: each convolution's input and ReLU output.
#[derive(Clone, Debug)]
pub struct Tape {
    inputs: Vec<FeatureMap>,
    outputs: Vec<FeatureMap>,
}

impl Tape {
    /// The ReLU output of layer `index` (position in [`LAYERS`]).
    pub fn output(&self, index: usize) -> &FeatureMap {
        &self.outputs[index]
    }
}

/// The forward pass up to layer `deepest` (position in [`LAYERS`]), keeping what the backward
/// pass needs.
pub fn forward_with_tape(weights: &VggWeights, rgb: &FeatureMap, deepest: usize) -> Tape {
    let mut tape = Tape {
        inputs: Vec::new(),
        outputs: Vec::new(),
    };
    let mut x = preprocess(rgb);
    for (index, conv) in weights.convolutions.iter().enumerate().take(deepest + 1) {
        let y = conv3x3_relu(&x, &conv.weight, &conv.bias, conv.out_channels);
        let next = if pool_after(index) {
            max_pool(&y)
        } else {
            y.clone()
        };
        tape.inputs.push(std::mem::replace(&mut x, next));
        tape.outputs.push(y);
    }
    tape
}

/// Adds the 3×3 neighbourhood columns back into their pixels (the adjoint of [`im2col`]).
fn col2im(columns: &[f32], channels: usize, h: usize, w: usize) -> FeatureMap {
    let n = h * w;
    let mut out = FeatureMap::zeros(channels, h, w);
    for_each_tap(channels, h, w, |row, column, target| {
        out.data[target] += columns[row * n + column]
    });
    out
}

/// Backward of [`conv3x3_relu`] w.r.t. its input: ∂f/∂x = col2im(Wᵀ (∂f/∂y ⊙ [y > 0])).
pub fn conv3x3_relu_input_vjp(
    y: &FeatureMap,
    grad_y: &FeatureMap,
    weight: &[f32],
    in_channels: usize,
) -> FeatureMap {
    let n = y.pixels();
    let k = in_channels * 9;
    let masked: Vec<f32> = grad_y
        .data
        .iter()
        .zip(&y.data)
        .map(|(g, v)| if *v > 0.0 { *g } else { 0.0 })
        .collect();
    let mut columns = vec![0.0f32; k * n];
    // Row-major K×N = (g_zᵀ (N×O) · W (O×K)) in column-major views.
    let lhs = MatRef::from_column_major_slice(&masked, n, y.channels);
    let rhs = MatRef::from_column_major_slice(weight, k, y.channels).transpose();
    let dst = MatMut::from_column_major_slice_mut(&mut columns, n, k);
    faer::linalg::matmul::matmul(dst, Accum::Replace, lhs, rhs, 1.0, Par::rayon(0));
    col2im(&columns, in_channels, y.height, y.width)
}

/// Backward of [`max_pool`]: each window's gradient goes to its maximum (the first of equal
/// maxima in reading order).
pub fn max_pool_vjp(x: &FeatureMap, grad: &FeatureMap) -> FeatureMap {
    let mut out = FeatureMap::zeros(x.channels, x.height, x.width);
    let (h, w) = (grad.height, grad.width);
    for c in 0..x.channels {
        let base = c * x.pixels();
        for y in 0..h {
            for xx in 0..w {
                let candidates = [(0, 0), (0, 1), (1, 0), (1, 1)]
                    .map(|(dy, dx)| base + (2 * y + dy) * x.width + 2 * xx + dx);
                let best = candidates.iter().copied().fold(candidates[0], |b, i| {
                    if x.data[i] > x.data[b] { i } else { b }
                });
                out.data[best] += grad.data[c * h * w + y * w + xx];
            }
        }
    }
    out
}

/// The gradient w.r.t. the RGB [0, 1] input of Σ_l ⟨grads_l, relu_l⟩, given ∂f/∂relu for some
/// layers (`(position in LAYERS, gradient)`), through ReLU masks, transposed convolutions,
/// max-pool routing and the preprocessing (× 255, BGR → RGB). Weights are frozen.
pub fn backward(weights: &VggWeights, tape: &Tape, grads: &[(usize, FeatureMap)]) -> FeatureMap {
    let deepest = tape.outputs.len() - 1;
    let mut grad_y: Option<FeatureMap> = None;
    let mut grad_x = FeatureMap::zeros(0, 0, 0);
    for index in (0..=deepest).rev() {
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
        let conv = &weights.convolutions[index];
        grad_x = conv3x3_relu_input_vjp(y, &g, &conv.weight, conv.in_channels);
        if index > 0 {
            grad_y = Some(if pool_after(index - 1) {
                max_pool_vjp(&tape.outputs[index - 1], &grad_x)
            } else {
                grad_x.clone()
            });
        }
    }
    let n = grad_x.pixels();
    let mut rgb = FeatureMap::zeros(3, grad_x.height, grad_x.width);
    for c in 0..3 {
        for (o, g) in rgb.data[c * n..(c + 1) * n]
            .iter_mut()
            .zip(&grad_x.data[(2 - c) * n..(3 - c) * n])
        {
            *o = 255.0 * g;
        }
    }
    rgb
}
