//! The CPU renderer: stage-wise and whole-chain gradient checks against central finite
//! differences, occlusion, background and degenerate input.
//!
//! Objective: f = Σ_p w_p · c_p with fixed pseudo-random weights w (a smooth scalar of the
//! image). Directional derivatives along random perturbations of all vertices are compared,
//! which averages out the rare pixel centres an edge crosses within ±h (there the image is
//! continuous but not differentiable).

mod common;

use glam::{Vec2, Vec3};
use meshstyle_geom::camera::{OrthoCamera, ViewDirection, bounding_sphere};
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_geom::{Mesh, shapes};
use meshstyle_gpu::cpu::{self, antialias, interpolate, rasterize, shade};
use meshstyle_gpu::{Image, Material, Scene, View};

/// Deterministic pseudo-random numbers in [−1, 1) (SplitMix64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn vec3(&mut self) -> Vec3 {
        Vec3::new(self.next(), self.next(), self.next())
    }
}

fn views_of(mesh: &Mesh, size: u32, directions: &[(f32, f32)]) -> Vec<View> {
    let (centre, radius) = bounding_sphere(&mesh.positions);
    directions
        .iter()
        .map(|&(az, el)| View {
            camera: OrthoCamera::framing(ViewDirection::new(az, el), centre, radius, 0.1),
            size,
        })
        .collect()
}

fn weights(size: u32, seed: u64) -> Image {
    let mut rng = Rng(seed);
    Image {
        width: size,
        height: size,
        pixels: (0..size * size).map(|_| rng.vec3()).collect(),
    }
}

/// f(positions) = Σ_views Σ_p w_p · c_p.
fn objective(
    mesh: &Mesh,
    positions: &[Vec3],
    views: &[View],
    material: &Material,
    w: &[Image],
) -> f64 {
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene {
        positions,
        triangles: &mesh.triangles,
        colors: mesh.colors.as_deref(),
        opposite: &opposite,
    };
    cpu::render(&scene, views, material)
        .iter()
        .zip(w)
        .map(|(r, w)| r.image.weighted_sum(w))
        .sum()
}

/// Compares analytic and central-difference directional derivatives along `directions` random
/// perturbations of single vertices; returns the worst relative error over the directions where
/// the image is smooth within ±h.
///
/// The rendered image is continuous but only piecewise smooth in the vertex positions (an edge
/// crossing a pixel centre switches the pixel's triangle; a silhouette edge may stop being one
/// when its neighbour unfolds), so a perturbation that meets such an event within ±h gives a
/// meaningless difference quotient. Those directions are recognised by the quotients at h and
/// h/2 disagreeing (by more than 0.5%) and are skipped; at least half must remain.
fn check_chain(
    mesh: &Mesh,
    views: &[View],
    material: &Material,
    w: &[Image],
    h: f32,
    directions: usize,
) -> Accuracy {
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(mesh, &opposite);
    let rendered = cpu::render(&scene, views, material);
    let gradient = cpu::backward(&scene, views, material, &rendered, w).positions;
    assert!(gradient.iter().all(|g| g.is_finite()));
    let mut rng = Rng(99);
    // Perturb one vertex at a time, the ones with the largest gradients (so few events can
    // happen within ±h), along random directions.
    let mut by_gradient: Vec<usize> = (0..mesh.vertex_count()).collect();
    by_gradient.sort_by(|&a, &b| gradient[b].length().total_cmp(&gradient[a].length()));
    by_gradient.truncate(directions);
    let quotients: Vec<(f64, f64, f64)> = by_gradient
        .iter()
        .cycle()
        .take(directions)
        .map(|&vertex| {
            let mut delta = vec![Vec3::ZERO; mesh.vertex_count()];
            delta[vertex] = rng.vec3();
            let analytic: f64 = gradient
                .iter()
                .zip(&delta)
                .map(|(g, d)| g.as_dvec3().dot(d.as_dvec3()))
                .sum();
            assert!(
                analytic.abs() > 1e-3,
                "the check must see a non-trivial derivative: {analytic}"
            );
            let quotient = |h: f32| central_difference(mesh, &delta, h, views, material, w);
            (analytic, quotient(h), quotient(0.5 * h))
        })
        .collect();
    accuracy(&quotients, h)
}

