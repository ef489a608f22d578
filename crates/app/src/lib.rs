//! meshstyle-app: orchestration of meshstyle's commands on top of the geometry core and the
//! differentiable operations.
//!
//! So far: [`info`] (what `meshstyle info` reports) and [`render`] (`meshstyle render`).

pub mod info;
pub mod render;
