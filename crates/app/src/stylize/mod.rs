//! `meshstyle stylize`: a static mesh and a style image in, the stylized mesh, `report.json`,
//! `preview.png` and `loss.png` out (Algorithm 1 for one frame; Sec. 3.1–3.5, 4.1–4.3).
//!
//! Every input is checked before any work starts: the mesh, the style image against the first
//! level's size, the mask's length, the config, and the mesh and images against the adapter's
//! limits.

pub mod adam;
pub mod config;
pub mod constraints;
pub mod evaluate;
pub mod optimize;
pub mod orientation;
mod output_dir;
pub use output_dir::remove_new_empty_folders;
pub mod palette;
pub mod plot;
pub mod progress;
pub mod sequence;
pub mod stage;
mod stamp;
pub mod views;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use glam::Vec3;
use image::RgbImage;
use meshstyle_geom::Mesh;
use meshstyle_geom::camera::ViewDirection;
use meshstyle_geom::io::{
    Format, Input, Sampling, read_input, unkept_data, write_atomically, write_mesh,
};
use meshstyle_geom::mask::{from_mesh, from_text_file};
use meshstyle_geom::measure::{
    closed_volume, coordinate_spacing_share, enclosed_volume, surface_area,
};
use meshstyle_geom::orientation::{OrientationSpec, RestFrame, orientation_field_advected};
use meshstyle_geom::topology::{connected_components, opposite_across_edges};
use meshstyle_geom::weld::Welding;
use meshstyle_geom::winding::Winding;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::style::{LossKind, StyleBackend, Subsample};
use meshstyle_gpu::vgg::VggWeights;
use meshstyle_gpu::wgpu_backend::style::GpuStyle;
use meshstyle_gpu::{
    CpuRenderer, DifferentiableRenderer, Image, Material, Scene, View, WgpuRenderer,
};
use serde::Serialize;

use crate::precision::{
    COORDINATE_SPACING_REFUSAL, check_has_area, coarse_coordinate_grid, coarse_grid_said,
};
use crate::refine::{self, Refined, Refinement, RefinementRecord, ShortOfTarget};
use crate::render::{Backend, Chosen, choose_backend, grid, write_png};
use crate::style_image::{
    MAX_UPSCALE, MIN_STYLE_SIDE, check_style_size, default_style, flat_share, load_style,
    reduced_for_levels, resized, style_long_side, style_set,
};
use crate::words::{agreeing, bytes_said, rounded_count, shown};
use config::{Config, LossChoice, Stage, Subdivide, apply_file, preset};
use optimize::{Job, LevelRecord, Progress, optimise};
use views::{Framing, fixed_directions};

/// The embedded default mesh: Keenan Crane's Spot (assets/meshes, CC0).
pub const DEFAULT_MESH: &[u8] = include_bytes!("../../../../assets/meshes/spot.obj");

/// Where a user mask comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum MaskSource {
    /// A text file with one weight per vertex.
    File(PathBuf),
    /// A vertex property of the mesh or a colour channel (`red`, `green`, `blue`).
    Field(String),
}

/// The options besides the config that change a run's result, as report.json records them:
/// the user mask, the orientation field and the feature net's weights (`None`: none, or the
/// embedded VGG16).
#[derive(Clone, Debug, Serialize)]
pub struct Steering {
    pub mask: Option<String>,
    pub orientation: Option<String>,
    pub weights: Option<String>,
    /// The frame rate an animated glTF was sampled at (`--fps`); `None`: its keyframes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fps: Option<f32>,
}

impl Steering {
    pub fn of(options: &Options) -> Self {
        Self {
            mask: options.mask.as_ref().map(|mask| match mask {
                MaskSource::File(path) => format!("file {}", path.display()),
                MaskSource::Field(name) => format!("field {name}"),
            }),
            orientation: options.orientation.as_ref().map(ToString::to_string),
            weights: options.weights.as_ref().map(|p| p.display().to_string()),
            fps: match options.sampling {
                Sampling::Keyframes => None,
                Sampling::FrameRate(fps) => Some(fps),
            },
        }
    }
}

/// Everything `meshstyle stylize` was asked.
#[derive(Clone, Debug)]
pub struct Options {
    /// The mesh; the embedded Spot when `None`.
    pub mesh: Option<PathBuf>,
    /// The style image; the embedded Great Wave when `None`.
    pub style: Option<PathBuf>,
    pub out: PathBuf,
    pub preset: String,
    pub config: Option<PathBuf>,
    pub seed: u64,
    pub backend: Backend,
    pub mask: Option<MaskSource>,
    pub stages: Option<Vec<Stage>>,
    pub loss: Option<LossChoice>,
    /// The output format; the input's when `None` (OBJ for the embedded mesh).
    pub format: Option<Format>,
    /// Other VGG16 weights (safetensors, the same layout).
    pub weights: Option<PathBuf>,
    /// Overrides the config's `subdivide`.
    pub subdivide: Option<config::Subdivide>,
    /// Overrides the config's `style_scale`.
    pub style_scale: Option<f32>,
    /// `false` turns the palette matching of the colour stage off whatever the config says.
    pub palette_matching: bool,
    /// The orientation field that steers the style's direction (Sec. 3.3).
    pub orientation: Option<OrientationSpec>,
    /// When an animated glTF's frames are taken: at its keyframes, or at a frame rate.
    pub sampling: Sampling,
    pub progress: progress::Mode,
}

