//! VGG16 on the GPU (`shaders/vgg.wgsl`): the forward keeps every convolution's input and ReLU
//! output on the device; the backward runs ReLU masks, transposed convolutions (the forward's
//! tiled kernel with flipped, transposed weights) and max-pool routing back to the RGB input.

use super::bindings::elementwise::{FIRST, PARAMS, RESULT, SECOND, THIRD};
use super::buffers::{Kernel, fetch_floats, float_words, linear_groups, output, storage, uniform};
use super::shaders::VGG;
use super::uniforms::VggUniform;
use crate::context::{GpuContext, GpuError};
use crate::vgg::{FeatureMap, VggWeights, pool_after};

/// A CHW map in a device buffer (clones share the buffer).
#[derive(Clone)]
pub struct GpuMap {
    pub buffer: wgpu::Buffer,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
}

impl GpuMap {
    fn zeros(context: &GpuContext, label: &str, [c, h, w]: [usize; 3]) -> Result<Self, GpuError> {
        Ok(Self {
            buffer: output(context, label, c * h * w)?,
            channels: c,
            height: h,
            width: w,
        })
    }

    /// Pixels per channel.
    pub fn pixels(&self) -> usize {
        self.height * self.width
    }

    fn len(&self) -> usize {
        self.channels * self.pixels()
    }

    /// Reads the map back.
    pub fn download(&self, context: &GpuContext) -> Result<FeatureMap, GpuError> {
        let encoder = context.device.create_command_encoder(&Default::default());
        Ok(FeatureMap {
            channels: self.channels,
            height: self.height,
            width: self.width,
            data: fetch_floats(context, encoder, &self.buffer, self.len())?,
        })
    }

    /// The kernels' uniform block with this map's shape as the input's.
    fn shape_uniform(&self) -> VggUniform {
        VggUniform {
            channels: self.channels as u32,
            height: self.height as u32,
            width: self.width as u32,
            ..Default::default()
        }
    }
}

/// One convolution's weights on the device.
struct GpuConvolution {
    in_channels: usize,
    out_channels: usize,
    weight: wgpu::Buffer,
    /// w'[c, o, i, j] = w[o, c, 2 − i, 2 − j]: the input-gradient convolution's weights.
    flipped: wgpu::Buffer,
    bias: wgpu::Buffer,
}

/// What the forward pass keeps on the device for the backward pass: every ReLU output (its
/// mask, and the max-pool routing of the layer after it).
pub struct GpuTape {
    outputs: Vec<GpuMap>,
}

impl GpuTape {
    /// The ReLU output of layer `index` (position in [`crate::vgg::LAYERS`]).
    pub fn output(&self, index: usize) -> &GpuMap {
        &self.outputs[index]
    }

    /// The deepest layer computed.
    pub fn deepest(&self) -> usize {
        self.outputs.len() - 1
    }
}

/// The compiled VGG kernels and the weights, uploaded once.
pub struct GpuVgg {
    /// The tiled convolution, 16 × 16 pixels by 16 output channels a workgroup.
    conv: Kernel,
    /// The convolution of maps smaller than one tile, a pixel by 8 channels per invocation.
    conv_small: Kernel,
    max_pool: Kernel,
    max_pool_backward: Kernel,
    relu_mask: Kernel,
    accumulate: Kernel,
    preprocess: Kernel,
    preprocess_backward: Kernel,
    convolutions: Vec<GpuConvolution>,
}

/// `conv3x3`'s tile side in pixels and its output channels per workgroup (`TILE` and `OUT_PER`).
const TILE: usize = 16;
/// Invocations per workgroup of `conv3x3_small`.
const WORKGROUP: usize = 256;
/// Output channels per invocation of `conv3x3_small` (`SMALL_OUT`).
const SMALL_OUT: usize = 8;

/// The kernels' uniform block.
fn params(context: &GpuContext, params: VggUniform) -> wgpu::Buffer {
    uniform(context, "vgg params", &params)
}

fn flip(weight: &[f32], out_channels: usize, in_channels: usize) -> Vec<f32> {
    let mut flipped = vec![0.0; weight.len()];
    for o in 0..out_channels {
        for c in 0..in_channels {
            for t in 0..9 {
                flipped[(c * out_channels + o) * 9 + 8 - t] = weight[(o * in_channels + c) * 9 + t];
            }
        }
    }
    flipped
}

