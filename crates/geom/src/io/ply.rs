//! Stanford PLY, ASCII and binary (either byte order).
//!
//! The `vertex` element gives positions (`x y z`), colours (`red green blue` and an `alpha`
//! attribute, integers scaled to [0, 1], floats taken as they are), velocities (`vx vy vz`)
//! and every other scalar property as a named attribute, except normals (`nx ny nz`, or PCL's
//! `normal_x normal_y normal_z`): they
//! follow from the positions, so they are dropped on reading and written afresh; the `face` element's
//! `vertex_indices` (or `vertex_index`) list gives polygons, cut into triangles by
//! [`crate::polygon::triangulate`], and a `tristrips` element's lists give triangle strips.
//! The elements may come in any order; others are read past and ignored.

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;

use crate::error::{GeomError, Result, ordinal};
use crate::mesh::Mesh;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Ascii,
    LittleEndian,
    BigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// An integer type's name and range of values; `None` for the float types.
    fn integer_range(self) -> Option<(&'static str, f64, f64)> {
        Some(match self {
            Self::I8 => ("char", i8::MIN.into(), i8::MAX.into()),
            Self::U8 => ("uchar", 0.0, u8::MAX.into()),
            Self::I16 => ("short", i16::MIN.into(), i16::MAX.into()),
            Self::U16 => ("ushort", 0.0, u16::MAX.into()),
            Self::I32 => ("int", i32::MIN.into(), i32::MAX.into()),
            Self::U32 => ("uint", 0.0, u32::MAX.into()),
            Self::F32 | Self::F64 => return None,
        })
    }

    /// The value that maps to 1.0 when this type stores colour channels whose largest value
    /// (over the colour and its alpha) is `largest`. A guess from the values, as the header
    /// does not say: a type wider than a byte holding only 0–255 holds a byte colour
    /// (exporters write `int red` for them; as 16-bit channels they would be all but black),
    /// and a 32-bit one holding up to 65535 a 16-bit colour (more is refused: as a
    /// fraction of 2³² − 1 such a colour came out black). The signed 8- and 16-bit types
    /// span their positive half: `char` 127, `short` over 255 32767 (as a fraction of 65535
    /// a `short` white was mid grey); negative channels are refused with the other colours
    /// outside [0, 1].
    fn colour_scale(self, largest: f32) -> f32 {
        match self {
            Self::U8 => 255.0,
            Self::I8 => 127.0,
            Self::U16 | Self::I16 | Self::I32 | Self::U32 if largest <= 255.0 => 255.0,
            Self::I16 => 32767.0,
            // 32-bit colours past 65535 are refused before they are scaled.
            Self::U16 | Self::I32 | Self::U32 => 65535.0,
            Self::F32 | Self::F64 => 1.0,
        }
    }
}

#[derive(Debug)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body_start: usize,
}

/// The header of a PLY file: its encoding and elements, and where the body starts.
fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let error = |m: String| GeomError::parse(path, m);
    let (end, body_start) =
        header_end(bytes).ok_or_else(|| error("not a PLY file: no end_header line".into()))?;
    let text = String::from_utf8_lossy(&bytes[..end]);
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(error(
            "not a PLY file: the first line is not \"ply\"".into(),
        ));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let tokens: Vec<&str> = line.split_ascii_whitespace().collect();
        match tokens.as_slice() {
            ["format", format, version] => encoding = Some(parse_encoding(format, version, path)?),
            ["element", name, _] if elements.iter().any(|e| e.name == *name) => {
                return Err(error(format!("element {name} is declared twice")));
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| error(format!("invalid count {count:?} for element {name}")))?,
                properties: Vec::new(),
            }),
            ["property", "list", count, item, name] => {
                let element = last_element(&mut elements, name, path)?;
                element.properties.push(Property::List {
                    name: name.to_string(),
                    count: scalar_type(count, path)?,
                    item: scalar_type(item, path)?,
                });
            }
            ["property", ty, name] => {
                let element = last_element(&mut elements, name, path)?;
                element.properties.push(Property::Scalar {
                    name: name.to_string(),
                    ty: scalar_type(ty, path)?,
                });
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            _ => return Err(error(format!("unrecognised header line {line:?}"))),
        }
    }
    Ok(Header {
        encoding: encoding.ok_or_else(|| error("the header has no format line".into()))?,
        elements,
        body_start,
    })
}

