//! Mesh refinement before stylizing and the shape constraints of the displacement stage.

use glam::Vec3;
use meshstyle_app::refine::{
    AUTO_VERTEX_LIMIT, BYTES_PER_REFINED_VERTEX, LONGEST_EDGE_SHARE, MAX_TIMES, Refinement,
    UNREFINED, refined_with_mask, refinement,
};
use meshstyle_app::stylize::config::{Subdivide, apply_toml, preset};
use meshstyle_app::stylize::constraints::{ShapeBound, ShapeConstraints, VolumeConstraint};
use meshstyle_geom::Mesh;
use meshstyle_geom::laplacian::combinatorial;
use meshstyle_geom::measure::signed_volume;
use meshstyle_geom::shapes;
use meshstyle_geom::smoothing::SmoothingOperator;
use meshstyle_geom::subdivision::{longest_edge_length, mean_edge_length};
use meshstyle_geom::winding::Winding;

/// The Loop steps `rule` asks of `mesh` at this pixel size.
fn subdivisions(mesh: &meshstyle_geom::Mesh, rule: Subdivide, pixel: f32) -> anyhow::Result<u32> {
    refinement(mesh, rule, pixel, None).map(|r| r.times)
}

/// The refinement makes no more vertices than the memory available holds: `--subdivide N`
/// and `auto` alike are refused with the memory named (a fixed cap of 8M accepted 21 GB of
/// work on a 23 GB machine); none is always allowed; `auto` stopped by its own limit says so.
/// The plan itself does not depend on the memory.
#[test]
fn refinement_fits_the_memory_available() {
    let mesh = shapes::icosphere(1);
    let edge = mean_edge_length(&mesh);
    // 42 vertices × 4⁴ ≈ 10.8K; memory for 3,000 vertices holds 3 steps (2,688).
    let memory = Some(3_000 * BYTES_PER_REFINED_VERTEX);
    let said = refinement(&mesh, Subdivide::Times(4), 1.0, memory)
        .unwrap_err()
        .to_string();
    assert_eq!(
        said,
        "subdivide: 4 times would make about 10752 vertices of the mesh's 42, more than the \
         3000 vertices that the 9.30 MB of memory available hold; at most 3 times for this mesh"
    );
    assert_eq!(
        refinement(&mesh, Subdivide::Times(3), 1.0, memory)
            .unwrap()
            .times,
        3
    );
    let said = refinement(&mesh, Subdivide::TO_PIXELS, edge / 64.0, memory).unwrap_err();
    assert!(
        said.to_string()
            .contains("auto's 6 Loop steps would make about 172032 vertices")
            && said
                .to_string()
                .contains("at most 3 Loop steps fit this mesh"),
        "{said}"
    );
    // Once is said so, and a memory that holds no step says that.
    let said = refinement(
        &mesh,
        Subdivide::Times(1),
        1.0,
        Some(100 * BYTES_PER_REFINED_VERTEX),
    );
    let said = said.unwrap_err().to_string();
    assert!(
        said.starts_with("subdivide: once would make about 168 vertices")
            && said.ends_with("; the mesh cannot be refined within it"),
        "{said}"
    );
    // A mesh larger than the memory holds, unrefined, is not refused here.
    let tiny = Some(10 * BYTES_PER_REFINED_VERTEX);
    assert_eq!(
        refinement(&mesh, Subdivide::Times(0), 1.0, tiny)
            .unwrap()
            .times,
        0
    );
    // auto's own limit: 42 × 4⁸ ≈ 2.75M is over 2M, so it stops at 7 steps and says so.
    let auto = refinement(&mesh, Subdivide::TO_PIXELS, edge / 1e4, None).unwrap();
    assert_eq!(auto.times, 7);
    assert_eq!(
        auto.short_of_target
            .expect("short of a 1e-4 edge")
            .warning(),
        format!(
            "--subdivide auto aims at a mean edge of 1 px, but its Loop steps stop at about 0.7M \
             vertices and a mean edge of 78.12 px (before the long edges are bisected), as one \
             more would pass auto's {}M vertices",
            AUTO_VERTEX_LIMIT / 1_000_000
        )
    );
    // A target it reaches leaves no warning.
    let reached = refinement(&mesh, Subdivide::TO_PIXELS, edge * 0.6, memory).unwrap();
    assert_eq!((reached.times, reached.short_of_target), (1, None));
}

