//! Stylizing an animated sequence (Sec. 3.4): the frames in order, each Algorithm 1 from its
//! own input with the same levels, coupled to the previous frame's result by temporal
//! coherency, each seen from cameras framing its own bounding sphere (or, with
//! `sequence_framing = "shot"`, the whole sequence's). Each frame is
//! written, atomically, as soon as it is done, under its input's file name, with its stamp
//! ([`super::stamp`]); `--resume` keeps frames already written whose stamps match this run's,
//! and frame t's coherency is recomputed from frame t − 1's output as written, so a resumed
//! run equals a run in one go.

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::camera::ViewDirection;
use meshstyle_geom::io::{
    Format, Input, Sampling, read_input, read_mesh, sequence, write_animation, write_atomically,
    write_mesh,
};
use meshstyle_geom::measure::{closed_volume, enclosed_volume, median};
use meshstyle_geom::orientation::{OrientationSpec, RestFrame, attribute_vectors};
use meshstyle_geom::shepard::ShepardInterpolator;
use meshstyle_geom::transport::{VelocitySource, semi_lagrangian, velocities, velocity_scale};
use meshstyle_geom::weld::Welding;
use meshstyle_geom::winding::Winding;
use meshstyle_gpu::{Image, Material};
use serde::Serialize;

use super::config::{Config, SequenceFraming};
use super::optimize::{Coherency, Job, PreviousFrame, Progress};
use super::stamp::{Digest, FrameStamp, MadeFrom, file_digest, input_digest};
use super::views::Framing;
use super::{
    HeldOut, MaskSource, Options, Session, check_not_speck, check_surface, far_from_origin,
    load_mask, load_style_for_run, orientation_of, refinement_for, resolve_config,
    settle_subdivision, small_in_frame, unkept_warning,
};
use crate::refine::{Refined, Refinement, RefinementRecord, SharedRefinement, refined_with_mask};
use crate::render::{grid, write_png};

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

/// An animated glTF's timeline: the stylized frames go out as one animated GLB too.
struct Timeline {
    /// `DIR/stem.glb` for an input `stem.gltf` or `stem.glb`.
    name: String,
    /// Each frame's time in seconds.
    times: Vec<f32>,
}

impl Timeline {
    /// Frames per second of the preview animation: the mean over the timeline.
    fn fps(&self) -> Option<f32> {
        let (first, last) = (self.times.first()?, self.times.last()?);
        (self.times.len() > 1 && last > first)
            .then(|| (self.times.len() - 1) as f32 / (last - first))
    }
}

/// What a sequence's input is read from: its frames, named after their files (an animated
/// glTF's as `stem_0000.ext`), their format, for an animated glTF its timeline, and the
/// files read (the frames' or the one glTF's).
struct Source {
    frames: Vec<Frame>,
    format: Format,
    timeline: Option<Timeline>,
    files: Vec<PathBuf>,
}

/// What the outputs of a sequence read from `files` will not keep: what the first file holds
/// that no output does ([`unkept_warning`]), and, where the files mix formats and `--format`
/// does not choose, that every output is written in the first one's (`format`).
fn file_warnings(files: &[PathBuf], format: Format, chosen: Option<Format>) -> Vec<String> {
    let unkept = files
        .first()
        .and_then(|file| Some(format!("{}: {}", file.display(), unkept_warning(file)?)));
    let other = files.iter().find_map(|file| {
        let other = Format::from_path(file).ok().filter(|&f| f != format)?;
        Some((file, other))
    });
    let mixed = other.filter(|_| chosen.is_none()).map(|(file, other)| {
        format!(
            "the frame files mix formats ({} is .{}, {} .{}): every output is written as \
             .{}, the first frame's (--format chooses another)",
            files[0].display(),
            format.extension(),
            file.display(),
            other.extension(),
            format.extension()
        )
    });
    unkept.into_iter().chain(mixed).collect()
}

/// The frames of `spec`, an animated glTF's sampled as `sampling` says.
fn frames_of(spec: &Path, sampling: Sampling) -> Result<Source> {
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
        return Ok(Source {
            frames,
            format,
            timeline: None,
            files: paths,
        });
    }
    let Input::Sequence(sequence) = read_input(&text, sampling)? else {
        bail!("{text}: one static mesh, not a sequence");
    };
    let format = Format::from_path(spec)?;
    let stem = spec
        .file_stem()
        .map_or("frame".into(), |s| s.to_string_lossy());
    let timeline = sequence.times.map(|times| Timeline {
        name: format!("{stem}.glb"),
        times,
    });
    let frames = sequence
        .frames
        .into_iter()
        .enumerate()
        .map(|(t, mesh)| Frame {
            name: format!("{stem}_{t:04}.{}", format.extension()),
            mesh,
        })
        .collect();
    Ok(Source {
        frames,
        format,
        timeline,
        files: vec![spec.to_path_buf()],
    })
}

/// The sequence `options.mesh`, checked before any work (every frame's surface and user mask,
/// the outputs against the inputs), and the frame numbers its files skip.
fn checked_source(options: &Options) -> Result<(Source, (u64, Vec<u64>))> {
    let spec = options.mesh.as_deref().context("a sequence needs --mesh")?;
    let source = frames_of(spec, options.sampling)?;
    let format = options.format.unwrap_or(source.format);
    check_outputs(&source, format, &options.out)?;
    for frame in &source.frames {
        check_surface(&frame.mesh, &frame.name)?;
        // Each frame's mask and attribute field are read when the run reaches it: a frame
        // without them must fail now, not after the frames before it are written.
        frame_mask(options, frame)?;
        if let Some(OrientationSpec::Attribute(name)) = &options.orientation {
            attribute_vectors(&frame.mesh, name)
                .with_context(|| format!("{}: --orientation", frame.name))?;
        }
    }
    let missing_numbers = match source.timeline {
        None => sequence::missing_numbers(&source.files),
        Some(_) => (0, Vec::new()),
    };
    Ok((source, missing_numbers))
}

/// Refuses a run whose outputs would overwrite one another (two frames of one name from
/// different folders) or one of its inputs (a shot stylized into its own folder), written in
/// `format` to `out`.
fn check_outputs(source: &Source, format: Format, out: &Path) -> Result<()> {
    let frames = &source.frames;
    let mut outputs: Vec<(PathBuf, usize)> = (0..frames.len())
        .map(|t| (output_path(out, &frames[t].name, format), t))
        .collect();
    outputs.sort();
    let inputs = &source.files;
    let name = |t: usize| match inputs.get(t).filter(|_| inputs.len() == frames.len()) {
        Some(file) => file.display().to_string(),
        None => frames[t].name.clone(),
    };
    if let Some(pair) = outputs.windows(2).find(|pair| pair[0].0 == pair[1].0) {
        bail!(
            "frames {} and {} ({} and {}) would both be written to {}: give frames distinct \
             file names",
            pair[0].1,
            pair[1].1,
            name(pair[0].1),
            name(pair[1].1),
            pair[0].0.display()
        );
    }
    let inputs: Vec<PathBuf> = inputs
        .iter()
        .filter_map(|p| p.canonicalize().ok())
        .collect();
    let animation = source
        .timeline
        .as_ref()
        .map(|timeline| out.join(&timeline.name));
    let clash = outputs
        .into_iter()
        .map(|(path, _)| path)
        .chain(animation)
        .find(|path| path.canonicalize().is_ok_and(|p| inputs.contains(&p)));
    match clash {
        Some(path) => bail!(
            "{}: the output would overwrite this input; choose another --out",
            path.display()
        ),
        None => Ok(()),
    }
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
    /// [`pixels_digest`] of the style image.
    style_pixels: String,
    preset: &'a str,
    seed: u64,
    backend: &'a str,
    config: &'a super::config::Config,
    #[serde(flatten)]
    steering: super::Steering,
    total_frames: usize,
    frame_range: &'a RangeInclusive<usize>,
    frames: &'a [FrameRecord],
    /// The frame a stop request interrupted (not written), if any.
    interrupted: Option<usize>,
    animation: Option<&'a str>,
    warnings: &'a [String],
    wall_seconds: f64,
}

