//! meshstyle-gpu: the differentiable operations of meshstyle — the renderer R_θ(x) of Eq. 1,
//! the VGG16 feature net ([`vgg`]) and the style losses of Eq. 2 ([`style`]) — with a forward
//! and a backward pass each, on the CPU ([`cpu`]) and on wgpu ([`wgpu_backend`]), behind two
//! interfaces ([`DifferentiableRenderer`], [`style::StyleBackend`]).
//!
//! The renderer follows the four-stage deferred design of Laine et al. 2020 (*Modular
//! Primitives for High-Performance Differentiable Rendering*): rasterize (triangle id and depth
//! per pixel), interpolate (analytic barycentrics at pixel centres), shade (Blinn–Phong, light
//! at the camera) and antialias (analytic edge coverage between neighbouring pixels, which gives
//! the silhouette gradients). Each stage has a forward and a backward that compose.

pub mod context;
pub mod cpu;
pub mod image;
pub mod renderer;
pub mod scene;
pub mod style;
pub mod vgg;
pub mod wgpu_backend;

pub use context::{GpuContext, GpuError};
pub use image::Image;
pub use renderer::{CpuRenderer, DifferentiableRenderer, WgpuRenderer};
pub use scene::{Material, Scene, SceneGradient, View};
/// The wgpu version the kernels are built on, for callers that pass buffers.
pub use wgpu;