/// (f(x + h δ) − f(x − h δ)) / 2h for the weighted image sum f.
fn central_difference(
    mesh: &Mesh,
    delta: &[Vec3],
    h: f32,
    views: &[View],
    material: &Material,
    w: &[Image],
) -> f64 {
    let shifted = |s: f32| -> Vec<Vec3> {
        mesh.positions
            .iter()
            .zip(delta)
            .map(|(p, d)| *p + *d * s)
            .collect()
    };
    (objective(mesh, &shifted(h), views, material, w)
        - objective(mesh, &shifted(-h), views, material, w))
        / (2.0 * h as f64)
}

/// The errors of the analytic derivatives against the quotients at h/2, over the directions
/// (analytic, quotient at h, quotient at h/2) where the two quotients agree.
fn accuracy(quotients: &[(f64, f64, f64)], h: f32) -> Accuracy {
    let directions = quotients.len();
    // Relative errors with a floor of 5% of the largest derivative, so that the f32 image's
    // rounding (≈1e-2 absolute in the quotients) does not dominate for tiny derivatives.
    let scale = quotients
        .iter()
        .map(|(a, _, _)| a.abs())
        .fold(0.0, f64::max);
    let relative = |x: f64, reference: f64| x.abs() / (reference.abs() + 0.05 * scale);
    // A kink (pixel centre crossing an edge) or jump within ±h shows as coarse ≠ fine.
    let pairs: Vec<(f64, f64)> = quotients
        .iter()
        .filter(|(_, coarse, fine)| relative(coarse - fine, *fine) < 5e-3)
        .map(|&(a, _, fine)| (a, fine))
        .collect();
    assert!(
        2 * pairs.len() >= directions,
        "only {} of {directions} directions were smooth within ±{h}",
        pairs.len()
    );
    let mut errors: Vec<f64> = pairs.iter().map(|(a, n)| relative(a - n, *n)).collect();
    errors.sort_by(f64::total_cmp);
    Accuracy {
        median: errors[errors.len() / 2],
        worst: errors[errors.len() - 1],
    }
}

/// Relative errors of the analytic directional derivatives over the smooth directions.
#[derive(Debug)]
struct Accuracy {
    median: f64,
    worst: f64,
}

impl Accuracy {
    /// Tolerances: the median error must be below 1% and the worst below 8%. A kink exactly at
    /// the unperturbed position (a pixel centre on an edge) biases every difference quotient by
    /// half the slope change and cannot be filtered out, so single directions may be off by a
    /// few per cent; a wrong or missing term shifts most directions by O(1), which the median
    /// catches.
    fn assert_within_tolerance(&self, what: &str) {
        assert!(
            self.median < 1e-2 && self.worst < 8e-2,
            "{what}: relative errors {self:?}"
        );
    }
}

fn jittered_sphere(subdivisions: u32, seed: u64) -> Mesh {
    let mut mesh = shapes::icosphere(subdivisions);
    let mut rng = Rng(seed);
    mesh.positions
        .iter_mut()
        .for_each(|p| *p *= 1.0 + 0.1 * rng.next());
    mesh
}

/// Flat material: the image is the albedo on the mesh and the background elsewhere, so only
/// the antialiasing (silhouette) term depends on vertex positions.
fn flat() -> Material {
    Material {
        ambient: 1.0,
        diffuse: 0.0,
        specular: 0.0,
        base_color: Vec3::new(0.9, 0.5, 0.2),
        background: Vec3::new(0.1, 0.2, 0.3),
        ..Material::default()
    }
}

/// Weights that are zero on background pixels and on (and next to) every pixel an antialiasing
/// transfer writes or reads, so only the shading of interior pixels counts.
fn interior_weights(mesh: &Mesh, views: &[View], material: &Material, seed: u64) -> Vec<Image> {
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(mesh, &opposite);
    cpu::render(&scene, views, material)
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let size = r.image.width;
            let ids = r.triangle_ids();
            let touched = r.antialiased_pixels();
            let mut w = weights(size, seed + k as u64);
            let s = size as usize;
            for p in 0..s * s {
                let neighbours = common::four_neighbours(p, s, s);
                let near_antialiasing =
                    touched[p] || neighbours.iter().flatten().any(|&q| touched[q]);
                if ids[p] == rasterize::BACKGROUND || near_antialiasing {
                    w.pixels[p] = Vec3::ZERO;
                }
            }
            w
        })
        .collect()
}