/// A sequence ready to stylize: its frames as read, how often each is subdivided, the frames
/// asked for and the cameras' sphere over all of them. Frames are refined one at a time as the
/// run reaches them ([`Loaded::refine`]), so a chunk of a long shot refines only its own.
struct Loaded {
    frames: Vec<Frame>,
    /// How each frame is refined (`config.subdivide`).
    refinements: Vec<Refinement>,
    range: RangeInclusive<usize>,
    format: Format,
    timeline: Option<Timeline>,
    /// The bounding sphere of every input frame: the pictures' camera, and with
    /// [`SequenceFraming::Shot`] the optimisation's.
    framing: Framing,
    /// All refined frames share one vertex numbering and triangle list.
    constant_topology: bool,
    /// The first frame's sharp features and bisection, kept in every frame when the inputs
    /// share one topology (so a fold crossing the crease angle does not change the rule, and
    /// the refined frames share one numbering); `None` when the topology changes, and then
    /// each frame refines by its own.
    shared_refinement: Option<SharedRefinement>,
    /// How many frame numbers the files skip, and the first of them
    /// ([`sequence::missing_numbers`]).
    missing_numbers: (u64, Vec<u64>),
    /// What welding did to each frame ([`welded_frames`]).
    welds: Vec<FrameWeld>,
    /// How the frames were rewound for the optimisation, undone on their outputs.
    winding: ShotWinding,
    /// For curl-noise orientation, where each frame's vertices were in the first frame
    /// ([`rest_positions`]), up to the last frame asked for; empty otherwise.
    rest: Vec<Vec<glam::Vec3>>,
    /// What the input files' formats lose or change in the outputs ([`file_warnings`]).
    file_warnings: Vec<String>,
}

impl Loaded {
    fn open(
        options: &Options,
        config: &Config,
        range: Option<RangeInclusive<usize>>,
    ) -> Result<Self> {
        let (source, missing_numbers) = checked_source(options)?;
        let Source {
            frames,
            format: input_format,
            timeline,
            files,
        } = source;
        let (frames, welds) = welded_frames(frames);
        let (frames, winding) = wound_frames(frames);
        let range = range.unwrap_or(0..=frames.len() - 1);
        if *range.end() >= frames.len() || range.start() > range.end() {
            bail!(
                "--frames {}..{}: the sequence has frames 0..{}",
                range.start(),
                range.end(),
                frames.len() - 1
            );
        }
        let framing = shot_framing(&frames);
        let same_input_topology = frames
            .windows(2)
            .all(|pair| pair[0].mesh.same_topology(&pair[1].mesh));
        let spheres: Vec<Framing> = (0..frames.len())
            .map(|t| camera_sphere(config, &framing, &frames[t]))
            .collect();
        let refinements = shot_refinements(&frames, &spheres, config, same_input_topology)?;
        // Loop subdivision's connectivity depends only on the input's and the step count, and
        // such frames share one bisection.
        let constant_topology =
            same_input_topology && refinements.windows(2).all(|w| w[0].times == w[1].times);
        let mut loaded = Self {
            constant_topology,
            shared_refinement: shot_refinement(
                &frames,
                &refinements,
                winding.of_frame(0),
                same_input_topology,
            ),
            rest: Vec::new(),
            missing_numbers,
            welds,
            winding,
            framing,
            format: options.format.unwrap_or(input_format),
            frames,
            refinements,
            range,
            timeline,
            file_warnings: file_warnings(&files, input_format, options.format),
        };
        if matches!(options.orientation, Some(OrientationSpec::Curl { .. })) {
            loaded.rest = rest_positions(&loaded, options)?;
        }
        Ok(loaded)
    }

    /// The digest of every input frame of the shot, as welded and wound: a frame's framing,
    /// refinement and masks may depend on the others.
    fn shot_digest(&self) -> String {
        self.frames
            .iter()
            .fold(Digest::default().count(self.frames.len()), |d, f| {
                d.mesh(&f.mesh)
            })
            .hex()
    }