#[test]
fn auto_subdivision_stops_at_a_pixel() {
    let mesh = shapes::icosphere(1);
    let edge = mean_edge_length(&mesh);
    assert_eq!(
        subdivisions(&mesh, Subdivide::TO_PIXELS, edge * 1.01).unwrap(),
        0
    );
    assert_eq!(
        subdivisions(&mesh, Subdivide::TO_PIXELS, edge * 0.6).unwrap(),
        1
    );
    assert_eq!(
        subdivisions(&mesh, Subdivide::TO_PIXELS, edge * 0.2).unwrap(),
        3
    );
    // auto:4 measures the edges against four pixels: 0.6 of the edge is then 2.4 edges.
    let four = Subdivide::Auto { edge_pixels: 4.0 };
    assert_eq!(subdivisions(&mesh, four, edge * 0.6).unwrap(), 0);
    assert_eq!(subdivisions(&mesh, four, edge * 0.2).unwrap(), 1);
    assert_eq!(subdivisions(&mesh, Subdivide::Times(2), 1.0).unwrap(), 2);
    let error = subdivisions(&mesh, Subdivide::Times(MAX_TIMES + 1), 1.0).unwrap_err();
    assert!(error.to_string().contains("subdivide"), "{error}");
    // A small mesh may take as many steps as fit its refined size: a tetrahedron 10 (4M
    // vertices), the icosphere's 42 vertices 8 (2.8M) but not 9 (11M).
    let tetrahedron = shapes::tetrahedron();
    assert_eq!(
        subdivisions(&tetrahedron, Subdivide::Times(MAX_TIMES), 1.0).unwrap(),
        10
    );
    assert_eq!(subdivisions(&mesh, Subdivide::Times(8), 1.0).unwrap(), 8);
    let error = subdivisions(&mesh, Subdivide::Times(9), 1.0).unwrap_err();
    assert!(
        error.to_string().contains("at most 8 times for this mesh"),
        "{error}"
    );
}

#[test]
fn auto_style_refines_further_for_textured_styles() {
    let rule = Subdivide::AutoForStyle;
    assert_eq!(rule.for_style(0.0), Subdivide::Auto { edge_pixels: 2.0 });
    assert_eq!(rule.for_style(0.23), Subdivide::Auto { edge_pixels: 4.0 });
    assert_eq!(Subdivide::Times(3).for_style(0.0), Subdivide::Times(3));
    assert_eq!(Subdivide::TO_PIXELS.for_style(0.5), Subdivide::TO_PIXELS);
    // Left unsettled, it is an error rather than a guess.
    let mesh = shapes::icosphere(1);
    assert!(subdivisions(&mesh, rule, 0.1).is_err());
}

#[test]
fn the_user_mask_follows_the_subdivision() {
    let mesh = shapes::icosphere(0);
    let mask: Vec<f32> = mesh
        .positions
        .iter()
        .map(|p| (p.y > 0.0) as u8 as f32)
        .collect();
    let twice = Refinement {
        times: 2,
        ..UNREFINED
    };
    let refinement =
        refined_with_mask(&mesh, twice, None, &Winding::of(&mesh), Some(mask.clone())).unwrap();
    assert_eq!(refinement.record.subdivisions, 2);
    assert_eq!(refinement.record.sharp_edges, 0, "a sphere has no creases");
    let (refined, carried) = (refinement.mesh, refinement.mask);
    let carried = carried.expect("the mask comes back");
    assert_eq!(carried.len(), refined.vertex_count());
    assert_eq!(carried[..mask.len()], mask[..]);
    assert!(
        refined.attributes.is_empty(),
        "no helper attribute is left behind"
    );
    // Vertices well inside either half keep that half's weight.
    for (p, w) in refined.positions.iter().zip(&carried) {
        if p.y > 0.6 {
            assert_eq!(*w, 1.0);
        } else if p.y < -0.6 {
            assert_eq!(*w, 0.0);
        }
    }
}

