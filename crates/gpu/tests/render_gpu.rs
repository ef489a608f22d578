//! The wgpu backend against the CPU backend on the same inputs. These tests need an adapter;
//! without one they fail with the message of [`GpuContext::new`] and a pointer to scripts/test,
//! which installs one (Debian: mesa-vulkan-drivers libvulkan1), so CI always runs them on
//! lavapipe.

mod common;

use glam::Vec3;
use meshstyle_geom::camera::{DEPTH_REACH, OrthoCamera, ViewDirection, bounding_sphere};
use meshstyle_geom::{Mesh, io, shapes};
use meshstyle_gpu::GpuContext;
use meshstyle_gpu::View;
use meshstyle_gpu::cpu::rasterize::{self, BACKGROUND};
use meshstyle_gpu::wgpu_backend::rasterize::{Geometry, GpuRasterizer};

fn context() -> GpuContext {
    common::gpu_context()
}

fn spot() -> Mesh {
    io::read_mesh(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/meshes/spot.obj"),
    )
    .unwrap()
}

fn view(mesh: &Mesh, azimuth: f32, elevation: f32, size: u32) -> View {
    let (centre, radius) = bounding_sphere(&mesh.positions);
    View {
        camera: OrthoCamera::framing(ViewDirection::new(azimuth, elevation), centre, radius, 0.05),
        size,
    }
}

/// Compares GPU and CPU rasters; returns the number of pixels whose ids differ.
fn compare(context: &GpuContext, rasterizer: &GpuRasterizer, mesh: &Mesh, view: &View) -> usize {
    let gpu = rasterizer
        .rasterize(
            context,
            &Geometry::upload(context, &mesh.positions, &mesh.triangles).unwrap(),
            view,
        )
        .unwrap();
    let screen = rasterize::screen_vertices(&mesh.positions, &view.camera, view.size);
    let cpu = rasterize::rasterize(&screen, &mesh.triangles, view.size);
    let mut differing = 0;
    let n = view.size as usize;
    for p in 0..cpu.triangle.len() {
        if gpu.triangle[p] != cpu.triangle[p] {
            // A tie: the pixel centre lies on an edge of each triangle involved, to within the
            // GPU's sub-pixel snapping of vertices (1/256 px in Vulkan; 1/100 px allowed).
            let centre = glam::Vec2::new((p % n) as f32 + 0.5, (p / n) as f32 + 0.5);
            for t in [gpu.triangle[p], cpu.triangle[p]]
                .into_iter()
                .filter(|&t| t != BACKGROUND)
            {
                let c = mesh.triangles[t as usize].map(|v| screen[v as usize].truncate());
                let distance = (0..3)
                    .map(|k| {
                        let (a, b) = (c[k], c[(k + 1) % 3]);
                        (b - a).perp_dot(centre - a).abs() / (b - a).length()
                    })
                    .fold(f32::MAX, f32::min);
                assert!(
                    distance < 1e-2,
                    "pixel {p}: triangle {t}'s nearest edge is {distance} px away"
                );
            }
            differing += 1;
            continue;
        }
        if cpu.triangle[p] != BACKGROUND {
            assert!(
                (gpu.depth[p] - cpu.depth[p]).abs() < 1e-5,
                "pixel {p}: depth {} vs {}",
                gpu.depth[p],
                cpu.depth[p]
            );
        }
    }
    differing
}

#[test]
fn gpu_triangle_ids_match_the_cpu_except_at_ties() {
    let context = context();
    eprintln!("adapter: {}", context.describe());
    let rasterizer = GpuRasterizer::new(&context);
    for (mesh, name) in [(spot(), "spot"), (shapes::icosphere(3), "icosphere")] {
        for (az, el) in [(0.0, 0.0), (47.0, 23.0), (-120.0, -60.0)] {
            let view = view(&mesh, az, el, 64);
            let differing = compare(&context, &rasterizer, &mesh, &view);
            // Pixel centres lying (to f32 rounding) on a shared edge may go to either
            // triangle: the GPU's top-left rule and the CPU's inclusive test differ there.
            // That is a handful of pixels in 4096.
            assert!(
                differing <= 8,
                "{name} ({az}, {el}): {differing} pixels differ"
            );
        }
    }
}

/// The unit sphere and a sphere of radius 0.3 at z = `front` before it, as one mesh, with the
/// front sphere's first triangle.
fn sphere_with_one_in_front(front: f32) -> (Mesh, u32) {
    let mut mesh = shapes::icosphere(2);
    let mut small = shapes::icosphere(1);
    small
        .positions
        .iter_mut()
        .for_each(|p| *p = *p * 0.3 + Vec3::new(0.0, 0.0, front));
    let (offset, first_front) = (mesh.vertex_count() as u32, mesh.triangles.len() as u32);
    mesh.positions.extend(small.positions);
    mesh.triangles
        .extend(small.triangles.iter().map(|t| t.map(|v| v + offset)));
    (mesh, first_front)
}

