//! Where a sequence's frames come from: a pattern or glob of files, or an animated glTF's
//! keyframes; their names, format and timeline, checked before any work.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::io::{Format, Input, Sampling, read_input, read_mesh, sequence};
use meshstyle_geom::orientation::{OrientationSpec, attribute_vectors};

use crate::stylize::{MaskSource, Options, check_surface, load_mask, unkept_warning};

use super::{Frame, output_path};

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
    Ok(animation(&text, sampling)?.frames.len())
}

/// The animated glTF `spec`, sampled as `sampling` says; a still mesh is an error.
fn animation(spec: &str, sampling: Sampling) -> Result<meshstyle_geom::Sequence> {
    match read_input(spec, sampling)? {
        Input::Sequence(sequence) => Ok(sequence),
        Input::Mesh(_) => bail!("{spec}: one static mesh, not a sequence"),
    }
}

/// An animated glTF's timeline: the stylized frames go out as one animated GLB too.
pub(super) struct Timeline {
    /// `DIR/stem.glb` for an input `stem.gltf` or `stem.glb`.
    pub(super) name: String,
    /// Each frame's time in seconds.
    pub(super) times: Vec<f32>,
}

impl Timeline {
    /// Frames per second of the preview animation: the mean over the timeline.
    pub(super) fn fps(&self) -> Option<f32> {
        let (first, last) = (self.times.first()?, self.times.last()?);
        (self.times.len() > 1 && last > first)
            .then(|| (self.times.len() - 1) as f32 / (last - first))
    }
}

/// What a sequence's input is read from: its frames, named after their files (an animated
/// glTF's as `stem_0000.ext`), their format, for an animated glTF its timeline, and the
/// files read (the frames' or the one glTF's).
pub(super) struct Source {
    pub(super) frames: Vec<Frame>,
    pub(super) format: Format,
    pub(super) timeline: Option<Timeline>,
    pub(super) files: Vec<PathBuf>,
}

/// What the outputs of a sequence read from `files` will not keep: what the first file holds
/// that no output does ([`unkept_warning`]), and, where the files mix formats and `--format`
/// does not choose, that every output is written in the first one's (`format`).
pub(super) fn file_warnings(
    files: &[PathBuf],
    format: Format,
    chosen: Option<Format>,
) -> Vec<String> {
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
                    file: path.display().to_string(),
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
    let sequence = animation(&text, sampling)?;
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
            file: format!("{} (frame {t})", spec.display()),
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
pub(super) fn checked_source(options: &Options) -> Result<(Source, sequence::MissingNumbers)> {
    let spec = options.mesh.as_deref().context("a sequence needs --mesh")?;
    let source = frames_of(spec, options.sampling)?;
    let format = options.format.unwrap_or(source.format);
    check_outputs(&source, format, &options.out)?;
    for frame in &source.frames {
        let file = &frame.file;
        check_surface(&frame.mesh, file)?;
        // Each frame's mask and attribute field are read when the run reaches it: a frame
        // without them must fail now, not after the frames before it are written.
        frame_mask(options, &frame.mesh, file)?;
        if let Some(OrientationSpec::Attribute(name)) = &options.orientation {
            attribute_vectors(&frame.mesh, name)
                .with_context(|| format!("{file}: --orientation"))?;
        }
    }
    let missing_numbers = match source.timeline {
        None => sequence::missing_numbers(&source.files),
        Some(_) => sequence::MissingNumbers::default(),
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
    let name = |t: usize| frames[t].file.clone();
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
    let inputs: Vec<PathBuf> = (source.files.iter())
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

/// A frame's user mask: a vertex property (or colour channel) read from that frame, as its
/// vertices may change from frame to frame; a mask file, one weight per vertex of one mesh,
/// does not apply to a sequence.
pub(super) fn frame_mask(options: &Options, mesh: &Mesh, file: &str) -> Result<Option<Vec<f32>>> {
    match &options.mask {
        None => Ok(None),
        Some(source @ MaskSource::Field(_)) => Ok(Some(load_mask(source, mesh, file)?)),
        Some(MaskSource::File(path)) => bail!(
            "{}: a mask file holds one weight per vertex of one mesh; on a sequence give the \
             mask as a vertex property of each frame (--mask-field NAME)",
            path.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
