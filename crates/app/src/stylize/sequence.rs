//! Stylizing an animated sequence (Sec. 3.4): the frames in order, each Algorithm 1 from its
//! own input with the same levels, coupled to the previous frame's result by temporal
//! coherency, all seen from cameras framing the whole sequence's bounding sphere. Each frame is
//! written, atomically, as soon as it is done, under its input's file name; `--resume` keeps
//! frames already written, and frame t's coherency is recomputed from frame t − 1's output as
//! written, so a resumed run equals a run in one go.

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::io::{Format, Input, Sampling, read_input, read_mesh, sequence, write_mesh};
use meshstyle_geom::measure::enclosed_volume;
use meshstyle_geom::transport::{VelocitySource, velocities};
use serde::Serialize;

use super::optimize::{Coherency, Job, Progress};
use super::views::Framing;
use super::{HeldOut, Options, Session, load_checked_style, refine_input, resolve_config};

/// One input frame: where its output goes and its mesh.
struct Frame {
    name: String,
    mesh: Mesh,
}

/// Whether `spec` names a sequence: a pattern or glob, or an animated glTF.
pub fn is_sequence(spec: &Path) -> bool {
    let text = spec.to_string_lossy();
    sequence::is_pattern(&text)
        || matches!(
            read_input(&text, Sampling::Keyframes),
            Ok(Input::Sequence(_))
        )
}

/// The frames of `spec`, named after their files (an animated glTF's as `stem_0000.ext`).
fn frames_of(spec: &Path) -> Result<(Vec<Frame>, Format)> {
    let text = spec.to_string_lossy();
    if sequence::is_pattern(&text) {
        let paths = sequence::resolve(&text)?;
        let format = Format::from_path(&paths[0])?;
        let frames = paths
            .iter()
            .map(|path| {
                Ok(Frame {
                    name: file_name(path),
                    mesh: read_mesh(path)?,
                })
            })
            .collect::<Result<_>>()?;
        return Ok((frames, format));
    }
    let Input::Sequence(sequence) = read_input(&text, Sampling::Keyframes)? else {
        bail!("{text}: one static mesh, not a sequence");
    };
    let format = Format::from_path(spec)?;
    let stem = spec
        .file_stem()
        .map_or("frame".into(), |s| s.to_string_lossy());
    let frames = sequence
        .frames
        .into_iter()
        .enumerate()
        .map(|(t, mesh)| Frame {
            name: format!("{stem}_{t:04}.{}", format.extension()),
            mesh,
        })
        .collect();
    Ok((frames, format))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or("frame".into(), |n| n.to_string_lossy().into_owned())
}

/// What one frame did, in report.json.
#[derive(Clone, Debug, Serialize)]
pub struct FrameRecord {
    pub frame: usize,
    pub output: String,
    /// Kept from an earlier run (`--resume`).
    pub resumed: bool,
    pub seconds: f64,
    pub vertices: usize,
    /// Fixed-view losses at the start and end of each level.
    pub level_losses: Vec<(f64, f64)>,
    pub held_out: Option<HeldOut>,
    pub volume_before: f64,
    pub volume_after: f64,
    /// Where the coherency's velocities came from (none for the run's first frame).
    pub velocities: Option<String>,
}

/// What a sequence run produced.
pub struct SequenceSummary {
    pub frames: Vec<FrameRecord>,
    pub total_frames: usize,
    pub backend: String,
    pub wall_seconds: f64,
}

#[derive(Serialize)]
struct SequenceReport<'a> {
    mesh: String,
    style: String,
    preset: &'a str,
    seed: u64,
    backend: &'a str,
    config: &'a super::config::Config,
    total_frames: usize,
    frames: &'a [FrameRecord],
    wall_seconds: f64,
}