/// Under `auto`, the edges that Loop's steps leave over twice the target are bisected, and only
/// under it: an unevenly tessellated cube (a 16 × 16 grid on top, slivers on the sides) gets
/// vertices on its sides, each triangle wound as the input triangle it lies in.
#[test]
fn auto_bisects_the_edges_loop_leaves_long() {
    let cube = shapes::uneven_cube(16);
    let pixel = 1.0 / 32.0;
    let rule = Subdivide::Auto { edge_pixels: 2.0 };
    let plan = refinement(&cube, rule, pixel, None).unwrap();
    let target = 2.0 * pixel;
    assert_eq!(plan.longest_edge, Some(LONGEST_EDGE_SHARE * target));
    assert_eq!(
        refinement(&cube, Subdivide::Times(1), pixel, None)
            .unwrap()
            .longest_edge,
        None
    );
    let refined = refined_with_mask(&cube, plan, None, &Winding::of(&cube), None).unwrap();
    assert!(mean_edge_length(&refined.mesh) <= target);
    let longest = longest_edge_length(&refined.mesh);
    assert!(longest <= LONGEST_EDGE_SHARE * target, "{longest}");
    assert!(refined.record.vertices_bisected > 0);
    let loop_only = Refinement {
        longest_edge: None,
        ..plan
    };
    let unbisected = refined_with_mask(&cube, loop_only, None, &Winding::of(&cube), None).unwrap();
    assert_eq!(
        refined.mesh.positions.len(),
        unbisected.mesh.positions.len() + refined.record.vertices_bisected
    );
    assert!((signed_volume(&refined.mesh.positions, &refined.mesh.triangles) - 1.0).abs() < 0.05);
    for (t, &origin) in refined.origins.iter().enumerate() {
        let [a, b, c] = cube.corners(origin as usize);
        let parent = (b - a).cross(c - a);
        let [p, q, r] = refined.mesh.corners(t);
        assert!((q - p).cross(r - p).dot(parent) >= 0.0, "triangle {t}");
    }
}

/// A cube wound some one way and some the other is wound outwards, refined with bisection,
/// and wound back: exactly the triangles within flipped input triangles come out flipped.
#[test]
fn bisected_triangles_are_wound_back_as_their_input_triangles() {
    let mut cube = shapes::uneven_cube(8);
    cube.triangles
        .iter_mut()
        .step_by(5)
        .for_each(|tri| tri.swap(1, 2));
    let winding = Winding::of(&cube);
    let wound = winding.applied(&cube);
    let plan = refinement(
        &wound,
        Subdivide::Auto { edge_pixels: 2.0 },
        1.0 / 16.0,
        None,
    )
    .unwrap();
    let refined = refined_with_mask(&wound, plan, None, &winding, None).unwrap();
    assert!(refined.record.vertices_bisected > 0);
    let back = Mesh {
        triangles: winding.rewound(&refined.mesh.triangles, &refined.origins),
        ..refined.mesh.clone()
    };
    let outward = Winding::of(&back).applied(&back).triangles;
    for (t, &origin) in refined.origins.iter().enumerate() {
        let flipped = outward[t] != back.triangles[t];
        assert_eq!(
            flipped,
            origin % 5 == 0,
            "triangle {t} in input triangle {origin}"
        );
    }
}

#[test]
fn subdivide_reads_from_toml_as_a_number_or_auto() {
    let draft = preset("draft").unwrap();
    let auto = apply_toml(&draft, "subdivide = \"auto\"\n", "a.toml").unwrap();
    assert_eq!(auto.subdivide, Subdivide::TO_PIXELS);
    let coarse = apply_toml(&draft, "subdivide = \"auto:4\"\n", "a.toml").unwrap();
    assert_eq!(coarse.subdivide, Subdivide::Auto { edge_pixels: 4.0 });
    let two = apply_toml(&draft, "subdivide = 2\n", "b.toml").unwrap();
    assert_eq!(two.subdivide, Subdivide::Times(2));
    let style = apply_toml(&draft, "subdivide = \"auto:style\"\n", "a.toml").unwrap();
    assert_eq!(style.subdivide, Subdivide::AutoForStyle);
    for text in ["often", "auto:0", "auto:-1", "auto:", "auto:styles"] {
        let bad = apply_toml(&draft, &format!("subdivide = {text:?}\n"), "c.toml").unwrap_err();
        assert!(format!("{bad:#}").contains("c.toml"), "{text}: {bad:#}");
    }
    for text in ["auto:0", "auto:-1", "auto:inf"] {
        let message = text.parse::<Subdivide>().unwrap_err();
        assert!(
            message.contains("finite mean edge length in pixels above 0"),
            "{text}: {message}"
        );
    }
}

