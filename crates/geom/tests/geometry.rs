//! Laplacians, the smoothing solve, normals and measures.

mod common;

use common::{TestRng, asset, jittered};
use faer::Mat;
use glam::Vec3;
use meshstyle_geom::laplacian::{self, LaplacianKind, SparseMatrix};
use meshstyle_geom::measure::{coordinate_spacing_share, enclosed_volume, surface_area};
use meshstyle_geom::normals::{vertex_normals, vertex_normals_vjp};
use meshstyle_geom::smoothing::{SmoothingOperator, SolvePrecision};
use meshstyle_geom::{Mesh, io, shapes};

fn spot() -> Mesh {
    io::read_mesh(&asset("meshes/spot.obj")).unwrap()
}

fn dense_entry(m: &SparseMatrix, i: usize, j: usize) -> f64 {
    let rows = m.symbolic().row_idx_of_col_raw(j);
    rows.iter()
        .zip(m.val_of_col(j))
        .filter(|(r, _)| **r == i)
        .map(|(_, v)| *v)
        .sum()
}

fn check_laplacian(l: &SparseMatrix, n: usize) {
    assert_eq!((l.nrows(), l.ncols()), (n, n));
    for j in 0..n {
        let rows = l.symbolic().row_idx_of_col_raw(j);
        let values = l.val_of_col(j);
        let column_sum: f64 = values.iter().sum();
        let scale: f64 = values.iter().map(|v| v.abs()).sum::<f64>().max(1.0);
        assert!(
            column_sum.abs() < 1e-9 * scale,
            "column {j} sums to {column_sum}"
        );
        for (&i, &v) in rows.iter().zip(values) {
            let transposed = dense_entry(l, j, i);
            assert!(
                (v - transposed).abs() <= 1e-12 * v.abs().max(1.0),
                "L[{i},{j}] = {v} but L[{j},{i}] = {transposed}"
            );
        }
    }
}

#[test]
fn laplacians_are_symmetric_with_zero_row_sums() {
    let mesh = spot();
    let n = mesh.vertex_count();
    let combinatorial = laplacian::combinatorial(n, &mesh.triangles).unwrap();
    check_laplacian(&combinatorial, n);
    // L = D − A: the diagonal is the vertex degree, off-diagonals −1 per edge.
    let neighbours = meshstyle_geom::topology::vertex_neighbours(n, &mesh.triangles);
    for v in [0, 17, n - 1] {
        assert_eq!(
            dense_entry(&combinatorial, v, v),
            neighbours[v].len() as f64
        );
        assert_eq!(
            dense_entry(&combinatorial, neighbours[v][0] as usize, v),
            -1.0
        );
    }
    let cotangent =
        laplacian::build(LaplacianKind::Cotangent, &mesh.positions, &mesh.triangles).unwrap();
    check_laplacian(&cotangent, n);
    // xᵀ L x = ½ Σ_ij w_ij ‖x_i − x_j‖² ≥ 0 on the coordinates of a convex-ish mesh; for the
    // cotangent Laplacian of a closed surface, ½ Σ_k x_kᵀ L x_k equals the area (Dirichlet
    // energy of the embedding).
    let dirichlet: f64 = (0..3)
        .map(|k| {
            let x = Mat::<f64>::from_fn(n, 1, |i, _| mesh.positions[i][k] as f64);
            let lx = &cotangent * &x;
            (0..n).map(|i| x[(i, 0)] * lx[(i, 0)]).sum::<f64>()
        })
        .sum();
    let area = surface_area(&mesh);
    assert!(
        (0.5 * dirichlet - area).abs() < 1e-6 * area,
        "½ Σ xᵀLx = {} vs area {area}",
        0.5 * dirichlet
    );
    // A sliver's corner of 10⁻⁷ rad weighs as one of 1° (½ cot 1° ≈ 28.6), not 5·10⁶.
    let sliver = [
        Vec3::ZERO,
        Vec3::X,
        Vec3::new(0.5, 1e-7, 0.0),
        Vec3::new(0.5, 0.5, 1.0),
    ];
    let faces = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]];
    let l = laplacian::build(LaplacianKind::Cotangent, &sliver, &faces).unwrap();
    let largest = (0..4)
        .flat_map(|i| (0..4).map(move |j| (i, j)))
        .map(|(i, j)| dense_entry(&l, i, j).abs())
        .fold(0.0, f64::max);
    assert!(largest < 200.0, "a sliver's weight {largest}");
}

/// ‖M x − b‖ / ‖b‖ for the operator's solve of M x = b, computed in f64.
fn residual(op: &SmoothingOperator, b: &[[f64; 3]]) -> f64 {
    let x = op.solve_rows(b);
    let as_mat = |rows: &[[f64; 3]]| Mat::<f64>::from_fn(rows.len(), 3, |i, k| rows[i][k]);
    let (x, b) = (as_mat(&x), as_mat(b));
    let mx = op.matrix() * &x;
    (&mx - &b).norm_l2() / b.norm_l2()
}