/// `report.json`.
#[derive(Serialize)]
struct Report<'a> {
    mesh: String,
    style: String,
    output: String,
    preset: &'a str,
    seed: u64,
    backend: String,
    config: &'a Config,
    #[serde(flatten)]
    steering: Steering,
    /// The input's vertices; how many of them shared a position with another and were welded
    /// into it, and how many no triangle used (dropped); `refinement` made `vertices` of the
    /// welded mesh.
    vertices_input: usize,
    vertices_merged: usize,
    vertices_unused: usize,
    /// The input's triangles wound the other way for the optimisation, so that each patch
    /// winds one way and closed ones outwards (the output keeps the input's winding).
    triangles_rewound: usize,
    #[serde(flatten)]
    refinement: RefinementRecord,
    vertices: usize,
    triangles: usize,
    /// Enclosed volumes of the input and the stylized mesh, wound consistently outwards;
    /// `None` for an open surface, as `info` gives it ([`closed_volume`]).
    volume_before: Option<f64>,
    volume_after: Option<f64>,
    /// None when a stop request (Ctrl-C) cut the run short: the measure is left out, so that
    /// the process ends soon.
    held_out: Option<HeldOut>,
    levels: &'a [LevelRecord],
    /// Whether the run was stopped before its last iteration (the viewer's stop and save, or
    /// Ctrl-C).
    stopped_early: bool,
    /// What the user was told before the run went on.
    warnings: &'a [String],
    wall_seconds: f64,
}

/// What a run produced.
#[derive(Clone, Debug)]
pub struct Summary {
    pub mesh_path: PathBuf,
    pub backend: String,
    /// The input's vertices, those welded into another, those no triangle used, and the
    /// optimised (refined) mesh's.
    pub vertices_input: usize,
    pub vertices_merged: usize,
    pub vertices_unused: usize,
    pub vertices: usize,
    /// `None` for an open surface ([`closed_volume`]).
    pub volume_before: Option<f64>,
    pub volume_after: Option<f64>,
    /// The loss on the fixed evaluation views at the start and end of each level.
    pub level_losses: Vec<(f64, f64)>,
    /// None when a stop request (Ctrl-C) cut the run short.
    pub held_out: Option<HeldOut>,
    /// Whether the run was stopped before its last iteration.
    pub stopped_early: bool,
    pub wall_seconds: f64,
}

/// The config of a run: the preset, the config file's overrides, then the flags'.
pub fn resolve_config(options: &Options) -> Result<Config> {
    let mut config = preset(&options.preset)?;
    if let Some(path) = &options.config {
        config = apply_file(&config, path)?;
    }
    if let Some(stages) = &options.stages {
        config.stages = stages.clone();
    }
    if let Some(loss) = options.loss {
        config.loss = loss;
    }
    if let Some(subdivide) = options.subdivide {
        config.subdivide = subdivide;
    }
    if let Some(scale) = options.style_scale {
        config.style_scale = scale;
    }
    config.palette_matching &= options.palette_matching;
    config.validate()?;
    if options.orientation.is_some() && config.orientation_rotations == Some(1) {
        bail!(
            "--orientation needs orientation_rotations of at least 2: with one copy of the \
             style there is no rotation for the field to choose (Sec. 3.3)"
        );
    }
    if options.orientation.is_some() && config.loss == LossChoice::Gram {
        bail!(
            "--orientation needs the neural-neighbour loss: the Gram loss (loss = \"gram\") \
             compares whole-image statistics and has no per-pixel matches for a field to \
             steer (Sec. 3.3)"
        );
    }
    Ok(config)
}

/// How reports and messages name the embedded Spot, the mesh of a run without `--mesh`.
pub const EMBEDDED_MESH_NAME: &str = "embedded spot.obj";

/// The mesh of a run (the embedded Spot when `None`), its name for reports and its format.
pub fn load_mesh(path: Option<&Path>) -> Result<(Mesh, String, Format)> {
    let Some(path) = path else {
        let mesh = meshstyle_geom::io::obj::parse(DEFAULT_MESH, Path::new("spot.obj"))?;
        return Ok((mesh, EMBEDDED_MESH_NAME.into(), Format::Obj));
    };
    let spec = path.to_string_lossy();
    let mesh = match read_input(&spec, Sampling::Keyframes)? {
        Input::Mesh(mesh) => mesh,
        Input::Sequence(sequence) => bail!(
            "{spec} is an animated sequence of {} frames; stylize takes one static mesh (pass one \
             frame's file)",
            sequence.frames.len()
        ),
    };
    check_surface(&mesh, &spec)?;
    Ok((mesh, spec.into_owned(), Format::from_path(path)?))
}

/// Checks that `mesh` (read from `name`) has a surface to stylize: at least 4 vertices,
/// triangles of some area (every one degenerate leaves no size to frame it by), and
/// positions that 32-bit floats hold finer than [`COORDINATE_SPACING_REFUSAL`] of its size.
pub(crate) fn check_surface(mesh: &Mesh, name: &str) -> Result<()> {
    let count = mesh.positions.len();
    if count < 4 {
        let [noun, verb] = agreeing(count, ["vertex", "is"], ["vertices", "are"]);
        bail!("{name}: {count} {noun} {verb} too few to stylize");
    }
    if let Some(share) = coordinate_spacing_share(mesh).filter(|&s| s > COORDINATE_SPACING_REFUSAL)
    {
        bail!(
            "{name}: its coordinates are so large beside its size that as 32-bit floats its \
             vertices lie on a grid of {:.1}% of its size: no view could render it faithfully \
             nor relief be carved; move it near the origin first",
            100.0 * share
        );
    }
    check_has_area(mesh, name, "stylize")
}

