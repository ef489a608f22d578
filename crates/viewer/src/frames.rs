//! What `view` shows: one mesh, or a sequence (a printf pattern or glob of files, or an
//! animated glTF). A pattern is scanned again every second, so that frames a running
//! `stylize` writes appear on the timeline as soon as they exist.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use meshstyle_geom::Mesh;
use meshstyle_geom::io::gltf::Sampling;
use meshstyle_geom::io::{Input, read_input, read_mesh, sequence};

/// How often a pattern is scanned for new files.
const RESCAN: Duration = Duration::from_secs(1);

/// The frames of a mesh argument, loaded as they are first shown.
pub struct Frames {
    spec: String,
    source: Source,
    scanned: Instant,
}

enum Source {
    /// One mesh, or an animated glTF's frames.
    Loaded(Vec<Mesh>),
    /// Files of a pattern, each read when first shown.
    Files(Vec<(PathBuf, Option<Mesh>)>),
}

impl Frames {
    pub fn open(spec: &str) -> Result<Self> {
        let source = if sequence::is_pattern(spec) {
            let paths = sequence::resolve(spec)?;
            Source::Files(paths.into_iter().map(|p| (p, None)).collect())
        } else {
            match read_input(spec, Sampling::Keyframes)? {
                Input::Mesh(mesh) => Source::Loaded(vec![mesh]),
                Input::Sequence(sequence) => Source::Loaded(sequence.frames),
            }
        };
        Ok(Self {
            spec: spec.to_string(),
            source,
            scanned: Instant::now(),
        })
    }

    pub fn len(&self) -> usize {
        match &self.source {
            Source::Loaded(meshes) => meshes.len(),
            Source::Files(files) => files.len(),
        }
    }

    /// Frame `index` (clamped to the last), read from its file if need be.
    pub fn frame(&mut self, index: usize) -> Result<&Mesh> {
        let last = self.len().saturating_sub(1);
        match &mut self.source {
            Source::Loaded(meshes) => Ok(&meshes[index.min(last)]),
            Source::Files(files) => {
                let (path, mesh) = &mut files[index.min(last)];
                if mesh.is_none() {
                    *mesh = Some(read_mesh(path).with_context(|| format!("frame {index}"))?);
                }
                Ok(mesh.as_ref().expect("just read"))
            }
        }
    }

    /// Adds the pattern's files that appeared since the last scan (at most once a second).
    pub fn rescan(&mut self) {
        let Source::Files(files) = &mut self.source else {
            return;
        };
        if self.scanned.elapsed() < RESCAN {
            return;
        }
        self.scanned = Instant::now();
        if let Ok(paths) = sequence::resolve(&self.spec) {
            let mut loaded: HashMap<PathBuf, Option<Mesh>> = files.drain(..).collect();
            *files = paths
                .into_iter()
                .map(|path| {
                    let mesh = loaded.remove(&path).flatten();
                    (path, mesh)
                })
                .collect();
        }
    }
}
