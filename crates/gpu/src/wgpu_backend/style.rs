//! The style losses on the GPU: VGG16 ([`GpuVgg`]), the nearest-neighbour search as a tiled
//! product with a row argmax and the Gram matrices as tiled products (`shaders/matmul.wgsl`),
//! and the neural-neighbour gradient (`shaders/style.wgsl`). Only per-row search results and
//! C × C Gram matrices come back to the CPU, where the loss values are summed in f64.

use std::sync::Arc;

use super::bindings::elementwise::{FIRST, PARAMS, RESULT, SECOND, THIRD};
use super::bindings::matmul::{A, B, BEST_INDEX, OUT, PRODUCT};
use super::buffers::{
    Kernel, fetch, fetch_floats, float_words, linear_groups, output, storage, uniform,
};
use super::shaders::{MATMUL, STYLE};
use super::uniforms::{ProductUniform, StyleUniform};
use super::vgg::{GpuMap, GpuTape, GpuVgg};
use crate::context::{GpuContext, GpuError};
use crate::style::{
    LossKind, LossValue, PixelWeights, StyleBackend, StyleTarget, Subsample, check_style_inputs,
    gram_difference, gram_pixel_weights, gram_weight_total, neighbour_loss, render_columns,
};
use crate::vgg::{FeatureMap, VggWeights};

/// The style target with each layer's normalised style columns and mean on the device.
pub struct GpuTarget {
    pub target: StyleTarget,
    normalised: Vec<wgpu::Buffer>,
    means: Vec<wgpu::Buffer>,
}

/// The style losses on one wgpu device.
pub struct GpuStyle {
    pub context: Arc<GpuContext>,
    vgg: GpuVgg,
    matmul: Kernel,
    row_argmax: Kernel,
    centre: Kernel,
    norms: Kernel,
    nn_gradient: Kernel,
    weigh_columns: Kernel,
}

/// One layer's neural-neighbour loss, its matches and its gradient buffer (C × N).
struct GpuLayerLoss {
    loss: f64,
    indices: Vec<Vec<u32>>,
    cosines: Vec<Vec<f32>>,
    gradient: wgpu::Buffer,
}

/// out = α A B with A (m × k) and B (k × n) read through strides (see `matmul.wgsl`).
struct Product<'a> {
    m: usize,
    n: usize,
    k: usize,
    a: (&'a wgpu::Buffer, usize, usize),
    b: (&'a wgpu::Buffer, usize, usize),
    alpha: f32,
}

impl Product<'_> {
    /// The uniform block of `matmul.wgsl` for this product, searching `columns` and writing
    /// rows `out_row` apart.
    fn uniform(&self, columns: (usize, usize), out_row: usize) -> ProductUniform {
        ProductUniform {
            m: self.m as u32,
            n: self.n as u32,
            k: self.k as u32,
            a_row: self.a.1 as u32,
            a_col: self.a.2 as u32,
            b_row: self.b.1 as u32,
            b_col: self.b.2 as u32,
            alpha: self.alpha,
            column_start: columns.0 as u32,
            column_end: columns.1 as u32,
            out_row: out_row as u32,
            _pad: 0,
        }
    }
}

/// One layer's evaluated render columns on the device: `rows` (of the N render columns), F̃
/// centred by the style's mean (C × R) and |F̃| per row.
struct CentredColumns {
    rows: Vec<usize>,
    rows_buffer: wgpu::Buffer,
    centred: wgpu::Buffer,
    norms: wgpu::Buffer,
}

/// The nearest-neighbour search's results, read back: per rotation group k and row q, the
/// dot product F̃_q · ŝ of the best style column and that column; and |F̃_q|.
struct Matches {
    dots: Vec<Vec<f32>>,
    indices: Vec<Vec<u32>>,
    norms: Vec<f32>,
}