/// The user mask `source` gives for `mesh` (`mesh_name` in errors).
fn load_mask(source: &MaskSource, mesh: &Mesh, mesh_name: &str) -> Result<Vec<f32>> {
    Ok(match source {
        MaskSource::File(path) => from_text_file(path, mesh.positions.len())?,
        MaskSource::Field(name) => from_mesh(mesh, name).with_context(|| mesh_name.to_string())?,
    })
}

/// Refuses work an adapter with `limits` cannot hold, before it starts: renders larger than
/// its largest texture, or a mesh of `triangles` or a VGG16 activation (of a render, or of the
/// style image at `style_scale` × the render size) larger than one storage binding.
pub fn check_limits(
    limits: &meshstyle_gpu::wgpu::Limits,
    triangles: usize,
    config: &Config,
) -> Result<()> {
    let largest = config.finest_render_size();
    let texture = limits.max_texture_dimension_2d;
    if largest > texture {
        bail!(
            "renders of {largest}² px exceed the adapter's max_texture_dimension_2d of {texture}; \
             lower resolution or the level scales, or use --backend cpu"
        );
    }
    let binding = limits.max_storage_buffer_binding_size;
    for (what, bytes) in [
        ("the mesh's triangle vertices", triangles as u64 * 36),
        (
            "VGG16's relu1 activations",
            64 * 4 * (largest as u64).pow(2),
        ),
        (
            "VGG16's relu1 activations of the style image (style_scale × the render size)",
            64 * 4 * u64::from(config.style_size(largest)).pow(2),
        ),
    ] {
        if bytes > binding {
            bail!(
                "{what} need {bytes} bytes, more than the adapter's \
                 max_storage_buffer_binding_size of {binding} bytes; use --backend cpu"
            );
        }
    }
    Ok(())
}

/// The CPU backend's memory per pixel of the finest renders and of the style image there:
/// VGG16's activations, their gradients and the Winograd buffers (measured: 1.2 GB at 512 px,
/// 3.5 GB at 1024 px with the Great Wave).
const CPU_BYTES_PER_PIXEL: u64 = 1600;

/// Refuses a run whose finest level would need more memory on the CPU than `available`
/// (where known), instead of aborting when an allocation fails.
fn check_cpu_memory(config: &Config, style: &RgbImage, available: Option<u64>) -> Result<()> {
    let largest = config.finest_render_size();
    let long_side = u64::from(style_long_side(style, config.style_size(largest)));
    let (w, h) = style.dimensions();
    let style_pixels = long_side * long_side * u64::from(w.min(h)) / u64::from(w.max(h).max(1));
    let largest = u64::from(largest);
    let needed = CPU_BYTES_PER_PIXEL * (largest * largest + style_pixels);
    match available {
        Some(available) if needed > available => {
            let level = config.finest_level().expect("a level renders");
            bail!(
                "level {}'s renders of {largest}² px (resolution {} × scale {}) need about \
                 {} of memory on the CPU (VGG16's activations and gradients for the render and \
                 the style image), more than the {} available; lower resolution or the level \
                 scales",
                level + 1,
                config.resolution,
                config.levels[level].scale,
                bytes_said(needed),
                bytes_said(available)
            )
        }
        _ => Ok(()),
    }
}

/// [`available_memory`] as it was when first asked for: every frame of a run is refused or
/// refined against one figure, whatever the frames loaded meanwhile took.
fn memory_at_start() -> Option<u64> {
    static AT_START: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    *AT_START.get_or_init(available_memory)
}

/// The memory available to a new process (MemAvailable in /proc/meminfo), where known.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kilobytes: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kilobytes * 1024)
}

/// The renderer and style backend of a run.
enum Backends {
    Cpu(CpuRenderer, CpuStyle),
    Gpu(Box<WgpuRenderer>, Box<GpuStyle>),
}

fn open_backends(
    backend: Backend,
    weights: VggWeights,
    config: &Config,
    style: &RgbImage,
) -> Result<Backends> {
    Ok(match choose_backend(backend)? {
        Chosen::Cpu(renderer) => {
            check_cpu_memory(config, style, available_memory())?;
            Backends::Cpu(renderer, CpuStyle::new(&weights))
        }
        Chosen::Gpu(renderer) => {
            check_limits(&renderer.context.limits, 0, config)?;
            let style = GpuStyle::new(Arc::clone(&renderer.context), &weights)?;
            Backends::Gpu(renderer, Box::new(style))
        }
    })
}

/// The fixed views of `preview.png`: azimuth and elevation in degrees.
const PREVIEW_VIEWS: [(f32, f32); 3] = [(30.0, 20.0), (150.0, 20.0), (270.0, 20.0)];
const PREVIEW_SIZE: u32 = 384;

/// The input (top row) and the result (bottom row) from the same fixed views, framed on the
/// input.
fn preview<R: DifferentiableRenderer>(renderer: &R, before: &Mesh, after: &Mesh) -> Result<Image> {
    let framing = Framing::of(&before.positions);
    let directions: Vec<ViewDirection> = PREVIEW_VIEWS
        .iter()
        .map(|&(azimuth, elevation)| ViewDirection::new(azimuth, elevation))
        .collect();
    let views = framing.views(&directions, PREVIEW_SIZE);
    let mut images = render_mesh(renderer, before, &views)?;
    images.extend(render_mesh(renderer, after, &views)?);
    Ok(grid(
        &images,
        PREVIEW_VIEWS.len(),
        Material::default().background,
    ))
}

/// `mesh` from each of `views` with the default material: the forward pass alone.
fn render_mesh<R: DifferentiableRenderer>(
    renderer: &R,
    mesh: &Mesh,
    views: &[View],
) -> Result<Vec<Image>> {
    let opposite = opposite_across_edges(&mesh.triangles);
    let scene = Scene::of_mesh(mesh, &opposite);
    let rendered = renderer.render(&scene, views, &Material::default())?;
    Ok(rendered.iter().map(|r| renderer.image(r)).collect())
}

