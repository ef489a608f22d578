//! Reading and writing meshes and sequences.
//!
//! [`read_mesh`] reads one file by extension (OBJ, PLY, OFF, STL, glTF/GLB). [`read_input`] also accepts
//! sequences: a printf-style pattern (`cloth_%04d.obj`), a glob (`liquid_*.ply`), or an
//! animated glTF. Writers are atomic: the file appears complete or not at all.

pub mod gltf;
mod gltf_check;
pub mod gltf_write;
pub mod obj;
pub mod off;
pub mod ply;
pub mod sequence;
pub mod stl;

use std::io::Write as _;
use std::path::{Path, PathBuf};

pub use self::gltf::Sampling;
use crate::error::{GeomError, Result};
use crate::mesh::{Mesh, Sequence};

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Format {
    Obj,
    Ply,
    /// Geomview OFF (read ASCII or binary, written ASCII).
    Off,
    /// STL (read ASCII or binary, written binary; colours per facet, 5 bits a channel).
    Stl,
    /// glTF JSON with an embedded buffer.
    Gltf,
    /// Binary glTF.
    Glb,
}

impl Format {
    /// The format a path's extension names.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Ok(Self::Obj),
            "ply" => Ok(Self::Ply),
            "off" => Ok(Self::Off),
            "stl" => Ok(Self::Stl),
            "gltf" => Ok(Self::Gltf),
            "glb" => Ok(Self::Glb),
            _ => Err(GeomError::UnsupportedFormat {
                path: path.to_path_buf(),
                ext,
            }),
        }
    }

    /// What of `mesh` this format does not write: its velocities and attributes, by name,
    /// where the format has no place for them (PLY writes everything; glTF all but the
    /// velocities, the attributes as custom `_NAME` ones).
    pub fn unwritten(self, mesh: &Mesh) -> Vec<String> {
        let velocities = mesh.velocities.as_ref().map(|_| "velocities".to_string());
        let attributes = mesh.attributes.keys().cloned();
        match self {
            Self::Ply => Vec::new(),
            Self::Gltf | Self::Glb => velocities.into_iter().collect(),
            Self::Obj | Self::Off | Self::Stl => velocities.into_iter().chain(attributes).collect(),
        }
    }

    /// The usual file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Obj => "obj",
            Self::Ply => "ply",
            Self::Off => "off",
            Self::Stl => "stl",
            Self::Gltf => "gltf",
            Self::Glb => "glb",
        }
    }
}

/// What a mesh argument, or a glTF file, resolved to.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// One static mesh.
    Mesh(Mesh),
    /// An animated sequence (several files, or an animated glTF).
    Sequence(Sequence),
}

impl Input {
    /// The mesh, or the sequence's first frame (`None` for a sequence without frames).
    pub fn into_first_frame(self) -> Option<Mesh> {
        match self {
            Input::Mesh(mesh) => Some(mesh),
            Input::Sequence(sequence) => sequence.frames.into_iter().next(),
        }
    }
}

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| GeomError::io(path, e))
}

/// Reads one mesh file; an animated glTF gives its first frame.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    first_frame(read_file(path, Sampling::Keyframes)?, path)
}

/// The mesh at `path` with every vertex as the file holds it: an STL's three corners of each
/// facet, a glTF's primitives' vertices, none welded to another (the readers weld coincident
/// ones, which would merge two vertices a stylization brought within a millionth of the
/// mesh's size and drop the triangle between them); other formats as [`read_mesh`] reads
/// them. An animated glTF gives its first keyframe.
pub fn read_mesh_as_written(path: &Path) -> Result<Mesh> {
    match Format::from_path(path)? {
        Format::Stl => stl::parse_soup(&read_bytes(path)?, path),
        Format::Gltf | Format::Glb => {
            first_frame(gltf::parse_as_written(&read_bytes(path)?, path)?, path)
        }
        Format::Obj | Format::Ply | Format::Off => read_mesh(path),
    }
}

/// `input`'s first frame ([`Input::into_first_frame`]); read from `path`, named in the error
/// where there is none.
fn first_frame(input: Input, path: impl AsRef<Path>) -> Result<Mesh> {
    input
        .into_first_frame()
        .ok_or_else(|| GeomError::parse(path.as_ref(), "the animation has no frames"))
}

