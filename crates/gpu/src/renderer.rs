//! One interface over both backends of the differentiable renderer, so that the optimiser does
//! not know which one runs.

use std::sync::Arc;

use crate::context::{GpuContext, GpuError};
use crate::cpu;
use crate::cpu::rasterize::BACKGROUND;
use crate::image::Image;
use crate::scene::{Material, Scene, SceneGradient, View};
use crate::wgpu_backend::render::{GpuRendered, GpuRenderer};

/// A differentiable renderer: forward images of a batch of views, and the gradient of a scalar
/// of those images w.r.t. the scene.
pub trait DifferentiableRenderer {
    /// What the forward pass of one view keeps for its backward pass.
    type Rendered;

    /// Renders every view (forward pass).
    fn render(
        &self,
        scene: &Scene,
        views: &[View],
        material: &Material,
    ) -> Result<Vec<Self::Rendered>, GpuError>;

    /// The final image of a rendered view.
    fn image(&self, rendered: &Self::Rendered) -> Image;

    /// Per pixel (row-major), whether a triangle covers its centre.
    fn coverage(&self, rendered: &Self::Rendered) -> Vec<bool>;

    /// ∂f/∂positions and ∂f/∂colours from ∂f/∂image of every view, summed over views.
    fn backward(
        &self,
        scene: &Scene,
        views: &[View],
        material: &Material,
        rendered: &[Self::Rendered],
        grad_images: &[Image],
    ) -> Result<SceneGradient, GpuError>;

    /// A flat render of the per-vertex vector `field` seen from `view` (Sec. 3.3), over the
    /// raster of `rendered`, a forward pass of the same scene and view: per pixel (row-major)
    /// the visible triangle's interpolated field projected onto the image axes
    /// ([`View::screen_direction`]), zero on background; occlusion respected, no lighting.
    fn vector_field(
        &self,
        rendered: &Self::Rendered,
        scene: &Scene,
        field: &[glam::Vec3],
        view: &View,
    ) -> Result<Vec<glam::Vec2>, GpuError>;

    /// A short description of where it runs, for reports.
    fn describe(&self) -> String;
}

/// The CPU backend (rayon over views).
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuRenderer;

impl DifferentiableRenderer for CpuRenderer {
    type Rendered = cpu::RenderedView;

    fn render(
        &self,
        scene: &Scene,
        views: &[View],
        material: &Material,
    ) -> Result<Vec<Self::Rendered>, GpuError> {
        Ok(cpu::render(scene, views, material))
    }

    fn image(&self, rendered: &Self::Rendered) -> Image {
        rendered.image.clone()
    }

    fn coverage(&self, rendered: &Self::Rendered) -> Vec<bool> {
        rendered
            .triangle_ids()
            .iter()
            .map(|&t| t != BACKGROUND)
            .collect()
    }

    fn backward(
        &self,
        scene: &Scene,
        views: &[View],
        material: &Material,
        rendered: &[Self::Rendered],
        grad_images: &[Image],
    ) -> Result<SceneGradient, GpuError> {
        Ok(cpu::backward(scene, views, material, rendered, grad_images))
    }

    fn vector_field(
        &self,
        rendered: &Self::Rendered,
        scene: &Scene,
        field: &[glam::Vec3],
        view: &View,
    ) -> Result<Vec<glam::Vec2>, GpuError> {
        Ok(cpu::vector_field_of(rendered, scene, field, view))
    }

    fn describe(&self) -> String {
        format!("CPU ({} threads)", rayon::current_num_threads())
    }
}

/// The wgpu backend on one device, which the style losses may share ([`Self::context`]).
pub struct WgpuRenderer {
    pub context: Arc<GpuContext>,
    kernels: GpuRenderer,
}

impl WgpuRenderer {
    /// Opens the best adapter and compiles the kernels.
    pub fn new() -> Result<Self, GpuError> {
        let context = Arc::new(GpuContext::new()?);
        let kernels = GpuRenderer::new(&context);
        Ok(Self { context, kernels })
    }
}

impl DifferentiableRenderer for WgpuRenderer {
    type Rendered = GpuRendered;

    fn render(
        &self,
        scene: &Scene,
        views: &[View],
        material: &Material,
    ) -> Result<Vec<Self::Rendered>, GpuError> {
        self.kernels
            .render_views(&self.context, scene, views, material)
    }

    fn coverage(&self, rendered: &Self::Rendered) -> Vec<bool> {
        rendered
            .raster
            .triangle
            .iter()
            .map(|&t| t != BACKGROUND)
            .collect()
    }

    fn image(&self, rendered: &Self::Rendered) -> Image {
        let size = rendered.raster.size;
        Image {
            width: size,
            height: size,
            pixels: rendered.image.clone(),
        }
    }

    fn backward(
        &self,
        scene: &Scene,
        views: &[View],
        material: &Material,
        rendered: &[Self::Rendered],
        grad_images: &[Image],
    ) -> Result<SceneGradient, GpuError> {
        (self.kernels).backward_views(&self.context, scene, views, material, rendered, grad_images)
    }

    fn vector_field(
        &self,
        rendered: &Self::Rendered,
        scene: &Scene,
        field: &[glam::Vec3],
        view: &View,
    ) -> Result<Vec<glam::Vec2>, GpuError> {
        self.kernels
            .vector_field_on(&self.context, scene, field, view, &rendered.raster)
    }

    fn describe(&self) -> String {
        self.context.describe()
    }
}
