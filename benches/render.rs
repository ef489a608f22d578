//! Renderer benchmarks: forward, and forward + backward, of one 512² view of a 200K-triangle
//! torus (500 × 200 grid) on the CPU backend and on the wgpu adapter present (its name is
//! printed), reported as triangles/s and pixels/s. The GPU figures include uploads and
//! readbacks, as the optimiser pays them today.
//!
//! `cargo bench --bench render`.

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use meshstyle_geom::camera::{OrthoCamera, ViewDirection, bounding_sphere};
use meshstyle_geom::shapes;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::{
    CpuRenderer, DifferentiableRenderer, Image, Material, Scene, View, WgpuRenderer,
};

fn bench_backend<R: DifferentiableRenderer>(
    group: &mut BenchmarkGroup<WallTime>,
    name: &str,
    renderer: &R,
    (scene, views, material, grad): (&Scene, &[View], &Material, &[Image]),
) {
    group.bench_function(format!("{name}_forward"), |b| {
        b.iter(|| renderer.render(scene, views, material).unwrap())
    });
    group.bench_function(format!("{name}_forward_backward"), |b| {
        b.iter(|| {
            let rendered = renderer.render(scene, views, material).unwrap();
            renderer
                .backward(scene, views, material, &rendered, grad)
                .unwrap()
        })
    });
}

fn bench_render(c: &mut Criterion) {
    let mesh = shapes::torus(500, 200, 0.35);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let (centre, radius) = bounding_sphere(&mesh.positions);
    let size = 512;
    let views = [View {
        camera: OrthoCamera::framing(ViewDirection::new(30.0, 40.0), centre, radius, 0.05),
        size,
    }];
    let material = Material::default();
    let grad = [Image::filled(size, size, glam::Vec3::splat(1e-3))];
    let gpu = match WgpuRenderer::new() {
        Ok(gpu) => {
            eprintln!("GPU backend: {}", gpu.describe());
            Some(gpu)
        }
        Err(e) => {
            eprintln!("no GPU backend measured: {e}");
            None
        }
    };
    let inputs = (&scene, &views[..], &material, &grad[..]);
    for (unit, count) in [
        ("triangles", mesh.triangles.len() as u64),
        ("pixels", (size * size) as u64),
    ] {
        let mut group = c.benchmark_group(format!("render_200k_512/{unit}"));
        group.sample_size(10);
        group.throughput(Throughput::Elements(count));
        bench_backend(&mut group, "cpu", &CpuRenderer, inputs);
        if let Some(gpu) = &gpu {
            bench_backend(&mut group, "gpu", gpu, inputs);
        }
        group.finish();
    }
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
