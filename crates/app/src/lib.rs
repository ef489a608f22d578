//! meshstyle-app: orchestration of meshstyle's commands on top of the geometry core and the
//! differentiable operations.
//!
//! [`info`] (what `meshstyle info` reports), [`render`] (`meshstyle render`), [`style_image`]
//! (style images per level), [`stylize`] (`meshstyle stylize`: Algorithm 1 end to end) and
//! [`interrupt`] (a request to stop from outside).

pub mod farm;
pub mod info;
pub mod interrupt;
pub mod refine;
pub mod render;
pub mod style_image;
pub mod stylize;
