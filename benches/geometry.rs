//! Geometry-core benchmarks at ~12K, ~187K and ~750K vertices (Spot subdivided 1, 3 and 4
//! times): Laplacian assembly, Cholesky factorisation of I + 20L (symbolic + numeric, and
//! numeric only), the 3-right-hand-side solve that runs twice per optimisation iteration, and
//! 50-nearest-neighbour Shepard interpolation at every vertex; the edge topology the renderer
//! and the refinement read (`edges`, `opposite_across_edges`) and the local thickness of the
//! relief bound; the per-vertex sums over triangles that run every iteration (vertex normals,
//! their VJP, the volume and its gradient), on the machine's threads and, as the in-run
//! baseline, on one.
//!
//! The solve is also timed with faer's own supernodal solve (f64, single-threaded) on the same
//! matrix as the in-run baseline. `MESHSTYLE_BENCH_EXPORT=DIR` writes the meshes as OBJ so that
//! `benches/cholmod_baseline.py` can time CHOLMOD (PyPI cholespy) on exactly the same systems.
//!
//! `cargo bench --bench geometry`; `MESHSTYLE_BENCH_SIZES=12k,187k` limits the sizes.

use std::path::Path;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use meshstyle_geom::laplacian::{self, SparseMatrix};
use meshstyle_geom::shepard::ShepardInterpolator;
use meshstyle_geom::smoothing::{SmoothingOperator, SolvePrecision};
use meshstyle_geom::{Mesh, io};

fn meshes() -> Vec<(&'static str, Mesh)> {
    let wanted = std::env::var("MESHSTYLE_BENCH_SIZES").unwrap_or_else(|_| "12k,187k,750k".into());
    let mut mesh =
        io::read_mesh(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/meshes/spot.obj"))
            .unwrap();
    let mut out = Vec::new();
    for (level, name) in [(1, "12k"), (3, "187k"), (4, "750k")] {
        while mesh.triangles.len() < 5856 * 4usize.pow(level) {
            mesh = meshstyle_geom::subdivision::midpoint(&mesh);
        }
        if wanted.split(',').any(|w| w == name) {
            out.push((name, mesh.clone()));
        }
    }
    out
}

type Group<'a> = criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>;

fn bench_geometry(c: &mut Criterion) {
    for (name, mesh) in meshes() {
        let n = mesh.vertex_count();
        let mut group = c.benchmark_group(format!("geometry/{name}"));
        group.sample_size(10);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function("laplacian_build", |b| {
            b.iter(|| laplacian::combinatorial(n, &mesh.triangles).unwrap())
        });
        let l = laplacian::combinatorial(n, &mesh.triangles).unwrap();
        group.bench_function("cholesky_symbolic_and_numeric", |b| {
            b.iter(|| SmoothingOperator::new(l.clone(), 20.0).unwrap())
        });
        let op = SmoothingOperator::new(l.clone(), 20.0).unwrap();
        group.bench_function("cholesky_numeric", |b| {
            b.iter(|| op.with_lambda(20.0).unwrap())
        });
        bench_solves(&mut group, &mesh, &l, &op);
        bench_shepard(&mut group, &mesh);
        bench_topology(&mut group, &mesh);
        bench_corner_sums(&mut group, &mesh);
        group.finish();
        if let Some(dir) = std::env::var_os("MESHSTYLE_BENCH_EXPORT") {
            let path = Path::new(&dir).join(format!("spot_{name}.obj"));
            io::write_mesh(&path, &mesh, io::Format::Obj).unwrap();
        }
        eprintln!(
            "{name}: {n} vertices, factor non-zeros {}",
            op.factor_nonzeros()
        );
    }
}

/// The edge topology and the local thickness (its radius a twentieth of Spot's size, a
/// relief bound's reach on draft), searching every vertex and thinned to a pixel of a 128 px
/// draft render (Spot's bounding radius is about 1.3, so a pixel is 0.022).
fn bench_topology(group: &mut Group, mesh: &Mesh) {
    group.bench_function("edges", |b| {
        b.iter(|| meshstyle_geom::topology::edges(&mesh.triangles))
    });
    group.bench_function("opposite_across_edges", |b| {
        b.iter(|| meshstyle_geom::topology::opposite_across_edges(&mesh.triangles))
    });
    for (name, spacing) in [("local_thickness", 0.0), ("local_thickness_thinned", 0.02)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                meshstyle_geom::thickness::local_thickness(
                    &mesh.positions,
                    &mesh.triangles,
                    0.05,
                    spacing,
                )
                .unwrap()
            })
        });
    }
}