    /// Frame t's rest positions for curl noise, sized by the first frame's bounding radius
    /// (the same for the whole shot); `None` without them.
    fn rest_frame(&self, t: usize) -> Option<RestFrame<'_>> {
        let first = self.rest.first()?;
        Some(RestFrame {
            positions: self.rest.get(t)?,
            radius: RestFrame::of(first).radius,
        })
    }

    /// Frame t refined as the config asks, with its user mask.
    fn refine(&self, options: &Options, t: usize) -> Result<Refined> {
        let frame = &self.frames[t];
        let mask = frame_mask(options, frame)?;
        Ok(refined_with_mask(
            &frame.mesh,
            self.refinements[t],
            self.shared_refinement.as_ref(),
            self.winding.of_frame(t),
            mask,
        ))
    }

    /// What frame t's cameras frame.
    fn sphere(&self, config: &Config, t: usize) -> Framing {
        camera_sphere(config, &self.framing, &self.frames[t])
    }

    fn output(&self, out: &Path, t: usize) -> PathBuf {
        output_path(out, &self.frames[t].name, self.format)
    }

    /// Writes frame t's `stylized` mesh (refined: its triangle t lies in the input's triangle
    /// `origins[t]`) to its output, in the input's winding; the path.
    fn write_output(
        &self,
        out: &Path,
        t: usize,
        stylized: &Mesh,
        origins: &[u32],
    ) -> Result<PathBuf> {
        let written = Mesh {
            triangles: self.written_triangles(t, &stylized.triangles, origins),
            ..stylized.clone()
        };
        let path = self.output(out, t);
        write_mesh(&path, &written, self.format)?;
        Ok(path)
    }

    /// Frame t's refined `triangles` (the triangle t lying in the input's `origins[t]`) as its
    /// output is written: in the input's winding.
    fn written_triangles(
        &self,
        t: usize,
        triangles: &[[u32; 3]],
        origins: &[u32],
    ) -> Vec<[u32; 3]> {
        self.winding.of_frame(t).rewound(triangles, origins)
    }

    /// Frame t's output read back in the numbering of its `refined` frame, or `None` when it
    /// does not hold that frame's triangles (another mesh, or a file cut short). The readers
    /// may renumber the vertices (STL welds its facets' corners in the order it meets them), so
    /// each vertex is found through the triangles, whose order and corners every format keeps.
    fn read_back(&self, out: &Path, t: usize, refined: &Refined) -> Option<Mesh> {
        let read = read_mesh(&self.output(out, t)).ok()?;
        let written = self.written_triangles(t, &refined.mesh.triangles, &refined.origins);
        if read.triangles.len() != written.len() {
            return None;
        }
        let mut source = vec![u32::MAX; refined.mesh.positions.len()];
        let corners = written
            .iter()
            .flatten()
            .zip(read.triangles.iter().flatten());
        for (&vertex, &found) in corners {
            let slot = &mut source[vertex as usize];
            if *slot != u32::MAX && read.positions[*slot as usize] != read.positions[found as usize]
            {
                return None;
            }
            *slot = found;
        }
        if source.contains(&u32::MAX) {
            return None;
        }
        let pick = |values: &[glam::Vec3]| source.iter().map(|&s| values[s as usize]).collect();
        Some(Mesh {
            positions: pick(&read.positions),
            colors: read.colors.as_deref().map(pick),
            triangles: refined.mesh.triangles.clone(),
            ..Mesh::default()
        })
    }

    /// The seed of frame t's stochastic masks: the sequence's first frame's with `fixed_mask`
    /// and constant topology (the same vertices pinned in every frame), frame t's own
    /// otherwise.
    fn mask_seed(&self, config: &Config, seed: u64, t: usize) -> u64 {
        if config.fixed_mask && self.constant_topology {
            seed
        } else {
            seed.wrapping_add(t as u64)
        }
    }

    /// For an animated glTF, once every frame's output exists and was made with this run's
    /// settings (`made_here(t, output)`: the last chunk of a farm run completes it), the
    /// stylized animation as one GLB with the input's timing.
    fn write_animation(
        &self,
        out: &Path,
        made_here: impl Fn(usize, &Path) -> bool,
    ) -> Result<Option<PathBuf>> {
        let Some(timeline) = &self.timeline else {
            return Ok(None);
        };
        let paths: Vec<PathBuf> = (0..self.frames.len())
            .map(|t| self.output(out, t))
            .collect();
        if !paths
            .iter()
            .enumerate()
            .all(|(t, p)| p.is_file() && made_here(t, p))
        {
            return Ok(None);
        }
        let frames = paths
            .iter()
            .map(|p| read_mesh(p))
            .collect::<Result<Vec<_>, _>>()?;
        let path = out.join(&timeline.name);
        write_animation(&path, &frames, &timeline.times)?;
        Ok(Some(path))
    }

    /// The warning for velocity attributes that do not move the frames as far as they move
    /// from one to the next ([`velocity_scale`]'s median over the frames in the range is off 1
    /// by more than a factor of 2): a simulator's per-second velocities, which the transport
    /// would take as per frame.
    fn velocity_scale_warning(&self) -> Option<String> {
        let first = (*self.range.start()).max(1);
        let mut scales: Vec<f32> = (first..=*self.range.end())
            .filter_map(|t| velocity_scale(&self.frames[t].mesh, &self.frames[t - 1].mesh))
            .collect();
        let scale = median(&mut scales)?;
        (!(0.5..=2.0).contains(&scale)).then(|| {
            format!(
                "the frames' velocity attribute is {scale:.3}× their motion from frame to frame \
                 (the median over the vertices): the transport takes velocities in units per \
                 frame, so per-second ones (Houdini's v) need dividing by the frame rate first"
            )
        })
    }

    /// What the user should know about how this sequence is run.
    fn warnings(&self, config: &Config) -> Vec<String> {
        let mut warnings = Vec::new();
        if config.fixed_mask
            && !self.constant_topology
            && config.levels.iter().any(|l| l.mask_ratio > 0.0)
        {
            warnings.push(
                "fixed_mask: the frames' vertices change from frame to frame, so each frame \
                 samples its own stochastic mask"
                    .to_string(),
            );
        }
        let size = config.finest_render_size();
        warnings.extend(self.file_warnings.iter().cloned());
        warnings.extend(self.frames_warned(far_from_origin));
        warnings.extend(self.frames_warned(|mesh| small_in_frame(mesh, size)));
        let (missing, listed) = &self.missing_numbers;
        if *missing > 0 {
            warnings.push(format!(
                "the frame files skip the number(s) {}: the frames on either side of a gap are \
                 stylized as consecutive (their motion and coherency as one frame apart)",
                sequence::listed_numbers(*missing, listed)
            ));
        }
        warnings.extend(self.welding_warnings());
        warnings.extend(self.velocity_scale_warning());
        warnings.extend(self.frames_warned(|mesh| super::unwritten_warning(mesh, self.format)));
        let small = match config.sequence_framing {
            SequenceFraming::Shot => {
                small_frames(&self.frames, self.range.clone(), &self.framing, size)
            }
            SequenceFraming::Frame => Vec::new(),
        };
        if let (Some(first), Some(last)) = (small.first(), small.last()) {
            warnings.push(format!(
                "{} of the frames asked for, from {first} to {last}, are under \
                 {SMALL_FRAME_PIXELS} px across in the shot's {size} px views (one camera rig \
                 frames every frame): the style's features come out as large as they are and \
                 may crumple them; a larger resolution or sequence_framing = \"frame\" helps",
                small.len()
            ));
        }
        warnings
    }

    /// Refuses a sequence with a frame asked for that fills a speck of its views
    /// ([`check_not_speck`]).
    fn check_not_specks(&self, size: u32) -> Result<()> {
        self.range
            .clone()
            .try_for_each(|t| check_not_speck(&self.frames[t].mesh, &format!("frame {t}"), size))
    }

    /// `warning`'s message for the first of the frames asked for that it warns about, saying
    /// how many it warns about.
    fn frames_warned(&self, warning: impl Fn(&Mesh) -> Option<String>) -> Option<String> {
        let mut warned = self
            .range
            .clone()
            .filter_map(|t| warning(&self.frames[t].mesh).map(|w| (t, w)));
        let (first, message) = warned.next()?;
        Some(match warned.count() {
            0 => format!("frame {first}: {message}"),
            more => format!("frame {first} and {more} more: {message}"),
        })
    }

    /// What welding did to the frames asked for: vertices merged, vertices no triangle uses
    /// and degenerate triangles dropped, each said of the first such frame and counted over
    /// the others.
    fn welding_warnings(&self) -> Vec<String> {
        let merged = |lost: usize| {
            format!(
                "{lost} of its vertices lie where another does, to a millionth of the mesh's \
                 size (a vertex per face corner, as triangle soups store them): they are welded \
                 so that the surface holds together, and the output has the welded vertices"
            )
        };
        let unused = |lost: usize| {
            format!(
                "{lost} of its vertices are used by no triangle: they are dropped, and the \
                 output does not have them"
            )
        };
        [
            self.frames_welded(|w| w.merged, merged),
            self.frames_welded(|w| w.unused, unused),
            self.frames_welded(|w| w.triangles, super::dropped_triangles_warning),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    /// `message` of the first frame asked for whose `count` is not 0, naming it, and how many
    /// more frames asked for have some.
    fn frames_welded(
        &self,
        count: impl Fn(&FrameWeld) -> usize,
        message: impl Fn(usize) -> String,
    ) -> Option<String> {
        let mut welded = self
            .range
            .clone()
            .map(|t| &self.welds[t])
            .filter(|w| count(w) > 0);
        let first = welded.next()?;
        let others = match welded.count() {
            0 => String::new(),
            1 => " (and 1 more frame)".to_string(),
            n => format!(" (and {n} more frames)"),
        };
        Some(format!("{}: {}{others}", first.name, message(count(first))))
    }
}

/// Frames narrower than this at the finest render size, in pixels (about relu4_1's receptive
/// field), meet the style's largest features at their own size: the liquid's first drop, 30 px
/// across at 128 px, comes out crumpled, and at 60 px keeps its shape (README, Sequences).
const SMALL_FRAME_PIXELS: f32 = 48.0;

/// The frames in `range` whose bounding sphere is under [`SMALL_FRAME_PIXELS`] across in the
/// shot's views (`framing`) of `size` pixels.
fn small_frames(
    frames: &[Frame],
    range: RangeInclusive<usize>,
    framing: &Framing,
    size: u32,
) -> Vec<usize> {
    let pixel = framing.pixel(size.max(1));
    range
        .filter(|&t| {
            2.0 * Framing::of(&frames[t].mesh.positions).radius / pixel < SMALL_FRAME_PIXELS
        })
        .collect()
}

/// What welding did to one frame: its input's name, its vertices merged into another at the
/// same place, those no triangle used, and its triangles dropped with two corners at one
/// vertex (as written, or once welded).
#[derive(Clone, Debug, PartialEq)]
struct FrameWeld {
    name: String,
    merged: usize,
    unused: usize,
    triangles: usize,
}

/// The frames with their coincident vertices welded ([`Welding`]): over the whole shot when
/// they share one topology, so that they go on sharing it, and each alone otherwise; and what
/// welding did to each.
fn welded_frames(frames: Vec<Frame>) -> (Vec<Frame>, Vec<FrameWeld>) {
    let (names, meshes): (Vec<String>, Vec<Mesh>) =
        frames.into_iter().map(|f| (f.name, f.mesh)).unzip();
    let one_topology = meshes.windows(2).all(|p| p[0].same_topology(&p[1]));
    let shot = one_topology.then(|| Welding::of_frames(&meshes));
    names
        .into_iter()
        .zip(&meshes)
        .map(|(name, input)| {
            let own;
            let welding = match &shot {
                Some(welding) => welding,
                None => {
                    own = Welding::of(input);
                    &own
                }
            };
            let mesh = welding.mesh(input);
            let weld = FrameWeld {
                name: name.clone(),
                merged: welding.merged_count(),
                unused: welding.unused_count(),
                triangles: input.triangles.len() - mesh.triangles.len(),
            };
            (Frame { name, mesh }, weld)
        })
        .unzip()
}

/// How a shot's frames were rewound ([`Winding`]): once for all when they share a topology,
/// so that they keep sharing it, and frame by frame otherwise.
enum ShotWinding {
    Shared(Winding),
    PerFrame(Vec<Winding>),
}

impl ShotWinding {
    fn of_frame(&self, t: usize) -> &Winding {
        match self {
            Self::Shared(winding) => winding,
            Self::PerFrame(windings) => &windings[t],
        }
    }
}

/// The frames wound consistently, closed parts outwards, and how.
fn wound_frames(frames: Vec<Frame>) -> (Vec<Frame>, ShotWinding) {
    let shared = frames
        .windows(2)
        .all(|pair| pair[0].mesh.same_topology(&pair[1].mesh));
    let winding = if shared {
        ShotWinding::Shared(Winding::of(&frames[0].mesh))
    } else {
        ShotWinding::PerFrame(frames.iter().map(|f| Winding::of(&f.mesh)).collect())
    };
    let wound = frames
        .into_iter()
        .enumerate()
        .map(|(t, frame)| Frame {
            mesh: winding.of_frame(t).applied(&frame.mesh),
            name: frame.name,
        })
        .collect();
    (wound, winding)
}

/// What frame t's cameras frame (`config.sequence_framing`): its own bounding sphere, or the
/// shot's (`shot`).
fn camera_sphere(config: &Config, shot: &Framing, frame: &Frame) -> Framing {
    match config.sequence_framing {
        SequenceFraming::Frame => Framing::of(&frame.mesh.positions),
        SequenceFraming::Shot => *shot,
    }
}

/// One camera rig for the whole shot: the bounding sphere of every input frame.
fn shot_framing(frames: &[Frame]) -> Framing {
    let all: Vec<glam::Vec3> = frames
        .iter()
        .flat_map(|f| f.mesh.positions.iter().copied())
        .collect();
    Framing::of(&all)
}

/// The sharp features and bisection every frame keeps when the frames share their topology:
/// the first frame's (the rest pose, for most shots), under its `refinements` and its input's
/// `winding`; `None` otherwise, and each frame refines by its own.
fn shot_refinement(
    frames: &[Frame],
    refinements: &[Refinement],
    winding: &Winding,
    same_input_topology: bool,
) -> Option<SharedRefinement> {
    same_input_topology.then(|| SharedRefinement::of(&frames[0].mesh, refinements[0], winding))
}

/// How each frame is refined, measured against a pixel of its cameras' sphere (`spheres`, one
/// per frame). Frames that share their topology share one refinement, so that the refined
/// frames keep one vertex numbering (fixed masks, coherency and the animated GLB rely on it):
/// that of the upper median of their Loop step counts, what most frames ask for. Framed frame by
/// frame, a cloth that drapes into half its first radius asks for one subdivision more at the
/// end than at the start, and the largest count refined its early frames to half a pixel
/// (judge's fg_ratio 0.932 on frame 1 against 0.906 at the median's count; README, Sequences).
fn shot_refinements(
    frames: &[Frame],
    spheres: &[Framing],
    config: &Config,
    same_input_topology: bool,
) -> Result<Vec<Refinement>> {
    let mut refinements = frames
        .iter()
        .zip(spheres)
        .map(|(frame, sphere)| {
            refinement_for(&frame.mesh, sphere, config).with_context(|| frame.name.clone())
        })
        .collect::<Result<Vec<_>>>()?;
    if same_input_topology {
        let mut sorted = refinements.clone();
        sorted.sort_by_key(|r| r.times);
        if let Some(&median) = sorted.get(sorted.len() / 2) {
            refinements.fill(median);
        }
    }
    Ok(refinements)
}

/// Where each frame's vertices were in the first frame, following the motion, for frames 0 up
/// to the last one asked for: the same vertex's first position with constant topology;
/// otherwise frame t − 1's rest positions carried to frame t's vertices by the semi-Lagrangian
/// transport of Eq. 6 (velocities from the file, else zero). Recomputed from frame 0 on every
/// run, so a resumed run sees the same.
fn rest_positions(loaded: &Loaded, options: &Options) -> Result<Vec<Vec<glam::Vec3>>> {
    let last = *loaded.range.end();
    let mut previous = loaded.refine(options, 0)?.mesh;
    if loaded.constant_topology {
        return Ok(vec![previous.positions; last + 1]);
    }
    let mut rest = vec![previous.positions.clone()];
    for t in 1..=last {
        let frame = loaded.refine(options, t)?.mesh;
        let (velocity, _) = velocities(&frame, Some(&previous));
        let interpolator = ShepardInterpolator::new(&previous.positions)?;
        let carried = semi_lagrangian(
            &interpolator,
            rest.last().expect("the first frame's"),
            &frame.positions,
            &velocity,
            1.0,
        )?;
        rest.push(carried);
        previous = frame;
    }
    Ok(rest)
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

/// Refuses to resume into an output directory whose report.json (of the run that wrote its
/// frames) names another style (path or pixels), seed, configuration, mask, orientation field
/// or weights: its frames would be kept beside frames made another way. A report.json that is
/// not a report is refused too. Without one, each frame's stamp still checks it.
fn check_resumable(options: &Options, config: &Config, style: &StyleName) -> Result<()> {
    let path = options.out.join("report.json");
    let bytes = match std::fs::read(&path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => bail!("--resume: cannot read {}: {e}", path.display()),
    };
    let earlier = serde_json::from_slice::<serde_json::Value>(&bytes)
        .ok()
        .filter(serde_json::Value::is_object)
        .with_context(|| {
            format!(
                "--resume: {} is not a report of meshstyle's; remove it or give another --out",
                path.display()
            )
        })?;
    // A key an earlier report lacks was unset then (reports before `fps` have none).
    let unset = serde_json::Value::Null;
    let differing: Vec<String> = resume_settings(options, config, style)?
        .iter()
        .filter(|(key, value)| earlier.get(key).unwrap_or(&unset) != value)
        .map(|(key, value)| differing_setting(key, value, earlier.get(key)))
        .collect();
    if !differing.is_empty() {
        bail!(
            "--resume: {} says its frames were made with another {}; resume with the same \
             settings, or give another --out",
            path.display(),
            differing.join(" and ")
        );
    }
    Ok(())
}

/// The settings report.json records that a frame's output depends on, as it records them.
fn resume_settings(
    options: &Options,
    config: &Config,
    style: &StyleName,
) -> Result<Vec<(&'static str, serde_json::Value)>> {
    let steering = super::Steering::of(options);
    Ok(vec![
        ("style", serde_json::json!(style.name)),
        ("style_pixels", serde_json::json!(style.pixels)),
        ("seed", serde_json::json!(options.seed)),
        // Through text, as the report was written: a float's JSON value differs from its text's.
        (
            "config",
            serde_json::from_slice(&serde_json::to_vec(config)?)?,
        ),
        ("mask", serde_json::json!(steering.mask)),
        ("orientation", serde_json::json!(steering.orientation)),
        ("weights", serde_json::json!(steering.weights)),
        ("fps", serde_json::json!(steering.fps)),
    ])
}

/// A setting of report.json's that differs from this run's, as the refusal names it: the
/// config with the keys that differ.
fn differing_setting(
    key: &str,
    now: &serde_json::Value,
    earlier: Option<&serde_json::Value>,
) -> String {
    match (
        key,
        now.as_object(),
        earlier.and_then(serde_json::Value::as_object),
    ) {
        ("style_pixels", ..) => "style image (the file at that path holds other pixels)".into(),
        ("config", Some(now), Some(earlier)) => {
            let keys: Vec<&str> = now
                .iter()
                .filter(|(k, v)| earlier.get(*k) != Some(*v))
                .map(|(k, _)| k.as_str())
                .collect();
            format!("config ({})", keys.join(", "))
        }
        _ => key.to_string(),
    }
}

/// How report.json names a run's style: its path (or "embedded …") and [`pixels_digest`].
struct StyleName {
    name: String,
    pixels: String,
}

impl StyleName {
    fn of(name: String, image: &image::RgbImage) -> Self {
        Self {
            pixels: pixels_digest(image),
            name,
        }
    }
}

/// A digest of `image`'s size and pixels (64-bit FNV-1a, in hex), by which `--resume` tells a
/// style file rewritten in place from the one the frames were made with.
fn pixels_digest(image: &image::RgbImage) -> String {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let size = [image.width(), image.height()].map(u32::to_le_bytes);
    let bytes = size.iter().flatten().chain(image.as_raw().iter());
    let hash = bytes.fold(OFFSET, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME));
    format!("{hash:016x}")
}

/// The warning for a run whose first frame t > 0 is stylized without temporal coherency,
/// because frame t − 1 has no output in `options.out` to couple it to (Eq. 5–6). With
/// `--resume`, a first frame whose stamp says it was made uncoupled is taken as kept (the run
/// checks the rest of the stamp, and that it reads back, only when it reaches it).
fn uncoupled_start(
    options: &Options,
    loaded: &Loaded,
    config: &Config,
    resume: bool,
) -> Option<String> {
    let start = *loaded.range.start();
    let previous = start.checked_sub(1)?;
    // Kept only where its stamp says it was made uncoupled too.
    let kept = resume
        && FrameStamp::read(&loaded.output(&options.out, start))
            .is_some_and(|s| s.made_from.coupled_to.is_none());
    let before = loaded.output(&options.out, previous);
    (config.temporal_alpha > 0.0 && !before.is_file() && !kept).then(|| {
        format!(
            "frame {start} is stylized without temporal coherency: frame {previous}'s output, \
             {}, is not there to couple it to; stylize from frame {previous} for a coherent shot",
            before.display()
        )
    })
}

/// What running a sequence's frames needs.
struct FrameRun<'a> {
    options: &'a Options,
    session: &'a Session,
    loaded: &'a Loaded,
    resume: bool,
    progress: &'a dyn Progress,
    style_name: &'a StyleName,
    /// The settings frames depend on ([`resume_settings`]), for their stamps.
    settings: &'a [u8],
    warnings: &'a [String],
    started: Instant,
}