#[test]
fn gpu_occlusion_and_empty_views() {
    let context = context();
    let rasterizer = GpuRasterizer::new(&context);
    let (mesh, first_front) = sphere_with_one_in_front(1.5);
    let v = view(&mesh, 0.0, 0.0, 32);
    let raster = rasterizer
        .rasterize(
            &context,
            &Geometry::upload(&context, &mesh.positions, &mesh.triangles).unwrap(),
            &v,
        )
        .unwrap();
    let centre = v.camera.project(Vec3::new(0.0, 0.0, 1.5), 32);
    assert!(
        raster.triangle[centre.y as usize * 32 + centre.x as usize] >= first_front,
        "the front sphere wins"
    );
    assert_eq!(raster.triangle[0], BACKGROUND);
    let away = View {
        camera: OrthoCamera::framing(ViewDirection::new(0.0, 0.0), Vec3::splat(40.0), 1.0, 0.1),
        size: 16,
    };
    let empty = rasterizer
        .rasterize(
            &context,
            &Geometry::upload(&context, &mesh.positions, &mesh.triangles).unwrap(),
            &away,
        )
        .unwrap();
    assert!(empty.triangle.iter().all(|&t| t == BACKGROUND));
    let no_triangles = rasterizer
        .rasterize(
            &context,
            &Geometry::upload(&context, &mesh.positions, &[]).unwrap(),
            &v,
        )
        .unwrap();
    assert!(no_triangles.triangle.iter().all(|&t| t == BACKGROUND));
}

/// Relief grown past the framed sphere towards the camera (a preset without a relief bound) is
/// drawn by both backends alike: the view volume reaches [`DEPTH_REACH`] radii in depth, where
/// at the image's 5% margin the GPU clipped a part 1.5 radii out and the CPU drew it.
#[test]
fn relief_past_the_framed_sphere_is_drawn_by_both_backends() {
    let context = context();
    let rasterizer = GpuRasterizer::new(&context);
    let (mesh, first_front) = sphere_with_one_in_front(1.6);
    // Framed as the unit sphere was, before the relief grew out of it.
    let v = View {
        camera: OrthoCamera::framing(ViewDirection::new(0.0, 0.0), Vec3::ZERO, 1.0, 0.05),
        size: 32,
    };
    const { assert!(DEPTH_REACH >= 2.0) };
    let centre = v.camera.project(Vec3::new(0.0, 0.0, 1.9), 32);
    let p = centre.y as usize * 32 + centre.x as usize;
    let gpu = rasterizer
        .rasterize(
            &context,
            &Geometry::upload(&context, &mesh.positions, &mesh.triangles).unwrap(),
            &v,
        )
        .unwrap();
    let screen = rasterize::screen_vertices(&mesh.positions, &v.camera, v.size);
    let cpu = rasterize::rasterize(&screen, &mesh.triangles, v.size);
    assert!(
        gpu.triangle[p] >= first_front,
        "the GPU clipped the front part"
    );
    assert!(
        cpu.triangle[p] >= first_front,
        "the CPU lost the front part"
    );
    assert!(compare(&context, &rasterizer, &mesh, &v) <= 8);
}

#[test]
fn gpu_rejects_views_larger_than_the_adapter_allows() {
    let context = context();
    let rasterizer = GpuRasterizer::new(&context);
    let mesh = shapes::tetrahedron();
    let too_big = context.limits.max_texture_dimension_2d + 1;
    let error = rasterizer
        .rasterize(
            &context,
            &Geometry::upload(&context, &mesh.positions, &mesh.triangles).unwrap(),
            &view(&mesh, 0.0, 0.0, too_big),
        )
        .unwrap_err();
    let limit = too_big - 1;
    assert!(
        error.to_string().contains(&format!(
            "a {too_big}×{too_big} view needs {too_big} px, more than the adapter's \
             max_texture_dimension_2d of {limit} px"
        )),
        "{error}"
    );
}

