//! The wgpu backend: the renderer's four stages ([`rasterize`], [`render`]), VGG16 ([`vgg`]) and
//! the style losses ([`style`]), each checked against the CPU backend.

pub mod bindings;
pub mod buffers;
pub mod rasterize;
pub mod render;
pub mod shaders;
pub mod style;
pub mod uniforms;
pub mod vgg;
