//! What the renderer draws and what its backward pass returns.

use glam::{Vec2, Vec3};
use meshstyle_geom::Mesh;
use meshstyle_geom::camera::OrthoCamera;

/// A triangle mesh to render, with the per-triangle edge adjacency the antialiasing needs
/// ([`meshstyle_geom::topology::opposite_across_edges`]).
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    pub positions: &'a [Vec3],
    pub triangles: &'a [[u32; 3]],
    /// Per-vertex albedo; the material's base colour where `None`.
    pub colors: Option<&'a [Vec3]>,
    /// For each triangle edge k (opposite corner k), the neighbour's opposite vertex.
    pub opposite: &'a [[Option<u32>; 3]],
}

impl<'a> Scene<'a> {
    /// The scene of a mesh (its positions, triangles and colours, if any) with its edge
    /// adjacency.
    pub fn of_mesh(mesh: &'a Mesh, opposite: &'a [[Option<u32>; 3]]) -> Self {
        Self {
            positions: &mesh.positions,
            triangles: &mesh.triangles,
            colors: mesh.colors.as_deref(),
            opposite,
        }
    }
}

/// One orthographic view: a camera and a square image size in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub camera: OrthoCamera,
    pub size: u32,
}

impl View {
    /// Pulls a gradient w.r.t. a vertex's screen position back to its world position: screen
    /// x = (right·(p − t)/h + 1)·size/2 and y = (1 − up·(p − t)/h)·size/2 are affine in p.
    pub fn world_gradient(&self, grad_screen: Vec2) -> Vec3 {
        let scale = 0.5 * self.size as f32 / self.camera.half_extent;
        scale * (grad_screen.x * self.camera.right - grad_screen.y * self.camera.up)
    }
}

impl View {
    /// A world-space vector projected onto the image axes (x right, y down), in world units:
    /// (v · right, −v · up). The orientation control of Sec. 3.3 compares such screen-space
    /// directions with the rotated style images' directions.
    pub fn screen_direction(&self, v: Vec3) -> Vec2 {
        Vec2::new(v.dot(self.camera.right), -v.dot(self.camera.up))
    }
}

/// A specular (Blinn–Phong) material lit by a white light at the camera (Sec. 4 of the paper).
///
/// c = albedo ⊙ (ambient + diffuse · |n·d|) + specular · |n·d|^shininess, with d the unit vector
/// towards the camera (light, view and half vector all coincide). Two-sided: a surface seen from
/// behind (an open sheet's back, or triangles wound inwards) is lit as its front would be.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub base_color: Vec3,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    pub background: Vec3,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            base_color: Vec3::splat(0.8),
            ambient: 0.15,
            diffuse: 0.75,
            specular: 0.25,
            shininess: 16.0,
            background: Vec3::ONE,
        }
    }
}

/// Gradients of a scalar objective with respect to the scene's inputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneGradient {
    pub positions: Vec<Vec3>,
    /// Gradient per vertex colour (zeros when the scene has none).
    pub colors: Vec<Vec3>,
}