#[test]
fn interior_shading_gradients_match_finite_differences() {
    let material = Material::default();
    for (mesh, size) in [(shapes::tetrahedron(), 24), (jittered_sphere(1, 3), 32)] {
        let views = views_of(&mesh, size, &[(20.0, 15.0), (-110.0, -30.0)]);
        let w = interior_weights(&mesh, &views, &material, 5);
        check_chain(&mesh, &views, &material, &w, 4e-3, 16)
            .assert_within_tolerance("interior shading");
    }
}

#[test]
fn silhouette_gradients_match_finite_differences() {
    let material = flat();
    for (mesh, size) in [
        (shapes::tetrahedron(), 24),
        (jittered_sphere(1, 4), 32),
        (jittered_sphere(2, 8), 48),
    ] {
        let views = views_of(&mesh, size, &[(35.0, 20.0), (170.0, -50.0)]);
        let w: Vec<Image> = (0..views.len())
            .map(|k| weights(size, 40 + k as u64))
            .collect();
        check_chain(&mesh, &views, &material, &w, 2e-4, 16).assert_within_tolerance("silhouettes");
    }
}

/// A small sphere in front of a large one, seen head on.
fn two_spheres() -> Mesh {
    let mut big = shapes::icosphere(2);
    let mut small = jittered_sphere(1, 11);
    small
        .positions
        .iter_mut()
        .for_each(|p| *p = *p * 0.3 + Vec3::new(0.1, 0.05, 1.6));
    let offset = big.vertex_count() as u32;
    big.positions.extend(small.positions);
    big.triangles
        .extend(small.triangles.iter().map(|t| t.map(|v| v + offset)));
    big
}

#[test]
fn occlusion_boundary_gradients_match_finite_differences() {
    let mesh = two_spheres();
    let mut material = flat();
    // Colour the two surfaces differently so the occlusion boundary is visible in the image.
    let mut colored = mesh.clone();
    let first = shapes::icosphere(2).vertex_count();
    colored.colors = Some(
        (0..mesh.vertex_count())
            .map(|v| {
                if v < first {
                    Vec3::new(0.2, 0.8, 0.3)
                } else {
                    Vec3::new(0.9, 0.1, 0.1)
                }
            })
            .collect(),
    );
    material.base_color = Vec3::ONE;
    let views = views_of(&colored, 40, &[(0.0, 0.0), (8.0, 5.0)]);
    let w: Vec<Image> = (0..2).map(|k| weights(40, 70 + k)).collect();
    check_chain(&colored, &views, &material, &w, 2e-4, 16)
        .assert_within_tolerance("occlusion boundary");
}

#[test]
fn occlusion_background_and_empty_views() {
    let mesh = two_spheres();
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let material = Material::default();
    let views = views_of(&mesh, 32, &[(0.0, 0.0)]);
    let rendered = &cpu::render(&scene, &views, &material)[0];
    let first_small = shapes::icosphere(2).triangles.len() as u32;
    // The small sphere sits in front of the centre of the large one (slightly right, up).
    let centre = views[0].camera.project(Vec3::new(0.1, 0.05, 1.6), 32);
    let p = centre.y as usize * 32 + centre.x as usize;
    assert!(
        rendered.triangle_ids()[p] >= first_small,
        "the front sphere occludes the back one"
    );
    // Corners are background and untouched by antialiasing.
    for p in [0, 31, 32 * 31, 32 * 32 - 1] {
        assert_eq!(rendered.triangle_ids()[p], rasterize::BACKGROUND);
        assert_eq!(rendered.image.pixels[p], material.background);
    }
    // A view that looks away from the mesh renders only background.
    let away = View {
        camera: OrthoCamera::framing(
            ViewDirection::new(0.0, 0.0),
            Vec3::new(50.0, 0.0, 0.0),
            1.0,
            0.1,
        ),
        size: 16,
    };
    let empty = &cpu::render(&scene, &[away], &material)[0];
    assert!(empty.image.pixels.iter().all(|c| *c == material.background));
}

