//! The wgpu backend of the renderer's stages, each checked against the CPU backend.
//!
//! So far: stage 1, [`rasterize`]. The interpolate, shade and antialias kernels and the
//! backward passes are still to come; until then the CPU backend renders.

pub mod rasterize;