/// Compares the GPU's shaded pixels with the CPU's where both saw the same triangle, and the
/// antialiased pixels where the pixel's four neighbours agree too; returns how many of each.
fn compare_pixels(
    gpu: &meshstyle_gpu::wgpu_backend::render::GpuRendered,
    cpu_view: &meshstyle_gpu::cpu::RenderedView,
    n: usize,
) -> (usize, usize) {
    let (mut compared, mut compared_final) = (0, 0);
    for p in 0..gpu.shaded.len() {
        if gpu.raster.triangle[p] != cpu_view.triangle_ids()[p] {
            continue; // a tie pixel (see gpu_triangle_ids_match_the_cpu_except_at_ties)
        }
        let difference = (gpu.shaded[p] - cpu_view.shaded()[p]).abs().max_element();
        assert!(
            difference < 1e-4,
            "pixel {p}: GPU {} vs CPU {}",
            gpu.shaded[p],
            cpu_view.shaded()[p]
        );
        compared += 1;
        let neighbours = common::four_neighbours(p, n, n);
        if neighbours
            .iter()
            .flatten()
            .all(|&q| gpu.raster.triangle[q] == cpu_view.triangle_ids()[q])
        {
            let difference = (gpu.image[p] - cpu_view.image.pixels[p])
                .abs()
                .max_element();
            assert!(
                difference < 1e-4,
                "antialiased pixel {p}: GPU {} vs CPU {}",
                gpu.image[p],
                cpu_view.image.pixels[p]
            );
            compared_final += 1;
        }
    }
    (compared, compared_final)
}

#[test]
fn gpu_shading_and_antialiasing_match_the_cpu() {
    use meshstyle_geom::topology::opposite_across_edges;
    use meshstyle_gpu::wgpu_backend::render::GpuRenderer;
    use meshstyle_gpu::{Material, Scene, cpu};
    let context = context();
    let renderer = GpuRenderer::new(&context);
    let tinted = |mesh: &Mesh| -> Vec<Vec3> {
        mesh.positions
            .iter()
            .map(|p| (*p * 0.5 + Vec3::splat(0.5)).clamp(Vec3::ZERO, Vec3::ONE))
            .collect()
    };
    let (spot, sphere) = (spot(), shapes::icosphere(2));
    let cases = [
        (spot.clone(), None),
        (spot.clone(), Some(tinted(&spot))),
        (sphere.clone(), Some(tinted(&sphere))),
        // Wound inwards: every visible normal faces away (two-sided shading).
        (inward(&sphere), Some(tinted(&sphere))),
    ];
    for (mut mesh, colors) in cases {
        mesh.colors = colors;
        let opposite = opposite_across_edges(&mesh.triangles);
        let scene = Scene::of_mesh(&mesh, &opposite);
        let material = Material::default();
        for (az, el) in [(30.0, 10.0), (-150.0, 45.0)] {
            let v = view(&mesh, az, el, 64);
            let gpu = renderer
                .render_views(&context, &scene, &[v], &material)
                .unwrap()
                .remove(0);
            let cpu_view = &cpu::render(&scene, &[v], &material)[0];
            let (compared, compared_final) = compare_pixels(&gpu, cpu_view, 64);
            assert!(
                compared > 4000 && compared_final > 3900,
                "compared {compared} and {compared_final} pixels"
            );
            let touched = cpu_view.antialiased_pixels().iter().filter(|&&t| t).count();
            // Spot's triangles are about a pixel at 64², so only part of its outline finds its
            // silhouette edge in the near pixel's own triangle; the sphere's are larger.
            assert!(
                touched > 20,
                "the view has silhouettes: {touched} pixels antialiased"
            );
        }
    }
}

#[test]
fn gpu_gradients_match_the_cpu() {
    use meshstyle_gpu::wgpu_backend::render::{Atomics, GpuRenderer};
    let context = context();
    let mut modes = vec![Atomics::CompareExchange];
    if context.has_float_atomics() {
        modes.push(Atomics::Native);
    }
    for atomics in modes {
        eprintln!("scatter-add: {atomics:?}");
        gradients_match_the_cpu(&context, &GpuRenderer::with_atomics(&context, atomics));
    }
}

/// A `size`² image of seeded values in [−1, 1].
fn random_image(size: usize, seed: u64) -> meshstyle_gpu::Image {
    let mut seed = seed;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    meshstyle_gpu::Image {
        width: size as u32,
        height: size as u32,
        pixels: (0..size * size)
            .map(|_| Vec3::new(next(), next(), next()))
            .collect(),
    }
}

