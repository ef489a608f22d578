//! Local thickness: through a torus's tube, across its hole, and where nothing is near.

use meshstyle_geom::shapes::{icosphere, torus};
use meshstyle_geom::thickness::local_thickness;

#[test]
fn a_torus_tube_is_twice_its_minor_radius_thick() {
    let minor = 0.2;
    let mesh = torus(96, 24, minor);
    // A radius reaching across the hole (1.6 away at the inner equator): those vertices face the
    // inner ones but lie in front of them, outside the shape, so they must not count.
    let thickness = local_thickness(&mesh.positions, &mesh.triangles, 2.0).unwrap();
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
    let thickness = local_thickness(&sphere.positions, &sphere.triangles, 0.5).unwrap();
    assert!(
        thickness.iter().all(|&t| t == 0.5),
        "a unit sphere is 2 thick"
    );
    let reaching = local_thickness(&sphere.positions, &sphere.triangles, 2.5).unwrap();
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
        let error = local_thickness(&sphere.positions, &sphere.triangles, radius).unwrap_err();
        assert!(error.to_string().contains("radius"), "{error}");
    }
}