impl GpuVgg {
    /// Compiles the kernels and uploads `weights`.
    pub fn new(context: &GpuContext, weights: &VggWeights) -> Result<Self, GpuError> {
        let kernel = |entry: &str| Kernel::new(context, entry, &[VGG], entry);
        let convolutions = weights
            .convolutions
            .iter()
            .map(|conv| {
                Ok(GpuConvolution {
                    in_channels: conv.in_channels,
                    out_channels: conv.out_channels,
                    weight: storage(context, "vgg weight", &float_words(&conv.weight))?,
                    flipped: storage(
                        context,
                        "vgg flipped weight",
                        &float_words(&flip(&conv.weight, conv.out_channels, conv.in_channels)),
                    )?,
                    bias: storage(context, "vgg bias", &float_words(&conv.bias))?,
                })
            })
            .collect::<Result<Vec<_>, GpuError>>()?;
        Ok(Self {
            conv: kernel("conv3x3"),
            conv_small: kernel("conv3x3_small"),
            max_pool: kernel("max_pool"),
            max_pool_backward: kernel("max_pool_backward"),
            relu_mask: kernel("relu_mask"),
            accumulate: kernel("accumulate"),
            preprocess: kernel("preprocess"),
            preprocess_backward: kernel("preprocess_backward"),
            convolutions,
        })
    }

    /// Records y = conv(x) with `weight` (`relu`: plus bias, then ReLU).
    #[allow(clippy::too_many_arguments)]
    fn record_conv(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        x: &GpuMap,
        weight: &wgpu::Buffer,
        bias: &wgpu::Buffer,
        y: &GpuMap,
        relu: bool,
    ) -> Result<(), GpuError> {
        let (kernel, slice_pixels, groups) = if x.pixels() < TILE * TILE {
            let slice_pixels = x.pixels().next_power_of_two();
            let channels_per_group = WORKGROUP / slice_pixels * SMALL_OUT;
            let groups = [y.channels.div_ceil(channels_per_group) as u32, 1, 1];
            (&self.conv_small, slice_pixels as u32, groups)
        } else {
            let groups = [
                x.width.div_ceil(TILE) as u32,
                x.height.div_ceil(TILE) as u32,
                y.channels.div_ceil(TILE) as u32,
            ];
            (&self.conv, 0, groups)
        };
        let uniform = params(
            context,
            VggUniform {
                out_channels: y.channels as u32,
                relu: relu as u32,
                slice_pixels,
                ..x.shape_uniform()
            },
        );
        kernel.dispatch(
            context,
            encoder,
            &[
                (PARAMS, &uniform),
                (FIRST, &x.buffer),
                (SECOND, weight),
                (THIRD, bias),
                (RESULT, &y.buffer),
            ],
            groups,
        )
    }

    /// Records an element-wise kernel over `count` elements.
    fn record_linear(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        kernel: &Kernel,
        count: usize,
        first: &wgpu::Buffer,
        result: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let (groups, groups_x) = linear_groups(count);
        let uniform = params(
            context,
            VggUniform {
                count: count as u32,
                groups_x,
                ..Default::default()
            },
        );
        kernel.dispatch(
            context,
            encoder,
            &[(PARAMS, &uniform), (FIRST, first), (RESULT, result)],
            groups,
        )
    }

    /// Records a max-pool kernel (forward or backward) over `x`'s pooled grid.
    #[allow(clippy::too_many_arguments)]
    fn record_pool(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        kernel: &Kernel,
        x: &GpuMap,
        second: Option<&wgpu::Buffer>,
        result: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let uniform = params(context, x.shape_uniform());
        let groups = [
            (x.width / 2).div_ceil(8).max(1) as u32,
            (x.height / 2).div_ceil(8).max(1) as u32,
            x.channels as u32,
        ];
        let mut bindings = vec![(PARAMS, &uniform), (FIRST, &x.buffer), (RESULT, result)];
        if let Some(second) = second {
            bindings.push((SECOND, second));
        }
        kernel.dispatch(context, encoder, &bindings, groups)
    }

    /// The forward pass of an RGB [0, 1] image (CHW) up to layer `deepest`, kept on the device.
    pub fn forward(
        &self,
        context: &GpuContext,
        rgb: &FeatureMap,
        deepest: usize,
    ) -> Result<GpuTape, GpuError> {
        assert_eq!(rgb.channels, 3, "an RGB image");
        let (h, w) = (rgb.height, rgb.width);
        let input = storage(context, "vgg rgb", &float_words(&rgb.data))?;
        let mut encoder = context.device.create_command_encoder(&Default::default());
        let mut x = GpuMap::zeros(context, "vgg input", [3, h, w])?;
        self.record_linear(
            context,
            &mut encoder,
            &self.preprocess,
            h * w,
            &input,
            &x.buffer,
        )?;
        let mut tape = GpuTape {
            outputs: Vec::new(),
        };
        for (index, conv) in self.convolutions.iter().enumerate().take(deepest + 1) {
            let y = GpuMap::zeros(context, "vgg relu", [conv.out_channels, x.height, x.width])?;
            self.record_conv(
                context,
                &mut encoder,
                &x,
                &conv.weight,
                &conv.bias,
                &y,
                true,
            )?;
            x = if pool_after(index) {
                let pooled = GpuMap::zeros(
                    context,
                    "vgg pooled",
                    [y.channels, y.height / 2, y.width / 2],
                )?;
                self.record_pool(
                    context,
                    &mut encoder,
                    &self.max_pool,
                    &y,
                    None,
                    &pooled.buffer,
                )?;
                pooled
            } else {
                y.clone()
            };
            tape.outputs.push(y);
        }
        context.queue.submit([encoder.finish()]);
        Ok(tape)
    }