fn gradients_match_the_cpu(
    context: &GpuContext,
    renderer: &meshstyle_gpu::wgpu_backend::render::GpuRenderer,
) {
    use meshstyle_geom::topology::opposite_across_edges;
    use meshstyle_gpu::wgpu_backend::render::GpuRendered;
    use meshstyle_gpu::{Material, Scene, cpu};
    let sphere = coloured_icosphere();
    for (mesh, az, el) in [
        (spot(), 0.0, 0.0),
        (sphere.clone(), 0.0, 0.0),
        (inward(&sphere), 0.0, 0.0),
        (sphere, 63.0, 31.0),
    ] {
        let opposite = opposite_across_edges(&mesh.triangles);
        let scene = Scene::of_mesh(&mesh, &opposite);
        let material = Material::default();
        // Two views, so that the sums over views (one normals VJP of their sum) are checked.
        let views = [
            view(&mesh, az, el, 64),
            view(&mesh, az + 100.0, el - 40.0, 64),
        ];
        let grads = [random_image(64, 17), random_image(64, 29)];
        // The same inputs for both backward passes: the CPU's forward pass (a tie pixel of the
        // GPU raster would feed other vertices).
        let cpu_forward = cpu::render(&scene, &views, &material);
        let forward: Vec<GpuRendered> = (cpu_forward.iter())
            .map(|f| GpuRendered {
                raster: f.raster().clone(),
                shaded: f.shaded().to_vec(),
                image: f.image.pixels.clone(),
            })
            .collect();
        let gpu = renderer
            .backward_views(context, &scene, &views, &material, &forward, &grads)
            .unwrap();
        let cpu = cpu::backward(&scene, &views, &material, &cpu_forward, &grads);
        assert_vertex_gradients_agree("positions", &gpu.positions, &cpu.positions, true);
        assert_vertex_gradients_agree("colours", &gpu.colors, &cpu.colors, false);
    }
}

/// `mesh` with every triangle wound the other way, so that its normals point inwards.
fn inward(mesh: &Mesh) -> Mesh {
    let mut inward = mesh.clone();
    inward.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    inward
}

/// An icosphere of 162 vertices coloured by position.
fn coloured_icosphere() -> meshstyle_geom::Mesh {
    let mut sphere = shapes::icosphere(2);
    sphere.colors = Some(
        sphere
            .positions
            .iter()
            .map(|p| (*p * 0.5 + Vec3::splat(0.5)).clamp(Vec3::ZERO, Vec3::ONE))
            .collect(),
    );
    sphere
}

/// Asserts per-vertex agreement to 1e-3 of the largest CPU entry (the GPU sums with atomics,
/// in another order); `nonzero` asks that the gradient is not trivially zero.
fn assert_vertex_gradients_agree(name: &str, gpu: &[Vec3], cpu: &[Vec3], nonzero: bool) {
    let scale = cpu
        .iter()
        .map(|g| g.abs().max_element())
        .fold(0.0, f32::max);
    assert!(
        scale > 0.0 || !nonzero,
        "{name}: the gradient is not trivially zero"
    );
    for (k, (x, y)) in gpu.iter().zip(cpu).enumerate() {
        assert!(
            (*x - *y).abs().max_element() <= 1e-3 * scale.max(1e-6),
            "{name} of vertex {k}: GPU {x} vs CPU {y}"
        );
    }
}

#[test]
fn buffers_beyond_the_binding_limit_are_refused_with_the_limit_named() {
    let context = context();
    let limit = context.limits.max_storage_buffer_binding_size;
    assert!(
        context
            .check_storage_size("vertex positions", limit)
            .is_ok()
    );
    let error = context
        .check_storage_size("vertex positions", limit + 1)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("max_storage_buffer_binding_size") && error.contains("vertex positions"),
        "{error}"
    );
}

#[test]
fn the_shared_interface_renders_the_same_on_both_backends() {
    use meshstyle_geom::topology::opposite_across_edges;
    use meshstyle_gpu::{CpuRenderer, DifferentiableRenderer, Material, Scene, WgpuRenderer};
    let gpu = WgpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let mesh = shapes::icosphere(2);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let views = [view(&mesh, 0.0, 0.0, 32), view(&mesh, 90.0, 30.0, 32)];
    let material = Material::default();
    let (a, b) = (
        gpu.render(&scene, &views, &material).unwrap(),
        CpuRenderer.render(&scene, &views, &material).unwrap(),
    );
    assert_eq!(a.len(), 2, "one result per view of the batch");
    for (x, y) in a.iter().zip(&b) {
        let (x, y) = (gpu.image(x), CpuRenderer.image(y));
        let close = x
            .pixels
            .iter()
            .zip(&y.pixels)
            .filter(|(p, q)| (**p - **q).abs().max_element() < 1e-3)
            .count();
        assert!(
            close >= x.pixels.len() - 16,
            "{close} of {} pixels agree",
            x.pixels.len()
        );
    }
}

