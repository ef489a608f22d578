//! Binary OFF (Geomview's `OFF BINARY`): after the keyword line, big-endian 32-bit words. The
//! counts `vertices faces edges` as integers; per vertex `x y z` as floats, then a normal
//! (three floats) where the keyword has `N` and a colour (`r g b a`, floats 0–1) where it has
//! `C`; per face the corner count n, n vertex indices and a colour count k ≤ 4 as integers,
//! then k colour words (ignored).

use std::path::Path;

use glam::Vec3;

use super::Layout;
use crate::error::{GeomError, Result};
use crate::mesh::Mesh;

/// The most colour words a face may carry (RGBA).
const MAX_FACE_COLOR_WORDS: usize = 4;

/// Parses the binary part `data` of a binary OFF of `layout`; `path` names the file in errors.
pub(super) fn parse(data: &[u8], layout: Layout, path: &Path) -> Result<Mesh> {
    let mut reader = Words { path, data, at: 0 };
    let vertex_count = reader.count("the counts")?;
    let face_count = reader.count("the counts")?;
    reader.count("the counts")?;
    let mut positions = Vec::with_capacity(vertex_count.min(data.len() / 12));
    let mut colors = Vec::new();
    for _ in 0..vertex_count {
        positions.push(reader.vec3("the vertices")?);
        if layout.normal {
            reader.vec3("the vertices")?;
        }
        if layout.colour {
            colors.push(reader.vec3("the vertices")?);
            reader.float("the vertices")?;
        }
    }
    let mut triangles = Vec::new();
    for _ in 0..face_count {
        reader.face(&positions, &mut triangles)?;
    }
    // More data than the counts declare means they are wrong; zeros may pad the file.
    if !crate::io::only_padding(&data[reader.at..], true) {
        return Err(reader.error(format!(
            "more data after the last face (at byte {}) than the counts declare",
            reader.at
        )));
    }
    let mesh = Mesh {
        positions,
        triangles,
        colors: layout.colour.then_some(colors),
        ..Mesh::default()
    };
    mesh.validate(path)?;
    Ok(mesh)
}

/// A cursor over big-endian 32-bit words.
struct Words<'a> {
    path: &'a Path,
    data: &'a [u8],
    at: usize,
}

impl Words<'_> {
    fn error(&self, message: String) -> GeomError {
        GeomError::parse(self.path, format!("binary OFF: {message}"))
    }

    fn word(&mut self, what: &str) -> Result<[u8; 4]> {
        let word = self.data.get(self.at..self.at + 4).ok_or_else(|| {
            self.error(format!("the file ends inside {what} (at byte {})", self.at))
        })?;
        self.at += 4;
        Ok(word.try_into().expect("4 bytes"))
    }

    fn float(&mut self, what: &str) -> Result<f32> {
        Ok(f32::from_be_bytes(self.word(what)?))
    }

    fn vec3(&mut self, what: &str) -> Result<Vec3> {
        Ok(Vec3::new(
            self.float(what)?,
            self.float(what)?,
            self.float(what)?,
        ))
    }

    /// A non-negative integer.
    fn count(&mut self, what: &str) -> Result<usize> {
        let n = i32::from_be_bytes(self.word(what)?);
        usize::try_from(n).map_err(|_| self.error(format!("negative number {n} in {what}")))
    }

    /// A face `n i₁ … iₙ k c₁ … c_k`, cut into `triangles` ([`crate::polygon`]).
    fn face(&mut self, positions: &[Vec3], triangles: &mut Vec<[u32; 3]>) -> Result<()> {
        let vertex_count = positions.len();
        let corners = self.count("the faces")?;
        if corners < 3 {
            return Err(self.error(format!("a face needs 3 corners or more, found {corners}")));
        }
        let indices = (0..corners)
            .map(|_| {
                let index = i32::from_be_bytes(self.word("the faces")?);
                super::checked_index(index.into(), vertex_count, triangles.len(), self.path)
            })
            .collect::<Result<Vec<u32>>>()?;
        triangles.extend(crate::polygon::triangulate(positions, &indices));
        let color_words = self.count("the faces")?;
        if color_words > MAX_FACE_COLOR_WORDS {
            return Err(self.error(format!(
                "a face's colour has at most {MAX_FACE_COLOR_WORDS} numbers, found {color_words}"
            )));
        }
        for _ in 0..color_words {
            self.word("the faces")?;
        }
        Ok(())
    }
}
