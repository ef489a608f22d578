//! Geomview OFF (ASCII), as CGAL and many research datasets ship meshes: a keyword line, the
//! counts `vertices faces edges`, a vertex per line (without colours, a line may hold several
//! whole vertices) and a polygon per line (`n i₁ … iₙ`, 0-based, cut into triangles by ear clipping).
//!
//! The keyword's prefixes say what follows a vertex's `x y z`: `N` a normal (ignored), then `C`
//! a colour (`r g b [a]`, integers 0–255 or floats 0–1, alpha ignored). Face colours are
//! ignored. `#` starts a comment. Binary OFF (`OFF BINARY`, any of the same keywords) is read
//! by [`binary`]. The 4-D (`4OFF`), n-D (`nOFF`) and textured (`STOFF`) variants are refused
//! with a message. Written as `OFF`, or `COFF` with float colours.

mod binary;

use std::fmt::Write as _;
use std::path::Path;

use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::mesh::Mesh;

/// Parses an OFF file, text or binary; `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let bytes = super::without_bom(bytes);
    if let Some((line, keyword, data)) = binary_part(bytes) {
        let layout = layout_of(&keyword)
            .map_err(|message| GeomError::parse(path, format!("line {line}: {message}")))?;
        return binary::parse(data, layout, path);
    }
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, raw)| (i + 1, raw.split('#').next().unwrap_or("").trim()))
        .filter(|(_, line)| !line.is_empty())
        .collect();
    let mut reader = OffReader {
        path,
        lines: &lines,
        next: 0,
    };
    let (layout, vertex_count, face_count) = reader.header()?;
    let vertices = reader.vertices(layout, vertex_count, face_count)?;
    let positions: Vec<Vec3> = vertices.iter().map(|v| v.position).collect();
    let mut triangles = Vec::with_capacity(face_count.min(lines.len()));
    for _ in 0..face_count {
        reader.face(&positions, &mut triangles)?;
    }
    reader.check_end()?;
    let mesh = Mesh {
        positions,
        triangles,
        colors: layout.colour.then(|| colours(&vertices)),
        ..Mesh::default()
    };
    mesh.validate(path)?;
    Ok(mesh)
}

/// What each vertex line carries after its position, from the keyword's prefixes.
#[derive(Clone, Copy, Debug)]
struct Layout {
    normal: bool,
    colour: bool,
}

impl Layout {
    /// The numbers a text vertex needs: its position, normal and colour (without alpha).
    fn numbers(self) -> usize {
        3 + 3 * usize::from(self.normal) + 3 * usize::from(self.colour)
    }
}

/// One vertex line: its position, and its colour as written with whether every number of it
/// was an integer.
struct VertexLine {
    position: Vec3,
    colour: Option<(Vec3, bool)>,
}

/// The vertices' colours in [0, 1]: divided by 255 when every colour in the file is written
/// in integers (Geomview's convention), as written otherwise.
fn colours(vertices: &[VertexLine]) -> Vec<Vec3> {
    let integers = vertices
        .iter()
        .all(|v| v.colour.is_some_and(|(_, int)| int));
    let range = if integers { 255.0 } else { 1.0 };
    vertices
        .iter()
        .map(|v| v.colour.map_or(Vec3::ONE, |(rgb, _)| rgb / range))
        .collect()
}

/// A cursor over the non-empty, comment-free lines of an OFF file with their line numbers.
struct OffReader<'a> {
    path: &'a Path,
    lines: &'a [(usize, &'a str)],
    next: usize,
}

impl<'a> OffReader<'a> {
    fn error(&self, line: usize, message: String) -> GeomError {
        GeomError::parse(self.path, format!("line {line}: {message}"))
    }

    /// The next line's number and its tokens; `what` names it if the file ends before it.
    fn line(&mut self, what: &str) -> Result<(usize, Vec<&'a str>)> {
        let &(number, text) = self
            .lines
            .get(self.next)
            .ok_or_else(|| GeomError::parse(self.path, format!("the file ends before {what}")))?;
        self.next += 1;
        Ok((number, text.split_ascii_whitespace().collect()))
    }