/// How far x is from M⁻¹u: the constraints keep the pair consistent.
fn solve_gap(op: &SmoothingOperator, u: &[Vec3], x: &[Vec3]) -> f32 {
    let solved = op.from_param(u);
    x.iter()
        .zip(&solved)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

fn bumpy_sphere() -> (meshstyle_geom::Mesh, Vec<Vec3>) {
    let sphere = shapes::icosphere(3);
    let moved: Vec<Vec3> = sphere
        .positions
        .iter()
        .map(|p| *p * (1.15 + 0.05 * (7.0 * p.x).sin()))
        .collect();
    (sphere, moved)
}

/// The volume constraint alone, keeping `mesh`'s volume.
fn keeping_volume(mesh: &meshstyle_geom::Mesh) -> ShapeConstraints<'_> {
    ShapeConstraints {
        triangles: &mesh.triangles,
        input: &mesh.positions,
        volume: Some(VolumeConstraint::new(signed_volume(
            &mesh.positions,
            &mesh.triangles,
        ))),
        depth: None,
        shape: None,
        user: None,
    }
}

#[test]
fn the_volume_constraint_restores_the_input_volume_without_moving_pins() {
    let (sphere, moved) = bumpy_sphere();
    let target = signed_volume(&sphere.positions, &sphere.triangles);
    let n = sphere.vertex_count();
    let op = SmoothingOperator::new(combinatorial(n, &sphere.triangles).unwrap(), 2.0).unwrap();
    let mut u = op.to_param(&moved);
    let mut x = op.from_param(&u);
    let mask: Vec<f32> = (0..n).map(|i| (i % 5 == 0) as u8 as f32).collect();
    let pinned: Vec<Vec3> = u.clone();
    let mut constraints = keeping_volume(&sphere);
    let before = (signed_volume(&x, &sphere.triangles) / target - 1.0).abs();
    for _ in 0..3 {
        constraints.project(&op, &mask, &mut u, &mut x, true);
    }
    let after = (signed_volume(&x, &sphere.triangles) / target - 1.0).abs();
    assert!(
        before > 0.3 && after < 1e-4,
        "volume error {before} → {after}"
    );
    for i in (0..n).filter(|i| mask[*i] == 1.0) {
        assert_eq!(u[i], pinned[i], "pinned parameter {i} moved");
    }
    let gap = solve_gap(&op, &u, &x);
    assert!(gap < 1e-4, "x and M⁻¹u differ by {gap}");
}

/// Between its solves the volume step reuses one direction: over many small steps like an
/// optimiser's, each projection still restores the volume, leaves pins in place and keeps
/// x = M⁻¹u.
#[test]
fn the_volume_constraint_holds_over_steps_that_share_a_direction() {
    let sphere = shapes::icosphere(3);
    let target = signed_volume(&sphere.positions, &sphere.triangles);
    let n = sphere.vertex_count();
    let op = SmoothingOperator::new(combinatorial(n, &sphere.triangles).unwrap(), 1.0).unwrap();
    let mask: Vec<f32> = (0..n).map(|i| (i % 7 == 0) as u8 as f32).collect();
    let mut u = op.to_param(&sphere.positions);
    let mut constraints = keeping_volume(&sphere);
    for step in 0..30 {
        // A swelling push with bumps that move over the surface from step to step.
        let phase = step as f32 * 0.4;
        for (i, (u, p)) in u.iter_mut().zip(&sphere.positions).enumerate() {
            if mask[i] == 0.0 {
                *u += *p * (0.0005 + 0.0004 * (9.0 * p.x + phase).sin());
            }
        }
        let pinned = u.clone();
        let mut x = op.from_param(&u);
        constraints.project(&op, &mask, &mut u, &mut x, true);
        let error = (signed_volume(&x, &sphere.triangles) / target - 1.0).abs();
        assert!(error < 1e-5, "step {step}: volume error {error}");
        for i in (0..n).filter(|i| mask[*i] == 1.0) {
            assert_eq!(u[i], pinned[i], "step {step}: pinned parameter {i} moved");
        }
        let gap = solve_gap(&op, &u, &x);
        assert!(gap < 1e-4, "step {step}: x and M⁻¹u differ by {gap}");
    }
}

