//! Semi-Lagrangian transport of per-vertex quantities between frames (Sec. 3.4, Eq. 6).
//!
//! T(d_{t−1})(x_t) = I(P(x_t, −u), d_{t−1}): each vertex of frame t is traced back along its
//! velocity by one frame (a first-order Euler step P), and the previous frame's field is
//! Shepard-interpolated there from the k nearest vertices of frame t−1 ([`crate::shepard`]).
//! This works whether or not the two frames share topology (liquids do not).

use std::ops::{Add, Mul};

use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::mesh::Mesh;
use crate::shepard::ShepardInterpolator;

/// Where a frame's velocities came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VelocitySource {
    /// The file's own per-vertex velocity attribute.
    Attribute,
    /// First-order differences x_t − x_{t−1} (constant topology only).
    FrameDifference,
    /// Neither is available (changing topology without velocities): zero, so the transport
    /// reduces to Shepard interpolation at the same positions.
    Unavailable,
}

/// Per-vertex velocities (units per frame) of `frame`, given the previous frame: the file's
/// attribute where present, else first-order differences when topology is constant, else zero.
pub fn velocities(frame: &Mesh, previous: Option<&Mesh>) -> (Vec<Vec3>, VelocitySource) {
    if let Some(v) = &frame.velocities {
        return (v.clone(), VelocitySource::Attribute);
    }
    match previous {
        Some(prev) if prev.same_topology(frame) => (
            frame
                .positions
                .iter()
                .zip(&prev.positions)
                .map(|(x, x_prev)| *x - *x_prev)
                .collect(),
            VelocitySource::FrameDifference,
        ),
        _ => (
            vec![Vec3::ZERO; frame.positions.len()],
            VelocitySource::Unavailable,
        ),
    }
}

/// How many times the motion from `previous` to `frame` (same topology) `frame`'s velocity
/// attribute is: the median over the moving vertices of |v| / |x_t − x_{t−1}|, about 1 for
/// velocities per frame and the frame rate for velocities per second. `None` without an
/// attribute or shared topology, or where no vertex moves.
pub fn velocity_scale(frame: &Mesh, previous: &Mesh) -> Option<f32> {
    let velocities = frame.velocities.as_ref()?;
    if !previous.same_topology(frame) {
        return None;
    }
    let mut ratios: Vec<f32> = frame
        .positions
        .iter()
        .zip(&previous.positions)
        .zip(velocities)
        .filter_map(|((x, x_prev), v)| {
            let moved = x.distance(*x_prev);
            (moved > 0.0).then(|| v.length() / moved)
        })
        .filter(|r| r.is_finite())
        .collect();
    crate::measure::median(&mut ratios)
}

/// Transports `previous_values` (defined on `previous_positions`) to the vertices
/// `positions` moving with `velocities`: the value at x is the previous field at x − u·dt.
pub fn semi_lagrangian<T>(
    interpolator: &ShepardInterpolator,
    previous_values: &[T],
    positions: &[Vec3],
    velocities: &[Vec3],
    dt: f32,
) -> Result<Vec<T>>
where
    T: Copy + Send + Sync + Add<Output = T> + Mul<f32, Output = T>,
{
    if velocities.len() != positions.len() {
        return Err(GeomError::LengthMismatch {
            what: "velocities for transport".into(),
            expected: positions.len(),
            actual: velocities.len(),
        });
    }
    if previous_values.len() != interpolator.len() {
        return Err(GeomError::LengthMismatch {
            what: "previous frame's values for transport".into(),
            expected: interpolator.len(),
            actual: previous_values.len(),
        });
    }
    let departure: Vec<Vec3> = positions
        .iter()
        .zip(velocities)
        .map(|(x, u)| *x - *u * dt)
        .collect();
    Ok(interpolator.interpolate(previous_values, &departure))
}