/// Where the line "end_header" starts (a comment that mentions it is not the end), and where
/// the body starts: after that line's terminator (\n or \r\n), whatever spaces precede it.
fn header_end(bytes: &[u8]) -> Option<(usize, usize)> {
    let mut line_start = 0;
    loop {
        let rest = &bytes[line_start..];
        let line_end = rest.iter().position(|&b| b == b'\n');
        let line = &rest[..line_end.unwrap_or(rest.len())];
        if line.trim_ascii() == b"end_header" {
            let indent = line.len() - line.trim_ascii_start().len();
            let body = line_end.map_or(bytes.len(), |end| line_start + end + 1);
            return Some((line_start + indent, body));
        }
        line_start += line_end? + 1;
    }
}

/// The body's encoding from the `format` line; PLY 1.0 is the only version there is (a later
/// one may lay its body out otherwise, so it is refused, not guessed at).
fn parse_encoding(format: &str, version: &str, path: &Path) -> Result<Encoding> {
    let encoding = match format {
        "ascii" => Encoding::Ascii,
        "binary_little_endian" => Encoding::LittleEndian,
        "binary_big_endian" => Encoding::BigEndian,
        other => {
            return Err(GeomError::parse(
                path,
                format!("unknown PLY format {other:?}"),
            ));
        }
    };
    match version.parse::<f64>() {
        Ok(1.0) => Ok(encoding),
        _ => Err(GeomError::parse(
            path,
            format!("PLY version {version:?}: only 1.0 is read"),
        )),
    }
}

/// The element a `property` line named `name` belongs to: the last one declared, which must
/// not have a property of that name already.
fn last_element<'e>(
    elements: &'e mut [Element],
    name: &str,
    path: &Path,
) -> Result<&'e mut Element> {
    let element = elements
        .last_mut()
        .ok_or_else(|| GeomError::parse(path, format!("property {name} before any element")))?;
    if element.properties.iter().any(|p| p.name() == name) {
        return Err(GeomError::parse(
            path,
            format!(
                "property {name} is declared twice in element {}",
                element.name
            ),
        ));
    }
    Ok(element)
}

fn scalar_type(name: &str, path: &Path) -> Result<Scalar> {
    Scalar::from_name(name)
        .ok_or_else(|| GeomError::parse(path, format!("unknown PLY type {name:?}")))
}

/// Reads scalars from a PLY body in its encoding.
struct BodyReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
    path: &'a Path,
}

