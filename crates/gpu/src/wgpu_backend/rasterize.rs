//! Stage 1 on the GPU: a render pipeline with a depth test (Depth32Float) writes the triangle
//! id and the bits of its depth (two R32Uint targets) at every pixel;
//! both are read back into a [`Raster`].

use glam::Vec3;

use super::buffers::{float_words, read_words, readback, storage, uniform};
use crate::context::{GpuContext, GpuError};
use crate::cpu::rasterize::{BACKGROUND, Raster};
use crate::scene::View;

/// The compiled rasterization pipeline.
pub struct GpuRasterizer {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl GpuRasterizer {
    /// Compiles the pipeline on `context`'s device.
    pub fn new(context: &GpuContext) -> Self {
        let device = &context.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("rasterize.wgsl"),
            source: wgpu::ShaderSource::Wgsl(super::shaders::RASTERIZE.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("rasterize"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage_entry(1),
                storage_entry(2),
            ],
        });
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
                targets: &[
                    Some(wgpu::ColorTargetState {
                        format: wgpu::TextureFormat::R32Uint,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    }),
                    Some(wgpu::ColorTargetState {
                        format: wgpu::TextureFormat::R32Uint,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    }),
                ],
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
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        view: &View,
    ) -> Result<Raster, GpuError> {
        let device = &context.device;
        let size = view.size;
        let max_texture = context.limits.max_texture_dimension_2d;
        if size > max_texture {
            return Err(GpuError::TooLarge {
                what: format!("a {size}×{size} view"),
                needed: size as u64,
                limit: "max_texture_dimension_2d",
                available: max_texture as u64,
            });
        }
        let flat_positions: Vec<f32> = positions.iter().flat_map(|p| p.to_array()).collect();
        let flat_indices: Vec<u32> = triangles.iter().flatten().copied().collect();
        let uniforms = uniform(
            context,
            "view_projection",
            &float_words(&view.camera.view_projection().to_cols_array()),
        );
        let positions_buffer = storage(context, "vertex positions", &float_words(&flat_positions))?;
        let indices_buffer = storage(context, "triangle indices", &flat_indices)?;
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("rasterize"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: positions_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: indices_buffer.as_entire_binding(),
                },
            ],
        });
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
        let ids = texture("triangle ids", wgpu::TextureFormat::R32Uint);
        let depth_copy = texture("depth bits", wgpu::TextureFormat::R32Uint);
        let depth = texture("depth", wgpu::TextureFormat::Depth32Float);
        let ids_view = ids.create_view(&Default::default());
        let depth_copy_view = depth_copy.create_view(&Default::default());
        let depth_view = depth.create_view(&Default::default());
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("rasterize"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: &ids_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: BACKGROUND as f64,
                                g: 0.0,
                                b: 0.0,
                                a: 0.0,
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &depth_copy_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: 1f32.to_bits() as f64,
                                g: 0.0,
                                b: 0.0,
                                a: 0.0,
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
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
            if !flat_indices.is_empty() {
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.draw(0..flat_indices.len() as u32, 0..1);
            }
        }
        // Rows of a texture copy are padded to 256 bytes.
        let row_bytes = (size * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let bytes = (row_bytes * size) as u64;
        let (ids_buffer, depth_buffer) = (
            readback(context, "ids readback", bytes),
            readback(context, "depth readback", bytes),
        );
        for (texture, target) in [(&ids, &ids_buffer), (&depth_copy, &depth_buffer)] {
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
                        rows_per_image: Some(size),
                    },
                },
                extent,
            );
        }
        context.queue.submit([encoder.finish()]);
        let (rows, row_bytes) = (size as usize, row_bytes as usize);
        let triangle = read_words(context, &ids_buffer, rows, rows, row_bytes)?;
        let depth = read_words(context, &depth_buffer, rows, rows, row_bytes)?
            .into_iter()
            .map(f32::from_bits)
            .collect();
        Ok(Raster {
            size,
            triangle,
            depth,
        })
    }
}