#[test]
fn smoothing_solve_residual_is_small_on_spot_and_bunny() {
    for file in ["meshes/spot.obj", "meshes/bunny.obj"] {
        let mesh = io::read_mesh(&asset(file)).unwrap();
        let n = mesh.vertex_count();
        let l = laplacian::combinatorial(n, &mesh.triangles).unwrap();
        let mut rng = TestRng(3);
        let b: Vec<[f64; 3]> = (0..n).map(|_| rng.vec3().as_dvec3().to_array()).collect();
        for precision in [SolvePrecision::Double, SolvePrecision::Mixed] {
            let op = SmoothingOperator::with_precision(l.clone(), 20.0, precision).unwrap();
            let r = residual(&op, &b);
            assert!(r < 1e-5, "{file}, {precision:?}: ‖Mx − b‖/‖b‖ = {r}");
            if precision == SolvePrecision::Double {
                assert!(
                    r < 1e-12,
                    "{file}: an f64 factor solves to f64 accuracy, got {r}"
                );
            }
            // A new λ reuses the symbolic analysis and still solves its own system.
            let op2 = op.with_lambda(0.5).unwrap();
            let r2 = residual(&op2, &b);
            assert!(r2 < 1e-5, "{file}, {precision:?}, λ = 0.5: residual {r2}");
        }
    }
}

#[test]
fn parametrisation_round_trips_and_smooths() {
    let mesh = spot();
    let l = laplacian::combinatorial(mesh.vertex_count(), &mesh.triangles).unwrap();
    let op = SmoothingOperator::new(l, 10.0).unwrap();
    let u = op.to_param(&mesh.positions);
    let x = op.from_param(&u);
    let worst = x
        .iter()
        .zip(&mesh.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "M⁻¹ M x deviates by {worst}");
    // A spike gradient on one vertex spreads to its neighbours (Sec. 3.2) and keeps its sum
    // (rows of M sum to 1, so columns of M⁻¹ do too).
    let mut g = vec![Vec3::ZERO; mesh.vertex_count()];
    g[100] = Vec3::X;
    let spread = op.gradient_to_param(&g);
    let total: f32 = spread.iter().map(|v| v.x).sum();
    assert!((total - 1.0).abs() < 1e-4, "sum {total}");
    assert!(
        spread[100].x < 0.5,
        "the spike is diffused: {}",
        spread[100].x
    );
    let touched = spread.iter().filter(|v| v.x > 1e-4).count();
    assert!(touched > 20, "only {touched} vertices received gradient");
    // λ must be valid.
    assert!(op.with_lambda(-1.0).is_err() && op.with_lambda(f64::NAN).is_err());
}

#[test]
fn volume_and_area_of_cube_and_sphere() {
    let cube = shapes::unit_cube();
    assert!((enclosed_volume(&cube) - 1.0).abs() < 1e-12);
    assert!((surface_area(&cube) - 6.0).abs() < 1e-12);
    // Translating does not change the volume.
    let mut moved = cube.clone();
    moved
        .positions
        .iter_mut()
        .for_each(|p| *p += Vec3::new(10.0, -3.0, 7.0));
    assert!((enclosed_volume(&moved) - 1.0).abs() < 1e-6);
    let sphere = shapes::icosphere(6);
    let (v, a) = (enclosed_volume(&sphere), surface_area(&sphere));
    let (v_true, a_true) = (4.0 / 3.0 * std::f64::consts::PI, 4.0 * std::f64::consts::PI);
    assert!((v - v_true).abs() / v_true < 1e-3, "sphere volume {v}");
    assert!((a - a_true).abs() / a_true < 1e-3, "sphere area {a}");
}

#[test]
fn normals_point_outward_on_a_sphere() {
    let sphere = shapes::icosphere(3);
    let normals = vertex_normals(&sphere.positions, &sphere.triangles);
    for (p, n) in sphere.positions.iter().zip(&normals) {
        assert!((n.length() - 1.0).abs() < 1e-5);
        assert!(n.dot(*p) > 0.99, "normal {n} at {p}");
    }
}