/// With a user mask the positions are blended, x = x₀ + (1 − w)(M⁻¹u − x₀): the volume and
/// depth constraints hold on them, and u stays the parameter whose blend they are (the
/// projections used to write the blend back into u, which then shrank at every step).
#[test]
fn the_constraints_hold_on_positions_blended_by_a_user_mask() {
    let (sphere, moved) = bumpy_sphere();
    let target = signed_volume(&sphere.positions, &sphere.triangles);
    let n = sphere.vertex_count();
    let op = SmoothingOperator::new(combinatorial(n, &sphere.triangles).unwrap(), 1.0).unwrap();
    let weights: Vec<f32> = (0..n).map(|i| [0.0, 0.3, 0.6, 1.0][i % 4]).collect();
    let blend = |free: &[Vec3]| -> Vec<Vec3> {
        free.iter()
            .zip(&sphere.positions)
            .zip(&weights)
            .map(|((x, x0), w)| *x0 + (1.0 - w) * (*x - *x0))
            .collect()
    };
    let mut u = op.to_param(&moved);
    let mut x = blend(&op.from_param(&u));
    let mut constraints = ShapeConstraints {
        depth: Some(vec![0.04; n]),
        user: Some(&weights),
        ..keeping_volume(&sphere)
    };
    let mask = meshstyle_geom::mask::fully_kept(&weights);
    for _ in 0..4 {
        constraints.project(&op, &mask, &mut u, &mut x, true);
    }
    let error = (signed_volume(&x, &sphere.triangles) / target - 1.0).abs();
    assert!(error < 1e-3, "volume error {error}");
    let deepest = x
        .iter()
        .zip(&sphere.positions)
        .map(|(x, x0)| x.distance(*x0))
        .fold(0.0, f32::max);
    assert!(deepest <= 0.04 + 1e-5, "depth {deepest}");
    let gap = blend(&op.from_param(&u))
        .iter()
        .zip(&x)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(gap < 1e-4, "x is not the blend of M⁻¹u: {gap}");
}

#[test]
fn the_depth_bound_clamps_every_vertex_to_its_ball() {
    let (sphere, moved) = bumpy_sphere();
    let n = sphere.vertex_count();
    let op = SmoothingOperator::new(combinatorial(n, &sphere.triangles).unwrap(), 0.5).unwrap();
    let mut u = op.to_param(&moved);
    let mut x = moved.clone();
    // Every vertex has its own bound, as thin parts get a tighter one.
    let depth: Vec<f32> = (0..n)
        .map(|i| if i % 2 == 0 { 0.05 } else { 0.02 })
        .collect();
    let mut constraints = ShapeConstraints {
        triangles: &sphere.triangles,
        input: &sphere.positions,
        volume: None,
        depth: Some(depth.clone()),
        shape: None,
        user: None,
    };
    constraints.project(&op, &vec![0.0; n], &mut u, &mut x, true);
    for ((p, q), d) in x.iter().zip(&sphere.positions).zip(&depth) {
        assert!(
            p.distance(*q) <= d + 1e-5,
            "{} beyond its bound {d}",
            p.distance(*q)
        );
        assert!(p.distance(*q) >= d - 1e-5, "the bumps all reach past 0.05");
    }
    let gap = solve_gap(&op, &u, &x);
    assert!(gap < 1e-4, "u = M x after the clamp (gap {gap})");
}