/// Up to 65,536 of the style image's pixels, evenly strided: the palette to match.
fn palette_of(style: &RgbImage) -> Vec<Vec3> {
    let pixels: Vec<Vec3> = style
        .pixels()
        .map(|p| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) / 255.0)
        .collect();
    let stride = pixels.len().div_ceil(65_536).max(1);
    pixels.into_iter().step_by(stride).collect()
}

/// The largest render size of the held-out measure.
const HELD_OUT_MAX_SIZE: u32 = 256;

/// The held-out measure of a result (see [`evaluate::held_out_distance`]).
#[derive(Clone, Copy, Debug, Serialize, serde::Deserialize)]
pub struct HeldOut {
    pub views: usize,
    pub size: u32,
    /// The neural-neighbour distance of the input over its own pixels.
    pub input: f64,
    /// The same of the stylized mesh.
    pub output: f64,
    /// output / input: 1 is no change, lower is closer to the style.
    pub ratio: f64,
}

/// The held-out measure of `after` against `before`; `None` where a stop is asked for before
/// it is done (a stop after the last iteration writes the outputs at once).
fn held_out<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style_backend: &S,
    job: &Job,
    before: &Mesh,
    after: &Mesh,
) -> Result<Option<HeldOut>> {
    let config = job.config;
    let size = config.finest_render_size().min(HELD_OUT_MAX_SIZE);
    let layers = config.layer_indices()?;
    let (images, groups) = style_set(job.style, config.style_size(size), 1, false)?;
    // Every render column, so that the distance is over all of the mesh's pixels.
    let subsample = Subsample {
        max_render_columns: None,
        ..config.subsample(job.seed)
    };
    let target = style_backend.target(
        LossKind::NeuralNeighbour,
        &layers,
        &images,
        &groups,
        subsample,
    )?;
    let framing = Framing::of(&before.positions);
    let views = framing.views(&fixed_directions(config.held_out_views), size);
    let distance = |mesh: &Mesh| {
        let opposite = opposite_across_edges(&mesh.triangles);
        let scene = Scene::of_mesh(mesh, &opposite);
        evaluate::held_out_distance(renderer, style_backend, &target, &layers, &scene, &views)
    };
    let Some(input) = distance(before)? else {
        return Ok(None);
    };
    Ok(distance(after)?.map(|output| HeldOut {
        views: config.held_out_views,
        size,
        input,
        output,
        ratio: output / input,
    }))
}

/// What [`run_with`] gives: the stylized mesh, its preview and its held-out measure.
struct Outcome {
    stylized: Mesh,
    records: Vec<LevelRecord>,
    stopped: bool,
    sheet: Image,
    /// None when a stop request cut the optimisation short ([`crate::interrupt`]): on a slow
    /// adapter the measure takes minutes, past a farm's grace after SIGTERM.
    held_out: Option<HeldOut>,
}

fn run_with<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style_backend: &S,
    job: &Job,
    input: &Mesh,
    progress: &dyn Progress,
) -> Result<Outcome> {
    let result = optimise(renderer, style_backend, job, progress)?;
    let mut stylized = job.mesh.clone();
    stylized.positions = result.state.positions;
    stylized.colors = result.state.colors;
    let colored = result.records.iter().any(|r| r.stage == Stage::Color);
    if job.config.palette_matching && colored {
        let colors = stylized
            .colors
            .as_ref()
            .expect("the colour stage sets colours");
        let original = Stage::Color.original(job.mesh, Material::default().base_color);
        stylized.colors = Some(palette::match_palette_masked(
            colors,
            &original,
            job.user_mask,
            &palette_of(job.style),
        ));
    }
    let sheet = preview(renderer, input, &stylized)?;
    // A stop asked for at any time, even after the last iteration, goes straight to writing.
    let held_out = match crate::interrupt::stop_requested() {
        true => None,
        false => {
            let count = job.config.held_out_views;
            let views = agreeing(count, ["view"], ["views"])[0];
            progress.note(&format!(
                "measuring the result from {count} held-out {views}"
            ));
            held_out(renderer, style_backend, job, input, &stylized)?
        }
    };
    Ok(Outcome {
        stylized,
        records: result.records,
        stopped: result.stopped,
        sheet,
        held_out,
    })
}

/// The input made ready to optimise: coincident vertices welded and unused ones dropped
/// ([`Welding`]), wound consistently with closed parts outwards ([`Winding`], undone on the
/// result), then refined with the user mask.
struct Prepared {
    /// The input welded and wound (the volume's reference).
    wound: Mesh,
    refined: Refined,
    /// Where `--subdivide auto` stopped short of its target.
    short_of_target: Option<ShortOfTarget>,
    welding: Welding,
    winding: Winding,
}