impl GpuStyle {
    /// Every layer's loss from VGG16's forward `tape`, and its gradient w.r.t. that layer's
    /// features (of the mean over Λ), on the device.
    fn layer_losses(
        &self,
        target: &GpuTarget,
        tape: &GpuTape,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<(LossValue, Vec<(usize, wgpu::Buffer)>), GpuError> {
        let layers = target.target.layers.len();
        let mut value = LossValue::default();
        let mut grads = Vec::with_capacity(layers);
        for (position, layer) in target.target.layers.iter().enumerate() {
            let features = tape.output(layer.layer);
            let (loss, gradient) = match target.target.kind {
                LossKind::NeuralNeighbour => {
                    let layer_loss = self.neural_neighbour_layer(
                        target,
                        position,
                        features,
                        pixel_weights,
                        seed,
                        layers,
                    )?;
                    value.indices.push(layer_loss.indices);
                    value.cosines.push(layer_loss.cosines);
                    (layer_loss.loss, layer_loss.gradient)
                }
                LossKind::Gram => {
                    value.indices.push(Vec::new());
                    value.cosines.push(Vec::new());
                    self.gram_layer(target, position, features, pixel_weights, layers)?
                }
            };
            value.per_layer.push(loss);
            grads.push((layer.layer, gradient));
        }
        Ok((value.averaged(), grads))
    }

    /// Compiles the kernels on `context`'s device and uploads `weights`.
    pub fn new(context: Arc<GpuContext>, weights: &VggWeights) -> Result<Self, GpuError> {
        let vgg = GpuVgg::new(&context, weights)?;
        let kernel = |source: &str, entry: &str| Kernel::new(&context, entry, &[source], entry);
        Ok(Self {
            matmul: kernel(MATMUL, "matmul"),
            row_argmax: kernel(MATMUL, "row_argmax"),
            centre: kernel(STYLE, "centre"),
            norms: kernel(STYLE, "norms"),
            nn_gradient: kernel(STYLE, "nn_gradient"),
            weigh_columns: kernel(STYLE, "weigh_columns"),
            vgg,
            context,
        })
    }

    /// Records out (m × n, row-major) = α A B.
    fn record_matmul(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        p: &Product,
        out: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let uniform = uniform(&self.context, "product", &p.uniform((0, 0), p.n));
        let groups = [p.n.div_ceil(64) as u32, p.m.div_ceil(64) as u32, 1];
        self.matmul.dispatch(
            &self.context,
            encoder,
            &[(PRODUCT, &uniform), (A, p.a.0), (B, p.b.0), (OUT, out)],
            groups,
        )
    }

    /// Records, per row of A B, the largest entry among `columns` and its column.
    fn record_argmax(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        p: &Product,
        columns: (usize, usize),
        best: &wgpu::Buffer,
        best_index: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let uniform = uniform(&self.context, "product", &p.uniform(columns, 1));
        let groups = [p.m.div_ceil(64) as u32, 1, 1];
        self.row_argmax.dispatch(
            &self.context,
            encoder,
            &[
                (PRODUCT, &uniform),
                (A, p.a.0),
                (B, p.b.0),
                (OUT, best),
                (BEST_INDEX, best_index),
            ],
            groups,
        )
    }

    /// The cosine nearest-neighbour search alone (for benchmarks and tests): for each column of
    /// `queries` (`channels × n`, row-major), the column of `normalised` (`channels × m`) with the
    /// largest dot product, and that product.
    pub fn nearest_neighbours(
        &self,
        queries: &[f32],
        n: usize,
        normalised: &[f32],
        m: usize,
    ) -> Result<(Vec<u32>, Vec<f32>), GpuError> {
        let context = &*self.context;
        let channels = queries.len() / n.max(1);
        let a = storage(context, "queries", &float_words(queries))?;
        let b = storage(context, "normalised", &float_words(normalised))?;
        let best = output(context, "best", n)?;
        let best_index = output(context, "best index", n)?;
        let product = Product {
            m: n,
            n: m,
            k: channels,
            a: (&a, 1, n),
            b: (&b, m, 1),
            alpha: 1.0,
        };
        let mut encoder = self.encoder();
        self.record_argmax(&mut encoder, &product, (0, m), &best, &best_index)?;
        context.queue.submit([encoder.finish()]);
        let dots = fetch_floats(context, self.encoder(), &best, n)?;
        Ok((fetch(context, self.encoder(), &best_index, n)?, dots))
    }

    fn encoder(&self) -> wgpu::CommandEncoder {
        self.context
            .device
            .create_command_encoder(&Default::default())
    }

    /// One layer's neural-neighbour loss (Eq. 2) and its gradient: the render's columns are
    /// centred and normalised, matched to the style's by a tiled product with a row argmax
    /// per rotation group, and the gradient is taken with the matches held fixed.
    fn neural_neighbour_layer(
        &self,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        weights: Option<&PixelWeights>,
        seed: u64,
        layers: usize,
    ) -> Result<GpuLayerLoss, GpuError> {
        let layer = &target.target.layers[position];
        let n = features.pixels();
        let rows = render_columns(n, target.target.subsample, layer.layer, seed);
        let mut encoder = self.encoder();
        let columns = self.record_centring(&mut encoder, target, position, features, rows)?;
        let matches = self.search(encoder, target, position, features, &columns)?;
        let weights = weights.map(|w| w.at_layer(layer.layer));
        let weight = |k: usize, q: usize| {
            weights
                .as_ref()
                .map_or(1.0, |w| w.data[k * n + columns.rows[q]])
        };
        let (loss, cosines) = neighbour_loss(&matches.dots, &matches.norms, weight);
        let scale = 1.0 / (columns.rows.len() as f32 * layers as f32);
        let gradient = self.nn_gradient(
            target, position, features, &columns, &matches, weight, scale,
        )?;
        Ok(GpuLayerLoss {
            loss,
            indices: matches.indices,
            cosines,
            gradient,
        })
    }

    /// The uniform block of `style.wgsl` for `features` against layer `position`'s style
    /// columns, over `rows` render columns dispatched `groups_x` workgroups wide.
    fn style_uniform(
        &self,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        rows: usize,
        groups_x: u32,
        scale: f32,
    ) -> wgpu::Buffer {
        let layer = &target.target.layers[position];
        let params = StyleUniform {
            channels: features.channels as u32,
            rows: rows as u32,
            columns: features.pixels() as u32,
            style_columns: layer.columns as u32,
            groups: layer.groups.len() as u32,
            groups_x,
            scale,
            _pad: 0,
        };
        uniform(&self.context, "style params", &params)
    }

    /// Records F̃ = F[:, rows] − μ (μ the style's mean) and |F̃| per row.
    fn record_centring(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        rows: Vec<usize>,
    ) -> Result<CentredColumns, GpuError> {
        let context = &*self.context;
        let (c, r) = (features.channels, rows.len());
        let row_words: Vec<u32> = rows.iter().map(|&i| i as u32).collect();
        let columns = CentredColumns {
            rows_buffer: storage(context, "nn rows", &row_words)?,
            centred: output(context, "nn centred", c * r)?,
            norms: output(context, "nn norms", r)?,
            rows,
        };
        let (groups, groups_x) = linear_groups(c * r);
        let uniform = self.style_uniform(target, position, features, r, groups_x, 0.0);
        let bindings = [
            (PARAMS, &uniform),
            (FIRST, &features.buffer),
            (SECOND, &target.means[position]),
            (THIRD, &columns.rows_buffer),
            (RESULT, &columns.centred),
        ];
        self.centre.dispatch(context, encoder, &bindings, groups)?;
        let (groups, groups_x) = linear_groups(r);
        let uniform = self.style_uniform(target, position, features, r, groups_x, 0.0);
        let bindings = [
            (PARAMS, &uniform),
            (FIRST, &columns.centred),
            (RESULT, &columns.norms),
        ];
        self.norms.dispatch(context, encoder, &bindings, groups)?;
        Ok(columns)
    }

    /// Records, per rotation group, the search of scores F̃ᵀ Ŝ (R × M) for each row's best
    /// style column, submits `encoder` and reads the matches back.
    fn search(
        &self,
        mut encoder: wgpu::CommandEncoder,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        columns: &CentredColumns,
    ) -> Result<Matches, GpuError> {
        let context = &*self.context;
        let layer = &target.target.layers[position];
        let (r, m) = (columns.rows.len(), layer.columns);
        // A[q, c] = F̃[c · R + q], B[c, j] = Ŝ[c · M + j].
        let product = Product {
            m: r,
            n: m,
            k: features.channels,
            a: (&columns.centred, 1, r),
            b: (&target.normalised[position], m, 1),
            alpha: 1.0,
        };
        let mut results = Vec::new();
        for range in &layer.groups {
            let best = output(context, "nn best", r)?;
            let best_index = output(context, "nn index", r)?;
            let range = (range.start, range.end);
            self.record_argmax(&mut encoder, &product, range, &best, &best_index)?;
            results.push((best, best_index));
        }
        context.queue.submit([encoder.finish()]);
        let mut matches = Matches {
            norms: fetch_floats(context, self.encoder(), &columns.norms, r)?,
            dots: Vec::new(),
            indices: Vec::new(),
        };
        for (best, best_index) in &results {
            matches
                .dots
                .push(fetch_floats(context, self.encoder(), best, r)?);
            matches
                .indices
                .push(fetch(context, self.encoder(), best_index, r)?);
        }
        Ok(matches)
    }

    /// ∂L/∂F (C × N) with the matches held fixed (`nn_gradient` in `style.wgsl`), each row's
    /// term weighted by `weight(group, row)` and the whole by `scale`.
    #[allow(clippy::too_many_arguments)]
    fn nn_gradient(
        &self,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        columns: &CentredColumns,
        matches: &Matches,
        weight: impl Fn(usize, usize) -> f32,
        scale: f32,
    ) -> Result<wgpu::Buffer, GpuError> {
        let context = &*self.context;
        let (c, r) = (features.channels, columns.rows.len());
        // The kernel's per-row words: rows, (j*, dot, w) per group, norms.
        let mut words: Vec<u32> = columns.rows.iter().map(|&i| i as u32).collect();
        for (k, (indices, dots)) in matches.indices.iter().zip(&matches.dots).enumerate() {
            for q in 0..r {
                words.extend([indices[q], dots[q].to_bits(), weight(k, q).to_bits()]);
            }
        }
        words.extend(matches.norms.iter().map(|v| v.to_bits()));
        let per_row = storage(context, "nn rows data", &words)?;
        let gradient = output(context, "nn gradient", c * features.pixels())?;
        let (groups, groups_x) = linear_groups(c * r);
        let uniform = self.style_uniform(target, position, features, r, groups_x, scale);
        let bindings = [
            (PARAMS, &uniform),
            (FIRST, &columns.centred),
            (SECOND, &target.normalised[position]),
            (THIRD, &per_row),
            (RESULT, &gradient),
        ];
        let mut encoder = self.encoder();
        self.nn_gradient
            .dispatch(context, &mut encoder, &bindings, groups)?;
        context.queue.submit([encoder.finish()]);
        Ok(gradient)
    }

    /// One layer's Gram loss and its gradient buffer (C × N): F W (the pixels' weights) and
    /// G = F W Fᵀ / Σ w on the device, the loss and D = G − G(S) on the CPU, then
    /// ∂L/∂F = 4 D F W / (C² Σ w) on the device.
    fn gram_layer(
        &self,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        weights: Option<&PixelWeights>,
        layers: usize,
    ) -> Result<(f64, wgpu::Buffer), GpuError> {
        let context = &*self.context;
        let layer = &target.target.layers[position];
        let (c, n) = (features.channels, features.pixels());
        let weights = gram_pixel_weights(weights, layer.layer);
        let total = gram_weight_total(weights.as_deref(), n);
        let mut encoder = self.encoder();
        let weighted = weights
            .map(|w| self.record_weighing(&mut encoder, target, position, features, &w))
            .transpose()?;
        let fw = weighted.as_ref().unwrap_or(&features.buffer);
        let gram = output(context, "gram", c * c)?;
        self.record_matmul(
            &mut encoder,
            &Product {
                m: c,
                n: c,
                k: n,
                a: (fw, n, 1),
                b: (&features.buffer, 1, n),
                alpha: 1.0 / total,
            },
            &gram,
        )?;
        let gram = fetch_floats(context, encoder, &gram, c * c)?;
        let (difference, loss) = gram_difference(&gram, &layer.gram);
        let difference = storage(context, "gram difference", &float_words(&difference))?;
        let gradient = output(context, "gram gradient", c * n)?;
        let mut encoder = self.encoder();
        self.record_matmul(
            &mut encoder,
            &Product {
                m: c,
                n,
                k: c,
                a: (&difference, c, 1),
                b: (fw, n, 1),
                alpha: 4.0 / ((c * c) as f32 * total * layers as f32),
            },
            &gradient,
        )?;
        context.queue.submit([encoder.finish()]);
        Ok((loss, gradient))
    }

    /// Records F W: `features` with each column scaled by its pixel's weight in `weights`.
    fn record_weighing(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &GpuTarget,
        position: usize,
        features: &GpuMap,
        weights: &[f32],
    ) -> Result<wgpu::Buffer, GpuError> {
        let context = &*self.context;
        let (c, n) = (features.channels, features.pixels());
        let weights = storage(context, "gram pixel weights", &float_words(weights))?;
        let weighted = output(context, "weighted features", c * n)?;
        let (groups, groups_x) = linear_groups(c * n);
        let uniform = self.style_uniform(target, position, features, 0, groups_x, 0.0);
        self.weigh_columns.dispatch(
            context,
            encoder,
            &[
                (PARAMS, &uniform),
                (FIRST, &features.buffer),
                (SECOND, &weights),
                (RESULT, &weighted),
            ],
            groups,
        )?;
        Ok(weighted)
    }
}

impl StyleBackend for GpuStyle {
    type Target = GpuTarget;