impl BodyReader<'_> {
    fn truncated(&self) -> GeomError {
        GeomError::parse(
            self.path,
            "the file ends before all elements in its header were read",
        )
    }

    fn next_token(&mut self) -> Result<&str> {
        let rest = &self.bytes[self.pos..];
        let start = rest
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .ok_or_else(|| self.truncated())?;
        let len = rest[start..]
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .unwrap_or(rest.len() - start);
        self.pos += start + len;
        std::str::from_utf8(&rest[start..start + len])
            .map_err(|_| GeomError::parse(self.path, "non-ASCII text in an ASCII PLY body"))
    }

    /// A body must end where its header's counts say: more data after the last element
    /// means the counts are wrong and the data was misread. (Trailing whitespace, and zero
    /// padding after a binary body, are allowed.)
    fn check_end(&self) -> Result<()> {
        let rest = &self.bytes[self.pos..];
        if !super::only_padding(rest, self.encoding != Encoding::Ascii) {
            return Err(GeomError::parse(
                self.path,
                "the body holds more data than the header's element counts declare",
            ));
        }
        Ok(())
    }

    /// A value that nothing keeps (another element's, or a list that is not a face's): read
    /// past, so that a value its type cannot hold there does no harm.
    fn skip(&mut self, ty: Scalar) -> Result<()> {
        match self.encoding {
            Encoding::Ascii => self.ascii_number().map(drop),
            _ => self.read(ty).map(drop),
        }
    }

    /// The next ASCII token as a number.
    fn ascii_number(&mut self) -> Result<(f64, &str)> {
        let path = self.path;
        let token = self.next_token()?;
        let value = token
            .parse::<f64>()
            .map_err(|_| GeomError::parse(path, format!("invalid number {token:?}")))?;
        Ok((value, token))
    }

    fn read(&mut self, ty: Scalar) -> Result<f64> {
        if self.encoding == Encoding::Ascii {
            let path = self.path;
            let (value, token) = self.ascii_number()?;
            // A value its type cannot hold would be misread (a uchar colour of 300 made every
            // colour 0–255 and then divided them by 255 again).
            if let Some((name, low, high)) = ty.integer_range()
                && !(value.fract() == 0.0 && (low..=high).contains(&value))
            {
                return Err(GeomError::parse(
                    path,
                    format!("{token:?} is not a whole number within {name}'s {low}..={high}"),
                ));
            }
            return Ok(value);
        }
        let size = ty.size();
        let raw = self
            .bytes
            .get(self.pos..self.pos + size)
            .ok_or_else(|| self.truncated())?;
        self.pos += size;
        let mut buf = [0u8; 8];
        buf[..size].copy_from_slice(raw);
        if self.encoding == Encoding::BigEndian {
            buf[..size].reverse();
        }
        Ok(match ty {
            Scalar::I8 => buf[0] as i8 as f64,
            Scalar::U8 => buf[0] as f64,
            Scalar::I16 => i16::from_le_bytes([buf[0], buf[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([buf[0], buf[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(buf),
        })
    }

    /// Reads a list property's length, rejecting negative or fractional counts.
    fn read_count(&mut self, ty: Scalar) -> Result<usize> {
        let n = self.read(ty)?;
        if n < 0.0 || n.fract() != 0.0 || n > self.bytes.len() as f64 {
            return Err(GeomError::parse(
                self.path,
                format!("invalid list length {n}"),
            ));
        }
        Ok(n as usize)
    }
}

/// Parses a PLY file; `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let bytes = super::without_bom(bytes);
    let header = parse_header(bytes, path)?;
    let mut reader = BodyReader {
        bytes,
        pos: header.body_start,
        encoding: header.encoding,
        path,
    };
    let (mut columns, faces) = read_body(&header, &mut reader)?;
    reader.check_end()?;
    let positions = take_vec3(&mut columns, ["x", "y", "z"], None)
        .ok_or_else(|| GeomError::parse(path, "the vertex element has no x, y and z properties"))?;
    let triangles = faces.triangles(&positions);
    let colors = take_colours(&mut columns, path)?;
    let velocities = take_vec3(&mut columns, ["vx", "vy", "vz"], None);
    // The input's normals would be written back beside moved positions (viewers that shade by
    // them showed the input's shading); `serialize` writes the surface's own.
    for names in [["nx", "ny", "nz"], ["normal_x", "normal_y", "normal_z"]] {
        take_vec3(&mut columns, names, None);
    }
    let mesh = Mesh {
        positions,
        triangles,
        colors,
        velocities,
        attributes: columns
            .into_iter()
            .map(|(name, (_, values))| (name, values))
            .collect(),
    };
    mesh.validate(path)?;
    Ok(mesh)
}

/// The colour channels' names, alpha last.
const COLOUR_CHANNELS: [&str; 4] = ["red", "green", "blue", ALPHA];

/// The vertex colours (removed from `columns`) and their alpha (left there), both scaled to
/// [0, 1] by one range ([`Scalar::colour_scale`]): 16-bit channels of a dark colour (all ≤
/// 255) beside an alpha of 65535 are 16-bit, not bytes. An integer channel below 0, or a
/// 32-bit one past 65535, is on no scale the reader knows: refused, as written.
fn take_colours(columns: &mut Columns, path: &Path) -> Result<Option<Vec<Vec3>>> {
    let channels = || {
        COLOUR_CHANNELS
            .iter()
            .filter_map(|name| Some((*name, columns.get(*name)?)))
    };
    let colour_largest = channels()
        .map(|(_, (_, values))| largest(values))
        .fold(0.0, f32::max);
    let wide = channels().any(|(_, (ty, _))| matches!(ty, Scalar::I32 | Scalar::U32));
    if wide && colour_largest > 65535.0 {
        return Err(GeomError::parse(
            path,
            format!(
                "colour channels in 32-bit integers are read as 0–255 or 0–65535 values, and \
                 these reach {colour_largest}"
            ),
        ));
    }
    let integers = channels().filter(|(_, (ty, _))| ty.integer_range().is_some());
    for (name, (ty, values)) in integers {
        if let Some(vertex) = values.iter().position(|&v| v < 0.0) {
            let type_name = ty.integer_range().map_or("", |(named, _, _)| named);
            return Err(GeomError::parse(
                path,
                format!(
                    "the {} vertex, property {name} ({type_name}): the colour channel is {}, \
                     and colour channels are not negative",
                    ordinal(vertex + 1),
                    values[vertex]
                ),
            ));
        }
    }
    let mut colors = take_vec3(columns, ["red", "green", "blue"], Some(colour_largest));
    if let Some(colors) = &mut colors {
        crate::mesh::unit_colours(colors);
    }
    if let Some((ty, alpha)) = columns.get_mut(ALPHA) {
        let scale = 1.0 / ty.colour_scale(colour_largest);
        alpha.iter_mut().for_each(|a| *a *= scale);
    }
    Ok(colors)
}

/// The colours' fourth channel, with or without colours: an attribute in [0, 1] (integers
/// scaled by their type's range, as the colours are), written back as a uchar, as MeshLab
/// writes it.
const ALPHA: &str = "alpha";

/// The vertex element's scalar properties by name: their type and values.
type Columns = BTreeMap<String, (Scalar, Vec<f32>)>;

/// The polygons of a PLY body: the `face` element's vertex index lists, and the `tristrips`
/// element's strips (−1 ends a strip), each index checked against the vertex count.
#[derive(Default)]
struct Faces {
    /// Every polygon's corners, one after another.
    corners: Vec<u32>,
    /// Where each polygon's corners end in `corners`.
    ends: Vec<usize>,
    /// Triangles read off the strips, wound as the strips alternate.
    strip_triangles: Vec<[u32; 3]>,
}

impl Faces {
    /// The triangles of every polygon ([`crate::polygon::triangulate`]: a fan for a convex one,
    /// ear clipping for a concave one), then those of the strips.
    fn triangles(&self, positions: &[Vec3]) -> Vec<[u32; 3]> {
        let mut triangles = Vec::with_capacity(self.ends.len() + self.strip_triangles.len());
        let mut start = 0;
        for &end in &self.ends {
            let corners = &self.corners[start..end];
            if corners.len() == 3 {
                triangles.push([corners[0], corners[1], corners[2]]);
            } else {
                triangles.extend(crate::polygon::triangulate(positions, corners));
            }
            start = end;
        }
        triangles.extend_from_slice(&self.strip_triangles);
        triangles
    }
}

/// The triangles of one triangle strip v₀ v₁ v₂ …: (vᵢ, vᵢ₊₁, vᵢ₊₂), every second one turned
/// over so that all are wound alike; those with a repeated corner (strips are stitched
/// together with them) are left out.
fn strip_triangles(strip: &[u32], out: &mut Vec<[u32; 3]>) {
    for (i, w) in strip.windows(3).enumerate() {
        let triangle = if i % 2 == 0 {
            [w[0], w[1], w[2]]
        } else {
            [w[1], w[0], w[2]]
        };
        if triangle[0] != triangle[1] && triangle[1] != triangle[2] && triangle[0] != triangle[2] {
            out.push(triangle);
        }
    }
}

/// `error`, where it is a parse error, placed at `property` of the `element`'s entry `entry`
/// (the value errors of the readers know the value, not where it lies).
fn at_entry(error: GeomError, element: &str, entry: usize, property: &Property) -> GeomError {
    match error {
        GeomError::Parse { path, message } => GeomError::Parse {
            path,
            message: format!(
                "the {} {element}, property {}: {message}",
                ordinal(entry + 1),
                property.name()
            ),
        },
        other => other,
    }
}

/// Every element's entries in order: the vertex element's scalar properties as columns, the
/// face element's vertex index lists and the tristrips element's strips; everything else is
/// read past. The elements may come in any order.
fn read_body(header: &Header, reader: &mut BodyReader) -> Result<(Columns, Faces)> {
    // No element can have more entries than the body has bytes: cap allocations by that.
    let body_bytes = reader.bytes.len();
    let vertex_count = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .map_or(0, |e| e.count);
    let mut columns = Columns::new();
    let mut faces = Faces::default();
    for element in &header.elements {
        let is_vertex = element.name == "vertex";
        if is_vertex {
            for property in &element.properties {
                if let Property::Scalar { name, ty } = property {
                    let values = Vec::with_capacity(element.count.min(body_bytes));
                    columns.insert(name.clone(), (*ty, values));
                }
            }
        }
        for entry in 0..element.count {
            for property in &element.properties {
                let here = |e| at_entry(e, &element.name, entry, property);
                match property {
                    Property::Scalar { name, ty } => {
                        match columns.get_mut(name).filter(|_| is_vertex) {
                            Some((_, column)) => {
                                column.push(reader.read(*ty).map_err(here)? as f32)
                            }
                            None => reader.skip(*ty).map_err(here)?,
                        }
                    }
                    Property::List { name, count, item } => {
                        let n = reader.read_count(*count).map_err(here)?;
                        let indices = is_index_list(name);
                        let list = ListRead {
                            n,
                            item: *item,
                            vertex_count,
                        };
                        match element.name.as_str() {
                            "face" if indices => read_face(reader, list, &mut faces),
                            "tristrips" if indices => read_strip(reader, list, &mut faces),
                            _ => (0..n).try_for_each(|_| reader.skip(*item)),
                        }
                        .map_err(here)?
                    }
                }
            }
        }
    }
    Ok((columns, faces))
}

/// Whether a list property of a face or strip is its vertex indices.
fn is_index_list(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

/// What a PLY file holds that [`parse`] reads past: per-face texture coordinates (`texcoord`),
/// other properties of faces or strips (colours, normals, flags), list properties of the
/// vertices, and elements besides vertices, faces and strips (edges, materials). A file whose
/// header cannot be read gives none (reading it names the problem).
pub(crate) fn unkept(bytes: &[u8], path: &Path) -> Vec<&'static str> {
    let Ok(header) = parse_header(bytes, path) else {
        return Vec::new();
    };
    let mut found = Vec::new();
    let mut note = |what: &'static str| {
        if !found.contains(&what) {
            found.push(what);
        }
    };
    for element in header.elements.iter().filter(|e| e.count > 0) {
        for property in &element.properties {
            let list = matches!(property, Property::List { .. });
            match (element.name.as_str(), property.name()) {
                ("vertex", _) if list => note("per-vertex lists"),
                ("vertex", _) => {}
                ("face" | "tristrips", name) if list && is_index_list(name) => {}
                ("face", "texcoord") => note("per-face texture coordinates"),
                ("face" | "tristrips", _) => note("per-face properties"),
                _ => {}
            }
        }
        if !matches!(element.name.as_str(), "vertex" | "face" | "tristrips") {
            note("elements other than vertices and faces");
        }
    }
    found
}

/// One vertex index list to read: its length and item type, and the vertex count its indices
/// must stay below.
#[derive(Clone, Copy)]
struct ListRead {
    n: usize,
    item: Scalar,
    vertex_count: usize,
}

/// A face's vertex indices (at least 3) appended to `faces` as one polygon.
fn read_face(reader: &mut BodyReader, list: ListRead, faces: &mut Faces) -> Result<()> {
    for _ in 0..list.n {
        let v = reader.read(list.item)?;
        faces.corners.push(checked_index(reader, v, list)?);
    }
    if list.n < 3 {
        return Err(GeomError::parse(
            reader.path,
            format!("it has {} corners; a face needs at least 3", list.n),
        ));
    }
    faces.ends.push(faces.corners.len());
    Ok(())
}

/// A tristrips entry's indices, −1 ending one strip and starting the next, as triangles.
fn read_strip(reader: &mut BodyReader, list: ListRead, faces: &mut Faces) -> Result<()> {
    let mut strip = Vec::new();
    for _ in 0..list.n {
        let v = reader.read(list.item)?;
        if v == -1.0 {
            strip_triangles(&strip, &mut faces.strip_triangles);
            strip.clear();
        } else {
            strip.push(checked_index(reader, v, list)?);
        }
    }
    strip_triangles(&strip, &mut faces.strip_triangles);
    Ok(())
}

/// `v`, read from a list of vertex indices, as a vertex index: a whole number below the
/// vertex count ([`at_entry`] says whose list).
fn checked_index(reader: &BodyReader, v: f64, list: ListRead) -> Result<u32> {
    if v.fract() != 0.0 {
        return Err(GeomError::parse(
            reader.path,
            format!("it has the vertex index {v}, not a whole number"),
        ));
    }
    if v < 0.0 {
        return Err(GeomError::parse(
            reader.path,
            format!("it has the negative vertex index {v}"),
        ));
    }
    if v >= list.vertex_count as f64 {
        return Err(GeomError::parse(
            reader.path,
            format!(
                "it refers to vertex {v}, but there are only {} vertices",
                list.vertex_count
            ),
        ));
    }
    Ok(v as u32)
}

/// The largest of `values` (0 for none).
fn largest(values: &[f32]) -> f32 {
    values.iter().copied().fold(0.0, f32::max)
}

/// The three columns `names` as vectors (removed from `columns`); for a colour, scaled to
/// [0, 1] by their integer type and the largest value of the colour's channels
/// (`colour_largest`, [`Scalar::colour_scale`]); `None` unless all three are there.
fn take_vec3(
    columns: &mut Columns,
    names: [&str; 3],
    colour_largest: Option<f32>,
) -> Option<Vec<Vec3>> {
    if !names.iter().all(|n| columns.contains_key(*n)) {
        return None;
    }
    let [x, y, z] = names.map(|n| columns.remove(n).expect("checked above"));
    let scale = |ty: Scalar| colour_largest.map_or(1.0, |most| 1.0 / ty.colour_scale(most));
    let (sx, sy, sz) = (scale(x.0), scale(y.0), scale(z.0));
    Some(
        (0..x.1.len())
            .map(|i| Vec3::new(x.1[i] * sx, y.1[i] * sy, z.1[i] * sz))
            .collect(),
    )
}

/// A value in [0, 1] (clamped) as a byte.
fn unit_to_byte(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Serialises `mesh` as binary little-endian PLY: float positions and area-weighted unit
/// normals, uchar colours (and alpha), float velocities and every other attribute as a float
/// property, then `uchar int vertex_indices` faces.
pub fn serialize(mesh: &Mesh) -> Vec<u8> {
    let mut header =
        String::from("ply\nformat binary_little_endian 1.0\ncomment written by meshstyle\n");
    header += &format!("element vertex {}\n", mesh.positions.len());
    header += "property float x\nproperty float y\nproperty float z\n";
    header += "property float nx\nproperty float ny\nproperty float nz\n";
    let normals = crate::normals::vertex_normals(&mesh.positions, &mesh.triangles);
    let alpha = mesh.attributes.get(ALPHA);
    if mesh.colors.is_some() {
        header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    }
    if alpha.is_some() {
        header += "property uchar alpha\n";
    }
    if mesh.velocities.is_some() {
        header += "property float vx\nproperty float vy\nproperty float vz\n";
    }
    let floats: Vec<_> = mesh
        .attributes
        .iter()
        .filter(|(name, _)| name.as_str() != ALPHA)
        .collect();
    for (name, _) in &floats {
        header += &format!("property float {name}\n");
    }
    header += &format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.triangles.len()
    );
    let mut out = header.into_bytes();
    let push_vec3 = |out: &mut Vec<u8>, v: Vec3| {
        for c in v.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    };
    for i in 0..mesh.positions.len() {
        push_vec3(&mut out, mesh.positions[i]);
        push_vec3(&mut out, normals[i]);
        if let Some(colors) = &mesh.colors {
            out.extend(colors[i].to_array().map(unit_to_byte));
        }
        if let Some(alpha) = alpha {
            out.push(unit_to_byte(alpha[i]));
        }
        if let Some(velocities) = &mesh.velocities {
            push_vec3(&mut out, velocities[i]);
        }
        for (_, values) in &floats {
            out.extend_from_slice(&values[i].to_le_bytes());
        }
    }
    for tri in &mesh.triangles {
        out.push(3);
        for &v in tri {
            out.extend_from_slice(&(v as i32).to_le_bytes());
        }
    }
    out
}