/// What the file at `path` holds that no reader keeps: an OBJ's texture coordinates (`vt`) and
/// materials (`usemtl`), a glTF's texture coordinates (`TEXCOORD_n`) and its primitives'
/// materials, a PLY's per-face properties and other elements ([`ply::unkept`]).
/// The surface is welded by position and written with vertex colours, so they cannot follow
/// it; a file that cannot be read says nothing here (reading it names the problem).
pub fn unkept_data(path: &Path) -> Vec<&'static str> {
    let Ok(bytes) = std::fs::read(path) else {
        return Vec::new();
    };
    let mut found = Vec::new();
    match Format::from_path(path) {
        Ok(Format::Obj) => {
            let text = String::from_utf8_lossy(without_bom(&bytes));
            let starts = |word: &str| {
                text_lines(&text).any(|l| {
                    let l = l.trim_start();
                    l.strip_prefix(word)
                        .is_some_and(|rest| rest.starts_with([' ', '\t']))
                })
            };
            if starts("vt") {
                found.push("texture coordinates");
            }
            // A library alone (`mtllib`) assigns nothing; `usemtl` gives faces a material.
            if starts("usemtl") {
                found.push("materials");
            }
        }
        Ok(Format::Gltf | Format::Glb) => {
            let Ok(gltf) = ::gltf::Gltf::from_slice(without_bom(&bytes)) else {
                return found;
            };
            let primitives: Vec<_> = gltf.meshes().flat_map(|m| m.primitives()).collect();
            let uv = |p: &::gltf::Primitive| {
                p.attributes()
                    .any(|(s, _)| matches!(s, ::gltf::Semantic::TexCoords(_)))
            };
            if primitives.iter().any(uv) {
                found.push("texture coordinates");
            }
            // Only a material that a primitive uses: a document may list others.
            if primitives.iter().any(|p| p.material().index().is_some()) {
                found.push("materials");
            }
        }
        Ok(Format::Ply) => found = ply::unkept(&bytes, path),
        _ => {}
    }
    found
}

/// Whether `rest`, what follows a body's last element, is only padding: whitespace, or in a
/// binary body also zeros. Anything else means the header's counts are wrong.
pub(crate) fn only_padding(rest: &[u8], binary: bool) -> bool {
    rest.iter()
        .all(|&b| b.is_ascii_whitespace() || (binary && b == 0))
}

/// A text file's bytes without the UTF-8 byte-order mark some editors write first.
pub(crate) fn without_bom(bytes: &[u8]) -> &[u8] {
    bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes)
}

/// A text file's lines, ended by LF or CRLF, or by CR alone in a file that has no LF (classic
/// Mac OS line endings).
pub(crate) fn text_lines(text: &str) -> Box<dyn Iterator<Item = &str> + '_> {
    if text.contains('\n') {
        Box::new(text.lines())
    } else {
        Box::new(text.split('\r'))
    }
}

/// Reads one file: a mesh, or a sequence where the file is an animated glTF.
pub fn read_file(path: &Path, sampling: Sampling) -> Result<Input> {
    if path.is_dir() {
        return Err(GeomError::parse(
            path,
            "a folder, not a mesh file; name the frames of a sequence in it by a pattern \
             (DIR/*.obj, DIR/frame_%04d.ply)",
        ));
    }
    if let Some(message) = sequence::unknown_conversion(&path.to_string_lossy()) {
        return Err(GeomError::Sequence {
            pattern: path.display().to_string(),
            message,
        });
    }
    let format = Format::from_path(path)?;
    let bytes = read_bytes(path)?;
    Ok(match format {
        Format::Obj => Input::Mesh(obj::parse(&bytes, path)?),
        Format::Ply => Input::Mesh(ply::parse(&bytes, path)?),
        Format::Off => Input::Mesh(off::parse(&bytes, path)?),
        Format::Stl => Input::Mesh(stl::parse(&bytes, path)?),
        Format::Gltf | Format::Glb => gltf::parse(&bytes, path, sampling)?,
    })
}

/// Reads a mesh, a sequence pattern or glob, or an animated glTF.
pub fn read_input(spec: &str, sampling: Sampling) -> Result<Input> {
    if sequence::is_pattern(spec) {
        let paths = sequence::resolve(spec)?;
        let frames = paths
            .iter()
            .map(|p| read_mesh(p))
            .collect::<Result<Vec<_>>>()?;
        return Ok(Input::Sequence(Sequence {
            frames,
            fps: None,
            times: None,
        }));
    }
    read_file(Path::new(spec), sampling)
}