/// Runs `meshstyle stylize` on the sequence `options.mesh`, frames `range` (inclusive indices
/// into the sorted sequence; all when `None`).
pub fn run_sequence(
    options: &Options,
    range: Option<RangeInclusive<usize>>,
    resume: bool,
    progress: &dyn Progress,
) -> Result<SequenceSummary> {
    let started = Instant::now();
    let spec = options.mesh.as_deref().context("a sequence needs --mesh")?;
    if options.mask.is_some() {
        bail!("--mask on a sequence: user masks per frame are not supported yet");
    }
    let config = resolve_config(options)?;
    let (frames, input_format) = frames_of(spec)?;
    let range = range.unwrap_or(0..=frames.len() - 1);
    if *range.end() >= frames.len() || range.start() > range.end() {
        bail!(
            "--frames {}..{}: the sequence has frames 0..{}",
            range.start(),
            range.end(),
            frames.len() - 1
        );
    }
    let (style, style_name) = load_checked_style(options, &config)?;
    let refined: Vec<Mesh> = frames
        .iter()
        .map(|f| Ok(refine_input(&f.mesh, &config, None)?.0))
        .collect::<Result<_>>()?;
    let all: Vec<glam::Vec3> = refined
        .iter()
        .flat_map(|m| m.positions.iter().copied())
        .collect();
    let framing = Framing::of(&all);
    let session = Session::open(options, config, style, &refined[*range.start()])?;
    let format = options.format.unwrap_or(input_format);
    let output = |t: usize| output_path(&options.out, &frames[t].name, format);
    let mut records = Vec::new();
    let mut backend = String::new();
    for t in range {
        let frame_started = Instant::now();
        let path = output(t);
        if resume && let Some(record) = resumed(&path, t, &refined[t], &frames[t].mesh) {
            records.push(record);
            continue;
        }
        let previous = match t.checked_sub(1) {
            Some(p) if output(p).is_file() => Some((&refined[p], read_mesh(&output(p))?)),
            _ => None,
        };
        let (velocity, source) = velocities(&refined[t], previous.as_ref().map(|(m, _)| *m));
        let coherency = previous.as_ref().map(|(mesh, stylized)| Coherency {
            previous: mesh,
            previous_stylized: &stylized.positions,
            velocities: &velocity,
            alpha: session.config.temporal_alpha,
            period: session.config.temporal_period,
        });
        let job = Job {
            mesh: &refined[t],
            style: &session.style,
            config: &session.config,
            user_mask: None,
            seed: options.seed.wrapping_add(t as u64),
            input_volume: enclosed_volume(&frames[t].mesh),
            framing: Some(framing),
            coherency: coherency.filter(|c| c.alpha > 0.0),
        };
        let (outcome, described) = session.stylize(&job, &frames[t].mesh, progress)?;
        backend = described;
        write_mesh(&path, &outcome.stylized, format)?;
        records.push(FrameRecord {
            frame: t,
            output: path.display().to_string(),
            resumed: false,
            seconds: frame_started.elapsed().as_secs_f64(),
            vertices: refined[t].positions.len(),
            level_losses: outcome
                .records
                .iter()
                .map(|r| r.evaluation_change())
                .collect(),
            held_out: Some(outcome.held_out),
            volume_before: enclosed_volume(&frames[t].mesh),
            volume_after: enclosed_volume(&outcome.stylized),
            velocities: previous.map(|_| describe(source)),
        });
        if outcome.stopped {
            break;
        }
    }
    let summary = SequenceSummary {
        frames: records,
        total_frames: frames.len(),
        backend,
        wall_seconds: started.elapsed().as_secs_f64(),
    };
    write_report(options, &session, &style_name, &summary)?;
    Ok(summary)
}

fn output_path(out: &Path, name: &str, format: Format) -> PathBuf {
    out.join(Path::new(name).with_extension(format.extension()))
}

/// Frame t's record when its output exists and reads back whole with the refined frame's
/// vertex count; `None` (stylize it again) otherwise.
fn resumed(path: &Path, t: usize, refined: &Mesh, input: &Mesh) -> Option<FrameRecord> {
    let written = read_mesh(path).ok()?;
    (written.positions.len() == refined.positions.len()).then(|| FrameRecord {
        frame: t,
        output: path.display().to_string(),
        resumed: true,
        seconds: 0.0,
        vertices: written.positions.len(),
        level_losses: Vec::new(),
        held_out: None,
        volume_before: enclosed_volume(input),
        volume_after: enclosed_volume(&written),
        velocities: None,
    })
}

fn describe(source: VelocitySource) -> String {
    match source {
        VelocitySource::Attribute => "the file's velocity attribute",
        VelocitySource::FrameDifference => "first-order differences",
        VelocitySource::Unavailable => {
            "none (topology changes and the file has no velocities): zero, so the transport \
             is Shepard interpolation in place"
        }
    }
    .to_string()
}

fn write_report(
    options: &Options,
    session: &Session,
    style_name: &str,
    summary: &SequenceSummary,
) -> Result<()> {
    let report = SequenceReport {
        mesh: options
            .mesh
            .as_ref()
            .map_or(String::new(), |p| p.display().to_string()),
        style: style_name.to_string(),
        preset: &options.preset,
        seed: options.seed,
        backend: &summary.backend,
        config: &session.config,
        total_frames: summary.total_frames,
        frames: &summary.frames,
        wall_seconds: summary.wall_seconds,
    };
    let json = serde_json::to_vec_pretty(&report).context("serialising report.json")?;
    meshstyle_geom::io::write_atomically(&options.out.join("report.json"), &json)?;
    Ok(())
}
