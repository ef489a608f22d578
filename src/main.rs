//! The `meshstyle` command line: parses arguments and hands over to meshstyle-app.

use std::process::ExitCode;

use std::ops::RangeInclusive;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use meshstyle_app::info::{InfoReport, significant};
use meshstyle_app::interrupt::{self, StopRequest};
use meshstyle_app::render::{Backend, Framing, render_to_png};
use meshstyle_app::stylize::config::{LossChoice, Stage, Subdivide};
use meshstyle_app::stylize::progress::Mode;
use meshstyle_app::stylize::{self, MaskSource, Options, sequence};
use meshstyle_app::{errln, out, outln};
use meshstyle_geom::camera::ViewDirection;
use meshstyle_geom::io::Format;
use meshstyle_geom::io::Sampling;
use meshstyle_geom::orientation::OrientationSpec;

/// Neural style transfer for static and animated triangle meshes
/// (Haetinger et al., SIGGRAPH 2024).
#[derive(Parser, Debug)]
#[command(name = "meshstyle", version, about, long_about = None, args_override_self = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Stylize a mesh with a style image, coarse to fine (Algorithm 1). With no arguments it
    /// stylizes the embedded Spot with the Great Wave on the `draft` preset.
    Stylize(Box<StylizeArgs>),
    /// Write a render-farm script that stylizes a sequence in chunks of frames.
    #[command(subcommand)]
    Farm(FarmCommand),
    /// Render a mesh from one view, or a contact sheet of Poisson-sampled views, to PNG.
    Render {
        /// A mesh, sequence pattern or glob (its first frame is rendered).
        file: String,
        /// The PNG to write.
        #[arg(long, value_name = "PNG")]
        out: PathBuf,
        /// Image width and height of each view, in pixels.
        #[arg(long, default_value_t = 512, allow_negative_numbers = true)]
        size: u32,
        /// Azimuth of the view in degrees (0 looks from +Z, 90 from +X; Y is up).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_degrees)]
        azimuth: f32,
        /// Elevation of the view in degrees, -90 to 90 (90 looks from above).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_elevation)]
        elevation: f32,
        /// Render a contact sheet of this many Poisson-disk views instead of one view.
        #[arg(long, value_name = "N", allow_negative_numbers = true, conflicts_with_all = ["azimuth", "elevation"])]
        views: Option<usize>,
        /// Seed of the Poisson views.
        #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
        seed: u64,
        /// Which implementation renders.
        #[arg(long, value_enum, default_value_t = Backend::Auto)]
        backend: Backend,
    },
    /// Open the interactive viewer on a mesh or a sequence: orbit (left drag), pan (right or
    /// shift drag), zoom (wheel), wireframe, the style beside it, a timeline for sequences.
    View(ViewArgs),
    /// Print counts, defects, bounding box, area and volume of a mesh or sequence.
    Info {
        /// A mesh (.obj, .ply, .off, .stl, .gltf, .glb), a sequence pattern (cloth_%04d.obj) or a glob
        /// (quote it: 'liquid_*.obj').
        file: String,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Sample glTF animations at this frame rate instead of at their keyframes.
        #[arg(long, value_name = "FPS", allow_negative_numbers = true, value_parser = parse_fps)]
        fps: Option<f32>,
    },
}

#[derive(Subcommand, Debug)]
enum FarmCommand {
    /// A Slurm batch script: a job array, one task per chunk of frames, one task at a time
    /// (each chunk starts from the previous chunk's last frame), each `stylize … --resume`.
    /// Submit it with `sbatch SCRIPT`.
    Slurm(SlurmArgs),
}

/// `meshstyle farm slurm` arguments.
#[derive(clap::Args, Debug)]
struct SlurmArgs {
    /// Frames per array task (at least 1).
    #[arg(long, value_name = "N", default_value_t = 10, allow_negative_numbers = true, value_parser = clap::value_parser!(u32).range(1..))]
    chunk: u32,
    /// The frames to stylize (`A..B`, inclusive; default all).
    #[arg(long, value_name = "A..B", allow_hyphen_values = true, value_parser = parse_frames)]
    frames: Option<RangeInclusive<usize>>,
    /// Where to write the script (default: standard output).
    #[arg(long, value_name = "FILE")]
    script: Option<PathBuf>,
    /// The Slurm job name (one line).
    #[arg(long, default_value = "meshstyle", value_parser = parse_job_name)]
    job_name: String,
    /// `stylize`'s options for every chunk (after `--`); `--mesh` names the sequence and
    /// `--out` the shared output directory, where the logs go too.
    #[arg(last = true, required = true, value_name = "STYLIZE OPTIONS")]
    stylize: Vec<String>,
}