#[test]
fn normals_vjp_matches_central_differences() {
    // An irregular closed mesh, so that no symmetry hides an error.
    let mut rng = TestRng(11);
    let mesh = jittered(shapes::icosphere(1), &mut rng, 0.15);
    let weights: Vec<Vec3> = (0..mesh.vertex_count()).map(|_| rng.vec3()).collect();
    let objective = |positions: &[Vec3]| -> f64 {
        vertex_normals(positions, &mesh.triangles)
            .iter()
            .zip(&weights)
            .map(|(n, w)| n.as_dvec3().dot(w.as_dvec3()))
            .sum()
    };
    let analytic = vertex_normals_vjp(&mesh.positions, &mesh.triangles, &weights);
    let h = 1e-3f32;
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for v in 0..mesh.vertex_count() {
        for k in 0..3 {
            let mut plus = mesh.positions.clone();
            let mut minus = mesh.positions.clone();
            plus[v][k] += h;
            minus[v][k] -= h;
            let numeric = (objective(&plus) - objective(&minus)) / (2.0 * h as f64);
            worst = worst.max((numeric - analytic[v][k] as f64).abs());
            scale = scale.max(numeric.abs());
        }
    }
    // f32 positions with h = 1e-3: truncation O(h²) and rounding O(ε/h) are both ~1e-4 of the
    // gradient's scale; 1e-2 relative leaves room and still catches any wrong term (O(1)).
    assert!(
        worst < 1e-2 * scale,
        "max |FD − VJP| = {worst} (gradient scale {scale})"
    );
}

#[test]
fn edge_topology_lists_opposite_vertices() {
    use meshstyle_geom::topology::{connected_components, edges};
    // A closed tetrahedron: 6 edges, each between two triangles whose third vertices are the
    // other two vertices.
    let tetra = shapes::tetrahedron();
    let list = edges(&tetra.triangles);
    assert_eq!(list.len(), 6);
    for edge in &list {
        let [a, b] = edge.vertices;
        assert!(a < b && !edge.is_boundary() && !edge.is_non_manifold());
        let mut opposite = edge.opposite.clone();
        opposite.sort_unstable();
        let expected: Vec<u32> = (0..4).filter(|v| *v != a && *v != b).collect();
        assert_eq!(opposite, expected, "edge {a}-{b}");
    }
    // One open triangle: three boundary edges, each opposite the remaining corner.
    let single = edges(&[[0, 1, 2]]);
    assert!(single.iter().all(|e| e.is_boundary()));
    assert_eq!(
        single.iter().map(|e| e.opposite[0]).collect::<Vec<_>>(),
        vec![2, 1, 0]
    );
    // Two separate triangles are two components; an unused vertex has no label.
    let (labels, count) = connected_components(7, &[[0, 1, 2], [3, 4, 5]]);
    assert_eq!(count, 2);
    assert_eq!(labels[6], None);
    assert_ne!(labels[0], labels[3]);
}

#[test]
fn opposite_vertices_across_each_triangle_edge() {
    use meshstyle_geom::topology::opposite_across_edges;
    // Two triangles sharing edge 1–2; corner k of a triangle is opposite its edge k.
    let across = opposite_across_edges(&[[0, 1, 2], [2, 1, 3]]);
    assert_eq!(across[0], [Some(3), None, None]);
    assert_eq!(across[1], [None, None, Some(0)]);
}

/// Three triangles on edge 0–1 (non-manifold) and a degenerate one: each edge lists its
/// opposite vertices in triangle order, the degenerate triangle adds no edge between equal
/// vertices, and across a non-manifold edge the first other triangle is taken.
#[test]
fn edges_and_opposites_on_non_manifold_and_degenerate_triangles() {
    use meshstyle_geom::topology::{edges, opposite_across_edges};
    let triangles = [[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 2, 5]];
    let listed: Vec<([u32; 2], Vec<u32>)> = edges(&triangles)
        .into_iter()
        .map(|e| (e.vertices, e.opposite))
        .collect();
    let expected = vec![
        ([0, 1], vec![2, 3, 4]),
        ([0, 2], vec![1]),
        ([0, 3], vec![1]),
        ([0, 4], vec![1]),
        ([1, 2], vec![0]),
        ([1, 3], vec![0]),
        ([1, 4], vec![0]),
        ([2, 5], vec![2, 2]),
    ];
    assert_eq!(listed, expected);
    let across = opposite_across_edges(&triangles);
    assert_eq!(across[0], [None, None, Some(3)]);
    assert_eq!(across[1], [None, None, Some(2)]);
    assert_eq!(across[2], [None, None, Some(2)]);
    assert_eq!(across[3], [None, None, None]);
}

