//! Renderer benchmarks: forward, and forward + backward, of one 512² view of a 200K-triangle
//! torus (500 × 200 grid) on the CPU backend, reported as triangles/s and pixels/s.
//!
//! `cargo bench --bench render`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use meshstyle_geom::camera::{OrthoCamera, ViewDirection, bounding_sphere};
use meshstyle_geom::shapes;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::{Image, Material, Scene, View, cpu};

fn bench_render(c: &mut Criterion) {
    let mesh = shapes::torus(500, 200, 0.35);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene {
        positions: &mesh.positions,
        triangles: &mesh.triangles,
        colors: None,
        opposite: &opposite,
    };
    let (centre, radius) = bounding_sphere(&mesh.positions);
    let size = 512;
    let views = [View {
        camera: OrthoCamera::framing(ViewDirection::new(30.0, 40.0), centre, radius, 0.05),
        size,
    }];
    let material = Material::default();
    let grad = [Image::filled(size, size, glam::Vec3::splat(1e-3))];
    for (unit, count) in [
        ("triangles", mesh.triangles.len() as u64),
        ("pixels", (size * size) as u64),
    ] {
        let mut group = c.benchmark_group(format!("render_cpu_200k_512/{unit}"));
        group.sample_size(10);
        group.throughput(Throughput::Elements(count));
        group.bench_function("forward", |b| {
            b.iter(|| cpu::render(&scene, &views, &material))
        });
        group.bench_function("forward_backward", |b| {
            b.iter(|| {
                let rendered = cpu::render(&scene, &views, &material);
                cpu::backward(&scene, &views, &material, &rendered, &grad)
            })
        });
        group.finish();
    }
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
