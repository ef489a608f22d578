//! STL, ASCII and binary: a triangle soup, three corners per facet and no shared vertices.
//!
//! The corners are welded by position ([`Welding`], to a millionth of the mesh's size), so the
//! surface reads back as one piece: STL has no other way to say that two facets meet
//! ([`parse_soup`] keeps them apart). Facet normals are ignored (the
//! winding is the corners' order). A file is binary when its length is 84 + 50 × its facet
//! count (followed by zero bytes at most), whatever its header says (binary exporters often begin the header with
//! `solid`), and ASCII otherwise when it begins with `solid`. Written as binary, with each
//! facet's unit normal.
//!
//! Colours: binary STL has two de-facto conventions for a facet colour in its 16-bit attribute
//! word, 5 bits per channel. Materialise Magics puts `COLOR=` and the part's RGBA bytes in the
//! header; a facet whose bit 15 is clear has its own colour, red in bits 0–4, green 5–9, blue
//! 10–14, and the others take the part's (white where the header ends before its bytes).
//! VisCAM and SolidView set bit 15 on a facet whose colour is valid, with red in bits 10–14 and
//! blue in bits 0–4. A file with `COLOR=` is read the first way, otherwise one with any bit 15
//! set the second (its other facets white), unless only some facets are flagged and they have
//! over 256 colours: such words are garbage, and the file has no colours. Each vertex takes
//! the mean colour of the facets around it. Colours are written the VisCAM way,
//! each facet the mean of its corners.

use std::path::Path;

use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::mesh::Mesh;
use crate::weld::Welding;

/// Bytes before a binary STL's first facet: an 80-byte header and a u32 facet count.
const BINARY_HEADER: usize = 84;
/// Bytes of one binary facet: normal and three corners as f32 triples, then a u16 attribute.
const BINARY_FACET: usize = 50;

/// Parses an STL file, ASCII or binary, its corners welded; `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let soup = parse_soup(bytes, path)?;
    let welding = Welding::of(&soup);
    let mut mesh = welding.mesh(&soup);
    mesh.colors = soup.colors.map(|colors| welding.mean(&colors));
    mesh.validate(path)?;
    Ok(mesh)
}

/// Parses an STL file as the soup it is: three vertices of its own per facet, in order, each
/// with its facet's colour.
pub fn parse_soup(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let (corners, facet_colors) = match binary_facet_count(bytes) {
        Some(count) => (binary_corners(bytes, count), binary_colors(bytes, count)),
        None if begins_with_solid(bytes) => {
            let corners = ascii_corners(bytes, path)?;
            // Binary files often begin "solid" too: one with no ASCII facet and a wrong size
            // is a damaged binary file.
            if corners.is_empty() && bytes.contains(&0) {
                return Err(not_stl(bytes, path));
            }
            (corners, None)
        }
        None => return Err(not_stl(bytes, path)),
    };
    let facets = (0..corners.len() as u32 / 3).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]);
    let mut soup = Mesh::new(corners, facets.collect());
    soup.colors = facet_colors.map(|colors| colors.iter().flat_map(|&c| [c; 3]).collect());
    soup.validate(path)?;
    Ok(soup)
}

/// Whether the file (after a byte-order mark and blanks) begins with ASCII STL's `solid`, in
/// any case.
fn begins_with_solid(bytes: &[u8]) -> bool {
    let start = super::without_bom(bytes).trim_ascii_start();
    start.len() >= 5 && start[..5].eq_ignore_ascii_case(b"solid")
}

/// The facet count of a binary STL whose length matches it: exactly, or with zero bytes after
/// the last facet.
fn binary_facet_count(bytes: &[u8]) -> Option<usize> {
    let count = u32::from_le_bytes(bytes.get(80..BINARY_HEADER)?.try_into().ok()?) as usize;
    let size = BINARY_HEADER.checked_add(BINARY_FACET.checked_mul(count)?)?;
    // Zero bytes after the last facet are padding (some tools write whole blocks).
    let padded = bytes
        .get(size..)
        .is_some_and(|rest| rest.iter().all(|&b| b == 0));
    padded.then_some(count)
}

