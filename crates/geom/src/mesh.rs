//! Triangle meshes and animated sequences of them.

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;

use crate::error::{GeomError, Result, ordinal};

/// A triangle mesh with welded vertices and optional per-vertex data.
///
/// Vertices are welded (an OBJ's position indices, never its split corners), so that the
/// Laplacian of Sec. 3.2 sees one connected surface.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Triangles as counter-clockwise (outward-facing) vertex index triples.
    pub triangles: Vec<[u32; 3]>,
    /// Optional linear RGB colour in [0, 1] per vertex.
    pub colors: Option<Vec<Vec3>>,
    /// Optional velocity per vertex (units per frame), e.g. PLY's `vx vy vz`.
    pub velocities: Option<Vec<Vec3>>,
    /// Any other per-vertex scalar property, by name (e.g. a PLY `mask` property).
    pub attributes: BTreeMap<String, Vec<f32>>,
}

impl Mesh {
    /// Whether `other` has the same vertex count and triangles, so that vertex v of one is
    /// vertex v of the other (constant topology between frames).
    pub fn same_topology(&self, other: &Mesh) -> bool {
        self.positions.len() == other.positions.len() && self.triangles == other.triangles
    }

    /// A mesh of positions and triangles only.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            triangles,
            ..Self::default()
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// The three corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        self.triangles[t].map(|i| self.positions[i as usize])
    }

    /// Checks what every consumer relies on, naming `source` in the error: at least one
    /// triangle, indices in range, finite coordinates within ±10⁹, and
    /// per-vertex data of the right length.
    pub fn validate(&self, source: &Path) -> Result<()> {
        if self.triangles.is_empty() {
            return Err(GeomError::NoTriangles {
                path: source.to_path_buf(),
            });
        }
        let count = self.positions.len();
        for (triangle, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= count) {
                return Err(GeomError::IndexOutOfRange {
                    path: source.to_path_buf(),
                    triangle,
                    index: index.into(),
                    count,
                });
            }
        }
        self.check_coordinates(source)?;
        self.check_vertex_data(source)
    }

    /// Finite positions within ±10⁹, on a surface not so small that its areas underflow.
    fn check_coordinates(&self, source: &Path) -> Result<()> {
        check_finite(source, "position", &self.positions)?;
        if let Some(vertex) = self
            .positions
            .iter()
            .position(|p| p.abs().max_element() > MAX_COORDINATE)
        {
            return Err(GeomError::parse(
                source,
                format!(
                    "the {} vertex has a coordinate of {:e}, beyond ±{MAX_COORDINATE:e}, where \
                     products of coordinates overflow 32-bit floats: scale the mesh down",
                    ordinal(vertex + 1),
                    self.positions[vertex].abs().max_element()
                ),
            ));
        }
        // The longest side, which unlike the diagonal does not underflow as it is computed.
        let extent = crate::measure::surface_bounding_box(self)
            .map_or(0.0, |(lo, hi)| (hi - lo).max_element());
        if extent > 0.0 && extent < MIN_EXTENT {
            return Err(GeomError::parse(
                source,
                format!(
                    "the surface is only {extent:e} across, so small that the squares of its \
                     triangles' areas underflow 32-bit floats: scale the mesh up (it may be in \
                     the wrong units)"
                ),
            ));
        }
        Ok(())
    }

    /// Colours and velocities: one finite value per vertex, colours in [0, 1]; scalar
    /// attributes: one value per vertex.
    fn check_vertex_data(&self, source: &Path) -> Result<()> {
        let count = self.positions.len();
        for (what, data) in [("colour", &self.colors), ("velocity", &self.velocities)] {
            if let Some(values) = data {
                check_length(source, what, count, values.len())?;
                check_finite(source, what, values)?;
            }
        }
        if let Some(colors) = &self.colors {
            check_unit_colours(source, colors)?;
        }
        // An attribute's values are checked where one is used (a mask, an orientation
        // field): a scanner's NaN confidence need not make the mesh unreadable.
        for (name, values) in &self.attributes {
            check_length(source, name, count, values.len())?;
        }
        Ok(())
    }

    /// Looks up a named per-vertex scalar: an attribute, or a colour channel
    /// (`red`/`r`, `green`/`g`, `blue`/`b`).
    pub fn scalar_field(&self, name: &str) -> Option<Vec<f32>> {
        if let Some(values) = self.attributes.get(name) {
            return Some(values.clone());
        }
        let channel = match name {
            "red" | "r" => 0,
            "green" | "g" => 1,
            "blue" | "b" => 2,
            _ => return None,
        };
        self.colors
            .as_ref()
            .map(|c| c.iter().map(|rgb| rgb[channel]).collect())
    }
}