#[test]
fn vector_fields_render_flat_in_screen_space_on_both_backends() {
    use meshstyle_geom::topology::opposite_across_edges;
    use meshstyle_gpu::wgpu_backend::render::GpuRenderer;
    use meshstyle_gpu::{Scene, cpu};
    let context = context();
    let renderer = GpuRenderer::new(&context);
    // A big sphere with the field "world +X" behind a small one with the field "world +Y".
    let mut mesh = shapes::icosphere(2);
    let back = mesh.vertex_count();
    let mut front = shapes::icosphere(1);
    front
        .positions
        .iter_mut()
        .for_each(|p| *p = *p * 0.3 + Vec3::new(0.0, 0.0, 1.5));
    mesh.triangles
        .extend(front.triangles.iter().map(|t| t.map(|v| v + back as u32)));
    mesh.positions.extend(front.positions);
    let field: Vec<Vec3> = (0..mesh.vertex_count())
        .map(|v| if v < back { Vec3::X } else { Vec3::Y })
        .collect();
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let v = view(&mesh, 0.0, 0.0, 32);
    let cpu_field = cpu::render_vector_field(&scene, &field, &v);
    let gpu_field = renderer
        .render_vector_field(&context, &scene, &field, &v)
        .unwrap();
    // Seen from the front, world +X is image right and world +Y is image up (y down: −1).
    let at = |p: Vec3| {
        let s = v.camera.project(p, 32);
        s.y as usize * 32 + s.x as usize
    };
    assert!(
        (cpu_field[at(Vec3::new(0.0, 0.0, 1.5))] - glam::Vec2::new(0.0, -1.0)).length() < 1e-4,
        "the front sphere occludes"
    );
    assert!((cpu_field[at(Vec3::new(0.7, 0.0, 0.7))] - glam::Vec2::new(1.0, 0.0)).length() < 1e-4);
    assert_eq!(cpu_field[0], glam::Vec2::ZERO, "background");
    let agreeing = cpu_field
        .iter()
        .zip(&gpu_field)
        .filter(|(a, b)| (**a - **b).length() < 1e-4)
        .count();
    assert!(agreeing >= 32 * 32 - 8, "{agreeing} of 1024 pixels agree");
}

#[test]
fn a_one_and_a_half_million_triangle_mesh_renders_and_differentiates_at_1024() {
    use meshstyle_geom::topology::opposite_across_edges;
    use meshstyle_gpu::{DifferentiableRenderer, Image, Material, Scene, WgpuRenderer};
    let gpu = WgpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let mesh = shapes::torus(1000, 750, 0.35);
    assert_eq!(mesh.triangles.len(), 1_500_000);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let views = [view(&mesh, 20.0, 50.0, 1024)];
    let material = Material::default();
    let rendered = gpu.render(&scene, &views, &material).unwrap();
    let image = gpu.image(&rendered[0]);
    let covered = image
        .pixels
        .iter()
        .filter(|c| **c != material.background)
        .count();
    assert!(
        covered > 1024 * 1024 / 5,
        "the torus covers {covered} pixels"
    );
    let grad = [Image::filled(1024, 1024, Vec3::splat(1e-3))];
    let gradient = gpu
        .backward(&scene, &views, &material, &rendered, &grad)
        .unwrap();
    assert!(gradient.positions.iter().all(|g| g.is_finite()));
    assert!(gradient.positions.iter().any(|g| *g != Vec3::ZERO));
}

#[test]
fn gpu_degenerate_triangles_produce_no_nan() {
    use meshstyle_geom::topology::opposite_across_edges;
    use meshstyle_gpu::{DifferentiableRenderer, Image, Material, Scene, WgpuRenderer};
    let gpu = WgpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let mut mesh = shapes::icosphere(1);
    let n = mesh.vertex_count() as u32;
    mesh.triangles.push([0, 0, 1]);
    mesh.positions.push(mesh.positions[2]);
    mesh.triangles.push([2, n, 3]);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let views = [view(&mesh, 10.0, 10.0, 32), view(&mesh, 200.0, -60.0, 32)];
    let material = Material::default();
    let rendered = gpu.render(&scene, &views, &material).unwrap();
    assert!(
        rendered
            .iter()
            .all(|r| gpu.image(r).pixels.iter().all(|c| c.is_finite()))
    );
    let grads: Vec<Image> = (0..2)
        .map(|_| Image::filled(32, 32, Vec3::splat(0.5)))
        .collect();
    let gradient = gpu
        .backward(&scene, &views, &material, &rendered, &grads)
        .unwrap();
    assert!(gradient.positions.iter().all(|g| g.is_finite()));
}
