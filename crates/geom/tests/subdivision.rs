//! Loop and midpoint subdivision: counts, surfaces, attributes; the volume gradient.

mod common;

use common::{TestRng, jittered};
use glam::Vec3;
use meshstyle_geom::measure::{enclosed_volume, signed_volume, volume_gradient};
use meshstyle_geom::subdivision::{
    SharpFeatures, loop_subdivide, loop_subdivide_times, loop_subdivide_with, mean_edge_length,
    midpoint,
};
use meshstyle_geom::topology::edges;
use meshstyle_geom::{Mesh, shapes};

fn with_mask(mut mesh: Mesh) -> Mesh {
    let n = mesh.vertex_count();
    mesh.attributes
        .insert("mask".into(), (0..n).map(|i| (i % 2) as f32).collect());
    mesh.colors = Some((0..n).map(|i| Vec3::splat(i as f32 / n as f32)).collect());
    mesh
}

/// A triangulated n × n grid of unit squares in z = 0, with (0, 0) at vertex 0.
fn grid(n: usize) -> Mesh {
    let positions: Vec<Vec3> = (0..n * n)
        .map(|i| Vec3::new((i % n) as f32, (i / n) as f32, 0.0))
        .collect();
    let mut triangles = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let v = (y * n + x) as u32;
            let m = n as u32;
            triangles.push([v, v + 1, v + m + 1]);
            triangles.push([v, v + m + 1, v + m]);
        }
    }
    Mesh::new(positions, triangles)
}

/// A 5 × 5 grid folded by `fold` (radians) along its middle column x = 0: the half x ≤ 0 stays
/// in z = 0, the half x ≥ 0 turns about the y axis.
fn hinge(fold: f32) -> Mesh {
    let mut mesh = grid(5);
    for p in &mut mesh.positions {
        let x = p.x - 2.0;
        *p = if x <= 0.0 {
            Vec3::new(x, p.y, 0.0)
        } else {
            Vec3::new(x * fold.cos(), p.y, x * fold.sin())
        };
    }
    mesh
}

/// How far `p` lies from the nearer of `hinge(fold)`'s two half-planes.
fn off_the_halves(p: Vec3, fold: f32) -> f32 {
    let turned_normal = Vec3::new(-fold.sin(), 0.0, fold.cos());
    p.z.abs().min(p.dot(turned_normal).abs())
}

/// The least and the greatest distance of `mesh`'s vertices from the origin.
fn radius_range(mesh: &Mesh) -> (f32, f32) {
    mesh.positions
        .iter()
        .map(|p| p.length())
        .fold((f32::MAX, f32::MIN), |(lo, hi), r| (lo.min(r), hi.max(r)))
}

#[test]
fn loop_adds_one_vertex_per_edge_and_four_triangles_per_triangle() {
    let mesh = shapes::icosphere(1);
    let refined = loop_subdivide(&mesh);
    assert_eq!(
        refined.vertex_count(),
        mesh.vertex_count() + edges(&mesh.triangles).len()
    );
    assert_eq!(refined.triangles.len(), 4 * mesh.triangles.len());
    assert!(
        edges(&refined.triangles)
            .iter()
            .all(|e| e.opposite.len() == 2),
        "a closed mesh stays closed"
    );
}

#[test]
fn loop_converges_towards_the_sphere_and_keeps_orientation() {
    // Loop's limit surface of an icosphere lies inside the unit sphere and close to it; the
    // midpoint split keeps the flat faces (points inside) and so shrinks less only at vertices.
    let mesh = shapes::icosphere(2);
    let refined = loop_subdivide(&loop_subdivide(&mesh));
    let (lo, hi) = radius_range(&refined);
    assert!(lo > 0.97 && hi <= 1.0 + 1e-5, "radii in [{lo}, {hi}]");
    assert!(enclosed_volume(&refined) > 0.0, "outward orientation kept");
    let sphere = 4.0 / 3.0 * std::f64::consts::PI;
    let ratio = enclosed_volume(&refined) / sphere;
    assert!(ratio > 0.9 && ratio < 1.0, "volume / sphere's = {ratio}");
}

