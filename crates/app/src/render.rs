//! `meshstyle render`: one view of a mesh, or a contact sheet of Poisson-sampled views, as PNG.

use std::path::Path;

use anyhow::{Context, bail};
use glam::Vec3;
use meshstyle_geom::camera::{OrthoCamera, ViewDirection, bounding_sphere, poisson_views};
use meshstyle_geom::io::{Sampling, read_first_frame, write_atomically};
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::{
    CpuRenderer, DifferentiableRenderer, Image, Material, Scene, View, WgpuRenderer,
};

use crate::precision::{check_has_area, coarse_coordinate_grid, coarse_grid_said};

/// Which implementation of the differentiable operations to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Backend {
    Cpu,
    Gpu,
    /// The GPU where a hardware adapter is present, else the CPU.
    Auto,
}

/// Where to look from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Framing {
    /// One view.
    Single(ViewDirection),
    /// A contact sheet of this many Poisson-disk views (seeded).
    Sheet { views: usize, seed: u64 },
}

/// The most pixels a contact sheet's views may hold together: 64 views of 1,024², about 4 GB
/// of renders in memory at once.
const MAX_SHEET_PIXELS: u64 = 64 * 1024 * 1024;

/// Margin around the bounding sphere, as a fraction of its radius.
const MARGIN: f32 = 0.05;

/// The directions `framing` asks for, checked against the contact sheet's pixel limit.
fn view_directions(framing: Framing, size: u32) -> anyhow::Result<Vec<ViewDirection>> {
    Ok(match framing {
        Framing::Single(direction) => vec![direction],
        Framing::Sheet { views, seed } => {
            let pixels = views as u64 * u64::from(size).pow(2);
            if views == 0 || pixels > MAX_SHEET_PIXELS {
                bail!(
                    "--views must be at least 1, and --views × --size² at most {MAX_SHEET_PIXELS} \
                     pixels (each view is rendered whole before the sheet is put together); got \
                     {views} views of {size}²"
                );
            }
            poisson_views(views, -90.0, 90.0, seed)?.directions
        }
    })
}

/// What `render` did: the device that rendered, and what the user should know about the mesh.
pub struct Rendered {
    pub device: String,
    pub warnings: Vec<String>,
}

/// Renders `spec` (its first frame for a sequence) and writes the PNG `out` atomically. The
/// mesh is moved to its bounding box's centre first: far from the origin, the cameras'
/// 32-bit transforms squashed it (a cube moved by 10⁷).
pub fn render_to_png(
    spec: &str,
    out: &Path,
    size: u32,
    framing: Framing,
    backend: Backend,
) -> anyhow::Result<Rendered> {
    if !(8..=8192).contains(&size) {
        bail!("--size must be between 8 and 8192 pixels, got {size}");
    }
    check_png_name(out).map_err(|e| anyhow::anyhow!("{e}; give --out a .png name"))?;
    let mut mesh = read_first_frame(spec, Sampling::Keyframes)?;
    check_has_area(&mesh, spec, "draw")?;
    let warnings = coarse_coordinate_grid(&mesh)
        .map(|share| {
            format!(
                "{spec}: {}, which the picture shows; moved near the origin it keeps its full \
                 precision",
                coarse_grid_said(share)
            )
        })
        .into_iter()
        .collect();
    centre_on_box(&mut mesh.positions);
    let (_, radius) = bounding_sphere(&mesh.positions);
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(&mesh, &opposite);
    let directions = view_directions(framing, size)?;
    let views: Vec<View> = directions
        .iter()
        .map(|&d| View {
            camera: OrthoCamera::framing(d, Vec3::ZERO, radius, MARGIN),
            size,
        })
        .collect();
    let material = Material::default();
    let (images, device) = match choose_backend(backend)? {
        Chosen::Cpu(renderer) => (
            render_images(&renderer, &scene, &views, &material)?,
            renderer.describe(),
        ),
        Chosen::Gpu(renderer) => (
            render_images(renderer.as_ref(), &scene, &views, &material)?,
            renderer.describe(),
        ),
    };
    let sheet = contact_sheet(&images, material.background);
    write_png(out, &sheet)?;
    Ok(Rendered { device, warnings })
}

