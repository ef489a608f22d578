//! Renderer benchmarks: forward, and forward + backward, of a 200K-triangle torus (500 × 200
//! grid) on the CPU backend and on the wgpu adapter present (its name is printed), one 512²
//! view reported as triangles/s and pixels/s, and a batch of four 256² views as pixels/s (the
//! scene is uploaded once per batch). The GPU figures include uploads and readbacks, as the
//! optimiser pays them.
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
    let views_of = |size: u32, count: usize| -> Vec<View> {
        (0..count)
            .map(|k| View {
                camera: OrthoCamera::framing(
                    ViewDirection::new(30.0 + 90.0 * k as f32, 40.0),
                    centre,
                    radius,
                    0.05,
                ),
                size,
            })
            .collect()
    };
    let material = Material::default();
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
    let batches = [
        (
            "render_200k_512/triangles",
            512,
            1,
            mesh.triangles.len() as u64,
        ),
        ("render_200k_512/pixels", 512, 1, 512 * 512),
        ("render_200k_256x4/pixels", 256, 4, 4 * 256 * 256),
    ];
    for (name, size, count, elements) in batches {
        let views = views_of(size, count);
        let grad = vec![Image::filled(size, size, glam::Vec3::splat(1e-3)); count];
        let inputs = (&scene, &views[..], &material, &grad[..]);
        let mut group = c.benchmark_group(name);
        group.sample_size(10);
        group.throughput(Throughput::Elements(elements));
        bench_backend(&mut group, "cpu", &CpuRenderer, inputs);
        if let Some(gpu) = &gpu {
            bench_backend(&mut group, "gpu", gpu, inputs);
        }
        group.finish();
    }
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