/// `input` (named `mesh_name` in errors) made ready to optimise; [`crate::interrupt::NothingDone`]
/// when a stop was asked for meanwhile.
fn prepare_input(
    options: &Options,
    (input, mesh_name): (&Mesh, &str),
    config: &Config,
    progress: &dyn Progress,
) -> Result<Prepared> {
    let user_mask = options
        .mask
        .as_ref()
        .map(|m| load_mask(m, input, mesh_name))
        .transpose()?;
    let welding = Welding::of(input);
    let welded = welding.mesh(input);
    if welded.triangles.is_empty() {
        bail!(
            "{mesh_name}: every triangle collapses once the vertices at one place (within a \
             millionth of its size) are welded: it is too thin beside its size to stylize"
        );
    }
    check_not_speck(&welded, mesh_name, config.finest_render_size())?;
    let winding = Winding::of(&welded);
    let wound = winding.applied(&welded);
    let user_mask = user_mask.map(|m| welding.largest(&m));
    let refinement = refinement_for(&wound, &Framing::of(&wound.positions), config)?;
    if refinement != refine::UNREFINED {
        let steps = agreeing(refinement.times as usize, ["step"], ["steps"])[0];
        let vertices = (wound.positions.len() as u128) << (2 * refinement.times);
        let bisected = match refinement.longest_edge {
            Some(_) => ", then any edges left long are bisected",
            None => "",
        };
        progress.note(&format!(
            "refining {mesh_name}: {} Loop {steps}, to about {} vertices{bisected}",
            refinement.times,
            rounded_count(vertices)
        ));
    }
    let refined = refine::refined_with_mask(&wound, refinement, None, &winding, user_mask)?;
    crate::interrupt::check_before_work()?;
    Ok(Prepared {
        refined,
        short_of_target: refinement.short_of_target,
        wound,
        welding,
        winding,
    })
}

/// The warning for what the file at `source` holds that the output will not
/// ([`unkept_data`]): a textured model's UVs and materials.
pub(crate) fn unkept_warning(source: &Path) -> Option<String> {
    let unkept = unkept_data(source);
    (!unkept.is_empty()).then(|| {
        format!(
            "its {} are not kept: the surface is welded by position and written with vertex \
             colours only",
            unkept.join(" and ")
        )
    })
}

/// The warning for `mesh` when its coordinate grid is coarse ([`coarse_coordinate_grid`]).
fn far_from_origin(mesh: &Mesh) -> Option<String> {
    let said = coarse_grid_said(coarse_coordinate_grid(mesh)?);
    Some(format!(
        "{said}, too coarse for fine relief or for its volume to be kept; move it near the \
         origin first"
    ))
}

/// A mesh whose surface fills less than this share of the views that frame it is warned about.
const SMALL_IN_FRAME_SHARE: f64 = 0.005;

/// The share of a view that `mesh` fills, estimated as its mean projected area (a quarter of
/// its area, Cauchy's formula, exact for a convex surface and an upper bound otherwise) over
/// the square that frames its bounding sphere.
fn frame_fill(mesh: &Mesh) -> f64 {
    let framing = Framing::of(&mesh.positions);
    let side = 2.0 * f64::from(framing.radius) * (1.0 + f64::from(views::MARGIN));
    surface_area(mesh) / 4.0 / (side * side)
}

/// A mesh shown as fewer pixels than this at the finest level is refused: nothing can be
/// carved in it, and steps in units of the views' radius would fling its vertices far (two
/// Spots 10⁵ apart, each a speck, had vertices thrown 3,000 units).
const MIN_SPECK_PIXELS: f64 = 4.0;

/// Refuses `mesh` (`name` in the error) when it fills fewer than [`MIN_SPECK_PIXELS`] of the
/// renders of `size` px.
fn check_not_speck(mesh: &Mesh, name: &str, size: u32) -> Result<()> {
    let pixels = frame_fill(mesh) * f64::from(size) * f64::from(size);
    if pixels < MIN_SPECK_PIXELS {
        bail!(
            "{name}: it fills about {pixels:.2} of the {size}² pixels of each view at the \
             finest level: {}",
            why_small_in_frame(mesh)
        );
    }
    Ok(())
}

/// Why a mesh fills little of the views that frame its bounding sphere, and what to do: parts
/// far apart beside their size, or one part too thin beside its length.
fn why_small_in_frame(mesh: &Mesh) -> &'static str {
    let (_, parts) = connected_components(mesh.positions.len(), &mesh.triangles);
    if parts > 1 {
        "its parts lie too far apart beside their size for anything to be carved; stylize the \
         parts one at a time"
    } else {
        "it is too thin beside its length for anything to be carved at this resolution"
    }
}

/// The warning for `mesh` when it fills so little of its views (Spot fills about 22%) that
/// the renders of `size` px show it as specks: parts far apart beside their size.
fn small_in_frame(mesh: &Mesh, size: u32) -> Option<String> {
    let share = frame_fill(mesh);
    (share < SMALL_IN_FRAME_SHARE).then(|| {
        format!(
            "it fills about {:.2e} of each view (some {:.2} of the {size}² pixels at the \
             finest level), so the renders show specks or threads and the result will hardly \
             change: {}",
            share,
            share * f64::from(size * size),
            why_small_in_frame(mesh)
        )
    })
}

/// How `config.subdivide` refines `input`: `auto` measures its edges against a pixel of the
/// finest level's render under `framing` (the input's own bounding sphere, or a sequence's
/// over all its frames).
fn refinement_for(input: &Mesh, framing: &Framing, config: &Config) -> Result<Refinement> {
    let pixel = framing.pixel(config.finest_render_size().max(1));
    refine::refinement(input, config.subdivide, pixel, memory_at_start())
}

/// The orientation field `options.orientation` asks for on `mesh` (refined: attributes were
/// interpolated onto its vertices), if any.
/// On a sequence's frame, `rest` gives where its vertices were in the first frame, which curl
/// noise is sampled at so that it moves with the surface, and the first frame's radius.
fn orientation_of(
    options: &Options,
    mesh: &Mesh,
    rest: Option<RestFrame>,
) -> Result<Option<Vec<Vec3>>> {
    options
        .orientation
        .as_ref()
        .map(|spec| {
            let rest = rest.unwrap_or_else(|| RestFrame::of(&mesh.positions));
            let field = orientation_field_advected(mesh, spec, rest).context("--orientation")?;
            if field.iter().all(|d| *d == Vec3::ZERO) {
                bail!(
                    "--orientation {spec}: the field has no direction along the surface at any \
                     vertex (zero, or along the normals everywhere): there is nothing to orient \
                     the style by"
                );
            }
            Ok(field)
        })
        .transpose()
}

