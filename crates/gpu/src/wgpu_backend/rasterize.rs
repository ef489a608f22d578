//! Stage 1 on the GPU: a render pipeline with a depth test (Depth32Float) writes the triangle
//! id and the bits of its depth (two R32Uint targets) at every pixel;
//! both are read back into a [`Raster`].

use glam::Vec3;

use super::bindings::rasterize;
use super::buffers::{float_words, read_words, readback, storage, uniform};
use super::uniforms::RasterUniform;
use crate::context::{GpuContext, GpuError};
use crate::cpu::rasterize::{BACKGROUND, Raster};
use crate::scene::View;

/// A mesh's positions (packed `vec3<f32>` words) and triangle corner indices on the device,
/// uploaded once and read by every view's rasterization and kernels.
pub struct Geometry {
    pub positions: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    /// How many corners the triangles have (three each).
    pub corners: u32,
}

impl Geometry {
    /// Uploads `positions` and `triangles`.
    pub fn upload(
        context: &GpuContext,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<Self, GpuError> {
        let flat_positions: Vec<f32> = positions.iter().flat_map(|p| p.to_array()).collect();
        let flat_indices: Vec<u32> = triangles.iter().flatten().copied().collect();
        Ok(Self {
            positions: storage(context, "vertex positions", &float_words(&flat_positions))?,
            indices: storage(context, "triangle indices", &flat_indices)?,
            corners: flat_indices.len() as u32,
        })
    }
}

/// The compiled rasterization pipeline.
pub struct GpuRasterizer {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

/// A buffer binding the vertex stage reads.
fn vertex_buffer_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The layout of `rasterize.wgsl`'s bindings: the view-projection uniform, the positions and
/// the triangles' corner indices.
fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let read_only = wgpu::BufferBindingType::Storage { read_only: true };
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("rasterize"),
        entries: &[
            vertex_buffer_entry(rasterize::UNIFORMS, wgpu::BufferBindingType::Uniform),
            vertex_buffer_entry(rasterize::POSITIONS, read_only),
            vertex_buffer_entry(rasterize::INDICES, read_only),
        ],
    })
}

/// The fragment stage's targets: `FragmentOutput`'s triangle id and depth bits, as R32Uint.
const ID_AND_DEPTH_TARGETS: [Option<wgpu::ColorTargetState>; 2] = {
    const TARGET: wgpu::ColorTargetState = wgpu::ColorTargetState {
        format: wgpu::TextureFormat::R32Uint,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    };
    [Some(TARGET), Some(TARGET)]
};

