//! Where the style gradient goes (issue 9's measurements): for a mesh and a style at one render
//! size, over several Poisson views, how ∂L/∂x splits between silhouette and interior vertices
//! and between normal and tangential components, before and after M⁻¹ (Eq. 4) at several λ; the
//! volume change a descent step asks for (−Σ gᵢ · ∂V/∂xᵢ, ∂V/∂xᵢ = area-weighted normal / 3);
//! and what the neural-neighbour matches pick in the style image.
//!
//!     cargo run --release -p meshstyle-app --example gradient_study -- [MESH] [STYLE] [SIZE] [VIEWS]

mod common;

use std::collections::HashMap;

use anyhow::Result;
use glam::Vec3;
use meshstyle_app::stylize::views::Framing;
use meshstyle_geom::Mesh;
use meshstyle_geom::camera::{ViewDirection, poisson_views};
use meshstyle_geom::laplacian::combinatorial;
use meshstyle_geom::normals::vertex_normals;
use meshstyle_geom::smoothing::SmoothingOperator;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::cpu::{self, rasterize::BACKGROUND};
use meshstyle_gpu::style::{LossValue, PixelWeights, StyleBackend};
use meshstyle_gpu::{Image, Material, Scene};

/// Share of Σ|g|² on `set`, and the normal share Σ(g·n)²/Σ|g|² within it.
fn split(g: &[Vec3], normals: &[Vec3], set: &[bool]) -> (f64, f64) {
    let total: f64 = g.iter().map(|v| v.length_squared() as f64).sum();
    let (mut inside, mut normal) = (0.0f64, 0.0f64);
    for ((v, n), &s) in g.iter().zip(normals).zip(set) {
        if s {
            inside += v.length_squared() as f64;
            normal += (v.dot(*n) as f64).powi(2);
        }
    }
    (inside / total.max(1e-30), normal / inside.max(1e-30))
}

/// ∂V/∂xᵢ: a third of the area-weighted normals of the triangles at i.
fn volume_gradient(mesh: &Mesh) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; mesh.positions.len()];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(c - a) / 6.0;
        for &v in &mesh.triangles[t] {
            out[v as usize] += n;
        }
    }
    out
}

fn report(name: &str, g: &[Vec3], normals: &[Vec3], silhouette: &[bool], dvdx: &[Vec3]) {
    let interior: Vec<bool> = silhouette.iter().map(|s| !s).collect();
    let (s_share, s_normal) = split(g, normals, silhouette);
    let (_, i_normal) = split(g, normals, &interior);
    let dv = |set: &[bool]| -> f64 {
        g.iter()
            .zip(dvdx)
            .zip(set)
            .filter(|(_, s)| **s)
            .map(|((g, d), _)| -(g.dot(*d) as f64))
            .sum::<f64>()
    };
    let norm = g
        .iter()
        .map(|v| v.length_squared() as f64)
        .sum::<f64>()
        .sqrt()
        * dvdx
            .iter()
            .map(|v| v.length_squared() as f64)
            .sum::<f64>()
            .sqrt();
    println!(
        "{name:<14} silhouette share {:5.1}% | normal share: silhouette {:5.1}%, interior {:5.1}% | \
         descent dV/|g||dV|: silhouette {:+.3}, interior {:+.3}",
        100.0 * s_share,
        100.0 * s_normal,
        100.0 * i_normal,
        dv(silhouette) / norm,
        dv(&interior) / norm
    );
}

/// The standard deviation of the luminance of `map` (RGB CHW) in the `size`² window at (x, y).
fn local_contrast(map: &meshstyle_gpu::vgg::FeatureMap, x: usize, y: usize, size: usize) -> f64 {
    let n = map.pixels();
    let mut values = Vec::new();
    for yy in y..(y + size).min(map.height) {
        for xx in x..(x + size).min(map.width) {
            let i = yy * map.width + xx;
            values.push(((map.data[i] + map.data[n + i] + map.data[2 * n + i]) / 3.0) as f64);
        }
    }
    let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len().max(1) as f64).sqrt()
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mesh, style_image) = common::mesh_and_style(&args)?;
    let size: u32 = args.get(2).map_or(Ok(128), |s| s.parse())?;
    let view_count: usize = args.get(3).map_or(Ok(8), |s| s.parse())?;
    let n = mesh.positions.len();
    let (loss, style_map) = common::JudgeLayersLoss::new(&style_image, size)?;
    let (style, target, layers) = (&loss.style, &loss.target, &loss.layers);
    let opposite = opposite_across_edges(&mesh.triangles);
    let study = ViewStudy {
        mesh: &mesh,
        scene: Scene::of_mesh(&mesh, &opposite),
        material: Material::default(),
        framing: Framing::of(&mesh.positions),
        size,
        style,
        target,
    };
    let normals = vertex_normals(&mesh.positions, &mesh.triangles);
    let dvdx = volume_gradient(&mesh);
    let laplacian = combinatorial(n, &mesh.triangles)?;
    let operators: Vec<(f64, SmoothingOperator)> = [0.5, 5.0, 20.0]
        .into_iter()
        .map(|l| Ok((l, SmoothingOperator::new(laplacian.clone(), l)?)))
        .collect::<Result<_>>()?;
    let mut matches: Vec<HashMap<u32, usize>> = vec![HashMap::new(); layers.len()];
    let mut total = vec![Vec3::ZERO; n];
    let mut any_silhouette = vec![false; n];
    let directions = poisson_views(view_count, -30.0, 60.0, 7)?.directions;
    for (k, d) in directions.iter().enumerate() {
        let (value, g, silhouette) = study.gradient(*d)?;
        for (l, layer) in value.indices.iter().enumerate() {
            for &j in &layer[0] {
                *matches[l].entry(j).or_default() += 1;
            }
        }
        println!("view {k}: loss {:.4}", value.total);
        report("  ∂L/∂x", &g, &normals, &silhouette, &dvdx);
        for (lambda, op) in &operators {
            let gu = op.gradient_to_param(&g);
            let name = |power: &str| format!("  M⁻{power} g, λ {lambda}");
            report(&name("¹"), &gu, &normals, &silhouette, &dvdx);
            report(&name("²"), &op.solve(&gu), &normals, &silhouette, &dvdx);
        }
        total.iter_mut().zip(&g).for_each(|(t, g)| *t += *g);
        any_silhouette
            .iter_mut()
            .zip(&silhouette)
            .for_each(|(a, s)| *a |= s);
    }
    println!("sum over the {view_count} views:");
    report("  ∂L/∂x", &total, &normals, &any_silhouette, &dvdx);
    for (l, used) in matches.iter().enumerate() {
        report_matches(&style_map, layers[l], target.layers[l].columns, used);
    }
    Ok(())
}