impl FrameRun<'_> {
    /// The frames asked for, in order, from `first` (the first of them, refined): each kept
    /// from an earlier run (`--resume`) or stylized, and added to `pictures`; their records,
    /// the backend that ran them, and the frame a stop request interrupted (not written).
    fn frames(
        &self,
        first: Refined,
        pictures: &mut Pictures,
    ) -> Result<(Vec<FrameRecord>, String, Option<usize>)> {
        let (options, loaded) = (self.options, self.loaded);
        let range = loaded.range.clone();
        let (start, count) = (*range.start(), range.end() - range.start() + 1);
        let mut next = Some(first);
        let mut previous = self.refined_before(start)?;
        let (mut records, mut backend) = (Vec::new(), String::new());
        for t in range {
            self.progress.frame(t, t - start, count);
            let current = match next.take() {
                Some(refined) => refined,
                None => loaded.refine(options, t)?,
            };
            let input = &loaded.frames[t].mesh;
            let (output, made_from) = (loaded.output(&options.out, t), self.made_from(t, &current));
            let kept = self
                .resume
                .then(|| FrameStamp::read(&output).filter(|s| s.made_from == made_from))
                .flatten()
                .and_then(|stamp| {
                    let written = loaded.read_back(&options.out, t, &current)?;
                    if backend.is_empty() {
                        backend.clone_from(&stamp.backend);
                    }
                    Some(resumed(
                        &output,
                        (t, &current, input),
                        written,
                        stamp.held_out,
                    ))
                });
            let (record, stylized) = match kept {
                Some(kept) => kept,
                None if crate::interrupt::stop_here() => return Ok((records, backend, Some(t))),
                None => {
                    let frame = FrameInput {
                        t,
                        refined: &current,
                        previous: previous.as_ref(),
                    };
                    match stylize_frame(options, self.session, loaded, &frame, self.progress)? {
                        Some((record, stylized, described)) => {
                            FrameStamp::of(&output, made_from, record.held_out, &described)?
                                .write(&output)?;
                            backend = described;
                            (record, stylized)
                        }
                        None => return Ok((records, backend, Some(t))),
                    }
                }
            };
            let sphere = loaded.sphere(&self.session.config, t);
            pictures.add(self.session, (t, sphere), input, &stylized)?;
            records.push(record);
            self.report_so_far(&records, &backend)?;
            self.progress.frame_finished();
            previous = Some(current);
        }
        Ok((records, backend, None))
    }

    /// report.json for the frames done so far, written after each one, so that a run ended
    /// outright (SIGKILL, a lost machine) leaves a report that `--resume` checks its frames by.
    fn report_so_far(&self, records: &[FrameRecord], backend: &str) -> Result<()> {
        let summary = SequenceSummary {
            frames: records.to_vec(),
            animation: None,
            warnings: self.warnings.to_vec(),
            total_frames: self.loaded.frames.len(),
            frame_range: self.loaded.range.clone(),
            interrupted: None,
            backend: backend.to_string(),
            wall_seconds: self.started.elapsed().as_secs_f64(),
        };
        write_report(self.options, self.session, self.style_name, &summary)
    }

    /// What frame t's output is made from when this run makes it from `refined`: its input,
    /// the settings with its framing, and the output of frame t − 1 it is coupled to, if any.
    fn made_from(&self, t: usize, refined: &Refined) -> MadeFrom {
        MadeFrom {
            input: input_digest(refined),
            settings: self.frame_settings(t),
            coupled_to: self.coupled_to(t),
        }
    }

    /// The digest of the settings and frame t's framing, as its stamp records them.
    fn frame_settings(&self, t: usize) -> String {
        let sphere = self.loaded.sphere(&self.session.config, t);
        Digest::default()
            .bytes(self.settings)
            .vectors(&[sphere.centre])
            .floats(&[sphere.radius])
            .hex()
    }

    /// Whether frame t's `output` is what this run would make, by its stamp (a frame outside
    /// this run's range may be an earlier run's): the same settings, shot and framing, and
    /// coupled to frame t − 1's output as it is now. (Its own refined input is covered by the
    /// shot's digest, except a mask file changed in place.)
    fn made_here(&self, t: usize, output: &Path) -> bool {
        FrameStamp::read(output).is_some_and(|s| {
            s.made_from.settings == self.frame_settings(t)
                && s.made_from.coupled_to == self.coupled_to(t)
        })
    }

    /// The digest of frame t − 1's output, which frame t is coupled to (Eq. 5–6); `None`
    /// without coherency or without that output.
    fn coupled_to(&self, t: usize) -> Option<String> {
        t.checked_sub(1)
            .filter(|_| self.session.config.temporal_alpha > 0.0)
            .and_then(|p| file_digest(&self.loaded.output(&self.options.out, p)))
    }

    /// Frame t − 1 refined, where its output exists for frame t's coherency to read.
    fn refined_before(&self, t: usize) -> Result<Option<Refined>> {
        t.checked_sub(1)
            .filter(|&p| self.loaded.output(&self.options.out, p).is_file())
            .map(|p| self.loaded.refine(self.options, p))
            .transpose()
    }
}