/// A sphere wound inwards renders as the one wound outwards: no triangle is culled, and the
/// shading is two-sided (the sheet's back, or an inward-wound file, is lit).
#[test]
fn a_surface_seen_from_behind_is_lit_as_from_the_front() {
    let outward = shapes::icosphere(3);
    let mut inward = outward.clone();
    inward.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    let material = Material::default();
    let views = views_of(&outward, 48, &[(20.0, 30.0)]);
    let render = |mesh: &Mesh| {
        let opposite = opposite_across_edges(&mesh.triangles);
        let scene = Scene::of_mesh(mesh, &opposite);
        cpu::render(&scene, &views, &material).remove(0).image
    };
    let (front, back) = (render(&outward), render(&inward));
    let largest = front
        .pixels
        .iter()
        .zip(&back.pixels)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max);
    assert!(largest < 1e-5, "differs by up to {largest}");
    let lit = back
        .pixels
        .iter()
        .filter(|c| c.x > 0.5 && c.x < 0.99)
        .count();
    assert!(lit > 500, "only {lit} pixels lit from behind");
}

#[test]
fn degenerate_triangles_produce_no_nan() {
    let mut mesh = shapes::icosphere(1);
    let n = mesh.vertex_count() as u32;
    mesh.triangles.push([0, 0, 1]); // repeated vertex
    mesh.positions.push(mesh.positions[2]);
    mesh.triangles.push([2, n, 3]); // zero-area sliver (two coincident corners)
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let views = views_of(&mesh, 32, &[(10.0, 10.0), (200.0, -60.0)]);
    let material = Material::default();
    let rendered = cpu::render(&scene, &views, &material);
    assert!(
        rendered
            .iter()
            .all(|r| r.image.pixels.iter().all(|c| c.is_finite()))
    );
    let w: Vec<Image> = (0..2).map(|k| weights(32, k)).collect();
    let gradient = cpu::backward(&scene, &views, &material, &rendered, &w);
    assert!(gradient.positions.iter().all(|g| g.is_finite()));
}

#[test]
fn barycentric_vjp_matches_finite_differences() {
    let s = [
        Vec2::new(1.3, 2.1),
        Vec2::new(9.7, 3.2),
        Vec2::new(4.4, 8.9),
    ];
    let p = Vec2::new(4.5, 4.5);
    let g = [0.3f32, -1.1, 0.7];
    let f = |s: [Vec2; 3]| -> f64 {
        interpolate::barycentrics(p, s)
            .iter()
            .zip(&g)
            .map(|(b, g)| (*b * *g) as f64)
            .sum()
    };
    let analytic = interpolate::barycentrics_vjp(p, s, g);
    let h = 1e-3;
    for k in 0..3 {
        for axis in 0..2 {
            let (mut plus, mut minus) = (s, s);
            plus[k][axis] += h;
            minus[k][axis] -= h;
            let numeric = (f(plus) - f(minus)) / (2.0 * h as f64);
            assert!(
                (numeric - analytic[k][axis] as f64).abs() < 1e-3,
                "vertex {k} axis {axis}: {numeric} vs {}",
                analytic[k][axis]
            );
        }
    }
}

/// The shading is two-sided: a normal turned away from the camera shades as its opposite, and
/// the VJP matches central differences on both sides.
#[test]
fn shade_vjp_matches_finite_differences() {
    let material = Material::default();
    let d = Vec3::new(0.2, 0.3, 0.9).normalize();
    let front = Vec3::new(0.3, 0.5, 1.4);
    let albedo = Vec3::new(0.7, 0.4, 0.2);
    let g = Vec3::new(0.5, -0.8, 1.2);
    assert_eq!(
        shade::shade(front, albedo, d, &material),
        shade::shade(-front, albedo, d, &material),
        "lit from behind as from the front"
    );
    let f = |m: Vec3, a: Vec3| {
        shade::shade(m, a, d, &material)
            .as_dvec3()
            .dot(g.as_dvec3())
    };
    for m in [front, -front] {
        let (grad_m, grad_albedo) = shade::shade_vjp(m, albedo, d, &material, g);
        let h = 1e-3;
        for axis in 0..3 {
            let e = Vec3::AXES[axis] * h;
            let numeric_m = (f(m + e, albedo) - f(m - e, albedo)) / (2.0 * h as f64);
            let numeric_a = (f(m, albedo + e) - f(m, albedo - e)) / (2.0 * h as f64);
            assert!(
                (numeric_m - grad_m[axis] as f64).abs() < 2e-3,
                "∂/∂m at {m}: {numeric_m} vs {}",
                grad_m[axis]
            );
            assert!(
                (numeric_a - grad_albedo[axis] as f64).abs() < 2e-3,
                "∂/∂albedo at {m}: {numeric_a} vs {}",
                grad_albedo[axis]
            );
        }
    }
}