/// One mesh and style target, seen from views at one render size.
struct ViewStudy<'a> {
    mesh: &'a Mesh,
    scene: Scene<'a>,
    material: Material,
    framing: Framing,
    size: u32,
    style: &'a CpuStyle,
    target: &'a <CpuStyle as StyleBackend>::Target,
}

impl ViewStudy<'_> {
    /// The foreground-only loss from direction `d`, its gradient w.r.t. the positions, and
    /// which vertices belong to the view's silhouette (antialiased) triangles.
    fn gradient(&self, d: ViewDirection) -> Result<(LossValue, Vec<Vec3>, Vec<bool>)> {
        let view = self.framing.view(d, self.size);
        let rendered = cpu::render(&self.scene, &[view], &self.material);
        let r = &rendered[0];
        let covered: Vec<f32> = r
            .triangle_ids()
            .iter()
            .map(|&t| if t == BACKGROUND { 0.0 } else { 1.0 })
            .collect();
        let weights = PixelWeights {
            groups: 1,
            height: self.size as usize,
            width: self.size as usize,
            data: covered,
        };
        let image = r.image.to_feature_map();
        let (value, gradient) = self.style.loss(self.target, &image, Some(&weights), 0)?;
        let upstream = [Image::from_feature_map(&gradient)];
        let g = cpu::backward(&self.scene, &[view], &self.material, &rendered, &upstream);
        let mut silhouette = vec![false; self.mesh.positions.len()];
        for (p, touched) in r.antialiased_pixels().iter().enumerate() {
            let t = r.triangle_ids()[p];
            if *touched && t != BACKGROUND {
                for &v in &self.mesh.triangles[t as usize] {
                    silhouette[v as usize] = true;
                }
            }
        }
        Ok((value, g.positions, silhouette))
    }
}

/// What the matches at VGG layer `layer` (of `columns` style columns) pick in `style_map`:
/// the local contrast of the matched columns' windows against all columns', and how
/// concentrated the matches are.
fn report_matches(
    style_map: &meshstyle_gpu::vgg::FeatureMap,
    layer: usize,
    columns: usize,
    used: &HashMap<u32, usize>,
) {
    let name = meshstyle_gpu::vgg::LAYERS[layer];
    let stride = 1usize
        << (0..layer)
            .filter(|&i| meshstyle_gpu::vgg::pool_after(i))
            .count();
    let width = style_map.width / stride;
    let contrast = |j: u32| {
        let (x, y) = (j as usize % width * stride, j as usize / width * stride);
        local_contrast(style_map, x, y, stride.max(4))
    };
    let mean_all: f64 = (0..columns as u32).map(contrast).sum::<f64>() / columns as f64;
    let mean_used: f64 = used
        .iter()
        .map(|(j, c)| contrast(*j) * *c as f64)
        .sum::<f64>()
        / used.values().sum::<usize>() as f64;
    println!(
        "{name}: style luminance std in the matched columns' windows {mean_used:.3} (all columns {mean_all:.3})"
    );
    let mut counts: Vec<usize> = used.values().copied().collect();
    counts.sort_unstable_by(|a, b| b.cmp(a));
    let all: usize = counts.iter().sum();
    let top: usize = counts.iter().take(counts.len().div_ceil(10)).sum();
    println!(
        "{name}: {} of {columns} style columns used by {all} matches; the most used 10% take {:.0}%",
        used.len(),
        100.0 * top as f64 / all as f64
    );
}
