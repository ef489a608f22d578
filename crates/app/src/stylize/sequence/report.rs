//! report.json of a sequence run.

use std::ops::RangeInclusive;
use std::path::Path;

use anyhow::{Context, Result};
use meshstyle_geom::Mesh;
use meshstyle_geom::io::write_atomically;
use meshstyle_geom::measure::closed_volume;
use serde::Serialize;

use crate::refine::{Refined, RefinementRecord};
use crate::stylize::stamp::{Digest, Remade};
use crate::stylize::{HeldOut, Options, Session};

/// What one frame did, in report.json.
#[derive(Clone, Debug, Serialize)]
pub struct FrameRecord {
    pub frame: usize,
    pub output: String,
    /// Kept from an earlier run (`--resume`).
    pub resumed: bool,
    pub seconds: f64,
    #[serde(flatten)]
    pub refinement: RefinementRecord,
    pub vertices: usize,
    /// Fixed-view losses at the start and end of each level.
    pub level_losses: Vec<(f64, f64)>,
    pub held_out: Option<HeldOut>,
    /// `None` for an open surface ([`closed_volume`]).
    pub volume_before: Option<f64>,
    pub volume_after: Option<f64>,
    /// Where the coherency's velocities came from (none for the run's first frame).
    pub velocities: Option<String>,
    /// Why `--resume` made the frame again although its output was there.
    pub made_again: Option<Remade>,
}

impl FrameRecord {
    /// Frame t's record for its `output` at `path`, made from `refined` (the input frame
    /// `input` refined); what making it took is filled in by the caller.
    pub(super) fn of(
        t: usize,
        path: &Path,
        refined: &Refined,
        input: &Mesh,
        output: &Mesh,
    ) -> Self {
        Self {
            frame: t,
            output: path.display().to_string(),
            resumed: false,
            seconds: 0.0,
            refinement: refined.record,
            vertices: output.positions.len(),
            level_losses: Vec::new(),
            held_out: None,
            volume_before: closed_volume(input),
            volume_after: closed_volume(output),
            velocities: None,
            made_again: None,
        }
    }
}

/// What a sequence run produced.
pub struct SequenceSummary {
    pub frames: Vec<FrameRecord>,
    /// The animated GLB of an animated glTF's stylized frames, once all of them exist.
    pub animation: Option<String>,
    /// What the user should know about how the sequence was run.
    pub warnings: Vec<String>,
    pub total_frames: usize,
    /// The frames asked for (`--frames`; all of them by default).
    pub frame_range: RangeInclusive<usize>,
    /// The frame a stop request (Ctrl-C) interrupted: not written, and the frames after it
    /// not run.
    pub interrupted: Option<usize>,
    pub backend: String,
    pub wall_seconds: f64,
}

#[derive(Serialize)]
struct SequenceReport<'a> {
    mesh: String,
    style: String,
    /// The digest of the style image's size and pixels (`--resume` tells a file rewritten in
    /// place by it).
    style_pixels: String,
    preset: &'a str,
    seed: u64,
    backend: &'a str,
    config: &'a crate::stylize::config::Config,
    #[serde(flatten)]
    steering: crate::stylize::Steering,
    total_frames: usize,
    frame_range: &'a RangeInclusive<usize>,
    frames: &'a [FrameRecord],
    /// The frame a stop request interrupted (not written), if any.
    interrupted: Option<usize>,
    animation: Option<&'a str>,
    warnings: &'a [String],
    wall_seconds: f64,
}

pub(super) fn write_report(
    options: &Options,
    session: &Session,
    style_name: &StyleName,
    summary: &SequenceSummary,
) -> Result<()> {
    let report = SequenceReport {
        mesh: options
            .mesh
            .as_ref()
            .map_or(String::new(), |p| p.display().to_string()),
        style: style_name.name.clone(),
        style_pixels: style_name.pixels.clone(),
        preset: &options.preset,
        seed: options.seed,
        backend: &summary.backend,
        config: &session.config,
        steering: crate::stylize::Steering::of(options),
        total_frames: summary.total_frames,
        frame_range: &summary.frame_range,
        frames: &summary.frames,
        interrupted: summary.interrupted,
        animation: summary.animation.as_deref(),
        warnings: &summary.warnings,
        wall_seconds: summary.wall_seconds,
    };
    let json = serde_json::to_vec_pretty(&report).context("serialising report.json")?;
    write_atomically(&options.out.join("report.json"), &json)?;
    Ok(())
}

/// How report.json names a run's style: its path (or "embedded …") and [`pixels_digest`].
pub(super) struct StyleName {
    pub(super) name: String,
    pub(super) pixels: String,
}

impl StyleName {
    pub(super) fn of(name: String, image: &image::RgbImage) -> Self {
        Self {
            pixels: pixels_digest(image),
            name,
        }
    }
}

/// A digest of `image`'s size and pixels (64-bit FNV-1a, in hex), by which `--resume` tells a
/// style file rewritten in place from the one the frames were made with.
fn pixels_digest(image: &image::RgbImage) -> String {
    Digest::default()
        .bytes(&image.width().to_le_bytes())
        .bytes(&image.height().to_le_bytes())
        .bytes(image.as_raw())
        .hex()
}
