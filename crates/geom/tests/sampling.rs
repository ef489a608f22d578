//! Cameras, Poisson views, masks, Shepard interpolation and semi-Lagrangian transport.

mod common;

use common::TestRng;
use glam::Vec3;
use meshstyle_geom::camera::{OrthoCamera, ViewDirection, bounding_sphere, poisson_views};
use meshstyle_geom::mask;
use meshstyle_geom::shepard::ShepardInterpolator;
use meshstyle_geom::transport::{VelocitySource, semi_lagrangian, velocities, velocity_scale};
use meshstyle_geom::{Mesh, shapes};

fn angle_degrees(a: ViewDirection, b: ViewDirection) -> f32 {
    a.to_vector()
        .dot(b.to_vector())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn poisson_views_respect_their_minimum_angle_and_range() {
    for (count, lo, hi) in [(64, -90.0, 90.0), (200, -90.0, 90.0), (40, 0.0, 60.0)] {
        let views = poisson_views(count, lo, hi, 5).unwrap();
        assert_eq!(views.directions.len(), count);
        assert!(views.min_angle > 0.0);
        for (i, a) in views.directions.iter().enumerate() {
            assert!(
                a.elevation >= lo - 1e-3 && a.elevation <= hi + 1e-3,
                "{a:?} outside [{lo}, {hi}]"
            );
            for b in &views.directions[..i] {
                assert!(
                    angle_degrees(*a, *b) >= views.min_angle - 1e-2,
                    "{a:?} and {b:?} closer than {}",
                    views.min_angle
                );
            }
        }
        // Poisson-disk: far more evenly spread than the minimum angle of uniform samples, which
        // shrinks like 1/N; the packing estimate gives roughly 0.75·√(4π/N) rad.
        let area = 2.0 * std::f32::consts::PI * (hi.to_radians().sin() - lo.to_radians().sin());
        let expected = 0.75 * (area / count as f32).sqrt();
        assert!(
            views.min_angle.to_radians() > 0.5 * expected,
            "min angle {} for {count}",
            views.min_angle
        );
    }
    assert_eq!(
        poisson_views(30, -90.0, 90.0, 9).unwrap(),
        poisson_views(30, -90.0, 90.0, 9).unwrap()
    );
    assert_ne!(
        poisson_views(30, -90.0, 90.0, 9).unwrap(),
        poisson_views(30, -90.0, 90.0, 10).unwrap()
    );
    assert!(poisson_views(10, 30.0, 10.0, 0).is_err());
}

#[test]
fn camera_convention_and_framing() {
    // (0°, 0°) looks from +Z; azimuth 90° from +X; elevation 90° from above.
    assert!((ViewDirection::new(0.0, 0.0).to_vector() - Vec3::Z).length() < 1e-6);
    assert!((ViewDirection::new(90.0, 0.0).to_vector() - Vec3::X).length() < 1e-6);
    assert!((ViewDirection::new(0.0, 90.0).to_vector() - Vec3::Y).length() < 1e-6);
    let d = ViewDirection::new(-37.0, 21.0);
    let back = ViewDirection::from_vector(d.to_vector());
    assert!((back.azimuth - d.azimuth).abs() < 1e-3 && (back.elevation - d.elevation).abs() < 1e-3);

    let sphere = shapes::icosphere(2);
    let (centre, radius) = bounding_sphere(&sphere.positions);
    assert!(centre.length() < 1e-5 && (radius - 1.0).abs() < 1e-5);
    for view in [
        ViewDirection::new(0.0, 0.0),
        ViewDirection::new(130.0, -40.0),
        ViewDirection::new(0.0, 90.0),
    ] {
        let camera = OrthoCamera::framing(view, centre, radius, 0.1);
        assert!(
            camera.right.dot(camera.up).abs() < 1e-6
                && camera.right.dot(camera.direction).abs() < 1e-6
        );
        let size = 64;
        for p in &sphere.positions {
            let q = camera.project(*p, size);
            // Inside the image with the 10% margin, and depth inside [0, 1].
            let limit = size as f32 * (0.5 + 0.5 / 1.1) + 1e-3;
            assert!(
                q.x >= size as f32 - limit
                    && q.x <= limit
                    && q.y >= size as f32 - limit
                    && q.y <= limit,
                "{q}"
            );
            assert!(q.z > 0.0 && q.z < 1.0);
        }
        // The point nearest the camera has the smallest depth.
        let near = camera.project(centre + camera.direction * radius, size);
        let far = camera.project(centre - camera.direction * radius, size);
        assert!(near.z < far.z);
        // Image up is world up projected: a point above the centre appears in an upper row.
        if view.elevation.abs() < 89.0 {
            assert!(
                camera.project(centre + Vec3::Y * 0.5, size).y < camera.project(centre, size).y
            );
        }
        // Image right is up × d (a right-handed screen).
        assert!((camera.up.cross(camera.direction) - camera.right).length() < 1e-5);
    }
}

#[test]
fn stochastic_masks_have_the_exact_ratio_and_are_seeded() {
    let m = mask::stochastic(1000, 0.2, 4).unwrap();
    assert_eq!(m.iter().filter(|&&w| w == 1.0).count(), 200);
    assert_eq!(m, mask::stochastic(1000, 0.2, 4).unwrap());
    assert_ne!(m, mask::stochastic(1000, 0.2, 5).unwrap());
    assert!(mask::stochastic(10, 1.5, 0).is_err());
    let u = mask::union(&[&m, &mask::stochastic(1000, 0.1, 8).unwrap()]);
    assert!(u.iter().filter(|&&w| w == 1.0).count() >= 200);
}

/// unpin undoes pin where a share is free, and gives the initial value where (nearly) none is.
#[test]
fn unpin_undoes_pin() {
    let initial = vec![Vec3::new(1.0, 2.0, 3.0); 5];
    let free = vec![Vec3::new(-4.0, 0.5, 7.0); 5];
    let weights = [0.0, 0.5, 0.99, 1.0 - mask::UNPIN_FREE_AT_LEAST / 2.0, 1.0];
    let mut pinned = free.clone();
    mask::pin(&mut pinned, &initial, &weights);
    let undone = mask::unpin(&pinned, &initial, &weights);
    for (i, (u, f)) in undone.iter().zip(&free).enumerate() {
        let expected = if i < 3 { *f } else { initial[i] };
        assert!(
            (*u - expected).length() < 1e-3,
            "weight {}: {u} for {expected}",
            weights[i]
        );
    }
}

#[test]
fn user_masks_from_attributes_colours_and_text_files() {
    let mut mesh = shapes::tetrahedron();
    mesh.attributes
        .insert("keep".into(), vec![0.0, 0.5, 1.0, 0.25]);
    mesh.attributes
        .insert("bytes".into(), vec![0.0, 255.0, 255.0, 0.0]);
    mesh.colors = Some(vec![Vec3::new(0.1, 0.2, 0.3); 4]);
    assert_eq!(
        mask::from_mesh(&mesh, "keep").unwrap(),
        vec![0.0, 0.5, 1.0, 0.25]
    );
    let error = mask::from_mesh(&mesh, "bytes").unwrap_err().to_string();
    assert!(
        error.contains("255 at the 2nd vertex, outside [0, 1]"),
        "{error}"
    );
    assert_eq!(mask::from_mesh(&mesh, "green").unwrap(), vec![0.2; 4]);
    let error = mask::from_mesh(&mesh, "face").unwrap_err().to_string();
    assert!(
        error.contains("keep") && error.contains("red"),
        "lists what is available: {error}"
    );

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mask.txt");
    std::fs::write(&path, "\u{feff}# weights\n1\n0.25\n\n0\n0.5\n").unwrap();
    assert_eq!(
        mask::from_text_file(&path, 4).unwrap(),
        vec![1.0, 0.25, 0.0, 0.5]
    );
    let short = mask::from_text_file(&path, 5).unwrap_err().to_string();
    assert!(
        short.contains("mask.txt") && short.contains('5') && short.contains('4'),
        "{short}"
    );
    for bad in ["1\nx\n", "1\n2\n", "1\n-0.5\n", "1\nnan\n"] {
        std::fs::write(&path, bad).unwrap();
        let error = mask::from_text_file(&path, 2).unwrap_err().to_string();
        assert!(
            error.contains("line 2") && error.contains("[0, 1]"),
            "{bad:?}: {error}"
        );
    }
    // A whole mesh's weights on one comma-separated line are not echoed in full.
    std::fs::write(&path, vec!["0.5"; 1000].join(",")).unwrap();
    let error = mask::from_text_file(&path, 1000).unwrap_err().to_string();
    assert!(
        error.len() < 300 && error.contains("0.5,0.5") && error.contains('…'),
        "{error}"
    );

    let mut u = vec![Vec3::ONE; 3];
    mask::pin(&mut u, &[Vec3::ZERO; 3], &[1.0, 0.5, 0.0]);
    assert_eq!(u, vec![Vec3::ZERO, Vec3::splat(0.5), Vec3::ONE]);
}

fn random_points(n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = TestRng(seed);
    (0..n).map(|_| rng.vec3()).collect()
}

#[test]
fn shepard_reproduces_constants_and_is_exact_at_samples() {
    let samples = random_points(2000, 1);
    let shepard = ShepardInterpolator::new(&samples).unwrap();
    let constant = vec![Vec3::new(0.3, -2.0, 7.5); samples.len()];
    for value in shepard.interpolate(&constant, &random_points(500, 2)) {
        assert!((value - constant[0]).abs().max_element() < 1e-5, "{value}");
    }
    let field: Vec<f32> = samples.iter().map(|p| p.x * 3.0 - p.y * p.z).collect();
    assert_eq!(shepard.interpolate(&field, &samples), field);
    // Between samples the value is a convex combination of the neighbours' values.
    let (lo, hi) = field
        .iter()
        .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(
        shepard
            .interpolate(&field, &random_points(100, 3))
            .iter()
            .all(|v| *v >= lo && *v <= hi)
    );
    // Nearer samples dominate: halfway between two samples of a two-point set gives the mean.
    let pair = ShepardInterpolator::with_parameters(&[Vec3::ZERO, Vec3::X], 2, 2.0).unwrap();
    assert!((pair.interpolate(&[0.0f32, 1.0], &[Vec3::X * 0.5])[0] - 0.5).abs() < 1e-6);
    assert!(
        (pair.interpolate(&[0.0f32, 1.0], &[Vec3::X * 0.25])[0] - 0.1).abs() < 1e-6,
        "w ∝ 1/d²: 16/(16+144)"
    );
    assert!(ShepardInterpolator::new(&[]).is_err());
}

#[test]
fn transport_under_uniform_velocity_is_the_shifted_field() {
    // Frame t−1: a jittered sphere; frame t: the same shape translated by v (a new sampling of
    // vertices, as for a liquid). Transporting d_{t−1} gives d_{t−1} at x − v.
    let previous = shapes::icosphere(3);
    let field = |p: Vec3| Vec3::new(p.x * p.y, p.z.sin(), 2.0 * p.x - p.y);
    let previous_values: Vec<Vec3> = previous.positions.iter().map(|&p| field(p)).collect();
    let v = Vec3::new(0.3, -0.1, 0.05);

    // Same vertices moved rigidly: the trace-back lands exactly on the previous vertices.
    let moved: Vec<Vec3> = previous.positions.iter().map(|&p| p + v).collect();
    let mut frame = Mesh::new(moved.clone(), previous.triangles.clone());
    let (u, source) = velocities(&frame, Some(&previous));
    assert_eq!(source, VelocitySource::FrameDifference);
    assert!(u.iter().all(|w| (*w - v).length() < 1e-6));
    let shepard = ShepardInterpolator::new(&previous.positions).unwrap();
    let transported = semi_lagrangian(&shepard, &previous_values, &moved, &u, 1.0).unwrap();
    let worst = transported
        .iter()
        .zip(&previous_values)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "rigid shift: {worst}");

    // A different sampling of the moved surface (topology changes), with file velocities:
    // the result approximates the shifted field to interpolation accuracy.
    let resampled: Vec<Vec3> = shapes::icosphere(2)
        .positions
        .iter()
        .map(|p| *p * 0.999 + v)
        .collect();
    frame = Mesh::new(resampled.clone(), shapes::icosphere(2).triangles);
    frame.velocities = Some(vec![v; resampled.len()]);
    let (u, source) = velocities(&frame, Some(&previous));
    assert_eq!(source, VelocitySource::Attribute);
    let transported = semi_lagrangian(&shepard, &previous_values, &resampled, &u, 1.0).unwrap();
    let mean_error: f32 = transported
        .iter()
        .zip(&resampled)
        .map(|(d, x)| (*d - field(*x - v)).length())
        .sum::<f32>()
        / resampled.len() as f32;
    assert!(mean_error < 0.1, "mean error {mean_error}");
    // Without velocities and with changed topology there is nothing to trace back with.
    frame.velocities = None;
    assert_eq!(
        velocities(&frame, Some(&previous)).1,
        VelocitySource::Unavailable
    );
    assert!(semi_lagrangian(&shepard, &previous_values, &resampled, &u[..3], 1.0).is_err());
}

