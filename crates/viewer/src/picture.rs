//! What the viewer draws of a mesh: the renderer's own forward pass (the CPU backend, the
//! shading of preview.png and of the optimisation's views) as an egui image, and a wireframe
//! of the edges facing the camera, projected with the same view.

use anyhow::Result;
use glam::Vec3;
use meshstyle_geom::Mesh;
use meshstyle_geom::normals::vertex_normals;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::{CpuRenderer, DifferentiableRenderer, Image, Material, Scene, View};

/// A mesh ready to draw: its topology and adjacency computed once, its positions and colours
/// replaceable (the live view updates them every few iterations).
pub struct Drawable {
    pub mesh: Mesh,
    opposite: Vec<[Option<u32>; 3]>,
    edges: Vec<[u32; 2]>,
}

impl Drawable {
    pub fn new(mesh: Mesh) -> Self {
        let opposite = opposite_across_edges(&mesh.triangles);
        let edges = unique_edges(&mesh.triangles);
        Self {
            mesh,
            opposite,
            edges,
        }
    }

    /// New positions (and colours) for the same triangles.
    pub fn update(&mut self, positions: Vec<Vec3>, colors: Option<Vec<Vec3>>) {
        self.mesh.positions = positions;
        self.mesh.colors = colors;
    }

    /// The mesh from `view`, rendered by the CPU backend.
    pub fn render(&self, view: View) -> Result<egui::ColorImage> {
        let scene = Scene::of_mesh(&self.mesh, &self.opposite);
        let renderer = CpuRenderer;
        let rendered = renderer.render(&scene, &[view], &Material::default())?;
        Ok(to_color_image(&renderer.image(&rendered[0])))
    }

    /// The edges of triangles facing the camera, in image pixels of `view`.
    pub fn wireframe(&self, view: View) -> Vec<[egui::Pos2; 2]> {
        let normals = vertex_normals(&self.mesh.positions, &self.mesh.triangles);
        let towards = view.camera.direction;
        let project = |v: u32| {
            let p = view
                .camera
                .project(self.mesh.positions[v as usize], view.size);
            egui::pos2(p.x, p.y)
        };
        self.edges
            .iter()
            .filter(|[a, b]| (normals[*a as usize] + normals[*b as usize]).dot(towards) > 0.0)
            .map(|&[a, b]| [project(a), project(b)])
            .collect()
    }
}

/// Each undirected edge of `triangles` once, smaller index first.
fn unique_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = triangles
        .iter()
        .flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]])
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// An image of the renderer (values in [0, 1], written to PNG as they are) for egui.
pub fn to_color_image(image: &Image) -> egui::ColorImage {
    egui::ColorImage::from_rgb(
        [image.width as usize, image.height as usize],
        &image.to_rgb8(),
    )
}
