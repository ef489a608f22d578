//! meshstyle-app: orchestration of meshstyle's commands on top of the geometry core and the
//! differentiable operations.
//!
//! So far: [`info`] (what `meshstyle info` reports about a mesh or sequence).

pub mod info;