    fn target(
        &self,
        kind: LossKind,
        layers: &[usize],
        images: &[FeatureMap],
        groups: &[usize],
        subsample: Subsample,
    ) -> Result<GpuTarget, GpuError> {
        check_style_inputs(layers, images, groups)?;
        let features = images
            .iter()
            .map(|image| self.vgg.features(&self.context, image, layers))
            .collect::<Result<Vec<_>, GpuError>>()?;
        let target = StyleTarget::new(kind, layers, &features, groups, subsample);
        let upload =
            |values: &[f32], label: &str| storage(&self.context, label, &float_words(values));
        Ok(GpuTarget {
            normalised: target
                .layers
                .iter()
                .map(|l| upload(&l.normalised, "style normalised"))
                .collect::<Result<_, _>>()?,
            means: target
                .layers
                .iter()
                .map(|l| upload(&l.mean, "style mean"))
                .collect::<Result<_, _>>()?,
            target,
        })
    }

    fn loss(
        &self,
        target: &GpuTarget,
        rgb: &FeatureMap,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<(LossValue, FeatureMap), GpuError> {
        target.target.check_render(rgb, pixel_weights)?;
        let tape = self
            .vgg
            .forward(&self.context, rgb, target.target.deepest())?;
        let (value, grads) = self.layer_losses(target, &tape, pixel_weights, seed)?;
        let grads: Vec<(usize, &wgpu::Buffer)> = grads.iter().map(|(l, b)| (*l, b)).collect();
        Ok((value, self.vgg.backward(&self.context, &tape, &grads)?))
    }

    fn loss_value(
        &self,
        target: &GpuTarget,
        rgb: &FeatureMap,
        pixel_weights: Option<&PixelWeights>,
        seed: u64,
    ) -> Result<LossValue, GpuError> {
        target.target.check_render(rgb, pixel_weights)?;
        let tape = self
            .vgg
            .forward(&self.context, rgb, target.target.deepest())?;
        Ok(self.layer_losses(target, &tape, pixel_weights, seed)?.0)
    }

    fn describe(&self) -> String {
        self.context.describe()
    }
}
