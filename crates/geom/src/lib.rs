//! meshstyle-geom: the geometry core of meshstyle.
//!
//! Everything the optimisation of Haetinger et al. 2024 (*Controllable Neural Style Transfer for
//! Dynamic Meshes*) needs from meshes, independent of any renderer:
//!
//! - uniform Loop [`subdivision`], the [`bisection`] of long edges and Delaunay [`flips`]
//!   within planes, to give relief vertices of fair shape;
//! - [`Mesh`] and [`Sequence`] with readers and atomic writers for OBJ, PLY, OFF, STL and glTF ([`io`]);
//! - combinatorial and cotangent [`laplacian`]s and the sparse Cholesky of M = I + λL that
//!   implements the reparametrisation of Eq. 3–4 ([`smoothing`]);
//! - area-weighted vertex [`normals`] with their vector–Jacobian product, [`measure`]s (area,
//!   enclosed volume, bounding box) and [`topology`] (edges, components, defects);
//! - orthographic [`camera`] sampling (Poisson-disk directions), stochastic and user [`mask`]s
//!   (Sec. 3.5, 4.3), Shepard interpolation ([`shepard`]) and semi-Lagrangian [`transport`]
//!   (Eq. 6), orientation fields ([`orientation`], Sec. 3.3) and the local [`thickness`] that
//!   bounds the relief of thin parts;
//! - the [`weld`]ing of coincident vertices, for files that store a vertex per face corner,
//!   and a consistent, outward winding ([`winding`]) for files wound some one way, some the other;
//! - the sRGB transfer function between display and linear [`colour`] values.

pub mod bisection;
pub mod camera;
pub mod colour;
pub mod corner_sum;
pub mod error;
pub mod flips;
pub mod io;
pub mod laplacian;
pub mod mask;
pub mod measure;
pub mod mesh;
pub mod normals;
pub mod orientation;
pub mod polygon;
pub mod shapes;
pub mod shepard;
pub mod smoothing;
pub mod stats;
pub mod subdivision;
pub mod supernodal;
pub mod thickness;
pub mod topology;
pub mod transport;
pub mod weld;
pub mod winding;

pub use error::{GeomError, Result};
pub use mesh::{Mesh, Sequence};
