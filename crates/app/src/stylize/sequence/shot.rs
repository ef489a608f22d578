//! A shot ready to stylize: its frames welded and wound as one when they share a topology,
//! how each is refined and framed, and what the run warns about them.

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::io::{Format, read_mesh_as_written, sequence, write_animation, write_mesh};
use meshstyle_geom::measure::median;
use meshstyle_geom::orientation::{OrientationSpec, RestFrame};
use meshstyle_geom::shepard::ShepardInterpolator;
use meshstyle_geom::transport::{semi_lagrangian, velocities, velocity_scale};
use meshstyle_geom::weld::Welding;
use meshstyle_geom::winding::Winding;

use crate::interrupt::NothingDone;
use crate::refine::{Refined, Refinement, SharedRefinement, refined_with_mask};
use crate::stylize::config::{Config, SequenceFraming};
use crate::stylize::stamp::Digest;
use crate::stylize::views::Framing;
use crate::stylize::{Options, check_not_speck, far_from_origin, refinement_for, small_in_frame};
use crate::words::{agreeing, other_frames};

use super::source::{Source, Timeline, checked_source, file_warnings, frame_mask};
use super::{Frame, output_path};

/// A sequence ready to stylize: its frames as read, how often each is subdivided, the frames
/// asked for and the cameras' sphere over all of them. Frames are refined one at a time as the
/// run reaches them ([`Loaded::refine`]), so a chunk of a long shot refines only its own.
pub(super) struct Loaded {
    pub(super) frames: Vec<Frame>,
    /// How each frame is refined (`config.subdivide`).
    pub(super) refinements: Vec<Refinement>,
    pub(super) range: RangeInclusive<usize>,
    /// The outputs' format.
    pub(super) format: Format,
    pub(super) timeline: Option<Timeline>,
    /// The bounding sphere of every input frame: the pictures' camera, and with
    /// [`SequenceFraming::Shot`] the optimisation's.
    pub(super) framing: Framing,
    /// All refined frames share one vertex numbering and triangle list.
    constant_topology: bool,
    /// The first frame's sharp features and bisection, kept in every frame when the inputs
    /// share one topology (so a fold crossing the crease angle does not change the rule, and
    /// the refined frames share one numbering); `None` when the topology changes, and then
    /// each frame refines by its own.
    shared_refinement: Option<SharedRefinement>,
    /// How many frame numbers the files skip, and the first of them
    /// ([`sequence::missing_numbers`]).
    missing_numbers: sequence::MissingNumbers,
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
    pub(super) fn open(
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
        let same_input_topology = one_topology(&frames);
        let (frames, welds) = welded_frames(frames, same_input_topology);
        let (frames, winding) = wound_frames(frames, same_input_topology);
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
            )?,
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
    pub(super) fn shot_digest(&self) -> String {
        self.frames
            .iter()
            .fold(Digest::default().count(self.frames.len()), |d, f| {
                d.mesh(&f.mesh)
            })
            .hex()
    }

