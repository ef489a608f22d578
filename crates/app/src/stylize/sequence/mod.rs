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

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::io::{Format, Input, Sampling, read_input, sequence};

use super::config::Config;
use super::optimize::Progress;
use super::stamp::file_digest;
use super::{Options, Session, load_style_for_run, resolve_config, settle_subdivision};
use crate::refine::Refinement;

use frames::FrameRun;
use pictures::{DEFAULT_FPS, Pictures};
use report::write_report;
pub use report::{FrameRecord, SequenceSummary};
use resume::{StyleName, check_resumable, resume_settings, uncoupled_start};
use shot::Loaded;
use source::Timeline;

/// One input frame: where its output goes and its mesh.
struct Frame {
    name: String,
    mesh: Mesh,
}

/// Whether `spec` names a sequence: a pattern or glob, or an animated glTF.
pub fn is_sequence(spec: &Path) -> bool {
    let text = spec.to_string_lossy();
    // Only glTF files can hold an animation: an OBJ or PLY is not read twice to find out.
    sequence::is_pattern(&text)
        || (matches!(Format::from_path(spec), Ok(Format::Gltf | Format::Glb))
            && matches!(
                read_input(&text, Sampling::Keyframes),
                Ok(Input::Sequence(_))
            ))
}

/// How many frames the sequence `spec` has, an animated glTF's sampled as `sampling` says.
pub fn frame_count(spec: &Path, sampling: Sampling) -> Result<usize> {
    let text = spec.to_string_lossy();
    if sequence::is_pattern(&text) {
        return Ok(sequence::resolve(&text)?.len());
    }
    match read_input(&text, sampling)? {
        Input::Sequence(sequence) => Ok(sequence.frames.len()),
        Input::Mesh(_) => bail!("{text}: one static mesh, not a sequence"),
    }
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
    let mut settings = serde_json::to_vec(&resume_settings(options, &config, &style_name)?)?;
    settings.extend(loaded.shot_digest().as_bytes());
    // The weights by their bytes too: a file replaced at the same path is other weights.
    if let Some(weights) = &options.weights {
        settings.extend(file_digest(weights).unwrap_or_default().as_bytes());
    }
    loaded.check_not_specks(config.finest_render_size())?;
    let mut warnings = warnings_before_the_run(options, &loaded, (&config, &style), resume);
    for warning in &warnings {
        progress.warning(warning);
    }
    let first = loaded.refine(options, *loaded.range.start())?;
    let session = Session::open(options, config, style)?;
    session.check_fits(most_triangles_refined(
        &loaded.frames,
        &loaded.refinements,
        loaded.range.clone(),
    ))?;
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
    let summary = SequenceSummary {
        frames: records,
        animation: loaded
            .write_animation(&options.out, |t, output| run.made_here(t, output))?
            .map(|p| p.display().to_string()),
        warnings,
        total_frames: loaded.frames.len(),
        frame_range: loaded.range.clone(),
        interrupted,
        backend,
        wall_seconds: started.elapsed().as_secs_f64(),
    };
    write_report(options, &session, &style_name, &summary)?;
    Ok(summary)
}

/// The most triangles one of `frames` in `range` has after its Loop steps, each of which
/// quarters every triangle (under `auto`, the bisection of long edges adds more).
fn most_triangles_refined(
    frames: &[Frame],
    refinements: &[Refinement],
    range: RangeInclusive<usize>,
) -> usize {
    range
        .map(|t| frames[t].mesh.triangles.len() << (2 * refinements[t].times))
        .max()
        .unwrap_or(0)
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

#[cfg(test)]
mod tests {
    use super::*;
    use meshstyle_geom::shapes;

    fn frame(name: &str, mesh: Mesh) -> Frame {
        Frame {
            name: name.to_string(),
            mesh,
        }
    }

    /// A shot is sized for the GPU by its largest refined frame in the range, not its first.
    #[test]
    fn the_largest_refined_frame_in_the_range_sizes_the_shot() {
        let frames = [
            frame("small", shapes::icosphere(1)),
            frame("large", shapes::icosphere(3)),
            frame("outside", shapes::icosphere(4)),
        ];
        let refinements = [1, 1, 0].map(|times| Refinement {
            times,
            longest_edge: None,
        });
        let most = most_triangles_refined(&frames, &refinements, 0..=1);
        assert_eq!(most, frames[1].mesh.triangles.len() * 4);
        assert_eq!(most_triangles_refined(&frames, &refinements, 0..=0), 80 * 4);
    }
}