fn check_length(source: &Path, what: &str, expected: usize, actual: usize) -> Result<()> {
    if expected == actual {
        Ok(())
    } else {
        Err(GeomError::LengthMismatch {
            what: format!("{}: per-vertex {what}", source.display()),
            expected,
            actual,
        })
    }
}

/// The largest coordinate a mesh may have: areas and normals multiply up to four
/// coordinates, and 32-bit floats end at about 3.4e38.
const MAX_COORDINATE: f32 = 1e9;

/// The shortest longest side of its bounding box a surface may have: Spot scaled to 1.7e-8
/// tall is stylized as at its own size, and at 1.7e-10 no longer.
const MIN_EXTENT: f32 = 1e-8;

/// How far past [0, 1] a colour channel may lie (rounding in the writer) before it is an error.
const COLOUR_SLACK: f32 = 1e-3;

/// Up to this, a largest channel over 1 is ambiguous: a unit colour a writer overshot (1.01)
/// or a dark byte colour (2 of 255).
const AMBIGUOUS_BYTE_SCALE: f32 = 2.0;

/// Colours that a writer stored on a 0–255 scale (some OBJ and float PLY exporters), brought to
/// [0, 1]: when every channel lies in 0–255 and the largest exceeds 2, or exceeds 1 with every
/// channel a whole number, all are divided by 255. A fractional channel just over 1 (1.01
/// beside 0.237) is on neither scale, and [`Mesh::validate`] names it: dividing all by 255
/// turned such a mesh black.
pub fn unit_colours(colors: &mut [Vec3]) {
    let values = || colors.iter().flat_map(|c| c.to_array());
    let (lo, hi) = values().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let whole = values().all(|v| (v - v.round()).abs() <= COLOUR_SLACK);
    let bytes = lo >= 0.0
        && hi <= 255.0
        && (hi > AMBIGUOUS_BYTE_SCALE || (hi > 1.0 + COLOUR_SLACK && whole));
    if bytes {
        colors.iter_mut().for_each(|c| *c /= 255.0);
    }
}

/// Every colour channel in [0, 1] (within [`COLOUR_SLACK`]).
fn check_unit_colours(source: &Path, colors: &[Vec3]) -> Result<()> {
    let outside =
        |c: &Vec3| c.min_element() < -COLOUR_SLACK || c.max_element() > 1.0 + COLOUR_SLACK;
    match colors.iter().position(outside) {
        None => Ok(()),
        Some(vertex) => Err(GeomError::parse(
            source,
            format!(
                "the {} vertex has the colour {:?}, outside [0, 1] (and not a whole number in \
                 0–255 with the others)",
                ordinal(vertex + 1),
                colors[vertex].to_array()
            ),
        )),
    }
}

fn check_finite(source: &Path, what: &'static str, values: &[Vec3]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(vertex) => {
            let v = values[vertex];
            let value = v
                .to_array()
                .into_iter()
                .find(|c| !c.is_finite())
                .unwrap_or(v.x);
            Err(GeomError::NonFinite {
                path: source.to_path_buf(),
                vertex,
                what: what.to_string(),
                value,
            })
        }
    }
}

/// Whether all `frames` have the first's vertex count and triangles (see
/// [`Mesh::same_topology`]).
pub fn share_topology(frames: &[Mesh]) -> bool {
    frames
        .windows(2)
        .all(|pair| pair[0].same_topology(&pair[1]))
}

/// An animated mesh: one [`Mesh`] per frame, with constant or changing topology.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sequence {
    /// The frames in playback order.
    pub frames: Vec<Mesh>,
    /// Frames per second, where the source says (glTF sampling); `None` for file sequences.
    pub fps: Option<f32>,
    /// Each frame's time in seconds, where the source has a timeline (glTF); `None` for file
    /// sequences.
    pub times: Option<Vec<f32>>,
}

impl Sequence {
    /// Whether every frame has the same vertex count and triangles as the first (cloth, skinned
    /// characters) rather than changing topology (liquids).
    pub fn has_constant_topology(&self) -> bool {
        share_topology(&self.frames)
    }
}
