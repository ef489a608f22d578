//! Orientation fields: tangent, unit or zero, and each kind doing what its name says.

use glam::Vec3;
use meshstyle_geom::normals::vertex_normals;
use meshstyle_geom::orientation::{CurlNoise, OrientationSpec, RestFrame, orientation_field};
use meshstyle_geom::shapes;

fn spec(text: &str) -> OrientationSpec {
    text.parse().unwrap()
}

/// Every vector is a unit tangent or zero.
fn assert_unit_tangents(field: &[Vec3], normals: &[Vec3]) {
    for (v, (f, n)) in field.iter().zip(normals).enumerate() {
        let length = f.length();
        assert!(
            length == 0.0 || (length - 1.0).abs() < 1e-4,
            "vertex {v}: |f| = {length}"
        );
        assert!(f.dot(*n).abs() < 1e-4, "vertex {v}: not tangent");
    }
}

#[test]
fn constant_field_is_the_tangent_part_and_vanishes_at_the_poles() {
    let sphere = shapes::icosphere(3);
    let normals = vertex_normals(&sphere.positions, &sphere.triangles);
    let field = orientation_field(&sphere, &spec("constant:0,2,0")).unwrap();
    assert_unit_tangents(&field, &normals);
    for ((f, n), p) in field.iter().zip(&normals).zip(&sphere.positions) {
        if n.y.abs() > 0.9999 {
            assert_eq!(
                *f,
                Vec3::ZERO,
                "at a pole {p} the field is along the normal"
            );
        } else {
            let expected = (Vec3::Y - n.y * *n).normalize();
            assert!(
                f.distance(expected) < 1e-4,
                "at {p}: {f} against {expected}"
            );
        }
    }
}

#[test]
fn around_field_circles_the_axis() {
    let sphere = shapes::icosphere(3);
    let normals = vertex_normals(&sphere.positions, &sphere.triangles);
    let field = orientation_field(&sphere, &spec("around:0,1,0")).unwrap();
    assert_unit_tangents(&field, &normals);
    for (f, p) in field.iter().zip(&sphere.positions) {
        if Vec3::new(p.x, 0.0, p.z).length() > 0.1 {
            let expected = Vec3::Y.cross(*p).normalize();
            assert!(
                f.distance(expected) < 0.03,
                "at {p}: {f} is not along the circle"
            );
        }
    }
}

#[test]
fn curl_noise_is_divergence_free_and_seeded() {
    let noise = CurlNoise::new(3, 0.5);
    let h = 1e-3;
    let mut largest = 0.0f32;
    for k in 0..50 {
        let p = Vec3::new(
            0.13 * k as f32,
            (0.7 * k as f32).sin(),
            (0.3 * k as f32).cos(),
        );
        let div = (noise.at(p + h * Vec3::X).x - noise.at(p - h * Vec3::X).x
            + noise.at(p + h * Vec3::Y).y
            - noise.at(p - h * Vec3::Y).y
            + noise.at(p + h * Vec3::Z).z
            - noise.at(p - h * Vec3::Z).z)
            / (2.0 * h);
        let magnitude = noise.at(p).length() * 2.0; // the field's scale per unit length
        assert!(div.abs() < 0.05 * magnitude.max(1.0), "div {div} at {p}");
        largest = largest.max(noise.at(p).length());
    }
    assert!(largest > 0.1, "the noise is not flat");
    let sphere = shapes::icosphere(3);
    let normals = vertex_normals(&sphere.positions, &sphere.triangles);
    let a = orientation_field(&sphere, &spec("curl:0.5,3")).unwrap();
    let b = orientation_field(&sphere, &spec("curl:0.5,3")).unwrap();
    let c = orientation_field(&sphere, &spec("curl:0.5,4")).unwrap();
    assert_unit_tangents(&a, &normals);
    assert_eq!(a, b, "one seed, one field");
    assert_ne!(a, c, "another seed, another field");
}

#[test]
fn attribute_field_reads_name_xyz_or_says_what_is_there() {
    let mut sphere = shapes::icosphere(2);
    let n = sphere.positions.len();
    for (axis, value) in [("x", 1.0), ("y", 0.0), ("z", 0.0)] {
        sphere
            .attributes
            .insert(format!("flow_{axis}"), vec![value; n]);
    }
    let from_attribute = orientation_field(&sphere, &spec("attribute:flow")).unwrap();
    let constant = orientation_field(&sphere, &spec("constant:1,0,0")).unwrap();
    assert_eq!(from_attribute, constant);
    let error = orientation_field(&sphere, &spec("attribute:wind")).unwrap_err();
    assert!(
        error.to_string().contains("wind_x") && error.to_string().contains("vectors there: flow"),
        "{error}"
    );
}

/// A mesh whose attribute holds a NaN reads (the attribute may be unused), and the field made
/// from it is refused at the vertex.
#[test]
fn a_non_finite_attribute_vector_is_refused_where_it_is_used() {
    let mut sphere = shapes::icosphere(1);
    let n = sphere.positions.len();
    for axis in ["x", "y", "z"] {
        sphere
            .attributes
            .insert(format!("flow_{axis}"), vec![1.0; n]);
    }
    sphere.attributes.get_mut("flow_y").unwrap()[5] = f32::NAN;
    let error = orientation_field(&sphere, &spec("attribute:flow")).unwrap_err();
    assert!(
        error.to_string().contains("not finite at the 6th vertex"),
        "{error}"
    );
}