/// Options of the viewer window, shared by `view` and `stylize --view`.
#[derive(clap::Args, Debug, Clone)]
struct WindowArgs {
    /// Save the window's image to this PNG after `--after` frames (for a live stylization,
    /// after the run) and close.
    #[arg(long, value_name = "PNG", value_parser = png_path)]
    screenshot: Option<PathBuf>,
    /// Frames to draw before the screenshot.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 3,
        allow_negative_numbers = true,
        requires = "screenshot"
    )]
    after: u32,
}

/// A `--screenshot` path, which must be a `.png` name.
fn png_path(text: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(text);
    meshstyle_app::render::check_png_name(&path).map(|()| path)
}

/// `meshstyle view` arguments.
#[derive(clap::Args, Debug)]
struct ViewArgs {
    /// A mesh (.obj, .ply, .off, .stl, .gltf, .glb), a sequence pattern (cloth_%04d.obj) or a glob.
    mesh: String,
    /// A style image to show beside the mesh.
    #[arg(long, value_name = "IMAGE")]
    style: Option<PathBuf>,
    /// Another mesh or sequence to compare with, side by side or toggled.
    #[arg(long, value_name = "OTHER")]
    compare: Option<String>,
    #[command(flatten)]
    window: WindowArgs,
}

/// `meshstyle stylize` arguments.
#[derive(clap::Args, Debug)]
struct StylizeArgs {
    /// The mesh (.obj, .ply, .off, .stl, .gltf, .glb); the embedded Spot when omitted.
    #[arg(long, value_name = "FILE")]
    mesh: Option<PathBuf>,
    /// The style image (PNG, JPEG, …); the embedded Great Wave when omitted.
    #[arg(long, value_name = "IMAGE")]
    style: Option<PathBuf>,
    /// The output directory: the stylized mesh, report.json, preview.png and loss.png.
    #[arg(long, value_name = "DIR", default_value = "meshstyle-out")]
    out: PathBuf,
    /// Parameter preset: draft, tiny, or a row of the paper's Table 1 (manticore,
    /// manticore-fig1, panda, cloth, liquids, viscous-sheet, spot, lost-soul).
    #[arg(long, value_name = "NAME", default_value = "draft")]
    preset: String,
    /// A TOML file overriding any field of the preset (unknown keys are errors).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seed of the views, masks and subsampling.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// Which implementation runs.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    backend: Backend,
    /// A user mask: a text file with one weight in [0, 1] per vertex (1 keeps the input).
    #[arg(long, value_name = "FILE", conflicts_with = "mask_field")]
    mask: Option<PathBuf>,
    /// A user mask from the mesh itself: a vertex property (PLY) or a colour channel
    /// (red, green, blue).
    #[arg(long, value_name = "NAME")]
    mask_field: Option<String>,
    /// The stages in order, e.g. `displacement,color` or `color` (default: the preset's).
    #[arg(long, value_enum, value_delimiter = ',')]
    stages: Option<Vec<Stage>>,
    /// The style loss (default: the preset's, neural neighbour).
    #[arg(long, value_enum)]
    loss: Option<LossChoice>,
    /// The output mesh format (default: the input's).
    #[arg(long, value_enum)]
    format: Option<Format>,
    /// Keep the colour stage's colours as optimised, without matching them to the style's
    /// palette.
    #[arg(long)]
    no_palette_matching: bool,
    /// Other VGG16 weights: a safetensors file of the embedded file's layout.
    #[arg(long, value_name = "FILE")]
    weights: Option<PathBuf>,
    /// Refine the mesh first: Loop subdivision N times, `auto` until the mean edge is at most
    /// a pixel at the finest level, `auto:N` at most N pixels, or `auto:style` 2 pixels for a
    /// textured style and 4 for one with flat regions (default: the preset's; draft's is
    /// auto:style).
    #[arg(
        long,
        value_name = "N|auto|auto:N|auto:style",
        allow_negative_numbers = true
    )]
    subdivide: Option<Subdivide>,
    /// The size of the style's features on the surface: the style image is resized to this ×
    /// the render size at every level (config style_scale; default 1, and 2 carves them twice
    /// as large).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    style_scale: Option<f32>,
    /// An orientation field that steers the direction of the style's patterns (Sec. 3.3):
    /// constant:X,Y,Z (a world direction), around:X,Y,Z (circles about that axis through the
    /// mesh's centre), curl:SCALE[,SEED] (curl noise, features SCALE × the mesh's radius) or
    /// attribute:NAME (a per-vertex vector: PLY NAME_x NAME_y NAME_z, glTF _NAME). The style's
    /// horizontal axis follows the field; config orientation_rotations sets K (default 8, or 4
    /// where the style's 45° copies would be too small for relu4, as at tiny's 64 px).
    #[arg(long, value_name = "SPEC")]
    orientation: Option<OrientationSpec>,
    /// No progress output (warnings are still printed).
    #[arg(long, short)]
    quiet: bool,
    /// For a sequence: the frames to stylize, inclusive 0-based indices into the sorted
    /// sequence (`A..B`; default all).
    #[arg(long, value_name = "A..B", allow_hyphen_values = true, value_parser = parse_frames)]
    frames: Option<RangeInclusive<usize>>,
    /// For a sequence: keep frames whose output already exists and reads back whole.
    #[arg(long)]
    resume: bool,
    /// For an animated glTF: its frames at this frame rate (from its first keyframe t0: t0,
    /// t0 + 1/FPS, …) instead of at its keyframes.
    #[arg(long, value_name = "FPS", allow_negative_numbers = true, value_parser = parse_fps)]
    fps: Option<f32>,
    /// Follow the run in the viewer: the mesh as it changes, the loss curve, pause, resume,
    /// stop and save.
    #[arg(long)]
    view: bool,
    #[command(flatten)]
    window: WindowArgs,
}