/// The corners of a binary STL's `count` facets, three per facet.
fn binary_corners(bytes: &[u8], count: usize) -> Vec<Vec3> {
    let float = |at: usize| f32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
    (0..count)
        .flat_map(|t| {
            let corners = BINARY_HEADER + BINARY_FACET * t + 12;
            (0..3).map(move |k| {
                let at = corners + 12 * k;
                Vec3::new(float(at), float(at + 4), float(at + 8))
            })
        })
        .collect()
}

/// The part colour's tag in a Materialise Magics header, followed by its RGBA bytes.
const MAGICS_COLOR: &[u8] = b"COLOR=";
/// Bit 15 of a facet's attribute word: VisCAM's "colour valid", Magics' "the part's colour".
const COLOR_FLAG: u16 = 1 << 15;

/// Which of the two conventions a binary STL's attribute words follow (see the module's doc).
enum ColorConvention {
    /// Materialise Magics, with the header's part colour.
    Magics { part: Vec3 },
    /// VisCAM and SolidView.
    VisCam,
}

impl ColorConvention {
    /// The convention of a file with this 80-byte `header` and these facet `attributes`, if
    /// it has colours at all.
    fn of(header: &[u8], attributes: impl Iterator<Item = u16>) -> Option<Self> {
        let tag = header
            .windows(MAGICS_COLOR.len())
            .position(|w| w == MAGICS_COLOR);
        match tag.map(|at| &header[at + MAGICS_COLOR.len()..]) {
            Some([r, g, b, ..]) => Some(Self::Magics {
                part: Vec3::new((*r).into(), (*g).into(), (*b).into()) / 255.0,
            }),
            Some(_) => Some(Self::Magics { part: Vec3::ONE }),
            None => viscam_colored(attributes).then_some(Self::VisCam),
        }
    }

    /// The colour in [0, 1] of a facet whose attribute word is `word`.
    fn facet_color(&self, word: u16) -> Vec3 {
        let channel = |shift: u16| f32::from((word >> shift) & 31) / 31.0;
        let flagged = word & COLOR_FLAG != 0;
        match self {
            Self::Magics { part } if flagged => *part,
            Self::Magics { .. } => Vec3::new(channel(0), channel(5), channel(10)),
            Self::VisCam if flagged => Vec3::new(channel(10), channel(5), channel(0)),
            Self::VisCam => Vec3::ONE,
        }
    }
}

/// The most distinct colours a file whose facets are only partly flagged may use and still be
/// read as VisCAM colours.
const PARTIAL_PALETTE: usize = 256;

/// Whether attribute words are VisCAM colours: some facets flagged, and either all of them or
/// with at most [`PARTIAL_PALETTE`] distinct colours. Words an exporter left unset (memory
/// garbage) flag about half the facets, each with a colour of its own; painted parts use few.
fn viscam_colored(attributes: impl Iterator<Item = u16>) -> bool {
    let (mut flagged, mut unflagged) = (std::collections::HashSet::new(), false);
    for word in attributes {
        if word & COLOR_FLAG != 0 {
            flagged.insert(word);
        } else {
            unflagged = true;
        }
    }
    !flagged.is_empty() && (!unflagged || flagged.len() <= PARTIAL_PALETTE)
}

/// The binary STL's facet colours in [0, 1] (see the module's doc), if it has any.
fn binary_colors(bytes: &[u8], count: usize) -> Option<Vec<Vec3>> {
    let attribute = |t: usize| {
        let at = BINARY_HEADER + BINARY_FACET * (t + 1) - 2;
        u16::from_le_bytes([bytes[at], bytes[at + 1]])
    };
    let convention = ColorConvention::of(&bytes[..80], (0..count).map(attribute))?;
    Some(
        (0..count)
            .map(|t| convention.facet_color(attribute(t)))
            .collect(),
    )
}