#[test]
fn loop_keeps_a_plane_flat_and_its_boundary_on_the_boundary() {
    // A triangulated 5 × 5 grid in z = 0: every point stays in the plane, boundary vertices
    // (crease rule) stay on the square's boundary lines, and its corners stay put.
    let n = 5;
    let mesh = grid(n);
    let positions = mesh.positions.clone();
    let refined = loop_subdivide(&mesh);
    assert!(refined.positions.iter().all(|p| p.z.abs() < 1e-6));
    for corner in [0, n - 1, n * (n - 1), n * n - 1] {
        assert_eq!(refined.positions[corner], positions[corner]);
    }
    let edge = (n - 1) as f32;
    for e in edges(&refined.triangles).iter().filter(|e| e.is_boundary()) {
        for &v in &e.vertices {
            let p = refined.positions[v as usize];
            let on_boundary = [p.x, p.y]
                .iter()
                .any(|c| c.abs() < 1e-5 || (c - edge).abs() < 1e-5);
            assert!(on_boundary, "boundary vertex {p} left the boundary");
        }
    }
}

#[test]
fn loop_keeps_sharp_edges_as_creases() {
    // A cube's edges fold by 90° and a tetrahedron's by 109.5°, over SHARP_FOLD: three Loop
    // steps keep both solids exactly (the smooth rule alone shrinks a tetrahedron to about a
    // tenth of its volume), and every cube vertex stays on the cube's faces.
    let cube = shapes::unit_cube();
    let refined = (0..3).fold(cube.clone(), |m, _| loop_subdivide(&m));
    assert_eq!(refined.vertex_count(), 386);
    for p in &refined.positions {
        let outside = (*p - Vec3::splat(0.5)).abs().max_element();
        assert!(
            (outside - 0.5).abs() < 1e-5,
            "vertex {p} left the cube's surface"
        );
    }
    let tetrahedron = shapes::tetrahedron();
    for (name, mesh) in [("cube", &cube), ("tetrahedron", &tetrahedron)] {
        let after = (0..3).fold(mesh.clone(), |m, _| loop_subdivide(&m));
        let ratio = enclosed_volume(&after) / enclosed_volume(mesh);
        assert!((ratio - 1.0).abs() < 1e-4, "{name}: volume ratio {ratio}");
    }
}

#[test]
fn sharp_features_are_carried_to_the_children() {
    // Tagged once on the cube (its 12 edges; the 6 face diagonals are flat), each crease
    // splits into two, and three steps with the carried tags give what re-tagging each level
    // gives.
    let cube = shapes::unit_cube();
    let features = SharpFeatures::of(&cube);
    assert_eq!(features.crease_count(), 12);
    let (once, carried) = loop_subdivide_with(&cube, &features);
    assert_eq!(carried.crease_count(), 24);
    assert_eq!(carried, SharpFeatures::of(&once));
    let retagged = (0..3).fold(cube.clone(), |m, _| loop_subdivide(&m));
    assert_eq!(loop_subdivide_times(&cube, 3, &features), retagged);
}

#[test]
fn features_tagged_on_one_frame_keep_the_rule_in_another() {
    // Folded by 90°, the hinge is a crease; folded by 40° (another frame of one topology) it
    // is not, and the smooth rule rounds it. Refined with the 90° frame's tags, the 40° frame
    // keeps its two halves flat.
    let (sharp, gentle) = (90f32.to_radians(), 40f32.to_radians());
    let tags = SharpFeatures::of(&hinge(sharp));
    let own = SharpFeatures::of(&hinge(gentle));
    assert!(tags.crease_count() > own.crease_count());
    let with_tags = loop_subdivide_times(&hinge(gentle), 2, &tags);
    let worst = |mesh: &Mesh| {
        mesh.positions
            .iter()
            .map(|&p| off_the_halves(p, gentle))
            .fold(0.0, f32::max)
    };
    assert!(
        worst(&with_tags) < 1e-5,
        "off the halves by {}",
        worst(&with_tags)
    );
    let with_own = loop_subdivide_times(&hinge(gentle), 2, &own);
    assert!(
        worst(&with_own) > 0.01,
        "the smooth rule kept the hinge sharp"
    );
}

#[test]
fn loop_rounds_a_coarse_smooth_mesh() {
    // An icosahedron's edges fold by 41.8°, under SHARP_FOLD: Loop's smooth rule applies, and
    // pulls the 12 vertices inwards while the face centres stay well inside the sphere.
    let mesh = shapes::icosphere(0);
    let refined = loop_subdivide(&loop_subdivide(&mesh));
    let (lo, hi) = radius_range(&refined);
    assert!(
        hi < 0.95,
        "the icosahedron's corners were kept (max radius {hi})"
    );
    assert!(hi - lo < 0.1, "radii in [{lo}, {hi}]: not rounded");
}