impl StylizeArgs {
    fn into_options(self) -> Options {
        Options {
            mesh: self.mesh,
            style: self.style,
            out: self.out,
            preset: self.preset,
            config: self.config,
            seed: self.seed,
            backend: self.backend,
            mask: match (self.mask, self.mask_field) {
                (Some(path), _) => Some(MaskSource::File(path)),
                (None, Some(name)) => Some(MaskSource::Field(name)),
                (None, None) => None,
            },
            stages: self.stages,
            loss: self.loss,
            format: self.format,
            weights: self.weights,
            subdivide: self.subdivide,
            style_scale: self.style_scale,
            palette_matching: !self.no_palette_matching,
            orientation: self.orientation,
            sampling: sampling(self.fps),
            progress: if self.quiet { Mode::Quiet } else { Mode::Auto },
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info { file, json, fps } => run_info(&file, json, fps),
        Command::Stylize(args) if args.mesh.as_deref().is_some_and(sequence::is_sequence) => {
            run_stylize_sequence(*args)
        }
        Command::Stylize(args) => run_stylize(*args),
        Command::Render {
            file,
            out,
            size,
            azimuth,
            elevation,
            views,
            seed,
            backend,
        } => {
            let framing = match views {
                Some(views) => Framing::Sheet { views, seed },
                None => Framing::Single(ViewDirection::new(azimuth, elevation)),
            };
            let rendered = render_to_png(&file, &out, size, framing, backend)?;
            for warning in &rendered.warnings {
                errln!("warning: {warning}");
            }
            errln!("wrote {} (rendered on {})", out.display(), rendered.device);
            Ok(())
        }
        Command::Farm(FarmCommand::Slurm(args)) => write_slurm_script(args),
        Command::View(args) => viewer::view(
            &args.mesh,
            args.style.as_deref(),
            args.compare.as_deref(),
            &args.window.into(),
        ),
    }
}

/// `meshstyle info FILE [--json] [--fps F]`.
fn run_info(file: &str, json: bool, fps: Option<f32>) -> anyhow::Result<()> {
    let sampling = sampling(fps);
    let report = InfoReport::load(file, sampling)?;
    let what = if meshstyle_geom::io::sequence::is_pattern(file) {
        Some("a pattern of frame files")
    } else {
        report.frames.is_none().then_some("a still mesh")
    };
    if let (Some(_), Some(what)) = (fps, what) {
        errln!(
            "warning: --fps samples an animated glTF's timeline; {file} is {what}, whose frames \
             are as they are: --fps is not used"
        );
    }
    if json {
        outln!("{}", report.to_json());
    } else {
        out!("{}", report.to_text());
    }
    Ok(())
}

/// `meshstyle stylize` on a sequence: the frames in order (`--frames`, `--resume`).
fn run_stylize_sequence(args: StylizeArgs) -> anyhow::Result<()> {
    if args.view {
        anyhow::bail!("--view follows one mesh; view a sequence's outputs with `meshstyle view`");
    }
    if let (Some(_), Some(mesh)) = (args.fps, &args.mesh)
        && meshstyle_geom::io::sequence::is_pattern(&mesh.to_string_lossy())
    {
        anyhow::bail!(
            "--fps samples an animated glTF's timeline; {} names files, whose frames are as \
             they are",
            mesh.display()
        );
    }
    let (frames, resume) = (args.frames.clone(), args.resume);
    let options = args.into_options();
    let summary = sequence::run_sequence(&options, frames, resume, &progress_of(&options))?;
    print_sequence_summary(&options, &summary);
    Ok(())
}

/// `meshstyle stylize` on one mesh, followed live in the viewer with `--view`.
fn run_stylize(args: StylizeArgs) -> anyhow::Result<()> {
    let mesh = || {
        args.mesh
            .as_deref()
            .map_or(format!("the {}", stylize::EMBEDDED_MESH_NAME), |path| {
                path.display().to_string()
            })
    };
    if args.fps.is_some() {
        anyhow::bail!(
            "--fps samples an animated glTF's timeline; {} is one still mesh",
            mesh()
        );
    }
    if args.frames.is_some() || args.resume {
        anyhow::bail!(
            "--frames and --resume are for sequences (a pattern, glob or animated glTF); {} is \
             one still mesh",
            mesh()
        );
    }
    let live = args.view.then(|| args.window.clone());
    if live.is_none() && args.window.screenshot.is_some() {
        anyhow::bail!("--screenshot needs --view");
    }
    let options = args.into_options();
    let summary = match live {
        Some(window) => viewer::stylize(&options, &window.into())?,
        None => stylize::run(&options)?,
    };
    print_summary(&options, &summary);
    Ok(())
}

/// The enclosed volume's change, "volume 1.2 → 1.3 (+8.3%)", or a note that there is none to
/// change (an open surface, or a closed one of no volume such as a double-sided sheet).
fn volume_change(before: Option<f64>, after: Option<f64>) -> String {
    match (before, after) {
        (Some(before), Some(after)) if before != 0.0 => {
            let percent = 100.0 * (after / before - 1.0);
            format!(
                "volume {} → {} ({percent:+.1}%)",
                significant(before),
                significant(after)
            )
        }
        (None, _) | (_, None) => "no enclosed volume (an open surface)".to_string(),
        _ => "no enclosed volume".to_string(),
    }
}

/// The closing lines of a one-mesh run: what was written, and how stylized it is.
fn print_summary(options: &Options, summary: &stylize::Summary) {
    let losses: Vec<String> = summary
        .level_losses
        .iter()
        .map(|(a, b)| format!("{} → {}", significant(*a), significant(*b)))
        .collect();
    let welded = match (summary.vertices_merged, summary.vertices_unused) {
        (0, 0) => String::new(),
        (merged, 0) => format!(" ({merged} welded into another at the same place)"),
        (0, unused) => format!(" ({unused} used by no triangle dropped)"),
        (merged, unused) => format!(
            " ({merged} welded into another at the same place, {unused} used by no triangle \
             dropped)"
        ),
    };
    errln!(
        "wrote {} and report.json, preview.png, loss.png to {} in {:.1} s on {}; {} → {} \
         vertices{welded}; loss per level {}; {}",
        summary.mesh_path.display(),
        options.out.display(),
        summary.wall_seconds,
        summary.backend,
        summary.vertices_input,
        summary.vertices,
        losses.join(", "),
        volume_change(summary.volume_before, summary.volume_after)
    );
    match &summary.held_out {
        Some(held_out) => errln!(
            "style distance on {} held-out view{}: {:.4} → {:.4}, ratio {:.3} (1 = unchanged, \
             lower = closer to the style)",
            held_out.views,
            if held_out.views == 1 { "" } else { "s" },
            held_out.input,
            held_out.output,
            held_out.ratio
        ),
        None => errln!("the held-out measure is left out: the run was interrupted"),
    }
    if summary.stopped_early {
        errln!(
            "stopped before the last iteration: the outputs hold the state so far \
             (report.json says \"stopped_early\": true)"
        );
    }
}

/// The stylize options after `farm slurm --`, parsed as `stylize` parses them, and checked to
/// suit a farm: no frames or resume of their own, no display.
fn farm_stylize_options(stylize_args: &[String]) -> anyhow::Result<Box<StylizeArgs>> {
    let parsed = Cli::try_parse_from(
        ["meshstyle", "stylize"]
            .into_iter()
            .map(String::from)
            .chain(stylize_args.iter().cloned()),
    )
    .map_err(|e| anyhow::anyhow!("the stylize options after --: {e}"))?;
    let Command::Stylize(stylize) = parsed.command else {
        unreachable!("parsed as stylize")
    };
    if stylize.frames.is_some() || stylize.resume {
        anyhow::bail!(
            "give the frames with farm's own --frames; each chunk adds --frames and --resume"
        );
    }
    if stylize.view || stylize.window.screenshot.is_some() {
        anyhow::bail!("a farm task has no display: --view and --screenshot are for one machine");
    }
    Ok(stylize)
}

/// `meshstyle farm slurm`: checks the stylize options as `stylize` would, then writes the script.
fn write_slurm_script(args: SlurmArgs) -> anyhow::Result<()> {
    let stylize = farm_stylize_options(&args.stylize)?;
    let mesh = stylize
        .mesh
        .clone()
        .filter(|m| sequence::is_sequence(m))
        .ok_or_else(|| {
            anyhow::anyhow!("farm runs a sequence: give --mesh PATTERN, a glob or an animated glTF")
        })?;
    let mesh = mesh.as_path();
    let out = stylize.out.clone();
    if let Some(path) = args.script.as_ref().filter(|p| p.is_dir()) {
        anyhow::bail!("--script {}: a folder, not a file to write", path.display());
    }
    let options = stylize.into_options();
    stylize::check_settings(&options).context("the stylize options after --")?;
    let count = sequence::frame_count(mesh, options.sampling)?;
    let frames = args.frames.unwrap_or(0..=count - 1);
    if *frames.end() >= count {
        anyhow::bail!(
            "--frames {}..{}: the sequence has frames 0..{}",
            frames.start(),
            frames.end(),
            count - 1
        );
    }
    let binary = std::env::current_exe().context("the meshstyle binary's path")?;
    let out = std::path::absolute(&out).context("the output directory")?;
    // Slurm opens each task's log there before the task runs.
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let workdir = std::env::current_dir().context("the working directory")?;
    let script = meshstyle_app::farm::slurm_script(
        &binary,
        &args.stylize,
        frames,
        args.chunk as usize,
        &args.job_name,
        &workdir,
        &out,
    );
    match &args.script {
        Some(path) => {
            let replaced = match path.exists() {
                true => " (replacing the file there)",
                false => "",
            };
            meshstyle_geom::io::write_atomically(path, script.as_bytes())?;
            errln!(
                "wrote {}{replaced}: submit it with `sbatch {}`",
                path.display(),
                path.display()
            );
        }
        None => out!("{script}"),
    }
    Ok(())
}

/// A Slurm job name: one line, as an `#SBATCH` line holds it.
fn parse_job_name(text: &str) -> Result<String, String> {
    match text.contains(['\n', '\r']) || text.is_empty() {
        true => Err(format!("{text:?}: a job name is one non-empty line")),
        false => Ok(text.to_string()),
    }
}

/// An angle in degrees: a finite number.
fn parse_degrees(text: &str) -> Result<f32, String> {
    text.trim()
        .parse::<f32>()
        .ok()
        .filter(|a| a.is_finite())
        .ok_or_else(|| format!("{text:?} is not an angle in degrees"))
}

/// An elevation in degrees, within [-90, 90].
fn parse_elevation(text: &str) -> Result<f32, String> {
    let elevation = parse_degrees(text)?;
    match (-90.0..=90.0).contains(&elevation) {
        true => Ok(elevation),
        false => Err(format!(
            "{text}: an elevation lies within -90 to 90 degrees"
        )),
    }
}

/// `--fps F`: a positive, finite number of frames per second.
fn parse_fps(text: &str) -> Result<f32, String> {
    let fps: f32 = text
        .parse()
        .map_err(|_| format!("expected a number of frames per second, got {text:?}"))?;
    if fps.is_finite() && fps > 0.0 {
        Ok(fps)
    } else {
        Err(format!(
            "--fps must be a positive, finite number of frames per second, got {fps}"
        ))
    }
}

/// An animated glTF's frames at `--fps`, or at its keyframes without it.
fn sampling(fps: Option<f32>) -> Sampling {
    fps.map_or(Sampling::Keyframes, Sampling::FrameRate)
}

/// `A..B` (inclusive frame indices).
fn parse_frames(text: &str) -> Result<RangeInclusive<usize>, String> {
    let (a, b) = text
        .split_once("..")
        .ok_or_else(|| format!("expected A..B (inclusive frame indices), got {text:?}"))?;
    let index = |s: &str| {
        s.trim()
            .parse::<usize>()
            .map_err(|_| format!("{s:?} is not a frame index in {text:?}"))
    };
    let (a, b) = (index(a)?, index(b)?);
    if a > b {
        return Err(format!("{text}: the first frame is after the last"));
    }
    Ok(a..=b)
}

fn progress_of(options: &Options) -> meshstyle_app::stylize::progress::Reporter {
    meshstyle_app::stylize::progress::Reporter::new(options.progress)
}

fn print_sequence_summary(options: &Options, summary: &sequence::SequenceSummary) {
    for record in &summary.frames {
        let held_out = record
            .held_out
            .map_or("kept from an earlier run".to_string(), |h| {
                format!("held-out ratio {:.3}", h.ratio)
            });
        let volume = volume_change(record.volume_before, record.volume_after);
        errln!(
            "frame {}: {} ({:.1} s, {held_out}, {volume})",
            record.frame,
            record.output,
            record.seconds
        );
        if let Some(velocities) = record
            .velocities
            .as_deref()
            .filter(|v| v.starts_with("none"))
        {
            errln!("warning: frame {}: velocities {velocities}", record.frame);
        }
    }
    if let Some(animation) = &summary.animation {
        errln!("the stylized animation: {animation}");
    }
    if let Some(t) = summary.interrupted {
        errln!(
            "stopped at frame {t}, which was not written: run the same command with --resume \
             to go on from it"
        );
    }
    errln!(
        "done: {}; report.json in {}; {:.1} s on {}",
        frames_done(summary),
        options.out.display(),
        summary.wall_seconds,
        summary.backend
    );
}

/// How many of the frames asked for are done, and how many of those an earlier run made: "10
/// of 200 frames", "7 of frames 20..29 (200 in the sequence), 3 of them kept from an earlier
/// run".
fn frames_done(summary: &sequence::SequenceSummary) -> String {
    let (range, total) = (&summary.frame_range, summary.total_frames);
    let asked = range.end() + 1 - range.start();
    let scope = if asked == total {
        format!("{total} frames")
    } else {
        format!(
            "frames {}..{} ({total} in the sequence)",
            range.start(),
            range.end()
        )
    };
    let done = summary.frames.len();
    match summary.frames.iter().filter(|r| r.resumed).count() {
        0 => format!("{done} of {scope}"),
        kept => format!("{done} of {scope}, {kept} of them kept from an earlier run"),
    }
}

/// The viewer, or errors saying how to get it where the binary was built without it.
#[cfg(feature = "viewer")]
mod viewer {
    pub use meshstyle_viewer::{stylize, view};