/// A colour in [0, 1] as a VisCAM attribute word: bit 15 set, 5 bits each of red, green, blue.
fn color_attribute(color: Vec3) -> u16 {
    let [r, g, b] = color
        .to_array()
        .map(|c| (c.clamp(0.0, 1.0) * 31.0).round() as u16);
    COLOR_FLAG | (r << 10) | (g << 5) | b
}

/// The corners of an ASCII STL: every `vertex x y z`, checked to come three to a facet.
fn ascii_corners(bytes: &[u8], path: &Path) -> Result<Vec<Vec3>> {
    let text = String::from_utf8_lossy(bytes);
    let mut corners = Vec::new();
    let (mut in_facet, mut ended) = (0, false);
    for (index, line) in super::text_lines(&text).enumerate() {
        let error =
            |message: String| GeomError::parse(path, format!("line {}: {message}", index + 1));
        let mut tokens = line.split_ascii_whitespace();
        // Keywords in any case: some exporters write SOLID, FACET, VERTEX.
        match tokens.next().map(str::to_ascii_lowercase).as_deref() {
            Some("vertex") => {
                let xyz = tokens
                    .map(|t| {
                        t.parse::<f32>()
                            .map_err(|_| error(format!("invalid number {t:?}")))
                    })
                    .collect::<Result<Vec<f32>>>()?;
                if xyz.len() != 3 {
                    return Err(error(format!(
                        "a vertex needs 3 coordinates, found {}",
                        xyz.len()
                    )));
                }
                corners.push(Vec3::from_slice(&xyz));
                in_facet += 1;
            }
            Some("endfacet") if in_facet != 3 => {
                return Err(error(format!("a facet needs 3 vertices, found {in_facet}")));
            }
            Some("endfacet") => in_facet = 0,
            // A file may hold several solids; each must be closed.
            Some("solid") => ended = false,
            Some("endsolid") => ended = true,
            _ => {}
        }
    }
    if in_facet != 0 {
        return Err(GeomError::parse(path, "the file ends inside a facet"));
    }
    // A file cut between two facets reads as a smaller mesh; only endsolid says it is whole.
    if !ended && !corners.is_empty() {
        return Err(GeomError::parse(
            path,
            "the file ends without \"endsolid\": it may be cut short",
        ));
    }
    Ok(corners)
}

/// Why `bytes`, neither an exact binary STL nor ASCII, is not read.
fn not_stl(bytes: &[u8], path: &Path) -> GeomError {
    let message = match bytes.get(80..BINARY_HEADER) {
        Some(count) => {
            let count = u32::from_le_bytes(count.try_into().expect("4 bytes")) as usize;
            let size = BINARY_HEADER.saturating_add(BINARY_FACET.saturating_mul(count));
            match bytes
                .get(size..)
                .and_then(|rest| rest.iter().position(|&b| b != 0))
            {
                Some(at) => format!(
                    "not ASCII STL (no \"solid\" with facets), and as binary STL its {count} \
                     facets end at byte {size}, but {} bytes follow them that are not padding \
                     (byte {} is not zero)",
                    bytes.len() - size,
                    size + at
                ),
                None => format!(
                    "not ASCII STL (no \"solid\" with facets), and as binary STL its {count} \
                     facets need {size} bytes, but the file has {}",
                    bytes.len()
                ),
            }
        }
        None => format!("{} bytes are too few for an STL file", bytes.len()),
    };
    GeomError::parse(path, message)
}

/// Serialises `mesh` as binary STL: three corners per triangle, with its unit normal, and its
/// corners' mean colour where the mesh has colours.
pub fn serialize(mesh: &Mesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(BINARY_HEADER + BINARY_FACET * mesh.triangles.len());
    let mut header = [b' '; 80];
    let title = b"binary STL written by meshstyle";
    header[..title.len()].copy_from_slice(title);
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        for v in [normal, a, b, c] {
            v.to_array()
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
        }
        let attribute = mesh.colors.as_deref().map_or(0, |colors| {
            color_attribute(t.iter().map(|&v| colors[v as usize]).sum::<Vec3>() / 3.0)
        });
        out.extend_from_slice(&attribute.to_le_bytes());
    }
    out
}
