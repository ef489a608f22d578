//! The renderer on the GPU: forward (rasterize, interpolate the vertex normals and albedo,
//! shade, antialias) and backward (antialias, shade and interpolate VJPs, scatter-added into
//! per-vertex gradients).

use glam::{Vec2, Vec3};
use meshstyle_geom::normals::{vertex_normals, vertex_normals_vjp};

use super::bindings::{antialias, backward, common, interpolate, shade};
use super::buffers::{Kernel, fetch, fetch_each, float_words, output, storage, uniform};
use super::rasterize::{Geometry, GpuRasterizer};
use super::shaders::{
    ANTIALIAS, ANTIALIAS_PAIRS, ATOMICS_EXCHANGE, ATOMICS_NATIVE, COMMON, INTERPOLATE,
    RENDER_BACKWARD, SHADE,
};
use super::uniforms::{BackwardUniform, CameraUniform, ShadingUniform};
use crate::context::{GpuContext, GpuError};
use crate::cpu::rasterize::{BACKGROUND, Raster};
use crate::image::Image;
use crate::scene::{Material, Scene, SceneGradient, View};

/// The compiled kernels of the GPU renderer.
pub struct GpuRenderer {
    rasterizer: GpuRasterizer,
    interpolate: Kernel,
    shade: Kernel,
    antialias: Kernel,
    antialias_backward: Kernel,
    shade_backward: Kernel,
}

/// How the backward pass scatter-adds per-vertex gradients.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Atomics {
    /// `atomicAdd` on `atomic<f32>` (SHADER_FLOAT32_ATOMIC).
    Native,
    /// A compare-exchange loop on `atomic<u32>`, on every adapter.
    CompareExchange,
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

fn words_to_vec3(words: &[u32]) -> Vec<Vec3> {
    words
        .chunks_exact(3)
        .map(|c| {
            Vec3::new(
                f32::from_bits(c[0]),
                f32::from_bits(c[1]),
                f32::from_bits(c[2]),
            )
        })
        .collect()
}

/// What every view of one scene reads, uploaded once for a batch of views: the geometry,
/// each triangle's opposite vertices, the vertex normals and the albedo.
pub struct SceneBuffers {
    /// How many vertices the scene has, and whether it has its own colours.
    vertices: usize,
    has_colors: bool,
    geometry: Geometry,
    opposite: wgpu::Buffer,
    normals: wgpu::Buffer,
    albedo: wgpu::Buffer,
}

impl SceneBuffers {
    /// Uploads `scene` shaded with `material` (its base colour where the scene has no colours).
    pub fn upload(
        context: &GpuContext,
        scene: &Scene,
        material: &Material,
    ) -> Result<Self, GpuError> {
        let albedo: Vec<Vec3> = match scene.colors {
            Some(colors) => colors.to_vec(),
            None => vec![material.base_color; scene.positions.len()],
        };
        let opposite: Vec<u32> = (scene.opposite.iter().flatten())
            .map(|o| o.unwrap_or(BACKGROUND))
            .collect();
        let normals = vertex_normals(scene.positions, scene.triangles);
        Ok(Self {
            vertices: scene.positions.len(),
            has_colors: scene.colors.is_some(),
            geometry: Geometry::upload(context, scene.positions, scene.triangles)?,
            opposite: storage(context, "opposite vertices", &opposite)?,
            normals: storage(context, "vertex normals", &vec3_words(&normals))?,
            albedo: storage(context, "vertex albedo", &vec3_words(&albedo))?,
        })
    }
}

/// What one view adds to the scene's buffers: its camera and its raster's ids and depths.
struct ViewBuffers<'a> {
    geometry: &'a Geometry,
    camera: wgpu::Buffer,
    ids: wgpu::Buffer,
    depths: wgpu::Buffer,
}

