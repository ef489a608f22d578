//! meshstyle-app: orchestration of meshstyle's commands on top of the geometry core and the
//! differentiable operations.
//!
//! So far: [`info`] (what `meshstyle info` reports), [`render`] (`meshstyle render`) and
//! [`style_image`] (style images per level).

pub mod info;
pub mod render;
pub mod style_image;