/// Frame t of a run: refined, and frame t − 1 refined where that frame's output exists.
struct FrameInput<'a> {
    t: usize,
    refined: &'a Refined,
    previous: Option<&'a Refined>,
}

/// Frame t − 1 refined and its output read back, where there is one, for `frame`'s
/// coherency; an output that is not that frame's is an error.
fn previous_frame<'f>(
    out: &Path,
    loaded: &Loaded,
    frame: &FrameInput<'f>,
) -> Result<Option<(&'f Refined, Mesh)>> {
    let (Some(before), Some(p)) = (frame.previous, frame.t.checked_sub(1)) else {
        return Ok(None);
    };
    match loaded.read_back(out, p, before) {
        Some(output) => Ok(Some((before, output))),
        None => bail!(
            "{}: frame {p}'s output does not hold its refined triangles (another mesh, or a \
             file cut short), and frame {}'s coherency reads it: stylize frame {p} again",
            loaded.output(out, p).display(),
            frame.t
        ),
    }
}

/// Frame t, coupled to frame t − 1's output as written (when there is one), written to its
/// output file: its record, the stylized mesh and where it ran. None when the run was stopped
/// before the frame's last iteration: an unfinished frame is not written, so that `--resume`
/// stylizes it again.
fn stylize_frame(
    options: &Options,
    session: &Session,
    loaded: &Loaded,
    frame: &FrameInput,
    progress: &dyn Progress,
) -> Result<Option<(FrameRecord, Mesh, String)>> {
    let started = Instant::now();
    let t = frame.t;
    let (refined, input) = (&frame.refined.mesh, &loaded.frames[t].mesh);
    // Without coherency frame t − 1's output is not read (an unreadable one is no error).
    let previous = match session.config.temporal_alpha > 0.0 {
        true => previous_frame(&options.out, loaded, frame)?,
        false => None,
    };
    let (velocity, source) = velocities(refined, previous.as_ref().map(|(r, _)| &r.mesh));
    // The field is evaluated on each frame: its own attribute, or generated on its surface.
    let orientation = orientation_of(options, refined, loaded.rest_frame(t))
        .with_context(|| loaded.frames[t].name.clone())?;
    let coherency = match &previous {
        Some((before, stylized)) => {
            frame_coherency(&session.config, before, stylized, refined, &velocity)?
        }
        None => None,
    };
    let job = Job {
        mesh: refined,
        style: &session.style,
        config: &session.config,
        user_mask: frame.refined.mask.as_deref(),
        seed: options.seed.wrapping_add(t as u64),
        mask_seed: loaded.mask_seed(&session.config, options.seed, t),
        input_volume: enclosed_volume(input),
        framing: Some(loaded.sphere(&session.config, t)),
        coherency,
        orientation: orientation.as_deref(),
    };
    let stylized = crate::interrupt::none_if_nothing_done(session.stylize(&job, input, progress))?;
    let Some((outcome, backend)) = stylized.filter(|(outcome, _)| !outcome.stopped) else {
        return Ok(None);
    };
    let origins = &frame.refined.origins;
    let path = loaded.write_output(&options.out, t, &outcome.stylized, origins)?;
    let record = FrameRecord {
        frame: t,
        output: path.display().to_string(),
        resumed: false,
        seconds: started.elapsed().as_secs_f64(),
        refinement: frame.refined.record,
        vertices: refined.positions.len(),
        level_losses: outcome
            .records
            .iter()
            .map(|r| r.evaluation_change())
            .collect(),
        held_out: outcome.held_out,
        volume_before: closed_volume(input),
        volume_after: closed_volume(&outcome.stylized),
        velocities: previous.map(|_| describe(source)),
    };
    Ok(Some((record, outcome.stylized, backend)))
}