    /// Frame t's rest positions for curl noise, sized by the first frame's bounding radius
    /// (the same for the whole shot); `None` without them.
    pub(super) fn rest_frame(&self, t: usize) -> Option<RestFrame<'_>> {
        let first = self.rest.first()?;
        Some(RestFrame {
            positions: self.rest.get(t)?,
            radius: RestFrame::of(first).radius,
        })
    }

    /// Frame t refined as the config asks, with its user mask.
    pub(super) fn refine(&self, options: &Options, t: usize) -> Result<Refined> {
        let frame = &self.frames[t];
        let mask = frame_mask(options, &frame.mesh, &frame.file)?;
        Ok(refined_with_mask(
            &frame.mesh,
            self.refinements[t],
            self.shared_refinement.as_ref(),
            self.winding.of_frame(t),
            mask,
        )?)
    }

    /// What frame t's cameras frame.
    pub(super) fn sphere(&self, config: &Config, t: usize) -> Framing {
        camera_sphere(config, &self.framing, &self.frames[t])
    }

    pub(super) fn output(&self, out: &Path, t: usize) -> PathBuf {
        output_path(out, &self.frames[t].name, self.format)
    }

    /// Writes frame t's `stylized` mesh (refined: its triangle t lies in the input's triangle
    /// `origins[t]`) to its output, in the input's winding; the path.
    pub(super) fn write_output(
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
    /// does not hold that frame's triangles (another mesh, or a file cut short). It is read as
    /// written ([`read_mesh_as_written`]: an STL as its soup of corners), unwelded, so that
    /// vertices the relief brought within the weld's tolerance stay two, and each vertex is
    /// found through the triangles, whose order and corners every format keeps.
    pub(super) fn read_back(&self, out: &Path, t: usize, refined: &Refined) -> Option<Mesh> {
        let read = read_mesh_as_written(&self.output(out, t)).ok()?;
        let written = self.written_triangles(t, &refined.mesh.triangles, &refined.origins);
        if read.triangles.len() != written.len() {
            return None;
        }
        let count = refined.mesh.positions.len();
        let (mut source, mut colours) =
            (vec![u32::MAX; count], vec![(glam::Vec3::ZERO, 0.0); count]);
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
            // An STL's vertex is a corner of each facet around it, each with its facet's colour.
            if let Some(read_colours) = read.colors.as_ref().filter(|_| *slot != found) {
                let (sum, corners) = &mut colours[vertex as usize];
                (*sum, *corners) = (*sum + read_colours[found as usize], *corners + 1.0);
            }
            *slot = found;
        }
        if source.contains(&u32::MAX) {
            return None;
        }
        Some(Mesh {
            positions: source.iter().map(|&s| read.positions[s as usize]).collect(),
            colors: read
                .colors
                .is_some()
                .then(|| colours.iter().map(|(sum, n)| *sum / *n).collect()),
            triangles: refined.mesh.triangles.clone(),
            ..Mesh::default()
        })
    }

    /// The seed of frame t's stochastic masks: the sequence's first frame's with `fixed_mask`
    /// and constant topology (the same vertices pinned in every frame), frame t's own
    /// otherwise.
    pub(super) fn mask_seed(&self, config: &Config, seed: u64, t: usize) -> u64 {
        if config.fixed_mask && self.constant_topology {
            seed
        } else {
            seed.wrapping_add(t as u64)
        }
    }

    /// For an animated glTF, once every frame's output exists and was made with this run's
    /// settings (`made_here(t, output)`: the last chunk of a farm run completes it), the
    /// stylized animation as one GLB with the input's timing.
    pub(super) fn write_animation(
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
        // As written, as the coherency reads them: a weld could drop a sliver from one frame.
        let frames = paths
            .iter()
            .map(|p| read_mesh_as_written(p))
            .collect::<Result<Vec<_>, _>>()?;
        let path = out.join(&timeline.name);
        write_animation(&path, &frames, &timeline.times)?;
        Ok(Some(path))
    }

    /// Where the animated GLB of an animated glTF's frames goes in `out`; `None` for files.
    pub(super) fn animation_output(&self, out: &Path) -> Option<PathBuf> {
        (self.timeline.as_ref()).map(|timeline| out.join(&timeline.name))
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
    pub(super) fn warnings(&self, config: &Config) -> Vec<String> {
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
        if self.missing_numbers.count > 0 {
            warnings.push(format!(
                "the frame files skip the number(s) {}: the frames on either side of a gap are \
                 stylized as consecutive (their motion and coherency as one frame apart)",
                self.missing_numbers.listed()
            ));
        }
        let short = self.refinements.iter().find_map(|r| r.short_of_target);
        warnings.extend(short.map(|short| short.warning()));
        warnings.extend(self.welding_warnings());
        warnings.extend(self.velocity_scale_warning());
        warnings.extend(
            self.frames_warned(|mesh| crate::stylize::unwritten_warning(mesh, self.format)),
        );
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

    /// The most triangles a frame asked for has once refined ([`most_triangles`]): what sizes
    /// the run for the GPU.
    pub(super) fn most_triangles_refined(&self) -> usize {
        most_triangles(&self.frames, &self.refinements, self.range.clone())
    }

    /// Refuses a sequence with a frame asked for that fills a speck of its views
    /// ([`check_not_speck`]).
    pub(super) fn check_not_specks(&self, size: u32) -> Result<()> {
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
        Some(format!(
            "frame {first}{}: {message}",
            other_frames(warned.count())
        ))
    }

    /// What welding did to the frames asked for: vertices merged, vertices no triangle uses
    /// and degenerate triangles dropped, each said of the first such frame and counted over
    /// the others.
    fn welding_warnings(&self) -> Vec<String> {
        let merged = |lost: usize| {
            let [lie, they, are] = agreeing(lost, ["lies", "it", "is"], ["lie", "they", "are"]);
            format!(
                "{lost} of its vertices {lie} where another does, to a millionth of the mesh's \
                 size (a vertex per face corner, as triangle soups store them): {they} {are} \
                 welded so that the surface holds together, and the output has the welded \
                 vertices"
            )
        };
        let unused = |lost: usize| {
            let [are, they, them] =
                agreeing(lost, ["is", "it is", "it"], ["are", "they are", "them"]);
            format!(
                "{lost} of its vertices {are} used by no triangle: {they} dropped, and the \
                 output does not have {them}"
            )
        };
        [
            self.frames_welded(|w| w.merged, merged),
            self.frames_welded(|w| w.unused, unused),
            self.frames_welded(|w| w.triangles, crate::stylize::dropped_triangles_warning),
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
        let others = other_frames(welded.count());
        Some(format!("{}: {}{others}", first.file, message(count(first))))
    }
}

/// The most triangles one of `frames` in `range` has after its Loop steps, each of which
/// quarters every triangle (under `auto`, the bisection of long edges adds more).
fn most_triangles(
    frames: &[Frame],
    refinements: &[Refinement],
    range: RangeInclusive<usize>,
) -> usize {
    range
        .map(|t| frames[t].mesh.triangles.len() << (2 * refinements[t].times))
        .max()
        .unwrap_or(0)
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
    file: String,
    merged: usize,
    unused: usize,
    triangles: usize,
}

/// Whether the frames share one topology (vertex count and triangles).
fn one_topology(frames: &[Frame]) -> bool {
    frames
        .windows(2)
        .all(|pair| pair[0].mesh.same_topology(&pair[1].mesh))
}

/// The frames with their coincident vertices welded ([`Welding`]): over the whole shot when
/// they share one topology (`shared`), so that they go on sharing it, and each alone otherwise;
/// and what welding did to each.
fn welded_frames(frames: Vec<Frame>, shared: bool) -> (Vec<Frame>, Vec<FrameWeld>) {
    let (names, meshes): (Vec<(String, String)>, Vec<Mesh>) = frames
        .into_iter()
        .map(|f| ((f.name, f.file), f.mesh))
        .unzip();
    let shot = shared.then(|| Welding::of_frames(&meshes));
    names
        .into_iter()
        .zip(&meshes)
        .map(|((name, file), input)| {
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
                file: file.clone(),
                merged: welding.merged_count(),
                unused: welding.unused_count(),
                triangles: input.triangles.len() - mesh.triangles.len(),
            };
            (Frame { name, file, mesh }, weld)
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

/// The frames wound consistently, closed parts outwards, and how: once for all where they
/// share one topology (`shared`).
fn wound_frames(frames: Vec<Frame>, shared: bool) -> (Vec<Frame>, ShotWinding) {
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
            ..frame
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
/// `winding`; `None` otherwise, and each frame refines by its own; [`NothingDone`] where a stop
/// is asked for meanwhile.
fn shot_refinement(
    frames: &[Frame],
    refinements: &[Refinement],
    winding: &Winding,
    same_input_topology: bool,
) -> Result<Option<SharedRefinement>, NothingDone> {
    let shared = || SharedRefinement::of(&frames[0].mesh, refinements[0], winding);
    same_input_topology.then(shared).transpose()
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
            refinement_for(&frame.mesh, sphere, config).with_context(|| frame.file.clone())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stylize::config::{Subdivide, preset};
    use meshstyle_geom::shapes;
    use meshstyle_geom::subdivision::SharpFeatures;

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
            file: format!("in/{name}"),
            mesh,
        }
    }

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
            ..crate::refine::UNREFINED
        });
        let most = most_triangles(&frames, &refinements, 0..=1);
        assert_eq!(most, frames[1].mesh.triangles.len() * 4);
        assert_eq!(most_triangles(&frames, &refinements, 0..=0), 80 * 4);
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
        let frames = vec![
            frame("a", still.clone(), 1.0),
            frame("b", parting.clone(), 1.0),
        ];
        assert!(one_topology(&frames));
        let (welded, welds) = welded_frames(frames, true);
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
        assert!(!one_topology(&frames));
        let (welded, welds) = welded_frames(frames, false);
        assert_eq!(welded[0].mesh.positions.len(), 4);
        assert_eq!(welded[1].mesh.positions.len(), 5);
        let counts: Vec<(&str, usize, usize)> = welds
            .iter()
            .map(|w| (w.file.as_str(), w.merged, w.triangles))
            .collect();
        // Each frame welds alone: a and c merge their two twins, b (one parted) one; c's
        // third triangle has two corners at one place once welded.
        assert_eq!(counts, vec![("in/a", 2, 0), ("in/b", 1, 0), ("in/c", 2, 1)]);
    }

    /// Frames of one topology are rewound by the first frame's winding, so they keep one
    /// triangle list; frames of changing topology each by their own.
    #[test]
    fn frames_are_wound_outwards_by_the_shots_winding() {
        let sphere = shapes::icosphere(2);
        let mut inward = sphere.clone();
        inward.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        let (wound, winding) = wound_frames(
            vec![
                frame("a", inward.clone(), 1.0),
                frame("b", inward.clone(), 2.0),
            ],
            true,
        );
        assert!(matches!(winding, ShotWinding::Shared(_)));
        assert_eq!(wound[0].mesh.triangles, sphere.triangles);
        assert_eq!(wound[1].mesh.triangles, sphere.triangles);
        let (wound, winding) = wound_frames(
            vec![
                frame("a", inward, 1.0),
                frame("b", shapes::icosphere(1), 1.0),
            ],
            false,
        );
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
            short_of_target: None,
        };
        let winding = Winding::of(&rest);
        assert_eq!(
            shot_refinement(&frames, &[once; 2], &winding, true).unwrap(),
            Some(SharedRefinement::of(&rest, once, &winding).unwrap())
        );
        let unshared = shot_refinement(&frames, &[once; 2], &winding, false).unwrap();
        assert_eq!(unshared, None);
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