    /// More lines after the last face mean the counts are wrong and the data was misread.
    fn check_end(&self) -> Result<()> {
        match self.lines.get(self.next) {
            Some(&(line, _)) => Err(self.error(
                line,
                "more data after the last face than the counts declare".into(),
            )),
            None => Ok(()),
        }
    }

    /// The next line as numbers.
    fn numbers(&mut self, what: &str) -> Result<(usize, Vec<f64>)> {
        let (line, tokens) = self.line(what)?;
        let numbers = tokens
            .iter()
            .map(|t| {
                t.parse::<f64>()
                    .map_err(|_| self.error(line, format!("invalid number {t:?} in {what}")))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok((line, numbers))
    }

    /// The keyword's layout and the vertex and face counts (on the keyword's line or the next).
    fn header(&mut self) -> Result<(Layout, usize, usize)> {
        let (line, tokens) = self.line("the OFF keyword")?;
        let layout = self.layout(tokens[0], line)?;
        let (line, counts) = match &tokens[1..] {
            [] => self.numbers("the counts")?,
            rest => {
                let counts: std::result::Result<Vec<f64>, _> =
                    rest.iter().map(|t| t.parse::<f64>()).collect();
                let counts = counts.map_err(|_| self.error(line, "invalid counts".into()))?;
                (line, counts)
            }
        };
        let count = |c: f64| (c >= 0.0 && c.fract() == 0.0).then_some(c as usize);
        match counts[..] {
            [v, f, ..] if count(v).is_some() && count(f).is_some() => {
                Ok((layout, v as usize, f as usize))
            }
            _ => Err(self.error(line, "expected the counts `vertices faces edges`".into())),
        }
    }

    /// The layout of the keyword on `line` ([`layout_of`]).
    fn layout(&self, keyword: &str, line: usize) -> Result<Layout> {
        layout_of(keyword).map_err(|message| self.error(line, message))
    }

    /// `count` vertices, a line each. A file with fewer lines than its vertices and `faces`
    /// need packs several whole vertices on a line, as some writers do; that is read without
    /// colours only (their alpha is optional, so their count per vertex varies).
    fn vertices(&mut self, layout: Layout, count: usize, faces: usize) -> Result<Vec<VertexLine>> {
        let needed = layout.numbers();
        let packed_file = self.lines.len() - self.next < count.saturating_add(faces);
        let mut vertices = Vec::with_capacity(count.min(self.lines.len()));
        while vertices.len() < count {
            let (line, tokens) = self.line("the last vertex")?;
            let packed = packed_file
                && !layout.colour
                && tokens.len() >= 2 * needed
                && tokens.len() % needed == 0;
            let on_line = if packed { tokens.len() / needed } else { 1 };
            if vertices.len() + on_line > count {
                return Err(self.error(line, "more vertices than the counts declare".into()));
            }
            for k in 0..on_line {
                vertices.push(self.vertex(line, &tokens[k * needed..], layout)?);
            }
        }
        Ok(vertices)
    }

    /// A vertex's numbers on `line`: `x y z`, then a normal and a colour where the layout says.
    fn vertex(&self, line: usize, tokens: &[&str], layout: Layout) -> Result<VertexLine> {
        let colour_at = if layout.normal { 6 } else { 3 };
        let needed = layout.numbers();
        if tokens.len() < needed {
            return Err(self.error(
                line,
                format!(
                    "a vertex needs {needed} numbers here, found {}",
                    tokens.len()
                ),
            ));
        }
        let number = |t: &str| {
            t.parse::<f32>()
                .map_err(|_| self.error(line, format!("invalid number {t:?} in a vertex")))
        };
        let triple = |at: usize| -> Result<Vec3> {
            Ok(Vec3::new(
                number(tokens[at])?,
                number(tokens[at + 1])?,
                number(tokens[at + 2])?,
            ))
        };
        let colour = match layout.colour {
            true => {
                let integer = tokens[colour_at..colour_at + 3]
                    .iter()
                    .all(|t| t.parse::<u32>().is_ok());
                let rgb = triple(colour_at)?;
                if integer && rgb.max_element() > 255.0 {
                    return Err(self.error(
                        line,
                        format!(
                            "the colour {} {} {} is outside 0–255",
                            tokens[colour_at],
                            tokens[colour_at + 1],
                            tokens[colour_at + 2]
                        ),
                    ));
                }
                Some((rgb, integer))
            }
            false => None,
        };
        Ok(VertexLine {
            position: triple(0)?,
            colour,
        })
    }

    /// A face line `n i₁ … iₙ [colour]`, cut into `triangles` ([`crate::polygon`]).
    fn face(&mut self, positions: &[Vec3], triangles: &mut Vec<[u32; 3]>) -> Result<()> {
        let vertex_count = positions.len();
        let (line, tokens) = self.line("the last face")?;
        let corners: usize = tokens
            .first()
            .and_then(|t| t.parse().ok())
            .filter(|&n| n >= 3 && tokens.len() > n)
            .ok_or_else(|| self.error(line, "a face is `n i₁ … iₙ` with n ≥ 3 indices".into()))?;
        let indices = tokens[1..=corners]
            .iter()
            .map(|t| {
                let index: i64 = t
                    .parse()
                    .map_err(|_| self.error(line, format!("invalid vertex index {t:?}")))?;
                checked_index(index, vertex_count, triangles.len(), self.path)
            })
            .collect::<Result<Vec<u32>>>()?;
        triangles.extend(crate::polygon::triangulate(positions, &indices));
        Ok(())
    }
}

/// The line number, keyword and binary data of a binary OFF: one whose first line (after
/// comments and blank lines, in any encoding) is `KEYWORD BINARY`, the data starting after
/// its newline.
fn binary_part(bytes: &[u8]) -> Option<(usize, String, &[u8])> {
    let mut at = 0;
    for line in 1.. {
        let rest = bytes.get(at..).filter(|rest| !rest.is_empty())?;
        let end = rest
            .iter()
            .position(|&b| b == b'\n')
            .map_or(rest.len(), |e| e + 1);
        let text = String::from_utf8_lossy(&rest[..end]);
        let mut tokens = text.split('#').next()?.split_ascii_whitespace();
        at += end;
        if let Some(keyword) = tokens.next() {
            let binary = tokens.next() == Some("BINARY");
            return binary.then(|| (line, keyword.to_string(), &bytes[at..]));
        }
    }
    None
}

/// What a keyword, `[C][N]OFF` (C and N in either order), says each vertex carries.
fn layout_of(keyword: &str) -> std::result::Result<Layout, String> {
    let prefix = keyword
        .strip_suffix("OFF")
        .ok_or_else(|| format!("not an OFF file: it begins with {keyword:?}"))?;
    if !matches!(prefix, "" | "C" | "N" | "CN" | "NC") {
        return Err(format!(
            "{keyword} is not supported (OFF, COFF, NOFF and CNOFF are)"
        ));
    }
    Ok(Layout {
        normal: prefix.contains('N'),
        colour: prefix.contains('C'),
    })
}

/// A face's vertex index checked against the vertex count (`triangle`: the triangles so far,
/// for the error).
fn checked_index(index: i64, vertex_count: usize, triangle: usize, path: &Path) -> Result<u32> {
    if index < 0 || index >= vertex_count as i64 {
        return Err(GeomError::IndexOutOfRange {
            path: path.into(),
            triangle,
            index,
            count: vertex_count,
        });
    }
    Ok(index as u32)
}

/// Serialises `mesh` as OFF text (`COFF` with float colours when it has colours). Floats are
/// printed in their shortest exact form, so a write–read round trip is lossless.
pub fn serialize(mesh: &Mesh) -> Vec<u8> {
    let mut out = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 24);
    out.push_str(if mesh.colors.is_some() {
        "COFF\n"
    } else {
        "OFF\n"
    });
    out.push_str("# written by meshstyle\n");
    let _ = writeln!(out, "{} {} 0", mesh.positions.len(), mesh.triangles.len());
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(out, "{} {} {}", p.x, p.y, p.z);
        if let Some(c) = &mesh.colors {
            // `{:?}` always writes a point or an exponent, so the reader takes them as floats.
            let _ = write!(out, " {:?} {:?} {:?} 1.0", c[i].x, c[i].y, c[i].z);
        }
        out.push('\n');
    }
    for [a, b, c] in &mesh.triangles {
        let _ = writeln!(out, "3 {a} {b} {c}");
    }
    out.into_bytes()
}
