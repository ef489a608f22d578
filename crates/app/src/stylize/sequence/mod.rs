//! Stylizing an animated sequence (Sec. 3.4): the frames in order, each Algorithm 1 from its
//! own input with the same levels, coupled to the previous frame's result by temporal
//! coherency, each seen from cameras framing its own bounding sphere (or, with
//! `sequence_framing = "shot"`, the whole sequence's). Each frame is
//! written, atomically, as soon as it is done, under its input's file name, with its stamp
//! ([`super::stamp`]); `--resume` keeps frames already written whose stamps match this run's,
//! and frame t's coherency is recomputed from frame t − 1's output as written, so a resumed
//! run equals a run in one go.

mod frames;
mod pictures;
mod report;
mod resume;
mod shot;
mod source;

pub use source::{frame_count, is_sequence};

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use meshstyle_geom::Mesh;
use meshstyle_geom::io::Format;

use super::config::Config;
use super::optimize::Progress;
use super::stamp::file_digest;
use super::{Options, Session, load_style_for_run, resolve_config, settle_subdivision};

use frames::FrameRun;
use pictures::{DEFAULT_FPS, Pictures};
use report::StyleName;
use report::write_report;
pub use report::{FrameRecord, SequenceSummary};
use resume::{check_resumable, resume_settings, uncoupled_start};
use shot::Loaded;
use source::Timeline;

/// One input frame: where its output goes, where it was read from and its mesh.
struct Frame {
    /// Its output's file name.
    name: String,
    /// Its file as messages name it: the path, or an animated glTF's path and frame number.
    file: String,
    mesh: Mesh,
}

/// Runs `meshstyle stylize` on the sequence `options.mesh`, frames `range` (inclusive indices
/// into the sorted sequence; all when `None`). A run that fails before it has written a frame
/// leaves no empty output folder.
pub fn run_sequence(
    options: &Options,
    range: Option<RangeInclusive<usize>>,
    resume: bool,
    progress: &dyn Progress,
) -> Result<SequenceSummary> {
    super::output_dir::tidied_on_failure(&options.out, || {
        stylize_sequence(options, range, resume, progress)
    })
}

/// [`run_sequence`]'s work.
fn stylize_sequence(
    options: &Options,
    range: Option<RangeInclusive<usize>>,
    resume: bool,
    progress: &dyn Progress,
) -> Result<SequenceSummary> {
    let started = Instant::now();
    super::output_dir::check_inputs_kept(&options.out, super::side_inputs(options))?;
    super::stamp::check_folder(&options.out)?;
    let mut config = resolve_config(options)?;
    let (style, name) = load_style_for_run(options, &mut config)?;
    let style_name = StyleName::of(name, &style);
    let config = settle_subdivision(config, &style);
    if resume {
        check_resumable(options, &config, &style_name)?;
    }
    let loaded = Loaded::open(options, &config, range)?;
    let outputs = (loaded.range.clone()).map(|t| loaded.output(&options.out, t));
    let outputs = outputs.chain(loaded.animation_output(&options.out));
    let pictures = &super::output_dir::SEQUENCE_RUN_OUTPUTS;
    super::output_dir::check_not_folders(&options.out, pictures, outputs)?;
    let settings = frame_settings(options, &config, &style_name, &loaded)?;
    loaded.check_not_specks(config.finest_render_size())?;
    let mut warnings = warnings_before_the_run(options, &loaded, (&config, &style), resume);
    for warning in &warnings {
        progress.warning(warning);
    }
    let first = loaded.refine(options, *loaded.range.start())?;
    if let Some(warning) = super::protected_everywhere(first.mask.as_deref()) {
        let warning = format!("{}: {warning}", loaded.frames[*loaded.range.start()].file);
        progress.warning(&warning);
        warnings.push(warning);
    }
    let session = Session::open(options, config, style)?;
    session.check_fits(loaded.most_triangles_refined())?;
    warnings.extend(session.adapter_warning(progress));
    let mut pictures = Pictures::new(loaded.framing, loaded.range.clone());
    let run = FrameRun {
        options,
        session: &session,
        loaded: &loaded,
        resume,
        progress,
        style_name: &style_name,
        settings: &settings,
        warnings: &warnings,
        started,
    };
    let (records, backend, interrupted) = run.frames(first, &mut pictures)?;
    if interrupted.is_some() && records.is_empty() {
        // An earlier run's report and pictures, where there are some, stay as they were.
        return Err(crate::interrupt::NothingDone.into());
    }
    let fps = loaded.timeline.as_ref().and_then(Timeline::fps);
    pictures.write(&options.out, fps.unwrap_or(DEFAULT_FPS))?;
    let animation = loaded
        .write_animation(&options.out, |t, output| run.made_here(t, output))?
        .map(|p| p.display().to_string());
    let summary = run.summary(records, backend, interrupted, animation);
    write_report(options, &session, &style_name, &summary)?;
    Ok(summary)
}

/// What every frame's stamp records the run's settings by: those `--resume` compares, the
/// shot's digest, the weights file's bytes (a file replaced at the same path is other
/// weights), and for glTF outputs the colour space of COLOR_0.
fn frame_settings(
    options: &Options,
    config: &Config,
    style_name: &StyleName,
    loaded: &Loaded,
) -> Result<Vec<u8>> {
    let mut settings = serde_json::to_vec(&resume_settings(options, config, style_name)?)?;
    settings.extend(loaded.shot_digest().as_bytes());
    if let Some(weights) = &options.weights {
        settings.extend(file_digest(weights).unwrap_or_default().as_bytes());
    }
    // glTF frames made before COLOR_0 was written linear would read back lighter: they are
    // made again.
    if matches!(loaded.format, Format::Gltf | Format::Glb) {
        settings.extend(b"COLOR_0 linear");
    }
    Ok(settings)
}

/// What the run warns about before its first frame: the frames' welding and sizes, the style's
/// size, and a start past frame 0 that runs without the frame before it.
fn warnings_before_the_run(
    options: &Options,
    loaded: &Loaded,
    (config, style): (&Config, &image::RgbImage),
    resume: bool,
) -> Vec<String> {
    let mut warnings = loaded.warnings(config);
    warnings.extend(super::style_size_warning(config, style));
    warnings.extend(uncoupled_start(options, loaded, config, resume));
    warnings
}

fn output_path(out: &Path, name: &str, format: Format) -> PathBuf {
    out.join(Path::new(name).with_extension(format.extension()))
}