    /// ∂f/∂I for the RGB input, given ∂f/∂relu for some layers (`(position in LAYERS, gradient
    /// buffer)`, each the size of that layer's output): from the deepest layer back, through
    /// each ReLU, convolution and max-pool in turn.
    pub fn backward(
        &self,
        context: &GpuContext,
        tape: &GpuTape,
        grads: &[(usize, &wgpu::Buffer)],
    ) -> Result<FeatureMap, GpuError> {
        let mut encoder = context.device.create_command_encoder(&Default::default());
        let mut upstream: Option<GpuMap> = None;
        for index in (0..=tape.deepest()).rev() {
            let g =
                self.record_relu_backward(context, &mut encoder, tape, index, upstream, grads)?;
            let dx = self.record_conv_backward(context, &mut encoder, index, &g)?;
            upstream = Some(if index > 0 && pool_after(index - 1) {
                self.record_pool_backward(context, &mut encoder, &tape.outputs[index - 1], &dx)?
            } else {
                dx
            });
        }
        let grad_x = upstream.expect("the tape has layer 0");
        let n = grad_x.pixels();
        let rgb = GpuMap::zeros(context, "vgg grad rgb", [3, grad_x.height, grad_x.width])?;
        self.record_linear(
            context,
            &mut encoder,
            &self.preprocess_backward,
            n,
            &grad_x.buffer,
            &rgb.buffer,
        )?;
        Ok(FeatureMap {
            channels: 3,
            height: rgb.height,
            width: rgb.width,
            data: fetch_floats(context, encoder, &rgb.buffer, 3 * n)?,
        })
    }

    /// ∂f/∂(pre-activation) of layer `index`: the gradient from the layers above (`upstream`,
    /// none at the deepest) plus the loss's own at this layer (`grads`), masked by the ReLU.
    fn record_relu_backward(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        tape: &GpuTape,
        index: usize,
        upstream: Option<GpuMap>,
        grads: &[(usize, &wgpu::Buffer)],
    ) -> Result<GpuMap, GpuError> {
        let y = &tape.outputs[index];
        let g = match upstream {
            Some(g) => g,
            None => GpuMap::zeros(context, "vgg grad", [y.channels, y.height, y.width])?,
        };
        for (_, direct) in grads.iter().filter(|(l, _)| *l == index) {
            self.record_linear(
                context,
                encoder,
                &self.accumulate,
                y.len(),
                direct,
                &g.buffer,
            )?;
        }
        self.record_linear(
            context,
            encoder,
            &self.relu_mask,
            y.len(),
            &y.buffer,
            &g.buffer,
        )?;
        Ok(g)
    }

    /// ∂f/∂(input) of convolution `index` from ∂f/∂(its output) `g`: the convolution with the
    /// flipped, transposed kernel.
    fn record_conv_backward(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        index: usize,
        g: &GpuMap,
    ) -> Result<GpuMap, GpuError> {
        let conv = &self.convolutions[index];
        let shape = [conv.in_channels, g.height, g.width];
        let dx = GpuMap::zeros(context, "vgg grad input", shape)?;
        self.record_conv(context, encoder, g, &conv.flipped, &conv.bias, &dx, false)?;
        Ok(dx)
    }

    /// ∂f/∂`before` (the max-pool's input) from ∂f/∂(the pooled map) `dx`: each gradient is
    /// routed to its window's maximum.
    fn record_pool_backward(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        before: &GpuMap,
        dx: &GpuMap,
    ) -> Result<GpuMap, GpuError> {
        let shape = [before.channels, before.height, before.width];
        let routed = GpuMap::zeros(context, "vgg grad pooled", shape)?;
        let kernel = &self.max_pool_backward;
        self.record_pool(
            context,
            encoder,
            kernel,
            before,
            Some(&dx.buffer),
            &routed.buffer,
        )?;
        Ok(routed)
    }

    /// The requested ReLU outputs of an RGB image, read back (layers as positions in LAYERS).
    pub fn features(
        &self,
        context: &GpuContext,
        rgb: &FeatureMap,
        layers: &[usize],
    ) -> Result<Vec<FeatureMap>, GpuError> {
        let deepest = layers.iter().copied().max().unwrap_or(0);
        let tape = self.forward(context, rgb, deepest)?;
        layers
            .iter()
            .map(|&l| tape.output(l).download(context))
            .collect()
    }
}
