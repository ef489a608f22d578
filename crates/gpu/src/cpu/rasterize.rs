//! Stage 1, rasterize: the visible triangle and its depth at every pixel centre.
//!
//! Pixel (x, y) has its centre at (x + ½, y + ½) in the screen coordinates of
//! [`OrthoCamera::project`]. A centre belongs to a triangle when all three barycentric
//! coordinates are ≥ 0; of several such triangles the nearest (smallest depth) wins, ties going
//! to the smaller triangle index so the result does not depend on the order of work. This
//! stage is piecewise constant in the vertex positions and has no backward pass: the
//! derivatives come from the analytic barycentrics (interpolate) and edges (antialias).

use glam::{Vec2, Vec3};
use meshstyle_geom::camera::OrthoCamera;
use rayon::prelude::*;

/// The id of pixels no triangle covers.
pub const BACKGROUND: u32 = u32::MAX;

/// Per-pixel triangle ids and depths of one view.
#[derive(Clone, Debug, PartialEq)]
pub struct Raster {
    pub size: u32,
    /// Triangle index per pixel, [`BACKGROUND`] where none.
    pub triangle: Vec<u32>,
    /// Depth in [0, 1] per pixel (1 for background).
    pub depth: Vec<f32>,
}

/// Screen coordinates (x right, y down, in pixels) and depth of every vertex.
pub fn screen_vertices(positions: &[Vec3], camera: &OrthoCamera, size: u32) -> Vec<Vec3> {
    positions.iter().map(|&p| camera.project(p, size)).collect()
}

/// Twice the signed area of the screen triangle (a, b, c): cross2(b − a, c − a).
pub fn signed_area(a: Vec2, b: Vec2, c: Vec2) -> f32 {
    (b - a).perp_dot(c - a)
}

/// Rasterizes `triangles` with screen-space vertices `screen` into a `size`×`size` raster.
pub fn rasterize(screen: &[Vec3], triangles: &[[u32; 3]], size: u32) -> Raster {
    let n = size as usize;
    // Bin triangles by the rows they touch, then fill rows in parallel.
    let mut rows: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| screen[i as usize]);
        let area = signed_area(a.truncate(), b.truncate(), c.truncate());
        if area.is_nan() || area.abs() <= 1e-12 {
            continue; // degenerate (or NaN) in screen space: covers no pixel centre
        }
        let (lo, hi) = (a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y));
        let first = (lo - 0.5).ceil().max(0.0) as usize;
        let last = ((hi - 0.5).floor() as i64).min(n as i64 - 1);
        for row in first as i64..=last {
            rows[row as usize].push(t as u32);
        }
    }
    let mut triangle = vec![BACKGROUND; n * n];
    let mut depth = vec![1.0f32; n * n];
    triangle
        .par_chunks_mut(n)
        .zip(depth.par_chunks_mut(n))
        .zip(rows.par_iter())
        .enumerate()
        .for_each(|(y, ((ids, depths), candidates))| {
            let py = y as f32 + 0.5;
            for &t in candidates {
                let [a, b, c] = triangles[t as usize].map(|i| screen[i as usize]);
                let (lo, hi) = (a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x));
                let first = (lo - 0.5).ceil().max(0.0) as usize;
                let last = ((hi - 0.5).floor() as i64).min(n as i64 - 1);
                for x in first as i64..=last {
                    let p = Vec2::new(x as f32 + 0.5, py);
                    let Some(w) = barycentrics_if_inside(p, [a, b, c]) else {
                        continue;
                    };
                    let z = w[0] * a.z + w[1] * b.z + w[2] * c.z;
                    let x = x as usize;
                    // The view volume's depth is [0, 1], as the GPU clips it.
                    if z >= 0.0 && (z < depths[x] || (z == depths[x] && t < ids[x])) {
                        depths[x] = z;
                        ids[x] = t;
                    }
                }
            }
        });
    Raster {
        size,
        triangle,
        depth,
    }
}

/// The barycentrics of `p` in the screen triangle when `p` is inside or on its boundary.
fn barycentrics_if_inside(p: Vec2, [a, b, c]: [Vec3; 3]) -> Option<[f32; 3]> {
    let w = super::interpolate::barycentrics(p, [a.truncate(), b.truncate(), c.truncate()]);
    w.iter().all(|&v| v >= 0.0).then_some(w)
}