/// Moves `points` so that their bounding box's centre is the origin, computed in 64 bits: the
/// centre of a box far from the origin need not be a 32-bit float.
fn centre_on_box(points: &mut [Vec3]) {
    let Some((lo, hi)) = meshstyle_geom::measure::bounding_box(points) else {
        return;
    };
    let centre = (lo.as_dvec3() + hi.as_dvec3()) / 2.0;
    points
        .iter_mut()
        .for_each(|p| *p = (p.as_dvec3() - centre).as_vec3());
}

/// A renderer of either backend.
pub enum Chosen {
    Cpu(CpuRenderer),
    Gpu(Box<WgpuRenderer>),
}

/// Resolves `--backend`: `gpu` requires an adapter; `auto` takes a hardware GPU where there is
/// one and the CPU otherwise (software adapters are far slower than the CPU backend).
pub fn choose_backend(backend: Backend) -> anyhow::Result<Chosen> {
    Ok(match backend {
        Backend::Cpu => Chosen::Cpu(CpuRenderer),
        Backend::Gpu => Chosen::Gpu(Box::new(WgpuRenderer::new()?)),
        Backend::Auto => match WgpuRenderer::new() {
            Ok(gpu) if !gpu.context.is_software() => Chosen::Gpu(Box::new(gpu)),
            _ => Chosen::Cpu(CpuRenderer),
        },
    })
}

fn render_images<R: DifferentiableRenderer>(
    renderer: &R,
    scene: &Scene,
    views: &[View],
    material: &Material,
) -> anyhow::Result<Vec<Image>> {
    let rendered = renderer.render(scene, views, material)?;
    Ok(rendered.iter().map(|r| renderer.image(r)).collect())
}

/// Lays square images out in a grid of ⌈√n⌉ columns, filling unused cells with `background`.
pub fn contact_sheet(images: &[Image], background: Vec3) -> Image {
    let columns = (images.len() as f64).sqrt().ceil() as usize;
    grid(images, columns, background)
}

/// Lays square images out row by row, `columns` to a row, filling unused cells with
/// `background`.
pub fn grid(images: &[Image], columns: usize, background: Vec3) -> Image {
    let size = images[0].width;
    let columns = columns.max(1) as u32;
    let rows = (images.len() as u32).div_ceil(columns);
    let mut sheet = Image::filled(columns * size, rows * size, background);
    for (k, image) in images.iter().enumerate() {
        let (cx, cy) = (k as u32 % columns * size, k as u32 / columns * size);
        for y in 0..size {
            let row = ((cy + y) * sheet.width + cx) as usize;
            let source = (y * size) as usize;
            sheet.pixels[row..row + size as usize]
                .copy_from_slice(&image.pixels[source..source + size as usize]);
        }
    }
    sheet
}

/// Refuses a picture's path whose name does not end in `.png` (the file written is PNG).
pub fn check_png_name(path: &Path) -> Result<(), String> {
    let png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if png {
        Ok(())
    } else {
        Err(format!("{}: the picture is written as PNG", path.display()))
    }
}

/// Encodes an image as 8-bit RGB PNG (values clamped to [0, 1]) and writes it atomically.
pub fn write_png(path: &Path, image: &Image) -> anyhow::Result<()> {
    let buffer = image::RgbImage::from_raw(image.width, image.height, image.to_rgb8())
        .context("image size")?;
    write_encoded_png(path, &buffer.into())
}

/// Encodes any 8-bit image as PNG and writes it atomically.
pub fn write_encoded_png(path: &Path, image: &image::DynamicImage) -> anyhow::Result<()> {
    let mut encoded = Vec::new();
    image
        .write_to(
            &mut std::io::Cursor::new(&mut encoded),
            image::ImageFormat::Png,
        )
        .with_context(|| format!("{}: cannot encode PNG", path.display()))?;
    write_atomically(path, &encoded)?;
    Ok(())
}
