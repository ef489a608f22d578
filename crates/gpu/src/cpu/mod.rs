//! The CPU backend of the differentiable renderer: the four stages in plain Rust, views in
//! parallel (rayon). It is the fast path on machines whose only adapter is a software one and
//! the oracle the GPU backend is tested against.

pub mod antialias;
pub mod interpolate;
pub mod lanes;
pub mod rasterize;
pub mod shade;
pub mod style;
pub mod vgg;
pub mod winograd;

use glam::{Vec2, Vec3};
use meshstyle_geom::normals::{vertex_normals, vertex_normals_vjp};
use rayon::prelude::*;

use crate::image::Image;
use crate::scene::{Material, Scene, SceneGradient, View};
use antialias::Transfer;
use rasterize::{BACKGROUND, Raster};

/// What the forward pass of one view keeps for its backward pass.
#[derive(Clone, Debug)]
pub struct RenderedView {
    /// The final (antialiased) image.
    pub image: Image,
    raster: Raster,
    screen: Vec<Vec3>,
    shaded: Vec<Vec3>,
    transfers: Vec<Transfer>,
}

impl RenderedView {
    /// Stage 1's output: triangle ids and depths.
    pub fn raster(&self) -> &Raster {
        &self.raster
    }

    /// Per-pixel triangle ids ([`rasterize::BACKGROUND`] where none).
    pub fn triangle_ids(&self) -> &[u32] {
        &self.raster.triangle
    }

    /// The shaded colours before antialiasing (stage 3's output).
    pub fn shaded(&self) -> &[Vec3] {
        &self.shaded
    }

    /// For every pixel, whether the antialiasing stage writes or reads it.
    pub fn antialiased_pixels(&self) -> Vec<bool> {
        let mut touched = vec![false; self.shaded.len()];
        for transfer in &self.transfers {
            touched[transfer.target] = true;
            touched[transfer.source] = true;
        }
        touched
    }
}

fn pixel_centre(index: usize, size: usize) -> Vec2 {
    Vec2::new((index % size) as f32 + 0.5, (index / size) as f32 + 0.5)
}

fn screen_triangle(screen: &[Vec3], tri: [u32; 3]) -> [Vec2; 3] {
    tri.map(|i| screen[i as usize].truncate())
}

/// Renders every view of `scene` (forward pass).
pub fn render(scene: &Scene, views: &[View], material: &Material) -> Vec<RenderedView> {
    let normals = vertex_normals(scene.positions, scene.triangles);
    views
        .par_iter()
        .map(|view| render_view(scene, &normals, view, material))
        .collect()
}

fn albedo_at(scene: &Scene, tri: [u32; 3], b: [f32; 3], material: &Material) -> Vec3 {
    match scene.colors {
        Some(colors) => (0..3).map(|k| b[k] * colors[tri[k] as usize]).sum(),
        None => material.base_color,
    }
}

fn render_view(scene: &Scene, normals: &[Vec3], view: &View, material: &Material) -> RenderedView {
    let size = view.size as usize;
    let screen = rasterize::screen_vertices(scene.positions, &view.camera, view.size);
    let raster = rasterize::rasterize(&screen, scene.triangles, view.size);
    let towards_camera = view.camera.direction;
    let shaded: Vec<Vec3> = (0..size * size)
        .into_par_iter()
        .map(|p| {
            let t = raster.triangle[p];
            if t == BACKGROUND {
                return material.background;
            }
            let tri = scene.triangles[t as usize];
            let b = interpolate::barycentrics(pixel_centre(p, size), screen_triangle(&screen, tri));
            let m: Vec3 = (0..3).map(|k| b[k] * normals[tri[k] as usize]).sum();
            shade::shade(
                m,
                albedo_at(scene, tri, b, material),
                towards_camera,
                material,
            )
        })
        .collect();
    let transfers = antialias::transfers(&raster, &screen, scene.triangles, scene.opposite);
    let pixels = antialias::antialias(&shaded, &transfers);
    RenderedView {
        image: Image {
            width: view.size,
            height: view.size,
            pixels,
        },
        raster,
        screen,
        shaded,
        transfers,
    }
}

/// A flat render of the per-vertex vector `field` (Sec. 3.3): at every pixel centre the visible
/// triangle's barycentric interpolation of the field, projected to screen space
/// ([`View::screen_direction`]); zero on background. Occlusion is respected; no lighting.
pub fn render_vector_field(scene: &Scene, field: &[Vec3], view: &View) -> Vec<Vec2> {
    let screen = rasterize::screen_vertices(scene.positions, &view.camera, view.size);
    let raster = rasterize::rasterize(&screen, scene.triangles, view.size);
    field_on_raster(scene, field, view, &raster, &screen)
}