/// K of quarter turns, which keep the whole style image.
const QUARTER_TURNS: usize = 4;

/// The style image of a run and its name for reports, checked large enough for every level.
/// With an orientation field and no `orientation_rotations`, a style too small for the
/// default K's 45° turns at some level (their valid region shrinks it) takes quarter turns,
/// which keep the whole image.
fn load_checked_style(options: &Options, config: &mut Config) -> Result<(RgbImage, String)> {
    let (style, style_name) = match &options.style {
        Some(path) => (load_style(path)?, path.display().to_string()),
        None => (default_style(), "embedded great_wave.png".to_string()),
    };
    let guided = options.orientation.is_some();
    let check = |config: &Config| -> Result<()> {
        for l in 0..config.levels.len() {
            let size = config.style_size(config.render_size(l));
            check_style_size(&style, size, config.rotations(guided))
                .with_context(|| format!("{style_name}: too small for level {}", l + 1))?;
        }
        Ok(())
    };
    if guided && config.orientation_rotations.is_none() && check(config).is_err() {
        config.orientation_rotations = Some(QUARTER_TURNS);
    }
    check(config)?;
    if guided {
        // report.json's config says the K the run used, chosen or not.
        config.orientation_rotations = Some(config.rotations(true));
    }
    Ok((style, style_name))
}

/// [`load_checked_style`], and with `--backend cpu` the renders' memory checked too, before
/// the refinement (`auto` is checked once it has chosen the CPU).
fn load_style_for_run(options: &Options, config: &mut Config) -> Result<(RgbImage, String)> {
    let (style, style_name) = load_checked_style(options, config)?;
    if options.backend == Backend::Cpu {
        check_cpu_memory(config, &style, available_memory())?;
    }
    Ok((style, style_name))
}

/// What a run refuses in its settings before any work, checked without running it: the
/// config (preset, file and options), the style image against every level, the weights and
/// the mask file. For `farm`, whose tasks would each fail on them; the memory a task needs is
/// its node's to judge, not the submitting machine's.
pub fn check_settings(options: &Options) -> Result<()> {
    let mut config = resolve_config(options)?;
    load_checked_style(options, &mut config)?;
    if let Some(path) = &options.weights {
        VggWeights::load(path)?;
    }
    if let Some(MaskSource::File(path)) = &options.mask {
        std::fs::metadata(path)
            .with_context(|| format!("cannot read the mask file {}", path.display()))?;
    }
    Ok(())
}

/// `config` with `subdivide = "auto:style"` settled for `style` as the finest level sees it.
fn settle_subdivision(mut config: Config, style: &RgbImage) -> Config {
    if config.subdivide == Subdivide::AutoForStyle {
        let long_side = style_long_side(style, config.style_size(config.finest_render_size()));
        let share = flat_share(&resized(style, long_side));
        config.subdivide = config.subdivide.for_style(share);
    }
    config
}

/// The run's input files besides the mesh, each with what it is.
fn side_inputs(options: &Options) -> Vec<(&'static str, &Path)> {
    let mask = match &options.mask {
        Some(MaskSource::File(path)) => Some(path.as_path()),
        _ => None,
    };
    [
        ("style image", options.style.as_deref()),
        ("mask", mask),
        ("config", options.config.as_deref()),
        ("weights", options.weights.as_deref()),
    ]
    .into_iter()
    .filter_map(|(what, path)| path.map(|p| (what, p)))
    .collect()
}

/// What every mesh of a run shares: the config, the style and the backends (opened for
/// `mesh`'s size), with the output directory created.
struct Session {
    config: Config,
    style: RgbImage,
    backends: Backends,
}

impl Session {
    /// The session of a run; a style image far larger than its levels use is reduced once
    /// here ([`reduced_for_levels`]), after every check and message has seen it as it is.
    fn open(options: &Options, config: Config, style: RgbImage) -> Result<Self> {
        output_dir::create(&options.out)?;
        let largest = (0..config.levels.len())
            .map(|l| style_long_side(&style, config.style_size(config.render_size(l))))
            .max()
            .unwrap_or(0);
        let style = reduced_for_levels(style, largest);
        let weights = match &options.weights {
            Some(path) => VggWeights::load(path)?,
            None => VggWeights::embedded(),
        };
        let backends = open_backends(options.backend, weights, &config, &style)?;
        Ok(Self {
            config,
            style,
            backends,
        })
    }

    /// A warning, said to `progress` and returned for the report, where the GPU backend runs
    /// on a software adapter (lavapipe, llvmpipe), which `--backend gpu` takes where there is
    /// no other: far slower than the CPU backend.
    fn adapter_warning(&self, progress: &dyn Progress) -> Option<String> {
        let Backends::Gpu(renderer, _) = &self.backends else {
            return None;
        };
        let warning = renderer.context.is_software().then(|| {
            format!(
                "the GPU backend runs on a software adapter, {}, which is far slower than \
                 --backend cpu (VGG16's convolutions 25–50× or more); --backend auto takes \
                 the CPU in its place",
                renderer.context.describe()
            )
        })?;
        progress.warning(&warning);
        Some(warning)
    }

    /// Refuses a mesh of `triangles` that the session's adapter cannot hold
    /// ([`check_limits`]); the CPU backend holds any.
    fn check_fits(&self, triangles: usize) -> Result<()> {
        match &self.backends {
            Backends::Cpu(..) => Ok(()),
            Backends::Gpu(renderer, _) => {
                check_limits(&renderer.context.limits, triangles, &self.config)
            }
        }
    }

