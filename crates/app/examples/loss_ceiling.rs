//! How far the style distance over a mesh's pixels can fall on one view, with no mesh at all
//! (issue 9's ceiling): for each of several Poisson views, the neural-neighbour distance over
//! the covered pixels (as report.json's `held_out`) of
//! - the render itself;
//! - the silhouette filled with one flat grey (the best of a few levels): what erasing the
//!   shading's gradient alone gives;
//! - the render's pixels optimised directly, grey (one value per pixel) and within the
//!   material's shading range, by Adam on the loss of Eq. 2 for STEPS steps: a bound below
//!   anything relief can reach from that view, since relief only changes the shading.
//!
//! Ratios are to the render's distance (1 = no change, lower = closer to the style). With
//! SHEET, a PNG of each view's render (left) beside its optimised pixels (right) is written
//! there: what the loss would make of the image if it could set every pixel.
//!
//!     cargo run --release -p meshstyle-app --example loss_ceiling -- [MESH] [STYLE] [SIZE] [VIEWS] [STEPS] [SHEET]

mod common;

use anyhow::Result;
use meshstyle_app::render::{grid, write_png};
use meshstyle_app::stylize::evaluate::covered_distance;
use meshstyle_app::stylize::views::Framing;
use meshstyle_geom::camera::poisson_views;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::cpu::{self, rasterize::BACKGROUND};
use meshstyle_gpu::style::{PixelWeights, StyleBackend, StyleTarget};
use meshstyle_gpu::vgg::FeatureMap;
use meshstyle_gpu::{Image, Material, Scene};

/// The flat greys tried for the filled silhouette.
const FLAT_GREYS: [f32; 4] = [0.3, 0.5, 0.7, 0.9];
/// Adam's step on a pixel value, per step.
const PIXEL_RATE: f32 = 0.01;

/// One view's image, its coverage and the loss's weights.
struct ViewImage {
    image: FeatureMap,
    covered: Vec<bool>,
    weights: PixelWeights,
}

impl ViewImage {
    fn of(rendered: &cpu::RenderedView, size: u32) -> Self {
        let covered: Vec<bool> = rendered
            .triangle_ids()
            .iter()
            .map(|&t| t != BACKGROUND)
            .collect();
        Self {
            image: rendered.image.to_feature_map(),
            weights: PixelWeights {
                groups: 1,
                height: size as usize,
                width: size as usize,
                data: covered.iter().map(|&c| f32::from(u8::from(c))).collect(),
            },
            covered,
        }
    }

    /// `grey` at every covered pixel, the render's pixel elsewhere.
    fn with_grey(&self, grey: &[f32]) -> FeatureMap {
        let mut out = self.image.clone();
        let n = self.covered.len();
        for (p, _) in self.covered.iter().enumerate().filter(|(_, c)| **c) {
            for c in 0..3 {
                out.data[c * n + p] = grey[p];
            }
        }
        out
    }
}

/// The flat grey of [`FLAT_GREYS`] whose filled silhouette is nearest the style, and its
/// distance.
fn best_flat_grey(
    view: &ViewImage,
    distance: &dyn Fn(&FeatureMap) -> Result<f64>,
) -> Result<(f32, f64)> {
    let mut best = (0.0, f64::INFINITY);
    for grey in FLAT_GREYS {
        let d = distance(&view.with_grey(&vec![grey; view.covered.len()]))?;
        if d < best.1 {
            best = (grey, d);
        }
    }
    Ok(best)
}

/// Adam on the covered pixels' grey values, clamped to [low, high]; returns the final image.
fn optimise_pixels(
    style: &CpuStyle,
    target: &StyleTarget,
    view: &ViewImage,
    steps: usize,
    (low, high): (f32, f32),
) -> Result<FeatureMap> {
    let n = view.covered.len();
    let mut grey: Vec<f32> = (0..n)
        .map(|p| (0..3).map(|c| view.image.data[c * n + p]).sum::<f32>() / 3.0)
        .collect();
    let (mut m, mut v) = (vec![0.0f32; n], vec![0.0f32; n]);
    for t in 1..=steps as i32 {
        let (_, gradient) = style.loss(target, &view.with_grey(&grey), Some(&view.weights), 0)?;
        let (c1, c2) = (1.0 - 0.9f32.powi(t), 1.0 - 0.999f32.powi(t));
        for p in (0..n).filter(|&p| view.covered[p]) {
            let g: f32 = (0..3).map(|c| gradient.data[c * n + p]).sum();
            m[p] = 0.9 * m[p] + 0.1 * g;
            v[p] = 0.999 * v[p] + 0.001 * g * g;
            let step = PIXEL_RATE * (m[p] / c1) / ((v[p] / c2).sqrt() + 1e-8);
            grey[p] = (grey[p] - step).clamp(low, high);
        }
    }
    Ok(view.with_grey(&grey))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mesh, style_image) = common::mesh_and_style(&args)?;
    let size: u32 = args.get(2).map_or(Ok(128), |s| s.parse())?;
    let view_count: usize = args.get(3).map_or(Ok(2), |s| s.parse())?;
    let steps: usize = args.get(4).map_or(Ok(200), |s| s.parse())?;
    let (loss, _) = common::JudgeLayersLoss::new(&style_image, size)?;
    let (style, target, layers) = (&loss.style, &loss.target, &loss.layers);
    let material = Material::default();
    let range = (
        material.base_color.x * material.ambient,
        (material.base_color.x * (material.ambient + material.diffuse) + material.specular)
            .min(1.0),
    );
    let framing = Framing::of(&mesh.positions);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let directions = poisson_views(view_count, -30.0, 60.0, 7)?.directions;
    println!("view  render  flat grey (best)  pixels optimised ({steps} steps)");
    let mut sheet = Vec::new();
    for (k, d) in directions.iter().enumerate() {
        let rendered = cpu::render(&scene, &[framing.view(*d, size)], &material);
        let view = ViewImage::of(&rendered[0], size);
        let distance =
            |image: &FeatureMap| covered_distance(style, target, layers, image, &view.weights);
        let base = distance(&view.image)?;
        let (flat_grey, flat) = best_flat_grey(&view, &distance)?;
        let pixels = optimise_pixels(style, target, &view, steps, range)?;
        let optimised = distance(&pixels)?;
        sheet.extend([&view.image, &pixels].map(Image::from_feature_map));
        println!(
            "{k:>4}  {base:.4}  {:.3} (grey {flat_grey})  {:.3}",
            flat / base,
            optimised / base
        );
    }
    if let Some(path) = args.get(5) {
        write_png(path.as_ref(), &grid(&sheet, 2, material.background))?;
        println!("wrote {path}");
    }
    Ok(())
}