/// [`render_vector_field`] over the raster of `rendered`, a forward pass of the same scene
/// and view.
pub fn vector_field_of(
    rendered: &RenderedView,
    scene: &Scene,
    field: &[Vec3],
    view: &View,
) -> Vec<Vec2> {
    field_on_raster(scene, field, view, &rendered.raster, &rendered.screen)
}

fn field_on_raster(
    scene: &Scene,
    field: &[Vec3],
    view: &View,
    raster: &Raster,
    screen: &[Vec3],
) -> Vec<Vec2> {
    let size = view.size as usize;
    (0..size * size)
        .into_par_iter()
        .map(|p| match raster.triangle[p] {
            BACKGROUND => Vec2::ZERO,
            t => {
                let tri = scene.triangles[t as usize];
                let b =
                    interpolate::barycentrics(pixel_centre(p, size), screen_triangle(screen, tri));
                view.screen_direction((0..3).map(|k| b[k] * field[tri[k] as usize]).sum())
            }
        })
        .collect()
}

/// Backward pass: the gradient of f w.r.t. vertex positions and colours, given ∂f/∂image for
/// each rendered view.
pub fn backward(
    scene: &Scene,
    views: &[View],
    material: &Material,
    rendered: &[RenderedView],
    grad_images: &[Image],
) -> SceneGradient {
    let n = scene.positions.len();
    let normals = vertex_normals(scene.positions, scene.triangles);
    // The views run in parallel a thread's worth at a time and are added in view order, so the
    // sum does not depend on how rayon splits the work (a `reduce` groups it as it goes).
    let mut sums = [
        vec![Vec3::ZERO; n],
        vec![Vec3::ZERO; n],
        vec![Vec3::ZERO; n],
    ];
    let inputs: Vec<_> = views.iter().zip(rendered).zip(grad_images).collect();
    for batch in inputs.chunks(rayon::current_num_threads().max(1)) {
        let parts: Vec<_> = batch
            .par_iter()
            .map(|((view, rendered), grad)| {
                backward_view(scene, &normals, view, material, rendered, grad)
            })
            .collect();
        for (positions, normals, colors) in parts {
            for (sum, part) in sums.iter_mut().zip([positions, normals, colors]) {
                sum.iter_mut().zip(part).for_each(|(s, p)| *s += p);
            }
        }
    }
    let [grad_positions, grad_normals, grad_colors] = sums;
    let through_normals = vertex_normals_vjp(scene.positions, scene.triangles, &grad_normals);
    SceneGradient {
        positions: grad_positions
            .iter()
            .zip(&through_normals)
            .map(|(a, b)| *a + *b)
            .collect(),
        colors: grad_colors,
    }
}

/// One view's contribution: (∂f/∂positions through screen space, ∂f/∂normals, ∂f/∂colours).
fn backward_view(
    scene: &Scene,
    normals: &[Vec3],
    view: &View,
    material: &Material,
    rendered: &RenderedView,
    grad: &Image,
) -> (Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
    let n = scene.positions.len();
    let size = view.size as usize;
    let mut grad_screen = vec![Vec2::ZERO; n];
    let mut grad_normals = vec![Vec3::ZERO; n];
    let mut grad_colors = vec![Vec3::ZERO; n];
    // Stage 4 backward.
    let grad_shaded = antialias::antialias_vjp(
        &rendered.shaded,
        &rendered.transfers,
        &grad.pixels,
        &rendered.screen,
        &mut grad_screen,
    );
    // Stages 3 and 2 backward.
    let towards_camera = view.camera.direction;
    for (p, g) in grad_shaded.iter().enumerate() {
        let t = rendered.raster.triangle[p];
        if t == BACKGROUND || *g == Vec3::ZERO {
            continue;
        }
        let tri = scene.triangles[t as usize];
        let corners = screen_triangle(&rendered.screen, tri);
        let centre = pixel_centre(p, size);
        let b = interpolate::barycentrics(centre, corners);
        let m: Vec3 = (0..3).map(|k| b[k] * normals[tri[k] as usize]).sum();
        let albedo = albedo_at(scene, tri, b, material);
        let (grad_m, grad_albedo) = shade::shade_vjp(m, albedo, towards_camera, material, *g);
        let mut grad_b = [0.0f32; 3];
        for k in 0..3 {
            let v = tri[k] as usize;
            grad_b[k] += grad_m.dot(normals[v]);
            grad_normals[v] += b[k] * grad_m;
            if let Some(colors) = scene.colors {
                grad_b[k] += grad_albedo.dot(colors[v]);
                grad_colors[v] += b[k] * grad_albedo;
            }
        }
        for (k, gs) in interpolate::barycentrics_vjp(centre, corners, grad_b)
            .into_iter()
            .enumerate()
        {
            grad_screen[tri[k] as usize] += gs;
        }
    }
    let grad_positions = grad_screen
        .iter()
        .map(|g| view.world_gradient(*g))
        .collect();
    (grad_positions, grad_normals, grad_colors)
}