/// Each triangle is judged by its own size: neither a vertex that no triangle uses far away nor
/// a second part far away makes the triangles of a unit sphere count as degenerate, and a
/// sliver with collinear corners still does.
#[test]
fn degenerate_triangles_are_judged_by_their_own_size() {
    use meshstyle_geom::measure::surface_bounding_box;
    use meshstyle_geom::topology::degenerate_triangles;
    let mut sphere = shapes::icosphere(2);
    let triangles = sphere.triangles.len();
    let n = sphere.positions.len() as u32;
    sphere.positions.push(Vec3::new(1e7, 0.0, 0.0));
    assert_eq!(degenerate_triangles(&sphere), Vec::<usize>::new());
    sphere
        .positions
        .extend([Vec3::ZERO, Vec3::X, 2.0 * Vec3::X]);
    sphere.triangles.push([n + 1, n + 2, n + 3]);
    assert_eq!(degenerate_triangles(&sphere), vec![triangles]);
    let (lo, hi) = surface_bounding_box(&sphere).expect("triangles");
    assert!(hi.x < 2.5 && lo.x > -1.5, "{lo} {hi}");
    let far = sphere.positions.len() as u32;
    sphere.positions.extend([
        Vec3::new(1e5, 0.0, 0.0),
        Vec3::new(1e5, 1.0, 0.0),
        Vec3::new(1e5, 0.0, 1.0),
    ]);
    sphere.triangles.push([far, far + 1, far + 2]);
    assert_eq!(degenerate_triangles(&sphere), vec![triangles]);
}

#[test]
fn torus_is_closed_outward_and_has_the_right_volume() {
    let torus = shapes::torus(120, 60, 0.3);
    let stats = meshstyle_geom::stats::MeshStats::of(&torus);
    assert_eq!(
        (
            stats.vertices,
            stats.triangles,
            stats.boundary_edges,
            stats.non_manifold_edges
        ),
        (7200, 14400, 0, 0)
    );
    // V = 2π² R r² for R = 1, r = 0.3.
    let expected = 2.0 * std::f64::consts::PI.powi(2) * 0.09;
    // The inscribed polygonal torus falls short by O(1/n²): 0.2% here.
    assert!(
        (stats.volume.unwrap() - expected).abs() / expected < 5e-3,
        "volume {:?}",
        stats.volume
    );
}

/// An open surface has no volume to report: the divergence-theorem sum of a unit square
/// depends on where it lies (0 at z = 0, 1/3 at z = 1); a closed one's does not.
#[test]
fn only_a_closed_surface_has_a_volume() {
    use meshstyle_geom::stats::MeshStats;
    let square = |z: f32| Mesh {
        positions: vec![
            Vec3::new(0.0, 0.0, z),
            Vec3::new(1.0, 0.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(0.0, 1.0, z),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Mesh::default()
    };
    for z in [0.0, 1.0] {
        assert_eq!(MeshStats::of(&square(z)).volume, None, "z = {z}");
    }
    let mut cube = shapes::unit_cube();
    let volume = MeshStats::of(&cube).volume.unwrap();
    cube.positions.iter_mut().for_each(|p| p.z += 5.0);
    let moved = MeshStats::of(&cube).volume.unwrap();
    assert!(
        (volume - 1.0).abs() < 1e-9 && (moved - 1.0).abs() < 1e-6,
        "{volume} {moved}"
    );
}

/// The unit cube at the origin holds its shape to ~1e-7 of its size; moved 10⁵ away, its
/// positions lie on a grid of 0.45% of it (2⁻⁷ between floats from 2¹⁶ up, against a
/// diagonal of √3).
#[test]
fn coordinate_spacing_grows_with_the_distance_from_the_origin() {
    let mut cube = shapes::unit_cube();
    let near = coordinate_spacing_share(&cube).unwrap();
    assert!(near < 1e-7, "{near}");
    cube.positions.iter_mut().for_each(|p| p.x += 1e5);
    let far = coordinate_spacing_share(&cube).unwrap();
    let expected = 2f64.powi(-7) / 3f64.sqrt();
    assert!(
        (far / expected - 1.0).abs() < 0.01,
        "{far} against {expected}"
    );
    assert_eq!(coordinate_spacing_share(&Mesh::default()), None);
}

/// `info` counts the triangles wound against the rest: none on the cube, one where a face's
/// triangle is turned over, all twelve where the whole cube is wound inwards.
#[test]
fn misoriented_triangles_are_counted() {
    use meshstyle_geom::stats::MeshStats;
    let cube = shapes::unit_cube();
    assert_eq!(MeshStats::of(&cube).misoriented_triangles, 0);
    let mut one = cube.clone();
    one.triangles[3].swap(1, 2);
    assert_eq!(MeshStats::of(&one).misoriented_triangles, 1);
    let mut inwards = cube.clone();
    inwards.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    assert_eq!(MeshStats::of(&inwards).misoriented_triangles, 12);
    // Counted on the welded surface, as stylize sees it: a soup with one face turned over.
    let soup = Mesh::new(
        one.triangles
            .iter()
            .flat_map(|t| t.map(|v| one.positions[v as usize]))
            .collect(),
        (0..12u32).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect(),
    );
    assert_eq!(MeshStats::of(&soup).misoriented_triangles, 1);
}