/// The velocity attribute against the motion between frames: 1 for velocities per frame, 24
/// for per-second ones at 24 fps, whichever way each vertex moves; nothing to say without an
/// attribute, with other topology, or where nothing moved.
#[test]
fn velocity_scale_compares_the_attribute_with_the_motion() {
    let previous = shapes::icosphere(2);
    let motion: Vec<Vec3> = previous
        .positions
        .iter()
        .map(|p| Vec3::new(0.01 * p.y, -0.02, 0.005 * p.x))
        .collect();
    let moved: Vec<Vec3> = previous
        .positions
        .iter()
        .zip(&motion)
        .map(|(p, m)| *p + *m)
        .collect();
    let mut frame = Mesh::new(moved, previous.triangles.clone());
    assert_eq!(velocity_scale(&frame, &previous), None, "no attribute");
    for scale in [1.0, 24.0] {
        frame.velocities = Some(motion.iter().map(|m| *m * scale).collect());
        let found = velocity_scale(&frame, &previous).unwrap();
        assert!((found - scale).abs() < 1e-3 * scale, "{found} for {scale}");
    }
    let mut still = previous.clone();
    still.velocities = Some(motion.clone());
    assert_eq!(velocity_scale(&still, &previous), None, "nothing moved");
    let other = shapes::icosphere(1);
    assert_eq!(velocity_scale(&frame, &other), None, "other topology");
}