impl<'a> ViewBuffers<'a> {
    fn upload(
        context: &GpuContext,
        geometry: &'a Geometry,
        view: &View,
        raster: &Raster,
    ) -> Result<Self, GpuError> {
        let camera = CameraUniform::new(view.camera.view_projection(), view.size);
        Ok(Self {
            geometry,
            camera: uniform(context, "camera", &camera),
            ids: storage(context, "triangle ids", &raster.triangle)?,
            depths: storage(context, "pixel depths", &float_words(&raster.depth))?,
        })
    }

    /// Bindings 0–3 of common.wgsl: camera, positions, indices, triangle ids.
    fn geometry(&self) -> Vec<(u32, &wgpu::Buffer)> {
        vec![
            (common::CAMERA, &self.camera),
            (common::POSITIONS, &self.geometry.positions),
            (common::INDICES, &self.geometry.indices),
            (common::TRIANGLE_IDS, &self.ids),
        ]
    }

    /// Bindings 0–5 that antialias_pairs.wgsl reads besides the colours: geometry, depths and
    /// the scene's `opposite` vertices.
    fn edges<'b>(&'b self, opposite: &'b wgpu::Buffer) -> Vec<(u32, &'b wgpu::Buffer)> {
        let mut bindings = self.geometry();
        bindings.extend([
            (antialias::DEPTHS, &self.depths),
            (antialias::OPPOSITE, opposite),
        ]);
        bindings
    }
}

/// One view's part of the backward pass: ∂f/∂positions through the screen positions (in world
/// space), ∂f/∂vertex normals and ∂f/∂colours.
struct ViewGradient {
    through_screen: Vec<Vec3>,
    normals: Vec<Vec3>,
    colors: Vec<Vec3>,
}

impl GpuRenderer {
    /// Compiles every kernel on `context`'s device.
    pub fn new(context: &GpuContext) -> Self {
        let atomics = if context.has_float_atomics() {
            Atomics::Native
        } else {
            Atomics::CompareExchange
        };
        Self::with_atomics(context, atomics)
    }

