//! Wavefront OBJ: `v x y z [r g b]` positions with optional vertex colours and `f` polygons.
//!
//! Faces are welded by position index (`f 1/4/2 …` uses vertex 1 whatever its texture or normal
//! index), so seams in texture space never split the surface. Polygons are cut into triangles by ear clipping ([`crate::polygon`]);
//! texture coordinates, normals, groups and materials are ignored. This is a small reader of
//! our own rather than tobj, because tobj re-indexes vertices per group and material, which
//! would cut the mesh apart along every material boundary.

use std::fmt::Write as _;
use std::path::Path;
use std::str::SplitAsciiWhitespace;

use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::mesh::Mesh;

/// Parses OBJ text; `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let text = String::from_utf8_lossy(super::without_bom(bytes));
    let mut reader = ObjReader {
        path,
        positions: Vec::new(),
        colors: Vec::new(),
        triangles: Vec::new(),
        last_line: 0,
    };
    // A line whose text before any `#` comment ends in `\` goes on in the next (the format's
    // continuation; a `\` inside a comment, `# C:\models\`, is the comment's); a logical line is
    // named by the numbers of the lines it spans.
    let (mut pending, mut start) = (String::new(), 0);
    for (index, raw) in super::text_lines(&text).enumerate() {
        reader.last_line = index + 1;
        let raw = raw.split('#').next().unwrap_or("");
        if let Some(continued) = raw.trim_end().strip_suffix('\\') {
            if pending.is_empty() {
                start = index;
            }
            pending.push_str(continued);
            pending.push(' ');
        } else if pending.is_empty() {
            reader.line(raw, index + 1)?;
        } else {
            pending.push_str(raw);
            reader.line(&pending, start + 1)?;
            pending.clear();
        }
    }
    if !pending.is_empty() {
        reader.line(&pending, start + 1)?;
    }
    reader.finish()
}

/// The mesh an OBJ file builds, line by line.
struct ObjReader<'a> {
    path: &'a Path,
    positions: Vec<Vec3>,
    colors: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    /// The last line of the logical line being read (past its first where it is continued).
    last_line: usize,
}

impl ObjReader<'_> {
    /// One logical line, `number` in the file, without its comments: a vertex, a face, or
    /// something not kept.
    fn line(&mut self, line: &str, number: usize) -> Result<()> {
        let mut tokens = line.split_ascii_whitespace();
        match tokens.next() {
            Some("v") => self.vertex(tokens, number),
            Some("f") => self.face(tokens, number),
            _ => Ok(()),
        }
    }

    /// An error in the logical line from `line` (to [`ObjReader::last_line`]).
    fn error(&self, line: usize, message: String) -> GeomError {
        let lines = match self.last_line > line {
            true => format!("lines {line}–{}", self.last_line),
            false => format!("line {line}"),
        };
        GeomError::parse(self.path, format!("{lines}: {message}"))
    }

    /// `v x y z [w]`, or with a colour `v x y z r g b` (`v x y z w r g b`).
    fn vertex(&mut self, tokens: SplitAsciiWhitespace, line: usize) -> Result<()> {
        let values = tokens
            .map(|t| {
                t.parse::<f32>()
                    .map_err(|_| self.error(line, format!("invalid number {t:?} in vertex")))
            })
            .collect::<Result<Vec<f32>>>()?;
        let (xyz, rgb) = match values.len() {
            3 | 4 => (&values[..3], None),
            6 => (&values[..3], Some(&values[3..6])),
            7 => (&values[..3], Some(&values[4..7])),
            n => {
                return Err(self.error(
                    line,
                    format!("a vertex needs 3 coordinates (or 6 with a colour), found {n}"),
                ));
            }
        };
        let vertex = self.positions.len();
        if let Some(v) = xyz.iter().find(|v| !v.is_finite()) {
            return Err(GeomError::NonFinite {
                path: self.path.into(),
                vertex,
                what: "position".into(),
                value: *v,
            });
        }
        self.positions.push(Vec3::from_slice(xyz));
        match rgb {
            Some(rgb) if self.colors.len() == vertex => self.colors.push(Vec3::from_slice(rgb)),
            None if self.colors.is_empty() => {}
            _ => {
                return Err(self.error(
                    line,
                    "some vertices have a colour and others do not; give every vertex one or none"
                        .into(),
                ));
            }
        }
        Ok(())
    }

    /// `f a b c …` (1-based, negative from the end, `/vt/vn` ignored), cut into triangles.
    fn face(&mut self, tokens: SplitAsciiWhitespace, line: usize) -> Result<()> {
        let count = self.positions.len();
        let corners = tokens
            .map(|t| {
                let index: i64 = t
                    .split('/')
                    .next()
                    .and_then(|i| i.parse().ok())
                    .ok_or_else(|| self.error(line, format!("invalid face corner {t:?}")))?;
                if index == 0 {
                    return Err(self.error(line, "vertex index 0: OBJ counts from 1".into()));
                }
                let resolved = if index < 0 {
                    count as i64 + index
                } else {
                    index - 1
                };
                if resolved < 0 || resolved >= count as i64 {
                    // OBJ's indices count the `v` lines before the face, from 1 (or back from it).
                    let before = match count {
                        1 => "1 vertex comes".to_string(),
                        n => format!("{n} vertices come"),
                    };
                    return Err(self.error(
                        line,
                        format!("the face refers to vertex {index}, but {before} before it"),
                    ));
                }
                Ok(resolved as u32)
            })
            .collect::<Result<Vec<u32>>>()?;
        if corners.len() < 3 {
            return Err(self.error(
                line,
                format!("a face needs at least 3 corners, found {}", corners.len()),
            ));
        }
        self.triangles
            .extend(crate::polygon::triangulate(&self.positions, &corners));
        Ok(())
    }

    fn finish(self) -> Result<Mesh> {
        if !self.colors.is_empty() && self.colors.len() != self.positions.len() {
            return Err(GeomError::parse(
                self.path,
                "some vertices have a colour and others do not",
            ));
        }
        let mut colors = self.colors;
        crate::mesh::unit_colours(&mut colors);
        let mesh = Mesh {
            positions: self.positions,
            triangles: self.triangles,
            colors: (!colors.is_empty()).then_some(colors),
            ..Mesh::default()
        };
        mesh.validate(self.path)?;
        Ok(mesh)
    }
}

/// Serialises `mesh` as OBJ text, with `v x y z r g b` lines when it has colours.
/// Floats are printed in their shortest exact form, so a write–read round trip is lossless.
pub fn serialize(mesh: &Mesh) -> Vec<u8> {
    let mut out = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 24);
    out.push_str("# written by meshstyle\n");
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(out, "v {} {} {}", p.x, p.y, p.z);
        if let Some(c) = &mesh.colors {
            let _ = write!(out, " {} {} {}", c[i].x, c[i].y, c[i].z);
        }
        out.push('\n');
    }
    for [a, b, c] in &mesh.triangles {
        let _ = writeln!(out, "f {} {} {}", a + 1, b + 1, c + 1);
    }
    out.into_bytes()
}