/// The coupling of frame `refined` to the previous frame `previous` (refined, with its user
/// mask) and its output `previous_output` (Eq. 5–6), moved by `velocity`; none when
/// `temporal_alpha` is 0.
fn frame_coherency(
    config: &Config,
    previous: &Refined,
    previous_output: &Mesh,
    refined: &Mesh,
    velocity: &[glam::Vec3],
) -> Result<Option<Coherency>> {
    if config.temporal_alpha <= 0.0 {
        return Ok(None);
    }
    let previous = PreviousFrame {
        input: &previous.mesh,
        stylized: &previous_output.positions,
        user_mask: previous.mask.as_deref(),
    };
    let coherency = Coherency::new(
        previous,
        &refined.positions,
        velocity,
        config.laplacian,
        config.temporal_alpha,
        config.temporal_period,
    )?;
    Ok(Some(coherency))
}

/// The GIF's frame rate where the source does not give one (file sequences).
const DEFAULT_FPS: f32 = 24.0;
/// Frames on the contact sheet.
const SHEET_FRAMES: usize = 8;
/// Side of each picture, in pixels.
const PICTURE_SIZE: u32 = 256;
/// Where the pictures are seen from.
const PICTURE_DIRECTION: ViewDirection = ViewDirection::new(30.0, 20.0);