/// The mesh `spec` names: the file's, or the first frame of a pattern, glob or animated
/// glTF, without reading a pattern's other files.
pub fn read_first_frame(spec: &str, sampling: Sampling) -> Result<Mesh> {
    if sequence::is_pattern(spec) {
        let paths = sequence::resolve(spec)?;
        return read_mesh(&paths[0]);
    }
    first_frame(read_file(Path::new(spec), sampling)?, spec)
}

/// Writes `mesh` to `path` in `format`, atomically.
pub fn write_mesh(path: &Path, mesh: &Mesh, format: Format) -> Result<()> {
    let bytes = match format {
        Format::Obj => obj::serialize(mesh),
        Format::Ply => ply::serialize(mesh),
        Format::Off => off::serialize(mesh),
        Format::Stl => stl::serialize(mesh),
        Format::Gltf => gltf_write::serialize(mesh, false),
        Format::Glb => gltf_write::serialize(mesh, true),
    };
    write_atomically(path, &bytes)
}

/// Writes frames of one topology shown at `times` (seconds) to `path` as an animated `.glb`
/// (morph targets; see [`gltf_write`]), atomically.
pub fn write_animation(path: &Path, frames: &[Mesh], times: &[f32]) -> Result<()> {
    let bytes = gltf_write::serialize_animation(frames, times)
        .map_err(|e| GeomError::InvalidArgument(format!("{}: {e}", path.display())))?;
    write_atomically(path, &bytes)
}

/// How much of a file's name its temporary's name keeps (before `.tmp` and the process id).
const TEMPORARY_NAME_BYTES: usize = 200;

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it into place, so an
/// interrupted run never leaves a truncated file under the final name.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let directory = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().ok_or_else(|| {
        GeomError::InvalidArgument(format!("{}: not a file path", path.display()))
    })?;
    // The temporary name stays within the 255 bytes a file name may have, whatever `name`'s.
    let name = name.to_string_lossy();
    let mut kept = name.len().min(TEMPORARY_NAME_BYTES);
    while !name.is_char_boundary(kept) {
        kept -= 1;
    }
    let temporary = directory.join(format!(".{}.tmp{}", &name[..kept], std::process::id()));
    let pending = PendingTemporary::new(temporary);
    let result = (|| {
        let mut file = std::fs::File::create(&pending.path)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&pending.path, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&pending.path);
        let folder = match std::fs::metadata(&directory) {
            Err(missing) if missing.kind() == std::io::ErrorKind::NotFound => "does not exist",
            Ok(meta) if !meta.is_dir() => "is a file, not a folder",
            _ => return GeomError::io(path, e),
        };
        GeomError::InvalidArgument(format!(
            "{}: cannot write it: {} {folder}",
            path.display(),
            directory.display()
        ))
    })
}

/// The temporary files being written now, for [`remove_pending_temporaries`].
static PENDING_TEMPORARIES: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// A temporary file of [`write_atomically`], listed in [`PENDING_TEMPORARIES`] while it is
/// written and until it is renamed or removed.
struct PendingTemporary {
    path: PathBuf,
}

impl PendingTemporary {
    fn new(path: PathBuf) -> Self {
        pending_temporaries().push(path.clone());
        Self { path }
    }
}

impl Drop for PendingTemporary {
    fn drop(&mut self) {
        let mut pending = pending_temporaries();
        if let Some(i) = pending.iter().position(|p| *p == self.path) {
            pending.swap_remove(i);
        }
    }
}

/// The list, even after a thread panicked while holding it (it holds only paths).
fn pending_temporaries() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING_TEMPORARIES
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes the temporary files that writes in progress have made, for a process about to exit
/// in the middle of one (a second Ctrl-C): the final names are untouched either way.
pub fn remove_pending_temporaries() {
    for path in pending_temporaries().drain(..) {
        let _ = std::fs::remove_file(path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_temporary_is_listed_while_it_is_written_and_not_after() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("listed.tmp");
        let listed = || pending_temporaries().contains(&path);
        let pending = PendingTemporary::new(path.clone());
        assert!(listed(), "listed while written");
        drop(pending);
        assert!(!listed(), "off the list once renamed or removed");
        write_atomically(&dir.path().join("done.obj"), b"v 0 0 0\n").unwrap();
        let name = |p: &PathBuf| p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            !pending_temporaries()
                .iter()
                .any(|p| name(p).starts_with(".done.obj")),
            "a finished write leaves nothing listed"
        );
    }
}