/// Displacements of the unit icosphere along its normals, by an amplitude per point.
fn displaced_sphere(sphere: &Mesh, amplitude: &dyn Fn(Vec3) -> f32) -> Vec<Vec3> {
    sphere
        .positions
        .iter()
        .map(|p| *p * (1.0 + amplitude(*p)))
        .collect()
}

/// The displacement's root mean square and largest length.
fn displacement_size(x: &[Vec3], input: &[Vec3]) -> (f32, f32) {
    let lengths: Vec<f32> = x.iter().zip(input).map(|(a, b)| a.distance(*b)).collect();
    let mean_square = lengths.iter().map(|l| l * l).sum::<f32>() / lengths.len() as f32;
    (
        mean_square.sqrt(),
        lengths.iter().fold(0.0, |m, &l| m.max(l)),
    )
}

/// A smooth bulge (0.1 · y) and fine ripples (amplitude 0.01, period ≈ 0.16).
const SMOOTH: &dyn Fn(Vec3) -> f32 = &|p: Vec3| 0.1 * p.y;
const RIPPLES: &dyn Fn(Vec3) -> f32 = &|p: Vec3| 0.01 * (40.0 * p.x).sin() * (40.0 * p.y).sin();

/// Projects the sphere displaced by `amplitude` under a shape bound of `bound` (λ_s = 2) and
/// returns the displacement's size (rms, largest) before and after.
fn shape_bounded(amplitude: &dyn Fn(Vec3) -> f32, bound: f32) -> ((f32, f32), (f32, f32)) {
    let sphere = shapes::icosphere(4);
    let n = sphere.vertex_count();
    let laplacian = combinatorial(n, &sphere.triangles).unwrap();
    let op = SmoothingOperator::new(laplacian.clone(), 0.5).unwrap();
    let smoothing = SmoothingOperator::new(laplacian, 2.0).unwrap();
    let mut constraints = ShapeConstraints {
        triangles: &sphere.triangles,
        input: &sphere.positions,
        volume: None,
        depth: None,
        shape: Some(ShapeBound {
            smoothing: &smoothing,
            bound,
        }),
        user: None,
    };
    let mut x = displaced_sphere(&sphere, amplitude);
    let before = displacement_size(&x, &sphere.positions);
    let mut u = op.to_param(&x);
    constraints.project(&op, &vec![0.0; n], &mut u, &mut x, true);
    let after = displacement_size(&x, &sphere.positions);
    let back = op.solve(&u);
    let drift = back
        .iter()
        .zip(&x)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(drift < 1e-5, "u no longer gives x: {drift}");
    (before, after)
}

#[test]
fn a_shape_bound_of_zero_removes_smooth_displacement_and_keeps_fine_relief() {
    let ((smooth_before, _), (smooth_after, _)) = shape_bounded(SMOOTH, 0.0);
    let ((ripples_before, _), (ripples_after, _)) = shape_bounded(RIPPLES, 0.0);
    let smooth_kept = smooth_after / smooth_before;
    let ripples_kept = ripples_after / ripples_before;
    assert!(smooth_kept < 0.15, "kept {smooth_kept} of the bulge");
    assert!(ripples_kept > 0.6, "kept {ripples_kept} of the ripples");
}

#[test]
fn a_shape_bound_shortens_smooth_displacement_to_it_and_leaves_smaller_alone() {
    // The bulge reaches 0.1; bounded at 0.03 it ends within the bound plus what S leaves out.
    let ((_, largest_before), (_, largest_after)) = shape_bounded(SMOOTH, 0.03);
    assert!((0.095..=0.1001).contains(&largest_before));
    assert!(
        (0.025..=0.045).contains(&largest_after),
        "largest displacement {largest_after} under a bound of 0.03"
    );
    // Under a bound larger than the bulge nothing moves.
    let (before, after) = shape_bounded(SMOOTH, 0.2);
    assert!((before.0 - after.0).abs() < 1e-7 && (before.1 - after.1).abs() < 1e-7);
    // Ripples' smooth part is far under 0.003: they stay as they are.
    let ((ripples_before, _), (ripples_after, _)) = shape_bounded(RIPPLES, 0.003);
    let kept = ripples_after / ripples_before;
    assert!(kept > 0.97, "kept {kept} of the ripples");
}