/// preview.png, a contact sheet of about 8 frames (input row above output row), each seen as
/// its cameras framed it, and preview.gif, the stylized animation from one fixed camera on the
/// sequence's sphere.
struct Pictures {
    /// The animation's camera.
    view: meshstyle_gpu::View,
    sheet_frames: Vec<usize>,
    inputs: Vec<Image>,
    outputs: Vec<Image>,
    animation: Vec<Image>,
}

impl Pictures {
    fn new(framing: Framing, range: RangeInclusive<usize>) -> Self {
        let (first, count) = (*range.start(), range.end() - range.start() + 1);
        let shown = count.min(SHEET_FRAMES);
        let sheet_frames = (0..shown)
            .map(|k| first + k * (count - 1) / (shown - 1).max(1))
            .collect();
        Self {
            view: framing.view(PICTURE_DIRECTION, PICTURE_SIZE),
            sheet_frames,
            inputs: Vec::new(),
            outputs: Vec::new(),
            animation: Vec::new(),
        }
    }

    /// Frame t's pictures; `sphere` is what its cameras framed.
    fn add(
        &mut self,
        session: &Session,
        (t, sphere): (usize, Framing),
        input: &Mesh,
        output: &Mesh,
    ) -> Result<()> {
        let animated = session.render(output, self.view)?;
        if self.sheet_frames.contains(&t) {
            let view = sphere.view(PICTURE_DIRECTION, PICTURE_SIZE);
            self.inputs.push(session.render(input, view)?);
            // Under the shot's rig the sheet's view is the animation's: render it once.
            let sheet = if view == self.view {
                animated.clone()
            } else {
                session.render(output, view)?
            };
            self.outputs.push(sheet);
        }
        self.animation.push(animated);
        Ok(())
    }

    fn write(&self, out: &Path, fps: f32) -> Result<()> {
        if self.animation.is_empty() {
            return Ok(());
        }
        let mut sheet = self.inputs.clone();
        sheet.extend(self.outputs.iter().cloned());
        let background = Material::default().background;
        write_png(
            &out.join("preview.png"),
            &grid(&sheet, self.inputs.len(), background),
        )?;
        write_gif(&out.join("preview.gif"), &self.animation, fps)
    }
}

/// An endlessly looping GIF of `images` at `fps`, written atomically.
fn write_gif(path: &Path, images: &[Image], fps: f32) -> Result<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let delay = image::Delay::from_numer_denom_ms(1000, fps.round().max(1.0) as u32);
    let mut encoded = Vec::new();
    {
        let mut encoder = GifEncoder::new_with_speed(&mut encoded, 10);
        encoder.set_repeat(Repeat::Infinite)?;
        for image in images {
            let rgb = image::RgbImage::from_raw(image.width, image.height, image.to_rgb8())
                .context("picture size")?;
            let frame =
                image::Frame::from_parts(image::DynamicImage::from(rgb).to_rgba8(), 0, 0, delay);
            encoder
                .encode_frame(frame)
                .with_context(|| format!("{}: cannot encode GIF", path.display()))?;
        }
    }
    write_atomically(path, &encoded)?;
    Ok(())
}

/// A frame's user mask: a vertex property (or colour channel) read from that frame, as its
/// vertices may change from frame to frame; a mask file, one weight per vertex of one mesh,
/// does not apply to a sequence.
fn frame_mask(options: &Options, frame: &Frame) -> Result<Option<Vec<f32>>> {
    match &options.mask {
        None => Ok(None),
        Some(source @ MaskSource::Field(_)) => {
            Ok(Some(load_mask(source, &frame.mesh, &frame.name)?))
        }
        Some(MaskSource::File(path)) => bail!(
            "{}: a mask file holds one weight per vertex of one mesh; on a sequence give the \
             mask as a vertex property of each frame (--mask-field NAME)",
            path.display()
        ),
    }
}

fn output_path(out: &Path, name: &str, format: Format) -> PathBuf {
    out.join(Path::new(name).with_extension(format.extension()))
}

