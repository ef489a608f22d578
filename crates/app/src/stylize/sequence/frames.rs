//! The frames of a run in order: each kept by its stamp or stylized, coupled to frame t − 1's
//! output (Eq. 5–6), written and stamped.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::measure::enclosed_volume;
use meshstyle_geom::transport::{VelocitySource, velocities};

use crate::refine::Refined;
use crate::stylize::config::Config;
use crate::stylize::optimize::{Coherency, Job, PreviousFrame, Progress};
use crate::stylize::stamp::{Digest, FrameStamp, MadeFrom, Remade, file_digest, input_digest};
use crate::stylize::{Options, Session, orientation_of};

use super::pictures::Pictures;
use super::report::{FrameRecord, SequenceSummary, StyleName, write_report};
use super::shot::Loaded;

/// What running a sequence's frames needs.
pub(super) struct FrameRun<'a> {
    pub(super) options: &'a Options,
    pub(super) session: &'a Session,
    pub(super) loaded: &'a Loaded,
    pub(super) resume: bool,
    pub(super) progress: &'a dyn Progress,
    pub(super) style_name: &'a StyleName,
    /// The settings frames depend on ([`super::resume::resume_settings`]), for their stamps.
    pub(super) settings: &'a [u8],
    pub(super) warnings: &'a [String],
    pub(super) started: Instant,
}

impl FrameRun<'_> {
    /// The frames asked for, in order, from `first` (the first of them, refined): each kept
    /// from an earlier run (`--resume`) or stylized, and added to `pictures`; their records,
    /// the backend that ran them, and the frame a stop request interrupted (not written).
    pub(super) fn frames(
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
            // A stop asked for while this frame is refined leaves it to --resume.
            let refined = match next.take() {
                Some(refined) => Ok(refined),
                None => loaded.refine(options, t),
            };
            let Some(current) = crate::interrupt::none_if_nothing_done(refined)? else {
                return Ok((records, backend, Some(t)));
            };
            let Some((record, stylized, made_on)) = self.frame(t, &current, previous.as_ref())?
            else {
                return Ok((records, backend, Some(t)));
            };
            if !record.resumed || backend.is_empty() {
                backend = made_on;
            }
            let input = &loaded.frames[t].mesh;
            let sphere = loaded.sphere(&self.session.config, t);
            pictures.add(self.session, (t, sphere), input, &stylized)?;
            records.push(record);
            self.report_so_far(&records, &backend)?;
            self.progress.frame_finished();
            previous = Some(current);
        }
        Ok((records, backend, None))
    }

    /// Frame t (`current`, refined), kept from an earlier run or stylized coupled to frame
    /// t − 1 (`previous`): its record, output and the backend that made it; `None` where a
    /// stop request came before it was written.
    fn frame(
        &self,
        t: usize,
        current: &Refined,
        previous: Option<&Refined>,
    ) -> Result<Option<(FrameRecord, Mesh, String)>> {
        let output = self.loaded.output(&self.options.out, t);
        let made_from = self.made_from(t, current);
        let why = match self.kept(t, &output, &made_from, current) {
            Ok((record, stylized, stamp)) => return Ok(Some((record, stylized, stamp.backend))),
            Err(why) => why,
        };
        if crate::interrupt::stop_here() {
            return Ok(None);
        }
        if let Some(why) = why {
            self.progress
                .note(&format!("making frame {t} again: {}", why.reason()));
        }
        let frame = FrameInput {
            t,
            refined: current,
            previous,
        };
        let made = stylize_frame(
            self.options,
            self.session,
            self.loaded,
            &frame,
            self.progress,
        )?;
        let Some((record, stylized, backend)) = made else {
            return Ok(None);
        };
        FrameStamp::of(&output, made_from, record.held_out, &backend)?.write(&output)?;
        let record = FrameRecord {
            made_again: why,
            ..record
        };
        Ok(Some((record, stylized, backend)))
    }

    /// Frame t's record and output kept from an earlier run (`--resume`), with its stamp,
    /// where its `output` was made from `made_from` and holds the `refined` frame; otherwise
    /// why it is made again (`None`: not resuming, or no output yet).
    fn kept(
        &self,
        t: usize,
        output: &Path,
        made_from: &MadeFrom,
        refined: &Refined,
    ) -> Result<(FrameRecord, Mesh, FrameStamp), Option<Remade>> {
        if !self.resume || !output.is_file() {
            return Err(None);
        }
        let stamp = FrameStamp::keeping(output, made_from)?;
        let written =
            (self.loaded.read_back(&self.options.out, t, refined)).ok_or(Remade::NotThisFrame)?;
        let input = &self.loaded.frames[t].mesh;
        let record = FrameRecord {
            resumed: true,
            held_out: stamp.held_out,
            ..FrameRecord::of(t, output, refined, input, &written)
        };
        Ok((record, written, stamp))
    }

    /// report.json for the frames done so far, written after each one, so that a run ended
    /// outright (SIGKILL, a lost machine) leaves a report that `--resume` checks its frames by.
    fn report_so_far(&self, records: &[FrameRecord], backend: &str) -> Result<()> {
        let summary = self.summary(records.to_vec(), backend.to_string(), None, None);
        write_report(self.options, self.session, self.style_name, &summary)
    }

    /// The run so far: the frames' `records`, the `backend` that made them, the frame a stop
    /// request `interrupted` and the animated GLB written.
    pub(super) fn summary(
        &self,
        records: Vec<FrameRecord>,
        backend: String,
        interrupted: Option<usize>,
        animation: Option<String>,
    ) -> SequenceSummary {
        SequenceSummary {
            frames: records,
            animation,
            warnings: self.warnings.to_vec(),
            total_frames: self.loaded.frames.len(),
            frame_range: self.loaded.range.clone(),
            interrupted,
            backend,
            wall_seconds: self.started.elapsed().as_secs_f64(),
        }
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
    /// shot's digest and the settings: a sequence's masks are its frames' vertex fields.)
    pub(super) fn made_here(&self, t: usize, output: &Path) -> bool {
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
        .with_context(|| loaded.frames[t].file.clone())?;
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
        seconds: started.elapsed().as_secs_f64(),
        level_losses: outcome
            .records
            .iter()
            .map(|r| r.evaluation_change())
            .collect(),
        held_out: outcome.held_out,
        velocities: previous.map(|_| describe(source)),
        ..FrameRecord::of(t, &path, frame.refined, input, &outcome.stylized)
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