/// The antialiasing is linear in the colours: forward differences at a few pixels match the
/// colour gradient.
fn check_antialias_colour_gradient(
    colours: &[Vec3],
    transfers: &[antialias::Transfer],
    w: &Image,
    grad_colours: &[Vec3],
) {
    let g = |c: &[Vec3]| -> f64 {
        antialias::antialias(c, transfers)
            .iter()
            .zip(&w.pixels)
            .map(|(c, w)| c.as_dvec3().dot(w.as_dvec3()))
            .sum()
    };
    let h = 1e-3f32;
    for p in [0usize, 100, 517] {
        for axis in 0..3 {
            let mut plus = colours.to_vec();
            plus[p][axis] += h;
            let numeric = (g(&plus) - g(colours)) / h as f64;
            assert!(
                (numeric - grad_colours[p][axis] as f64).abs() < 1e-2,
                "colour {p}: {numeric} vs {}",
                grad_colours[p][axis]
            );
        }
    }
}

#[test]
fn antialias_vjp_matches_finite_differences_with_the_raster_fixed() {
    let mesh = jittered_sphere(1, 21);
    let opposite = opposite_across_edges(&mesh.triangles);
    let views = views_of(&mesh, 32, &[(30.0, 10.0)]);
    let camera = views[0].camera;
    let screen = rasterize::screen_vertices(&mesh.positions, &camera, 32);
    let raster = rasterize::rasterize(&screen, &mesh.triangles, 32);
    let mut rng = Rng(5);
    let colours: Vec<Vec3> = (0..32 * 32)
        .map(|_| (rng.vec3() + Vec3::ONE) * 0.5)
        .collect();
    let w = weights(32, 6);
    let f = |screen: &[Vec3]| -> f64 {
        let transfers = antialias::transfers(&raster, screen, &mesh.triangles, &opposite);
        antialias::antialias(&colours, &transfers)
            .iter()
            .zip(&w.pixels)
            .map(|(c, w)| c.as_dvec3().dot(w.as_dvec3()))
            .sum()
    };
    let transfers = antialias::transfers(&raster, &screen, &mesh.triangles, &opposite);
    assert!(
        transfers.len() > 20,
        "the silhouette has transfers: {}",
        transfers.len()
    );
    let mut grad_screen = vec![Vec2::ZERO; screen.len()];
    let grad_colours =
        antialias::antialias_vjp(&colours, &transfers, &w.pixels, &screen, &mut grad_screen);
    check_antialias_colour_gradient(&colours, &transfers, &w, &grad_colours);
    // Screen-position gradient of the silhouette vertices.
    let mut checked = 0;
    for v in 0..screen.len() {
        if grad_screen[v] == Vec2::ZERO {
            continue;
        }
        for axis in 0..2 {
            let (mut plus, mut minus) = (screen.clone(), screen.clone());
            plus[v][axis] += 1e-3;
            minus[v][axis] -= 1e-3;
            let numeric = (f(&plus) - f(&minus)) / 2e-3;
            let analytic = grad_screen[v][axis] as f64;
            assert!(
                (numeric - analytic).abs() < 1e-2 * analytic.abs().max(1.0),
                "vertex {v} axis {axis}: {numeric} vs {analytic}"
            );
        }
        checked += 1;
    }
    assert!(checked > 5, "silhouette vertices checked: {checked}");
}

/// The gradient of many views is the same on any number of threads: the views' parts are
/// added in view order (a parallel reduce grouped them as the work was split, so the sums'
/// rounding, and then the run, changed with the thread count and the scheduling).
#[test]
fn the_gradient_of_many_views_does_not_depend_on_the_thread_count() {
    let mesh = jittered_sphere(2, 9);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let material = Material::default();
    let directions: Vec<(f32, f32)> = (0..9)
        .map(|k| (40.0 * k as f32, 10.0 - 5.0 * k as f32))
        .collect();
    let views = views_of(&mesh, 24, &directions);
    let grads: Vec<Image> = (0..views.len())
        .map(|k| weights(24, 40 + k as u64))
        .collect();
    let gradient_on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let rendered = cpu::render(&scene, &views, &material);
            cpu::backward(&scene, &views, &material, &rendered, &grads).positions
        })
    };
    let one = gradient_on(1);
    assert!(one.iter().any(|g| g.length() > 0.0), "no gradient");
    for threads in [2, 3, 5] {
        assert!(
            gradient_on(threads) == one,
            "{threads} threads give another gradient than one"
        );
    }
}