    impl From<super::WindowArgs> for meshstyle_viewer::Window {
        fn from(args: super::WindowArgs) -> Self {
            Self {
                screenshot: args.screenshot,
                after: args.after,
            }
        }
    }
}

#[cfg(not(feature = "viewer"))]
mod viewer {
    use std::path::Path;

    use meshstyle_app::stylize::{Options, Summary};

    const MISSING: &str = "this meshstyle was built without the viewer (cargo feature                            `viewer`, on by default): rebuild without --no-default-features";

    pub struct Window;

    impl From<super::WindowArgs> for Window {
        fn from(_: super::WindowArgs) -> Self {
            Self
        }
    }

    pub fn view(_: &str, _: Option<&Path>, _: Option<&str>, _: &Window) -> anyhow::Result<()> {
        anyhow::bail!(MISSING)
    }

    pub fn stylize(_: &Options, _: &Window) -> anyhow::Result<Summary> {
        anyhow::bail!(MISSING)
    }
}

fn main() -> ExitCode {
    keep_freed_memory();
    give_drivers_a_runtime_dir();
    let cli = Cli::parse();
    handle_interrupts(matches!(cli.command, Command::Stylize(_)));
    match run(cli) {
        Ok(()) if interrupt::work_cut_short() => ExitCode::from(INTERRUPTED),
        Ok(()) => ExitCode::SUCCESS,
        Err(error) if error.is::<interrupt::NothingDone>() => {
            errln!("{error}");
            ExitCode::from(INTERRUPTED)
        }
        Err(error) => {
            errln!("error: {}", meshstyle_app::describe_error(&error));
            ExitCode::FAILURE
        }
    }
}

/// The exit status of a process ended by SIGINT, as shells report it (128 + 2).
const INTERRUPTED: u8 = 130;

/// Ctrl-C, SIGTERM (Slurm's at a job's time limit) and SIGHUP. During `stylize` the first asks
/// the run to stop after its current iteration and write what it has; otherwise, and at the
/// second (not the first delivered twice, [`StopRequest::Echo`]), the process exits at once
/// with status 130, removing the temporary file of any write in progress (finished files are
/// complete either way).
fn handle_interrupts(stop_gracefully: bool) {
    let installed = ctrlc::set_handler(move || {
        let request = stop_gracefully.then(interrupt::request_stop);
        match request {
            Some(StopRequest::First) => {
                errln!(
                    "\ninterrupted: stopping after the current step (an iteration, or a step \
                     of the preparation) and writing what is done (interrupt again to quit at \
                     once)"
                );
                interrupt::first_request_handled();
                return;
            }
            Some(StopRequest::Echo) => return,
            Some(StopRequest::Again) => {
                errln!("\ninterrupted again: quitting at once; what was not yet written is lost")
            }
            None => errln!("\ninterrupted"),
        }
        meshstyle_geom::io::remove_pending_temporaries();
        stylize::remove_new_empty_folders();
        std::process::exit(INTERRUPTED.into());
    });
    if let Err(error) = installed {
        errln!("warning: Ctrl-C will not stop the run cleanly: {error}");
    }
}

/// Fixes glibc's malloc thresholds so that freed memory stays with the process. Every iteration
/// allocates and frees megabytes of feature maps and images; by default glibc returns blocks
/// above a threshold that moves with the allocation history to the kernel, and the default
/// command took 0.15 to 6 million page faults from run to run (up to 25 s of system time).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_memory() {
    // SAFETY: mallopt only sets allocator parameters, and runs before any other thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}

/// Mesa's Vulkan driver looks for a Wayland display in `$XDG_RUNTIME_DIR`; where the variable
/// is unset or not an absolute path (no login session: CI, Slurm nodes, containers, cron),
/// libwayland prints "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice
/// before meshstyle says anything. Such a process gets a folder of its own instead,
/// `$TMPDIR/meshstyle-runtime-UID`, private as the XDG base directory specification asks
/// (owned by the user, mode 0700, not a link): no display is found in it, quietly. A folder of
/// that name that is not private is left alone, and so is the message.
#[cfg(unix)]
fn give_drivers_a_runtime_dir() {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    let set =
        std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_absolute());
    if set {
        return;
    }
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    let dir = std::env::temp_dir().join(format!("meshstyle-runtime-{uid}"));
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    let private = std::fs::symlink_metadata(&dir)
        .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o777 == 0o700);
    if private && dir.is_absolute() {
        // SAFETY: runs first in main, before any other thread starts.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
    }
}

#[cfg(not(unix))]
fn give_drivers_a_runtime_dir() {}
