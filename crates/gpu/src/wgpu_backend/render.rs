//! The renderer's forward pass on the GPU: rasterize, interpolate the vertex normals and albedo,
//! shade, antialias.

use glam::Vec3;
use meshstyle_geom::normals::vertex_normals;

use super::buffers::{Kernel, float_words, output, read_words, readback, storage, uniform};
use super::rasterize::GpuRasterizer;
use super::shaders::{ANTIALIAS, ANTIALIAS_PAIRS, COMMON, INTERPOLATE, SHADE};
use crate::context::{GpuContext, GpuError};
use crate::cpu::rasterize::{BACKGROUND, Raster};
use crate::scene::{Material, Scene, View};

/// The compiled kernels of the GPU renderer.
pub struct GpuRenderer {
    rasterizer: GpuRasterizer,
    interpolate: Kernel,
    shade: Kernel,
    antialias: Kernel,
}

/// The forward pass of one view on the GPU.
#[derive(Clone, Debug)]
pub struct GpuRendered {
    pub raster: Raster,
    /// Stage 3's colours, before antialiasing.
    pub shaded: Vec<Vec3>,
    /// The final image's pixels.
    pub image: Vec<Vec3>,
}

fn vec3_words(values: &[Vec3]) -> Vec<u32> {
    values
        .iter()
        .flat_map(|v| v.to_array())
        .map(f32::to_bits)
        .collect()
}

impl GpuRenderer {
    /// Compiles every kernel on `context`'s device.
    pub fn new(context: &GpuContext) -> Self {
        Self {
            rasterizer: GpuRasterizer::new(context),
            interpolate: Kernel::new(
                context,
                "interpolate",
                &[COMMON, INTERPOLATE],
                "interpolate_main",
            ),
            shade: Kernel::new(context, "shade", &[COMMON, SHADE], "shade_main"),
            antialias: Kernel::new(
                context,
                "antialias",
                &[COMMON, ANTIALIAS_PAIRS, ANTIALIAS],
                "antialias_main",
            ),
        }
    }

    /// Renders one view: its raster, the shaded colours and the antialiased image.
    pub fn render_view(
        &self,
        context: &GpuContext,
        scene: &Scene,
        view: &View,
        material: &Material,
    ) -> Result<GpuRendered, GpuError> {
        let raster = self
            .rasterizer
            .rasterize(context, scene.positions, scene.triangles, view)?;
        let pixels = (view.size * view.size) as usize;
        let albedo: Vec<Vec3> = match scene.colors {
            Some(colors) => colors.to_vec(),
            None => vec![material.base_color; scene.positions.len()],
        };
        let mut camera_words = float_words(&view.camera.view_projection().to_cols_array());
        camera_words.extend([view.size, 0, 0, 0]);
        let camera = uniform(context, "camera", &camera_words);
        let positions = storage(context, "vertex positions", &vec3_words(scene.positions))?;
        let indices = storage(
            context,
            "triangle indices",
            &scene
                .triangles
                .iter()
                .flatten()
                .copied()
                .collect::<Vec<_>>(),
        )?;
        let ids = storage(context, "triangle ids", &raster.triangle)?;
        let depths = storage(context, "pixel depths", &float_words(&raster.depth))?;
        let opposite_words: Vec<u32> = scene
            .opposite
            .iter()
            .flatten()
            .map(|o| o.unwrap_or(BACKGROUND))
            .collect();
        let opposite = storage(context, "opposite vertices", &opposite_words)?;
        let normals = storage(
            context,
            "vertex normals",
            &vec3_words(&vertex_normals(scene.positions, scene.triangles)),
        )?;
        let albedo = storage(context, "vertex albedo", &vec3_words(&albedo))?;
        let pixel_normals = output(context, "pixel normals", 3 * pixels)?;
        let pixel_albedo = output(context, "pixel albedo", 3 * pixels)?;
        let shaded = output(context, "shaded colours", 3 * pixels)?;
        let image = output(context, "antialiased colours", 3 * pixels)?;
        let d = view.camera.direction;
        let shading_words = [
            d.x,
            d.y,
            d.z,
            material.ambient,
            material.background.x,
            material.background.y,
            material.background.z,
            material.diffuse,
            material.specular,
            material.shininess,
            0.0,
            0.0,
        ];
        let shading = uniform(context, "shading", &float_words(&shading_words));

        let mut encoder = context.device.create_command_encoder(&Default::default());
        for (values, target) in [(&normals, &pixel_normals), (&albedo, &pixel_albedo)] {
            let bindings = [
                (0, &camera),
                (1, &positions),
                (2, &indices),
                (3, &ids),
                (4, values),
                (5, target),
            ];
            self.interpolate
                .dispatch_image(context, &mut encoder, &bindings, view.size);
        }
        let bindings = [
            (0, &camera),
            (3, &ids),
            (4, &shading),
            (5, &pixel_normals),
            (6, &pixel_albedo),
            (7, &shaded),
        ];
        self.shade
            .dispatch_image(context, &mut encoder, &bindings, view.size);
        let bindings = [
            (0, &camera),
            (1, &positions),
            (2, &indices),
            (3, &ids),
            (4, &depths),
            (5, &opposite),
            (6, &shaded),
            (7, &image),
        ];
        self.antialias
            .dispatch_image(context, &mut encoder, &bindings, view.size);
        let bytes = (3 * pixels * 4) as u64;
        let shaded_readback = readback(context, "shaded readback", bytes);
        let image_readback = readback(context, "image readback", bytes);
        encoder.copy_buffer_to_buffer(&shaded, 0, &shaded_readback, 0, bytes);
        encoder.copy_buffer_to_buffer(&image, 0, &image_readback, 0, bytes);
        context.queue.submit([encoder.finish()]);
        let read = |buffer| -> Result<Vec<Vec3>, GpuError> {
            let words = read_words(context, buffer, 1, 3 * pixels, 3 * pixels * 4)?;
            Ok(words
                .chunks_exact(3)
                .map(|c| {
                    Vec3::new(
                        f32::from_bits(c[0]),
                        f32::from_bits(c[1]),
                        f32::from_bits(c[2]),
                    )
                })
                .collect())
        };
        Ok(GpuRendered {
            shaded: read(&shaded_readback)?,
            image: read(&image_readback)?,
            raster,
        })
    }
}
