//! Stages 1–3 forward on the GPU: rasterize, interpolate the vertex normals and albedo, shade.

use glam::Vec3;

use super::buffers::{Kernel, float_words, output, read_words, readback, storage, uniform};
use super::rasterize::GpuRasterizer;
use crate::context::{GpuContext, GpuError};
use crate::cpu::rasterize::Raster;
use crate::scene::{Material, Scene, View};
use meshstyle_geom::normals::vertex_normals;

/// The compiled kernels of the GPU renderer.
pub struct GpuRenderer {
    rasterizer: GpuRasterizer,
    interpolate: Kernel,
    shade: Kernel,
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
                "interpolate.wgsl",
                include_str!("../../../../shaders/interpolate.wgsl"),
                "interpolate_main",
            ),
            shade: Kernel::new(
                context,
                "shade.wgsl",
                include_str!("../../../../shaders/shade.wgsl"),
                "shade_main",
            ),
        }
    }

    /// The raster and the shaded, not yet antialiased, colours of one view (stages 1–3).
    pub fn shade_view(
        &self,
        context: &GpuContext,
        scene: &Scene,
        view: &View,
        material: &Material,
    ) -> Result<(Raster, Vec<Vec3>), GpuError> {
        let raster = self
            .rasterizer
            .rasterize(context, scene.positions, scene.triangles, view)?;
        let pixels = (view.size * view.size) as usize;
        let normals = vertex_normals(scene.positions, scene.triangles);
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
        let normals = storage(context, "vertex normals", &vec3_words(&normals))?;
        let albedo = storage(context, "vertex albedo", &vec3_words(&albedo))?;
        let pixel_normals = output(context, "pixel normals", 3 * pixels)?;
        let pixel_albedo = output(context, "pixel albedo", 3 * pixels)?;
        let colours = output(context, "pixel colours", 3 * pixels)?;
        let d = view.camera.direction;
        let shading = uniform(
            context,
            "shading",
            &float_words(&[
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
            ]),
        );
        let mut encoder = context.device.create_command_encoder(&Default::default());
        for (attribute, target) in [(&normals, &pixel_normals), (&albedo, &pixel_albedo)] {
            let bindings = [
                (0, &camera),
                (1, &positions),
                (2, &indices),
                (3, &ids),
                (4, attribute),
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
            (7, &colours),
        ];
        self.shade
            .dispatch_image(context, &mut encoder, &bindings, view.size);
        let bytes = (3 * pixels * 4) as u64;
        let target = readback(context, "colours readback", bytes);
        encoder.copy_buffer_to_buffer(&colours, 0, &target, 0, bytes);
        context.queue.submit([encoder.finish()]);
        let words = read_words(context, &target, 1, 3 * pixels, 3 * pixels * 4)?;
        let shaded = words
            .chunks_exact(3)
            .map(|c| {
                Vec3::new(
                    f32::from_bits(c[0]),
                    f32::from_bits(c[1]),
                    f32::from_bits(c[2]),
                )
            })
            .collect();
        Ok((raster, shaded))
    }
}