#[test]
fn subdivision_interpolates_attributes_linearly() {
    for refine in [loop_subdivide, midpoint] {
        let mesh = with_mask(shapes::icosphere(0));
        let refined = refine(&mesh);
        let n = mesh.vertex_count();
        let mask = &refined.attributes["mask"];
        let colors = refined.colors.as_ref().unwrap();
        assert_eq!(mask[..n], mesh.attributes["mask"][..]);
        for e in edges(&mesh.triangles) {
            let [a, b] = e.vertices.map(|v| v as usize);
            // The new vertex of edge ab is the one whose position is nearest the edge's
            // midpoint among the new vertices (exact for the midpoint split).
            let target = (mesh.positions[a] + mesh.positions[b]) * 0.5;
            let new = (n..refined.vertex_count())
                .min_by(|&i, &j| {
                    refined.positions[i]
                        .distance(target)
                        .total_cmp(&refined.positions[j].distance(target))
                })
                .unwrap();
            let expected = 0.5 * (mesh.attributes["mask"][a] + mesh.attributes["mask"][b]);
            assert!((mask[new] - expected).abs() < 1e-6);
            let colour =
                (mesh.colors.as_ref().unwrap()[a] + mesh.colors.as_ref().unwrap()[b]) * 0.5;
            assert!(colors[new].distance(colour) < 1e-6);
        }
    }
}

#[test]
fn mean_edge_length_halves_with_each_split() {
    let mesh = shapes::icosphere(1);
    let ratio = mean_edge_length(&midpoint(&mesh)) / mean_edge_length(&mesh);
    assert!((ratio - 0.5).abs() < 1e-4, "ratio {ratio}");
}

/// The largest |central difference − analytic| of the volume's gradient over every coordinate.
fn volume_gradient_error(mesh: &Mesh) -> f64 {
    let analytic = volume_gradient(&mesh.positions, &mesh.triangles);
    let h = 1e-3f32;
    let mut worst = 0.0f64;
    for v in 0..mesh.vertex_count() {
        for k in 0..3 {
            let mut plus = mesh.positions.clone();
            let mut minus = mesh.positions.clone();
            plus[v][k] += h;
            minus[v][k] -= h;
            let numeric = (signed_volume(&plus, &mesh.triangles)
                - signed_volume(&minus, &mesh.triangles))
                / (2.0 * h as f64);
            worst = worst.max((numeric - analytic[v][k] as f64).abs());
        }
    }
    worst
}

#[test]
fn volume_gradient_matches_central_differences() {
    let mesh = jittered(shapes::icosphere(1), &mut TestRng(5), 0.1);
    let worst = volume_gradient_error(&mesh);
    assert!(worst < 1e-4, "max |FD − analytic| = {worst}");
}

/// An open surface's volume is the cones' from the file's origin (Σ a · (b × c) / 6 as it
/// stands), however far the surface lies from it, and its gradient is that sum's: the working
/// centre, which moves with the vertices, must leave no trace in either.
#[test]
fn an_open_surfaces_volume_is_taken_about_the_origin() {
    let mut sheet = shapes::icosphere(2);
    sheet.triangles.retain(|t| {
        t.iter()
            .map(|&i| sheet.positions[i as usize].y)
            .sum::<f32>()
            > 0.0
    });
    let mut rng = TestRng(9);
    sheet
        .positions
        .iter_mut()
        .for_each(|p| *p += rng.vec3() * 0.05 + Vec3::new(0.7, 0.3, -0.2));
    let plain = |m: &Mesh| -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.positions[i as usize].as_dvec3());
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0
    };
    let volume = signed_volume(&sheet.positions, &sheet.triangles);
    assert!(
        (volume - plain(&sheet)).abs() < 1e-9,
        "{volume} against {}",
        plain(&sheet)
    );
    let worst = volume_gradient_error(&sheet);
    assert!(worst < 1e-4, "max |FD − analytic| = {worst}");
    let mut far = sheet.clone();
    far.positions
        .iter_mut()
        .for_each(|p| *p += Vec3::new(300.0, -200.0, 100.0));
    let relative =
        (signed_volume(&far.positions, &far.triangles) - plain(&far)).abs() / plain(&far).abs();
    assert!(
        relative < 1e-6,
        "relative error {relative} far from the origin"
    );
}
