//! Local thickness: through a torus's tube, across its hole, and where nothing is near.

use glam::Vec3;
use meshstyle_geom::normals::vertex_normals;
use meshstyle_geom::shapes::{icosphere, torus};
use meshstyle_geom::thickness::local_thickness;

#[test]
fn a_torus_tube_is_twice_its_minor_radius_thick() {
    let minor = 0.2;
    let mesh = torus(96, 24, minor);
    // A radius reaching across the hole (1.6 away at the inner equator): those vertices face the
    // inner ones but lie in front of them, outside the shape, so they must not count.
    let thickness = local_thickness(&mesh.positions, &mesh.triangles, 2.0, 0.0).unwrap();
    for (i, t) in thickness.iter().enumerate() {
        assert!(
            (t - 2.0 * minor).abs() < 0.02,
            "vertex {i}: thickness {t}, expected {}",
            2.0 * minor
        );
    }
}

#[test]
fn beyond_the_search_radius_the_thickness_is_the_radius() {
    let sphere = icosphere(3);
    let thickness = local_thickness(&sphere.positions, &sphere.triangles, 0.5, 0.0).unwrap();
    assert!(
        thickness.iter().all(|&t| t == 0.5),
        "a unit sphere is 2 thick"
    );
    let reaching = local_thickness(&sphere.positions, &sphere.triangles, 2.5, 0.0).unwrap();
    for t in reaching {
        assert!(
            (t - 2.0).abs() < 0.02,
            "thickness {t} through a unit sphere"
        );
    }
}

#[test]
fn a_bad_radius_is_an_error() {
    let sphere = icosphere(1);
    for radius in [0.0, -1.0, f32::NAN] {
        let error = local_thickness(&sphere.positions, &sphere.triangles, radius, 0.0).unwrap_err();
        assert!(error.to_string().contains("radius"), "{error}");
    }
    for spacing in [-0.1, f32::INFINITY, f32::NAN] {
        let error =
            local_thickness(&sphere.positions, &sphere.triangles, 1.0, spacing).unwrap_err();
        assert!(error.to_string().contains("spacing"), "{error}");
    }
}

/// The definition searched over every vertex, for comparison with the binned search.
fn thickness_by_brute_force(positions: &[Vec3], triangles: &[[u32; 3]], radius: f32) -> Vec<f32> {
    let normals = vertex_normals(positions, triangles);
    positions
        .iter()
        .zip(&normals)
        .map(|(x, n)| {
            (0..positions.len())
                .filter_map(|j| {
                    let offset = *x - positions[j];
                    let depth = offset.dot(*n);
                    let opposed = normals[j].dot(*n) < -0.5 && depth > 0.0;
                    (opposed && offset.length_squared() <= radius * radius)
                        .then(|| ((offset - depth * *n).length_squared(), depth))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(radius, |(_, depth)| depth.min(radius))
        })
        .collect()
}

/// The search skips only vertices whose normals cannot be opposed: on a crumpled torus (normals
/// in every direction, thin and thick places) it finds what a search of every vertex finds.
#[test]
fn the_binned_search_finds_what_a_search_of_every_vertex_finds() {
    let mut mesh = torus(64, 20, 0.3);
    for (i, p) in mesh.positions.iter_mut().enumerate() {
        let wobble = 0.08 * ((i as f32 * 12.9898).sin() * 43_758.547).fract();
        *p *= 1.0 + wobble;
    }
    let thickness = local_thickness(&mesh.positions, &mesh.triangles, 0.7, 0.0).unwrap();
    let expected = thickness_by_brute_force(&mesh.positions, &mesh.triangles, 0.7);
    let thin = expected.iter().filter(|&&t| t < 0.7).count();
    assert!(thin > mesh.positions.len() / 2, "{thin} thin vertices");
    for (i, (t, e)) in thickness.iter().zip(&expected).enumerate() {
        assert!((t - e).abs() <= 1e-6, "vertex {i}: {t}, expected {e}");
    }
}

/// Thinned to one searched vertex per cube of a spacing four times the vertex spacing, the
/// search still finds a dense torus's tube to within that spacing, and thinner where the tube
/// is thinner: the thickness follows the shape, not the thinning's cubes.
#[test]
fn a_thinned_search_finds_the_thickness_to_within_its_spacing() {
    let minor = 0.2;
    let mesh = torus(512, 128, minor);
    let spacing = 4.0 * std::f32::consts::TAU * minor / 128.0;
    let thickness = local_thickness(&mesh.positions, &mesh.triangles, 0.6, spacing).unwrap();
    for (i, t) in thickness.iter().enumerate() {
        assert!(
            (t - 2.0 * minor).abs() < spacing,
            "vertex {i}: thickness {t}, expected {} within {spacing}",
            2.0 * minor
        );
    }
    let mut squashed = mesh.clone();
    for p in &mut squashed.positions {
        p.y *= 0.5;
    }
    let flat = local_thickness(&squashed.positions, &squashed.triangles, 0.6, spacing).unwrap();
    let top = (0..squashed.positions.len())
        .max_by(|&a, &b| squashed.positions[a].y.total_cmp(&squashed.positions[b].y))
        .unwrap();
    assert!(
        (flat[top] - minor).abs() < spacing,
        "through the squashed tube's top: {}, expected {minor}",
        flat[top]
    );
}