impl GpuRasterizer {
    /// Compiles the pipeline on `context`'s device.
    pub fn new(context: &GpuContext) -> Self {
        let device = &context.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("rasterize.wgsl"),
            source: wgpu::ShaderSource::Wgsl(super::shaders::RASTERIZE.into()),
        });
        let layout = bind_group_layout(device);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("rasterize"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("rasterize"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vertex_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fragment_main"),
                compilation_options: Default::default(),
                targets: &ID_AND_DEPTH_TARGETS,
            }),
            multiview_mask: None,
            cache: None,
        });
        Self { pipeline, layout }
    }

    /// Rasterizes the triangles of `positions` for one view.
    pub fn rasterize(
        &self,
        context: &GpuContext,
        geometry: &Geometry,
        view: &View,
    ) -> Result<Raster, GpuError> {
        let size = view.size;
        let max_texture = context.limits.max_texture_dimension_2d;
        if size > max_texture {
            return Err(GpuError::TooLarge {
                what: format!("a {size}×{size} view"),
                needed: size.into(),
                limit: "max_texture_dimension_2d",
                available: max_texture.into(),
                unit: "px",
            });
        }
        let readback = u64::from(RasterTargets::row_bytes_of(size)) * u64::from(size);
        let max_buffer = context.limits.max_buffer_size;
        if readback > max_buffer {
            return Err(GpuError::TooLarge {
                what: format!("reading back a {size}×{size} view"),
                needed: readback,
                limit: "max_buffer_size",
                available: max_buffer,
                unit: "bytes",
            });
        }
        let bind_group = self.bind_group(context, geometry, view);
        let targets = RasterTargets::new(&context.device, size);
        let mut encoder = context.device.create_command_encoder(&Default::default());
        self.draw(&mut encoder, &targets, &bind_group, geometry.corners);
        let readbacks = targets.copy_out(context, &mut encoder);
        context.queue.submit([encoder.finish()]);
        let [triangle, depth_bits] = readbacks.map(|buffer| {
            let (rows, row_bytes) = (size as usize, targets.row_bytes() as usize);
            read_words(context, &buffer, rows, rows, row_bytes)
        });
        Ok(Raster {
            size,
            triangle: triangle?,
            depth: depth_bits?.into_iter().map(f32::from_bits).collect(),
        })
    }

    /// The pass's inputs: the view-projection matrix, the positions and the triangles' corner
    /// indices.
    fn bind_group(
        &self,
        context: &GpuContext,
        geometry: &Geometry,
        view: &View,
    ) -> wgpu::BindGroup {
        let uniforms = uniform(
            context,
            "view_projection",
            &RasterUniform {
                view_projection: view.camera.view_projection().to_cols_array(),
            },
        );
        let resources = [
            (rasterize::UNIFORMS, &uniforms),
            (rasterize::POSITIONS, &geometry.positions),
            (rasterize::INDICES, &geometry.indices),
        ];
        let entries: Vec<wgpu::BindGroupEntry> = resources
            .iter()
            .map(|(binding, buffer)| wgpu::BindGroupEntry {
                binding: *binding,
                resource: buffer.as_entire_binding(),
            })
            .collect();
        context
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("rasterize"),
                layout: &self.layout,
                entries: &entries,
            })
    }

    /// The render pass: every corner drawn by vertex pulling into the id and depth targets,
    /// cleared to the background id and the far plane.
    fn draw(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &RasterTargets,
        bind_group: &wgpu::BindGroup,
        corners: u32,
    ) {
        let colour_target = |view, clear: f64| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: clear,
                        g: 0.0,
                        b: 0.0,
                        a: 0.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        let (ids, depth_bits, depth) = (
            targets.ids.create_view(&Default::default()),
            targets.depth_bits.create_view(&Default::default()),
            targets.depth.create_view(&Default::default()),
        );
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("rasterize"),
            color_attachments: &[
                colour_target(&ids, BACKGROUND as f64),
                colour_target(&depth_bits, 1f32.to_bits() as f64),
            ],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        if corners > 0 {
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.draw(0..corners, 0..1);
        }
    }
}

/// The render targets of one view: triangle ids, the depth's bits (a colour target, so it can
/// be copied out) and the depth buffer itself.
struct RasterTargets {
    extent: wgpu::Extent3d,
    ids: wgpu::Texture,
    depth_bits: wgpu::Texture,
    depth: wgpu::Texture,
}

impl RasterTargets {
    fn new(device: &wgpu::Device, size: u32) -> Self {
        let extent = wgpu::Extent3d {
            width: size,
            height: size,
            depth_or_array_layers: 1,
        };
        let texture = |label, format| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        };
        Self {
            extent,
            ids: texture("triangle ids", wgpu::TextureFormat::R32Uint),
            depth_bits: texture("depth bits", wgpu::TextureFormat::R32Uint),
            depth: texture("depth", wgpu::TextureFormat::Depth32Float),
        }
    }

    /// Bytes per row of a texture copy: padded to 256.
    fn row_bytes(&self) -> u32 {
        Self::row_bytes_of(self.extent.width)
    }

    /// The bytes of a `width`-texel row of 32-bit texels, padded for a texture copy.
    fn row_bytes_of(width: u32) -> u32 {
        (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
    }

    /// Copies of the ids and the depth bits into readback buffers.
    fn copy_out(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
    ) -> [wgpu::Buffer; 2] {
        let (row_bytes, rows) = (self.row_bytes(), self.extent.height);
        let bytes = u64::from(row_bytes) * u64::from(rows);
        let buffers = [
            readback(context, "ids readback", bytes),
            readback(context, "depth readback", bytes),
        ];
        for (texture, target) in [&self.ids, &self.depth_bits].into_iter().zip(&buffers) {
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: target,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row_bytes),
                        rows_per_image: Some(rows),
                    },
                },
                self.extent,
            );
        }
        buffers
    }
}
