//! The wgpu backend of the renderer's stages, each checked against the CPU backend.
//!
//! So far the forward passes of stages 1–3: [`rasterize`] (render pipeline), and interpolate
//! and shade (compute kernels, [`render`]). The antialiasing kernel and the backward passes are
//! still to come; until then the CPU backend renders and differentiates.

pub mod buffers;
pub mod rasterize;
pub mod render;
pub mod shaders;
