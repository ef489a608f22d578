//! The viewer's camera: an orthographic view orbiting the framing sphere's centre, as the
//! renderer's cameras do (the same framing, so a mesh looks as it does in preview.png).

use glam::{Vec2, Vec3};
use meshstyle_app::stylize::views::{Framing, MARGIN};
use meshstyle_geom::camera::{DEPTH_REACH, OrthoCamera, ViewDirection};
use meshstyle_gpu::View;

/// Azimuth and elevation in degrees, a zoom factor (1 frames the sphere) and a pan in units
/// of the sphere's radius along the image axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    pub azimuth: f32,
    pub elevation: f32,
    pub zoom: f32,
    pub pan: Vec2,
}

impl Default for Orbit {
    /// The three-quarter view of preview.png's first column.
    fn default() -> Self {
        Self {
            azimuth: 30.0,
            elevation: 20.0,
            zoom: 1.0,
            pan: Vec2::ZERO,
        }
    }
}

impl Orbit {
    /// The view of `framing` at `size` pixels.
    pub fn view(&self, framing: Framing, size: u32) -> View {
        let direction = ViewDirection::new(self.azimuth, self.elevation);
        let radius = framing.radius / self.zoom;
        let mut camera = OrthoCamera::framing(direction, framing.centre, radius, MARGIN);
        let shift: Vec3 = framing.radius * (self.pan.x * camera.right + self.pan.y * camera.up);
        camera.target -= shift;
        // The depth range the optimisation's views have, whatever the zoom: relief grown past
        // the sphere, or a larger mesh beside it, stays drawn.
        camera.half_depth = framing.radius * DEPTH_REACH;
        View { camera, size }
    }

    /// Dragging by `delta` pixels of a `size`-pixel view: orbit (half a turn across the view).
    pub fn rotate(&mut self, delta: Vec2, size: f32) {
        self.azimuth -= 180.0 * delta.x / size;
        self.elevation = (self.elevation + 180.0 * delta.y / size).clamp(-89.0, 89.0);
    }

    /// Panning by `delta` pixels: the mesh follows the pointer.
    pub fn translate(&mut self, delta: Vec2, size: f32) {
        let world_per_pixel = 2.0 * (1.0 + MARGIN) / (self.zoom * size);
        self.pan += Vec2::new(delta.x, -delta.y) * world_per_pixel;
    }

    /// Zooming by a factor (scroll), within 0.2× to 20×.
    pub fn scale(&mut self, factor: f32) {
        self.zoom = (self.zoom * factor).clamp(0.2, 20.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point 1.5 radii out of the framed sphere towards the camera lies within the depth
    /// range at any zoom (the CPU raster, which the viewer draws with, keeps depth in [0, 1]).
    #[test]
    fn relief_past_the_sphere_stays_within_the_depth_range() {
        let framing = Framing {
            centre: Vec3::new(1.0, 2.0, 3.0),
            radius: 2.0,
        };
        for zoom in [0.5, 1.0, 4.0] {
            let orbit = Orbit {
                zoom,
                ..Orbit::default()
            };
            let view = orbit.view(framing, 64);
            let near = framing.centre + view.camera.direction * (1.5 * framing.radius);
            let depth = view.camera.project(near, 64).z;
            assert!((0.0..=1.0).contains(&depth), "zoom {zoom}: depth {depth}");
        }
    }
}