    /// `mesh` from `view`, on the session's renderer.
    fn render(&self, mesh: &Mesh, view: View) -> Result<Image> {
        let mut images = match &self.backends {
            Backends::Cpu(renderer, _) => render_mesh(renderer, mesh, &[view])?,
            Backends::Gpu(renderer, _) => render_mesh(renderer.as_ref(), mesh, &[view])?,
        };
        Ok(images.remove(0))
    }

    /// [`run_with`] on whichever backends the session has; also says where it ran.
    fn stylize(
        &self,
        job: &Job,
        input: &Mesh,
        progress: &dyn Progress,
    ) -> Result<(Outcome, String)> {
        self.check_fits(job.mesh.triangles.len())?;
        Ok(match &self.backends {
            Backends::Cpu(renderer, style) => (
                run_with(renderer, style, job, input, progress)?,
                style.describe(),
            ),
            Backends::Gpu(renderer, style) => (
                run_with(renderer.as_ref(), style.as_ref(), job, input, progress)?,
                style.describe(),
            ),
        })
    }
}

/// Runs `meshstyle stylize`, reporting progress as `options.progress` asks.
pub fn run(options: &Options) -> Result<Summary> {
    run_observed(options, &progress::Reporter::new(options.progress))
}

/// Where a one-mesh run writes its stylized mesh in `format`: `STEM_stylized.EXT` in
/// `options.out`, STEM the input's, `spot` for the embedded default.
fn mesh_output(options: &Options, format: Format) -> PathBuf {
    let stem = (options.mesh.as_ref())
        .and_then(|p| p.file_stem())
        .map_or("spot".into(), |s| s.to_string_lossy().into_owned());
    options
        .out
        .join(format!("{stem}_stylized.{}", format.extension()))
}

/// Writes a one-mesh run's pictures and its stylized mesh ([`mesh_output`]) into
/// `options.out`; the mesh's path.
fn write_outputs(options: &Options, outcome: &Outcome, format: Format) -> Result<PathBuf> {
    let mesh_path = mesh_output(options, format);
    write_mesh(&mesh_path, &outcome.stylized, format)?;
    write_png(&options.out.join("preview.png"), &outcome.sheet)?;
    write_png(
        &options.out.join("loss.png"),
        &plot::loss_plot(&outcome.records),
    )?;
    Ok(mesh_path)
}

/// The warning for `lost` triangles dropped from a mesh.
fn dropped_triangles_warning(lost: usize) -> String {
    let [have, they, enclose, are, them] = agreeing(
        lost,
        ["has", "it", "encloses", "is", "it"],
        ["have", "they", "enclose", "are", "them"],
    );
    format!(
        "{lost} of its triangles {have} two corners at one vertex (as written, or once \
         coincident vertices are welded): {they} {enclose} nothing and {are} dropped, and the \
         output does not have {them}"
    )
}

/// The warning for a user `mask` of weight 1 at every vertex: it keeps every position and
/// colour as they are.
fn protected_everywhere(mask: Option<&[f32]>) -> Option<String> {
    mask.is_some_and(|m| m.iter().all(|&w| w >= 1.0)).then(|| {
        "the user mask has weight 1 at every vertex, so the run changes none of them (a \
         refinement still smooths them as it subdivides)"
            .to_string()
    })
}

/// The warning for what of `mesh` the output `format` cannot hold ([`Format::unwritten`]).
fn unwritten_warning(mesh: &Mesh, format: Format) -> Option<String> {
    let unwritten = format.unwritten(mesh);
    (!unwritten.is_empty()).then(|| {
        format!(
            "the output format, {}, has no place for its {}: the output leaves them out \
             (--format ply keeps them)",
            format.extension().to_ascii_uppercase(),
            unwritten.join(", ")
        )
    })
}

/// The warning for a style size at the finest level that the style image cannot be used at:
/// under the least that keeps its short side at [`MIN_STYLE_SIDE`] px (smaller `style_scale`
/// values all give that), or over [`MAX_UPSCALE`]× its own size.
pub(crate) fn style_size_warning(config: &Config, style: &RgbImage) -> Option<String> {
    let render = config.finest_render_size();
    let asked = config.style_size(render);
    let used = style_long_side(style, asked);
    let (w, h) = style.dimensions();
    let why = match used.cmp(&asked) {
        std::cmp::Ordering::Equal => return None,
        // So narrow that even the render size would not keep the short side: the image's
        // shape, not style_scale, sets the size (and the time, as its square).
        std::cmp::Ordering::Greater if style_long_side(style, render) > render => format!(
            "the least that keeps the short side of so narrow an image ({w}×{h}) at \
             {MIN_STYLE_SIDE} px for VGG16's relu4 layers; the loss's time grows as its \
             square: a squarer crop of the image runs faster"
        ),
        std::cmp::Ordering::Greater => format!(
            "the least that keeps its short side at {MIN_STYLE_SIDE} px for VGG16's relu4 \
             layers: a smaller style_scale gives the same result"
        ),
        std::cmp::Ordering::Less => format!("at most {MAX_UPSCALE}× its own size"),
    };
    Some(format!(
        "style_scale {} × the finest level's {render} px asks for the style image at a long \
         side of {asked} px; it is used at {used} px, {why}",
        shown(config.style_scale)
    ))
}