/// Frame t's record, kept from an earlier run, for its `written` output read back at `path`.
fn resumed(
    path: &Path,
    (t, refined, input): (usize, &Refined, &Mesh),
    written: Mesh,
    held_out: Option<HeldOut>,
) -> (FrameRecord, Mesh) {
    let record = FrameRecord {
        frame: t,
        output: path.display().to_string(),
        resumed: true,
        seconds: 0.0,
        refinement: refined.record,
        vertices: written.positions.len(),
        level_losses: Vec::new(),
        held_out,
        volume_before: closed_volume(input),
        volume_after: closed_volume(&written),
        velocities: None,
    };
    (record, written)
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
        steering: super::Steering::of(options),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stylize::config::{Subdivide, preset};
    use meshstyle_geom::shapes;
    use meshstyle_geom::subdivision::SharpFeatures;

    /// A shot is sized for the GPU by its largest refined frame in the range, not its first.
    #[test]
    fn the_largest_refined_frame_in_the_range_sizes_the_shot() {
        let frames = [
            frame("small", shapes::icosphere(1), 1.0),
            frame("large", shapes::icosphere(3), 1.0),
            frame("outside", shapes::icosphere(4), 1.0),
        ];
        let refinements = [1, 1, 0].map(|times| Refinement {
            times,
            longest_edge: None,
        });
        let most = most_triangles_refined(&frames, &refinements, 0..=1);
        assert_eq!(most, frames[1].mesh.triangles.len() * 4);
        assert_eq!(most_triangles_refined(&frames, &refinements, 0..=0), 80 * 4);
    }

    /// Files of several formats are warned about, naming one of each, unless `--format`
    /// chooses the outputs' format.
    #[test]
    fn frame_files_of_mixed_formats_are_warned_about() {
        let files = ["f_1.obj", "f_2.obj", "f_3.ply"].map(PathBuf::from);
        let warnings = file_warnings(&files, Format::Obj, None);
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].contains("f_1.obj is .obj, f_3.ply .ply")
                && warnings[0].contains("written as .obj"),
            "{warnings:?}"
        );
        assert!(file_warnings(&files, Format::Obj, Some(Format::Ply)).is_empty());
        assert!(file_warnings(&files[..2], Format::Obj, None).is_empty());
    }

    /// Each frame's Loop step count.
    fn shot_counts(
        frames: &[Frame],
        spheres: &[Framing],
        config: &Config,
        shared: bool,
    ) -> Vec<u32> {
        let refinements = shot_refinements(frames, spheres, config, shared).unwrap();
        refinements.iter().map(|r| r.times).collect()
    }

    fn frame(name: &str, mesh: Mesh, scale: f32) -> Frame {
        let mut mesh = mesh;
        mesh.positions.iter_mut().for_each(|p| *p *= scale);
        Frame {
            name: name.to_string(),
            mesh,
        }
    }

    /// Two triangles sharing an edge, stored with a vertex per corner (6 vertices).
    fn two_triangle_soup() -> Mesh {
        let [a, b, c, d] = [
            glam::Vec3::ZERO,
            glam::Vec3::X,
            glam::Vec3::Y,
            glam::Vec3::new(1.0, 1.0, 0.0),
        ];
        Mesh::new(vec![a, b, c, c, b, d], vec![[0, 1, 2], [3, 4, 5]])
    }

    /// Frames of one topology weld over the whole shot (a copy that parts from its twin in any
    /// frame stays apart in all, so the frames keep one numbering); frames of changing
    /// topology each weld alone.
    #[test]
    fn frames_weld_over_the_shot_when_they_share_a_topology() {
        let still = two_triangle_soup();
        let mut parting = still.clone();
        parting.positions[3].z = 0.5;
        let (welded, welds) = welded_frames(vec![
            frame("a", still.clone(), 1.0),
            frame("b", parting.clone(), 1.0),
        ]);
        assert!(welds.iter().all(|w| w.triangles == 0));
        assert!(
            welds.iter().all(|w| w.merged == 1),
            "only b's twin at x stays together in both frames"
        );
        assert!(welded[0].mesh.same_topology(&welded[1].mesh));
        assert_eq!(welded[0].mesh.positions.len(), 5);
        let mut grown = parting;
        grown.triangles.push([0, 1, 5]);
        let mut sliver = still.clone();
        sliver.triangles.push([2, 3, 0]);
        let frames = vec![
            frame("a", still, 1.0),
            frame("b", grown, 1.0),
            frame("c", sliver, 1.0),
        ];
        let (welded, welds) = welded_frames(frames);
        assert_eq!(welded[0].mesh.positions.len(), 4);
        assert_eq!(welded[1].mesh.positions.len(), 5);
        let counts: Vec<(&str, usize, usize)> = welds
            .iter()
            .map(|w| (w.name.as_str(), w.merged, w.triangles))
            .collect();
        // Each frame welds alone: a and c merge their two twins, b (one parted) one; c's
        // third triangle has two corners at one place once welded.
        assert_eq!(counts, vec![("a", 2, 0), ("b", 1, 0), ("c", 2, 1)]);
    }

    /// Frames of one topology are rewound by the first frame's winding, so they keep one
    /// triangle list; frames of changing topology each by their own.
    #[test]
    fn frames_are_wound_outwards_by_the_shots_winding() {
        let sphere = shapes::icosphere(2);
        let mut inward = sphere.clone();
        inward.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        let (wound, winding) = wound_frames(vec![
            frame("a", inward.clone(), 1.0),
            frame("b", inward.clone(), 2.0),
        ]);
        assert!(matches!(winding, ShotWinding::Shared(_)));
        assert_eq!(wound[0].mesh.triangles, sphere.triangles);
        assert_eq!(wound[1].mesh.triangles, sphere.triangles);
        let (wound, winding) = wound_frames(vec![
            frame("a", inward, 1.0),
            frame("b", shapes::icosphere(1), 1.0),
        ]);
        assert!(matches!(winding, ShotWinding::PerFrame(_)));
        assert_eq!(wound[0].mesh.triangles, sphere.triangles);
        assert_eq!(winding.of_frame(1).flipped_count(), 0);
    }

    /// Every frame's camera sphere under `config`.
    fn spheres_of(config: &Config, frames: &[Frame]) -> Vec<Framing> {
        let shot = shot_framing(frames);
        frames
            .iter()
            .map(|frame| camera_sphere(config, &shot, frame))
            .collect()
    }

    #[test]
    fn auto_subdivision_measures_every_frame_against_its_cameras_pixel() {
        let mut config = preset("tiny").unwrap();
        config.subdivide = Subdivide::TO_PIXELS;
        // A finer sphere of half the size beside a coarse one: against its own bounding
        // sphere its edges are half as long in pixels, so it needs one subdivision fewer; under
        // the shot's camera a quarter as long, two fewer.
        let frames = [
            frame("small", shapes::icosphere(1), 0.5),
            frame("large", shapes::icosphere(0), 1.0),
        ];
        for (framing, fewer) in [(SequenceFraming::Frame, 1), (SequenceFraming::Shot, 2)] {
            config.sequence_framing = framing;
            let counts = shot_counts(&frames, &spheres_of(&config, &frames), &config, false);
            assert!(counts[1] >= 2, "{framing:?}: {counts:?}");
            assert_eq!(counts[0] + fewer, counts[1], "{framing:?}: {counts:?}");
        }
    }

    #[test]
    fn each_frame_framed_by_its_own_sphere_or_all_by_the_shots() {
        let mut config = preset("tiny").unwrap();
        let frames = [
            frame("small", shapes::icosphere(1), 0.1),
            frame("large", shapes::icosphere(1), 1.0),
        ];
        let own = spheres_of(&config, &frames);
        assert!((own[0].radius - 0.1).abs() < 1e-3, "{}", own[0].radius);
        assert!((own[1].radius - 1.0).abs() < 1e-3, "{}", own[1].radius);
        config.sequence_framing = SequenceFraming::Shot;
        let shot = shot_framing(&frames);
        assert!(spheres_of(&config, &frames).iter().all(|s| *s == shot));
    }

    #[test]
    fn frames_of_one_topology_keep_the_first_frames_sharp_features() {
        // An icosahedron (folds of 41.8°: no creases), then the same with one vertex pulled
        // out into a spike whose edges fold by more than 60°.
        let rest = shapes::icosphere(0);
        let mut spiked = rest.clone();
        spiked.positions[0] *= 3.0;
        assert_eq!(SharpFeatures::of(&rest).crease_count(), 0);
        assert!(SharpFeatures::of(&spiked).crease_count() > 0);
        let frames = [
            frame("rest", rest.clone(), 1.0),
            frame("spiked", spiked, 1.0),
        ];
        let once = Refinement {
            times: 1,
            longest_edge: Some(0.1),
        };
        let winding = Winding::of(&rest);
        assert_eq!(
            shot_refinement(&frames, &[once; 2], &winding, true),
            Some(SharedRefinement::of(&rest, once, &winding))
        );
        assert_eq!(shot_refinement(&frames, &[once; 2], &winding, false), None);
    }

    #[test]
    fn frames_small_in_the_shots_views_are_named() {
        // Under one rig framing both, a sphere of a tenth of the other's radius is about 12 px
        // across at 128 px, the large one about 116 px; at 1024 px both are over 48 px.
        let frames = [
            frame("small", shapes::icosphere(1), 0.1),
            frame("large", shapes::icosphere(1), 1.0),
        ];
        let framing = shot_framing(&frames);
        assert_eq!(small_frames(&frames, 0..=1, &framing, 128), vec![0]);
        assert_eq!(
            small_frames(&frames, 1..=1, &framing, 128),
            Vec::<usize>::new()
        );
        assert_eq!(
            small_frames(&frames, 0..=1, &framing, 1024),
            Vec::<usize>::new()
        );
    }

    #[test]
    fn frames_of_one_topology_share_the_median_count() {
        let mut config = preset("tiny").unwrap();
        config.subdivide = Subdivide::TO_PIXELS;
        // One rig, so that the smaller sphere's edges are shorter in pixels.
        config.sequence_framing = SequenceFraming::Shot;
        let small = || frame("small", shapes::icosphere(0), 0.25);
        let large = || frame("large", shapes::icosphere(0), 1.0);
        let frames = [small(), large(), small()];
        let spheres = spheres_of(&config, &frames);
        let alone = shot_counts(&frames, &spheres, &config, false);
        assert!(alone[0] < alone[1], "{alone:?}");
        let shared = shot_counts(&frames, &spheres, &config, true);
        assert_eq!(
            shared,
            vec![alone[0]; 3],
            "two of three frames ask for fewer"
        );
        let frames = [small(), large(), large(), small()];
        let shared = shot_counts(&frames, &spheres_of(&config, &frames), &config, true);
        assert_eq!(
            shared,
            vec![alone[1]; 4],
            "the upper median of an even count"
        );
    }
}
