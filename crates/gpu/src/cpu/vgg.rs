//! VGG16 on the CPU: preprocessing, 3×3 convolution + ReLU as nine shifted GEMMs over a padded
//! map (faer's matrix product, no im2col copy), 2×2 max-pooling (floor), up to any requested
//! ReLU output, and the input gradient.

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

/// A CHW map zero-padded by one pixel on every side, plus two spare zeros at the end, so that
/// each 3×3 tap is a strided view of it: tap t = 3i + j is the C × P matrix
/// X_t[c, p] = xpad[c, p + i(W + 2) + j] over the "wide" grid p = y(W + 2) + x (x < W + 2; the
/// two extra columns per row are discarded). A convolution is then 9 GEMMs with no im2col copy.
struct Padded {
    data: Vec<f32>,
    channels: usize,
    height: usize,
    width: usize,
}

impl Padded {
    fn zeros(channels: usize, height: usize, width: usize) -> Self {
        Self {
            data: vec![0.0; channels * (height + 2) * (width + 2) + 2],
            channels,
            height,
            width,
        }
    }

    fn of(x: &FeatureMap) -> Self {
        let mut padded = Self::zeros(x.channels, x.height, x.width);
        let (w, plane) = (x.width, padded.plane());
        for c in 0..x.channels {
            for y in 0..x.height {
                let source = &x.data[(c * x.height + y) * w..][..w];
                padded.data[c * plane + (y + 1) * (w + 2) + 1..][..w].copy_from_slice(source);
            }
        }
        padded
    }

    fn plane(&self) -> usize {
        (self.height + 2) * (self.width + 2)
    }

    /// Positions of the wide grid: H (W + 2).
    fn wide(&self) -> usize {
        self.height * (self.width + 2)
    }

    /// Where tap t's view starts.
    fn offset(&self, tap: usize) -> usize {
        tap / 3 * (self.width + 2) + tap % 3
    }

    /// Tap t as a column-major P × C matrix (X_tᵀ).
    fn tap(&self, tap: usize) -> MatRef<'_, f32> {
        MatRef::from_column_major_slice_with_stride(
            &self.data[self.offset(tap)..],
            self.wide(),
            self.channels,
            self.plane(),
        )
    }

    /// The interior, as a map.
    fn interior(&self) -> FeatureMap {
        let (h, w, plane) = (self.height, self.width, self.plane());
        let mut out = FeatureMap::zeros(self.channels, h, w);
        for c in 0..self.channels {
            for y in 0..h {
                out.data[(c * h + y) * w..][..w]
                    .copy_from_slice(&self.data[c * plane + (y + 1) * (w + 2) + 1..][..w]);
            }
        }
        out
    }
}

/// The weights (OIHW) regrouped per tap: `taps[t]` is the column-major C × O matrix
/// W_t[c, o] = w[o, c, t].
fn tap_weights(weight: &[f32], in_channels: usize, out_channels: usize) -> Vec<Vec<f32>> {
    (0..9)
        .map(|t| {
            let mut tap = vec![0.0; in_channels * out_channels];
            for o in 0..out_channels {
                for c in 0..in_channels {
                    tap[o * in_channels + c] = weight[(o * in_channels + c) * 9 + t];
                }
            }
            tap
        })
        .collect()
}

/// y = max(W ∗ x + b, 0): 3×3 cross-correlation with zero padding 1, as the sum over the nine
/// taps of X_tᵀ W_t (P × O, faer GEMMs accumulating in place) on the padded map's wide grid.
pub fn conv3x3_relu(
    x: &FeatureMap,
    weight: &[f32],
    bias: &[f32],
    out_channels: usize,
) -> FeatureMap {
    let padded = Padded::of(x);
    let taps = tap_weights(weight, x.channels, out_channels);
    let p = padded.wide();
    let mut wide = vec![0.0f32; p * out_channels];
    let mut dst = MatMut::from_column_major_slice_mut(&mut wide, p, out_channels);
    for (t, tap) in taps.iter().enumerate() {
        let w_t = MatRef::from_column_major_slice(tap, x.channels, out_channels);
        let accum = if t == 0 { Accum::Replace } else { Accum::Add };
        faer::linalg::matmul::matmul(dst.as_mut(), accum, padded.tap(t), w_t, 1.0, Par::rayon(0));
    }
    let (h, w) = (x.height, x.width);
    let mut out = FeatureMap::zeros(out_channels, h, w);
    for o in 0..out_channels {
        for y in 0..h {
            let row = &wide[o * p + y * (w + 2)..][..w];
            for (v, &z) in out.data[(o * h + y) * w..][..w].iter_mut().zip(row) {
                *v = (z + bias[o]).max(0.0);
            }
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

/// Backward of [`conv3x3_relu`] w.r.t. its input: with G the masked gradient ∂f/∂y ⊙ [y > 0]
/// on the wide grid, ∂f/∂xpad[:, p + offset_t] += W_t G[:, p] for each tap (the adjoint of the
/// forward's shifted views), then the interior.
pub fn conv3x3_relu_input_vjp(
    y: &FeatureMap,
    grad_y: &FeatureMap,
    weight: &[f32],
    in_channels: usize,
) -> FeatureMap {
    let (h, w, o) = (y.height, y.width, y.channels);
    let mut padded = Padded::zeros(in_channels, h, w);
    let p = padded.wide();
    let mut masked = vec![0.0f32; p * o];
    for ch in 0..o {
        for row in 0..h {
            let at = (ch * h + row) * w;
            for (m, (g, v)) in masked[ch * p + row * (w + 2)..][..w]
                .iter_mut()
                .zip(grad_y.data[at..at + w].iter().zip(&y.data[at..at + w]))
            {
                *m = if *v > 0.0 { *g } else { 0.0 };
            }
        }
    }
    let g = MatRef::from_column_major_slice(&masked, p, o);
    let taps = tap_weights(weight, in_channels, o);
    let plane = padded.plane();
    for (t, tap) in taps.iter().enumerate() {
        let offset = padded.offset(t);
        let w_t = MatRef::from_column_major_slice(tap, in_channels, o);
        let dst = MatMut::from_column_major_slice_with_stride_mut(
            &mut padded.data[offset..],
            p,
            in_channels,
            plane,
        );
        faer::linalg::matmul::matmul(dst, Accum::Add, g, w_t.transpose(), 1.0, Par::rayon(0));
    }
    padded.interior()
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