/// What the user is told about the input before the run goes on, told through `progress`;
/// `format` is the output's.
fn input_warnings(
    (input, source): (&Mesh, Option<&Path>),
    prepared: &Prepared,
    (mesh_name, format): (&str, Format),
    (config, style): (&Config, &RgbImage),
    progress: &dyn Progress,
) -> Vec<String> {
    let dropped = input.triangles.len() - prepared.wound.triangles.len();
    let dropped = (dropped > 0).then(|| dropped_triangles_warning(dropped));
    let small = small_in_frame(&prepared.wound, config.finest_render_size());
    let warnings: Vec<String> = source
        .and_then(unkept_warning)
        .into_iter()
        .chain(far_from_origin(input))
        .chain(small)
        .chain(dropped)
        .chain(prepared.short_of_target.map(|short| short.warning()))
        .chain(protected_everywhere(prepared.refined.mask.as_deref()))
        .chain(unwritten_warning(input, format))
        .map(|warning| format!("{mesh_name}: {warning}"))
        .chain(style_size_warning(config, style))
        .collect();
    warnings
        .iter()
        .for_each(|warning| progress.warning(warning));
    warnings
}

/// Runs `meshstyle stylize` followed by `progress` (the live viewer's, for one), which can
/// stop the run early: the outputs are then those of the state so far. A run that fails
/// leaves no empty output folder.
pub fn run_observed(options: &Options, progress: &dyn Progress) -> Result<Summary> {
    output_dir::tidied_on_failure(&options.out, || stylize_mesh(options, progress))
}

/// [`run_observed`]'s work.
fn stylize_mesh(options: &Options, progress: &dyn Progress) -> Result<Summary> {
    let started = Instant::now();
    output_dir::check_inputs_kept(&options.out, side_inputs(options))?;
    let mut config = resolve_config(options)?;
    let (input, mesh_name, input_format) = load_mesh(options.mesh.as_deref())?;
    let format = options.format.unwrap_or(input_format);
    let mesh_path = mesh_output(options, format);
    output_dir::check_not_folders(&options.out, &output_dir::MESH_RUN_OUTPUTS, [mesh_path])?;
    let (style, style_name) = load_style_for_run(options, &mut config)?;
    let config = settle_subdivision(config, &style);
    let prepared = prepare_input(options, (&input, &mesh_name), &config, progress)?;
    let named = (mesh_name.as_str(), format);
    let source = (&input, options.mesh.as_deref());
    let mut warnings = input_warnings(source, &prepared, named, (&config, &style), progress);
    let (wound, refined) = (&prepared.wound, &prepared.refined);
    let mesh = &refined.mesh;
    let orientation = orientation_of(options, mesh, None).with_context(|| mesh_name.clone())?;
    let session = Session::open(options, config, style)?;
    warnings.extend(session.adapter_warning(progress));
    let config = &session.config;
    let job = still_job(
        options,
        &session,
        refined,
        enclosed_volume(wound),
        orientation.as_deref(),
    );
    let (mut outcome, backend) = session.stylize(&job, wound, progress)?;
    let (volume_before, volume_after) = (closed_volume(wound), closed_volume(&outcome.stylized));
    outcome.stylized.triangles = prepared
        .winding
        .rewound(&outcome.stylized.triangles, &refined.origins);
    let mesh_path = write_outputs(options, &outcome, format)?;
    let report = Report {
        mesh: mesh_name,
        style: style_name,
        output: mesh_path.display().to_string(),
        preset: &options.preset,
        seed: options.seed,
        backend,
        config,
        steering: Steering::of(options),
        vertices_input: input.positions.len(),
        vertices_merged: prepared.welding.merged_count(),
        vertices_unused: prepared.welding.unused_count(),
        triangles_rewound: prepared.winding.flipped_count(),
        refinement: refined.record,
        vertices: mesh.positions.len(),
        triangles: mesh.triangles.len(),
        volume_before,
        volume_after,
        held_out: outcome.held_out,
        levels: &outcome.records,
        stopped_early: outcome.stopped,
        warnings: &warnings,
        wall_seconds: started.elapsed().as_secs_f64(),
    };
    report.write(&options.out)?;
    Ok(report.summary(mesh_path))
}

/// A still mesh's optimisation: `refined` under its own framing and the user mask, with no
/// temporal coherency, its stochastic masks seeded as its views, keeping `input_volume`.
fn still_job<'a>(
    options: &Options,
    session: &'a Session,
    refined: &'a Refined,
    input_volume: f64,
    orientation: Option<&'a [Vec3]>,
) -> Job<'a> {
    Job {
        mesh: &refined.mesh,
        style: &session.style,
        config: &session.config,
        user_mask: refined.mask.as_deref(),
        seed: options.seed,
        mask_seed: options.seed,
        input_volume,
        framing: None,
        coherency: None,
        orientation,
    }
}

impl Report<'_> {
    /// Writes the report as `out`/report.json, atomically.
    fn write(&self, out: &Path) -> Result<()> {
        let json = serde_json::to_vec_pretty(self).context("serialising report.json")?;
        Ok(write_atomically(&out.join("report.json"), &json)?)
    }

    /// What the run's caller is told, with the stylized mesh at `mesh_path`.
    fn summary(self, mesh_path: PathBuf) -> Summary {
        Summary {
            mesh_path,
            backend: self.backend,
            vertices_input: self.vertices_input,
            vertices_merged: self.vertices_merged,
            vertices_unused: self.vertices_unused,
            vertices: self.vertices,
            volume_before: self.volume_before,
            volume_after: self.volume_after,
            level_losses: self
                .levels
                .iter()
                .map(LevelRecord::evaluation_change)
                .collect(),
            held_out: self.held_out,
            stopped_early: self.stopped_early,
            wall_seconds: self.wall_seconds,
        }
    }
}