/// A direction's length does not matter, however large or small: (1e20, 1e20, 1e20), whose
/// squared length is beyond f32, gave an empty field; so did an attribute of 1e30.
#[test]
fn directions_of_any_length_give_the_same_field() {
    let mut sphere = shapes::icosphere(2);
    let unit = orientation_field(&sphere, &spec("constant:1,1,1")).unwrap();
    assert!(unit.iter().any(|f| *f != Vec3::ZERO));
    for text in ["constant:1e20,1e20,1e20", "constant:1e-30,1e-30,1e-30"] {
        let gap = largest_gap(&orientation_field(&sphere, &spec(text)).unwrap(), &unit);
        assert!(gap < 1e-5, "{text}: {gap}");
    }
    let around = orientation_field(&sphere, &spec("around:0,1,0")).unwrap();
    let huge_axis = orientation_field(&sphere, &spec("around:0,1e20,0")).unwrap();
    assert_eq!(around, huge_axis);
    let n = sphere.positions.len();
    for axis in ["x", "y", "z"] {
        sphere
            .attributes
            .insert(format!("flow_{axis}"), vec![1e30; n]);
    }
    let from_attribute = orientation_field(&sphere, &spec("attribute:flow")).unwrap();
    let gap = largest_gap(&from_attribute, &unit);
    assert!(gap < 1e-5, "attribute of 1e30: {gap}");
}

/// The largest distance between two fields' vectors at one vertex.
fn largest_gap(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

/// A spec written out reads back as itself (report.json records it so).
#[test]
fn specs_print_as_they_are_spelt() {
    for text in [
        "constant:0,1,0",
        "around:1,0,0",
        "curl:0.5,3",
        "attribute:flow",
    ] {
        assert_eq!(spec(text).to_string(), text);
        assert_eq!(spec(&spec(text).to_string()), spec(text));
    }
}

#[test]
fn bad_specs_are_errors_that_say_what_is_expected() {
    for (text, expected) in [
        ("sideways", "expected constant"),
        ("constant:1,0", "three numbers"),
        ("constant:0,0,0", "zero"),
        ("around:a,b,c", "\"a\" is not a number"),
        (
            "constant:1e40,0,0",
            "\"1e40\" is not a finite 32-bit number (within ±3.4e38)",
        ),
        ("curl:-1", "SCALE between 0.001 and 1000"),
        ("curl:1e-30", "SCALE between 0.001 and 1000"),
        ("curl:1,2.5", "whole SEED"),
        ("curl:1,-1", "whole SEED"),
        ("curl:1,2,3", "whole SEED"),
        ("attribute:", "expected constant"),
    ] {
        let error = text.parse::<OrientationSpec>().unwrap_err();
        assert!(error.contains(expected), "{text}: {error}");
    }
}

/// A missing attribute vector names the vectors the mesh has, and its other attributes.
#[test]
fn a_missing_attribute_vector_names_the_vectors_there_are() {
    let mut mesh = shapes::tetrahedron();
    for name in ["dir_x", "dir_y", "dir_z", "w_x", "roughness"] {
        mesh.attributes.insert(name.into(), vec![1.0; 4]);
    }
    let error = orientation_field(&mesh, &spec("attribute:w"))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("(vectors there: dir; other attributes: roughness, w_x)"),
        "{error}"
    );
}

#[test]
fn advected_curl_noise_moves_with_the_surface() {
    use meshstyle_geom::orientation::orientation_field_advected;
    let still = shapes::icosphere(3);
    let mut moved = still.clone();
    for p in &mut moved.positions {
        *p += Vec3::new(0.4, -0.2, 0.1);
    }
    let curl = spec("curl:0.5,2");
    let at_rest = orientation_field(&still, &curl).unwrap();
    let carried =
        orientation_field_advected(&moved, &curl, RestFrame::of(&still.positions)).unwrap();
    let largest_difference = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max)
    };
    let carried_off = largest_difference(&carried, &at_rest);
    assert!(
        carried_off < 1e-4,
        "sampled where the vertices came from: off by {carried_off}"
    );
    let fixed = orientation_field(&moved, &curl).unwrap();
    assert!(
        largest_difference(&fixed, &at_rest) > 0.5,
        "a world-fixed noise differs where the surface moved to"
    );
    let error = orientation_field_advected(&moved, &curl, RestFrame::of(&still.positions[1..]))
        .unwrap_err();
    assert!(error.to_string().contains("rest positions"), "{error}");
}

/// A shot's curl noise keeps the first frame's scale: where the carried rest positions reach
/// further (one vertex carried far out), the field elsewhere stays as it was.
#[test]
fn curl_noise_keeps_the_first_frames_scale() {
    use meshstyle_geom::orientation::orientation_field_advected;
    let sphere = shapes::icosphere(3);
    let curl = spec("curl:0.5,2");
    let first = RestFrame::of(&sphere.positions);
    let at_rest = orientation_field_advected(&sphere, &curl, first).unwrap();
    let mut carried = sphere.positions.clone();
    carried[0] *= 3.0;
    let later = RestFrame {
        positions: &carried,
        radius: first.radius,
    };
    let field = orientation_field_advected(&sphere, &curl, later).unwrap();
    assert_eq!(field[1..], at_rest[1..], "the other vertices' directions");
    assert_ne!(field[0], at_rest[0], "the carried vertex samples elsewhere");
}

/// Every 64-bit seed is its own noise: 2²⁴ and 2²⁴ + 1 (one float apart) differ.
#[test]
fn curl_seeds_are_whole_64_bit_numbers() {
    let sphere = shapes::icosphere(2);
    let field = |text: &str| orientation_field(&sphere, &spec(text)).unwrap();
    assert_ne!(field("curl:0.5,16777216"), field("curl:0.5,16777217"));
    let largest = format!("curl:0.5,{}", u64::MAX);
    assert_eq!(spec(&largest).to_string(), largest);
}