    /// Compiles the kernels with the given scatter-add implementation (`Native` needs
    /// [`GpuContext::has_float_atomics`]).
    pub fn with_atomics(context: &GpuContext, atomics: Atomics) -> Self {
        let scatter = match atomics {
            Atomics::Native => ATOMICS_NATIVE,
            Atomics::CompareExchange => ATOMICS_EXCHANGE,
        };
        let backward = [COMMON, ANTIALIAS_PAIRS, scatter, RENDER_BACKWARD];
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
            antialias_backward: Kernel::new(
                context,
                "antialias backward",
                &backward,
                "antialias_backward_main",
            ),
            shade_backward: Kernel::new(
                context,
                "shade backward",
                &backward,
                "shade_backward_main",
            ),
        }
    }

    /// Renders every view of `scene` (uploaded once): each view's raster, shaded colours and
    /// antialiased image.
    pub fn render_views(
        &self,
        context: &GpuContext,
        scene: &Scene,
        views: &[View],
        material: &Material,
    ) -> Result<Vec<GpuRendered>, GpuError> {
        let buffers = SceneBuffers::upload(context, scene, material)?;
        (views.iter())
            .map(|view| self.render_view(context, &buffers, view, material))
            .collect()
    }

    /// Renders one view of the uploaded `scene`.
    fn render_view(
        &self,
        context: &GpuContext,
        scene: &SceneBuffers,
        view: &View,
        material: &Material,
    ) -> Result<GpuRendered, GpuError> {
        let raster = self.rasterizer.rasterize(context, &scene.geometry, view)?;
        let pixels = view.size as usize * view.size as usize;
        let b = ViewBuffers::upload(context, &scene.geometry, view, &raster)?;
        let pixel_normals = output(context, "pixel normals", 3 * pixels)?;
        let pixel_albedo = output(context, "pixel albedo", 3 * pixels)?;
        let shaded = output(context, "shaded colours", 3 * pixels)?;
        let image = output(context, "antialiased colours", 3 * pixels)?;
        let shading = ShadingUniform::new(view.camera.direction, material);
        let shading = uniform(context, "shading", &shading);
        let mut encoder = context.device.create_command_encoder(&Default::default());
        for (values, target) in [
            (&scene.normals, &pixel_normals),
            (&scene.albedo, &pixel_albedo),
        ] {
            let mut bindings = b.geometry();
            bindings.extend([
                (interpolate::VERTEX_VALUES, values),
                (interpolate::INTERPOLATED, target),
            ]);
            self.interpolate
                .dispatch_image(context, &mut encoder, &bindings, view.size)?;
        }
        let bindings = [
            (common::CAMERA, &b.camera),
            (common::TRIANGLE_IDS, &b.ids),
            (shade::SHADING, &shading),
            (shade::NORMALS, &pixel_normals),
            (shade::ALBEDO, &pixel_albedo),
            (shade::COLOURS, &shaded),
        ];
        self.shade
            .dispatch_image(context, &mut encoder, &bindings, view.size)?;
        let mut bindings = b.edges(&scene.opposite);
        bindings.extend([
            (antialias::SHADED, &shaded),
            (antialias::ANTIALIASED, &image),
        ]);
        self.antialias
            .dispatch_image(context, &mut encoder, &bindings, view.size)?;
        let [shaded_words, image_words] = fetch_each(
            context,
            encoder,
            [(&shaded, 3 * pixels), (&image, 3 * pixels)],
        )?;
        Ok(GpuRendered {
            shaded: words_to_vec3(&shaded_words),
            image: words_to_vec3(&image_words),
            raster,
        })
    }

    /// A flat render of the per-vertex vector `field` in screen space (see
    /// [`crate::cpu::render_vector_field`]): rasterized and interpolated on the GPU.
    pub fn render_vector_field(
        &self,
        context: &GpuContext,
        scene: &Scene,
        field: &[Vec3],
        view: &View,
    ) -> Result<Vec<Vec2>, GpuError> {
        let geometry = Geometry::upload(context, scene.positions, scene.triangles)?;
        let raster = self.rasterizer.rasterize(context, &geometry, view)?;
        self.vector_field_with(context, &geometry, field, view, &raster)
    }

    /// [`Self::render_vector_field`] over an existing `raster` of the same scene and view (a
    /// forward pass's), interpolated on the GPU.
    pub fn vector_field_on(
        &self,
        context: &GpuContext,
        scene: &Scene,
        field: &[Vec3],
        view: &View,
        raster: &Raster,
    ) -> Result<Vec<Vec2>, GpuError> {
        let geometry = Geometry::upload(context, scene.positions, scene.triangles)?;
        self.vector_field_with(context, &geometry, field, view, raster)
    }

    /// [`Self::vector_field_on`] of the uploaded `geometry`.
    fn vector_field_with(
        &self,
        context: &GpuContext,
        geometry: &Geometry,
        field: &[Vec3],
        view: &View,
        raster: &Raster,
    ) -> Result<Vec<Vec2>, GpuError> {
        let pixels = view.size as usize * view.size as usize;
        let b = ViewBuffers::upload(context, geometry, view, raster)?;
        let values = storage(context, "vector field", &vec3_words(field))?;
        let interpolated = output(context, "pixel vectors", 3 * pixels)?;
        let mut encoder = context.device.create_command_encoder(&Default::default());
        let mut bindings = b.geometry();
        bindings.extend([
            (interpolate::VERTEX_VALUES, &values),
            (interpolate::INTERPOLATED, &interpolated),
        ]);
        self.interpolate
            .dispatch_image(context, &mut encoder, &bindings, view.size)?;
        let words = fetch(context, encoder, &interpolated, 3 * pixels)?;
        Ok(words_to_vec3(&words)
            .into_iter()
            .map(|v| view.screen_direction(v))
            .collect())
    }

    /// The backward pass over every view of `scene` (uploaded once): the gradient of f w.r.t.
    /// vertex positions and colours, summed over views, given each view's ∂f/∂image and
    /// forward pass. The normals' part goes through one VJP of the summed ∂f/∂normals.
    pub fn backward_views(
        &self,
        context: &GpuContext,
        scene: &Scene,
        views: &[View],
        material: &Material,
        rendered: &[GpuRendered],
        grads: &[Image],
    ) -> Result<SceneGradient, GpuError> {
        let n = scene.positions.len();
        let buffers = SceneBuffers::upload(context, scene, material)?;
        let mut total = ViewGradient {
            through_screen: vec![Vec3::ZERO; n],
            normals: vec![Vec3::ZERO; n],
            colors: vec![Vec3::ZERO; n],
        };
        for ((view, rendered), grad) in views.iter().zip(rendered).zip(grads) {
            let one = self.backward_view(context, &buffers, view, material, rendered, grad)?;
            let sums = [
                &mut total.through_screen,
                &mut total.normals,
                &mut total.colors,
            ];
            for (sum, part) in sums
                .into_iter()
                .zip([one.through_screen, one.normals, one.colors])
            {
                sum.iter_mut().zip(part).for_each(|(s, g)| *s += g);
            }
        }
        let through_normals = vertex_normals_vjp(scene.positions, scene.triangles, &total.normals);
        let positions = (total.through_screen.iter().zip(&through_normals))
            .map(|(screen, normals)| *screen + *normals)
            .collect();
        Ok(SceneGradient {
            positions,
            colors: total.colors,
        })
    }

    /// The backward pass of one view of the uploaded scene.
    fn backward_view(
        &self,
        context: &GpuContext,
        buffers: &SceneBuffers,
        view: &View,
        material: &Material,
        rendered: &GpuRendered,
        grad: &Image,
    ) -> Result<ViewGradient, GpuError> {
        let n = buffers.vertices;
        let pixels = view.size as usize * view.size as usize;
        let b = ViewBuffers::upload(context, &buffers.geometry, view, &rendered.raster)?;
        let shaded = storage(context, "shaded colours", &vec3_words(&rendered.shaded))?;
        let grad_image = storage(context, "image gradient", &vec3_words(&grad.pixels))?;
        let grad_shaded = output(context, "shaded gradient", 3 * pixels)?;
        let gradients = output(context, "vertex gradients", 8 * n)?;
        let parameters =
            BackwardUniform::new(n, buffers.has_colors, view.camera.direction, material);
        let parameters = uniform(context, "backward parameters", &parameters);
        let mut encoder = context.device.create_command_encoder(&Default::default());
        let mut bindings = b.edges(&buffers.opposite);
        bindings.extend([
            (antialias::SHADED, &shaded),
            (backward::GRAD_IMAGE, &grad_image),
            (backward::GRAD_SHADED, &grad_shaded),
            (backward::GRADIENTS, &gradients),
        ]);
        self.antialias_backward
            .dispatch_image(context, &mut encoder, &bindings, view.size)?;
        let mut bindings = b.geometry();
        bindings.extend([
            (backward::GRAD_SHADED, &grad_shaded),
            (backward::GRADIENTS, &gradients),
            (backward::VERTEX_NORMALS, &buffers.normals),
            (backward::VERTEX_ALBEDO, &buffers.albedo),
            (backward::BACKWARD, &parameters),
        ]);
        self.shade_backward
            .dispatch_image(context, &mut encoder, &bindings, view.size)?;
        let words = fetch(context, encoder, &gradients, 8 * n)?;
        let value = |i: usize| f32::from_bits(words[i]);
        let through_screen = (0..n)
            .map(|v| view.world_gradient(Vec2::new(value(2 * v), value(2 * v + 1))))
            .collect();
        let colors = match buffers.has_colors {
            true => words_to_vec3(&words[5 * n..8 * n]),
            false => vec![Vec3::ZERO; n],
        };
        Ok(ViewGradient {
            through_screen,
            normals: words_to_vec3(&words[2 * n..5 * n]),
            colors,
        })
    }
}