/// The scatters of every iteration, each also inside a one-thread pool (the baseline: the
/// same code with its two halves run in turn).
fn bench_corner_sums(group: &mut Group, mesh: &Mesh) {
    use meshstyle_geom::measure::{signed_volume, volume_gradient};
    use meshstyle_geom::normals::{vertex_normals, vertex_normals_vjp};
    use std::hint::black_box;
    let (p, t) = (&mesh.positions[..], &mesh.triangles[..]);
    let upstream: Vec<Vec3> = p.iter().map(|p| Vec3::new(p.y, p.z, p.x)).collect();
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let sums: [(&str, &(dyn Fn() + Sync)); 4] = [
        ("vertex_normals", &|| {
            black_box(vertex_normals(p, t));
        }),
        ("vertex_normals_vjp", &|| {
            black_box(vertex_normals_vjp(p, t, &upstream));
        }),
        ("volume_gradient", &|| {
            black_box(volume_gradient(p, t));
        }),
        ("signed_volume", &|| {
            black_box(signed_volume(p, t));
        }),
    ];
    for (name, sum) in sums {
        group.bench_function(name, |b| b.iter(sum));
        group.bench_function(format!("{name}_one_thread"), |b| {
            b.iter(|| one_thread.install(sum))
        });
    }
}

/// The 3-right-hand-side solve in mixed and in double precision, and faer's own supernodal
/// solve (f64, single-threaded) on the same matrix as the baseline.
fn bench_solves(group: &mut Group, mesh: &Mesh, l: &SparseMatrix, op: &SmoothingOperator) {
    use faer::linalg::solvers::SolveCore;
    let rhs: Vec<[f64; 3]> = mesh
        .positions
        .iter()
        .map(|p| p.as_dvec3().to_array())
        .collect();
    group.bench_function("solve_3rhs_mixed", |b| b.iter(|| op.solve_rows(&rhs)));
    let double =
        SmoothingOperator::with_precision(l.clone(), 20.0, SolvePrecision::Double).unwrap();
    group.bench_function("solve_3rhs_double", |b| b.iter(|| double.solve_rows(&rhs)));
    drop(double);
    faer::set_global_parallelism(faer::Par::Seq);
    let symbolic = faer::sparse::linalg::solvers::SymbolicLlt::try_new(
        op.matrix().symbolic(),
        faer::Side::Lower,
    )
    .unwrap();
    let llt = faer::sparse::linalg::solvers::Llt::try_new_with_symbolic(
        symbolic,
        op.matrix().as_ref(),
        faer::Side::Lower,
    )
    .unwrap();
    let b0 = faer::Mat::<f64>::from_fn(rhs.len(), 3, |i, k| rhs[i][k]);
    group.bench_function("solve_3rhs_faer_baseline", |b| {
        b.iter(|| {
            let mut x = b0.clone();
            llt.solve_in_place_with_conj(faer::Conj::No, x.as_mut());
            x
        })
    });
}

/// 50-nearest-neighbour Shepard interpolation of the positions at every vertex, moved a little.
fn bench_shepard(group: &mut Group, mesh: &Mesh) {
    let values: Vec<Vec3> = mesh.positions.clone();
    let shepard = ShepardInterpolator::new(&mesh.positions).unwrap();
    let queries: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| *p + Vec3::splat(1e-3))
        .collect();
    let n = mesh.vertex_count();
    group.bench_function(BenchmarkId::new("shepard_50nn", n), |b| {
        b.iter(|| shepard.interpolate(&values, &queries))
    });
}

criterion_group!(benches, bench_geometry);
criterion_main!(benches);
