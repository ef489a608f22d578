//! Writing glTF 2.0: one still mesh (positions, area-weighted normals, `COLOR_0`, indices, and
//! its other attributes as custom `_NAME` ones) as `.gltf` with an embedded buffer or as
//! `.glb`, and a vertex-animated sequence as `.glb`.
//!
//! glTF animates node transforms and morph-target weights, not vertices, so a sequence of
//! frames with one topology is stored as morph targets: frame 0 is the base mesh, frame k ≥ 1
//! the target of positions and normals x_k − x_0, and the animation's `weights` channel is one-hot
//! on frame k at its time t_k with linear interpolation, so that playback blends consecutive
//! frames, x(t) = (1 − s) x_k + s x_{k+1}, at the source's own keyframe times.

use base64::Engine as _;
use glam::Vec3;
use serde_json::{Value, json};

use crate::colour::srgb_to_linear;
use crate::error::{GeomError, Result};
use crate::mesh::Mesh;
use crate::normals::vertex_normals;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
/// glTF's primitive mode for triangle lists.
const TRIANGLES: u32 = 4;

/// The binary buffer of a document, with its buffer views and accessors.
#[derive(Default)]
struct Buffers {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Buffers {
    /// Appends `data` as a new buffer view (4-byte aligned) read by `accessor`, whose index it
    /// returns.
    fn push(&mut self, data: &[u8], target: Option<u32>, mut accessor: Value) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut view = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": data.len()});
        if let Some(target) = target {
            view["target"] = target.into();
        }
        self.bin.extend_from_slice(data);
        accessor["bufferView"] = self.views.len().into();
        self.views.push(view);
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    /// Float 3-vectors, with their bounds where the spec requires them (positions).
    fn vec3s(&mut self, values: &[Vec3], bounds: bool) -> usize {
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|p| p.to_array())
            .flat_map(f32::to_le_bytes)
            .collect();
        let mut accessor = json!({"componentType": FLOAT, "count": values.len(), "type": "VEC3"});
        if bounds {
            let (lo, hi) = crate::measure::bounding_box(values).unwrap_or((Vec3::ZERO, Vec3::ZERO));
            accessor["min"] = json!(lo.to_array());
            accessor["max"] = json!(hi.to_array());
        }
        self.push(&bytes, Some(ARRAY_BUFFER), accessor)
    }

    /// Float scalars (animation inputs and outputs, custom attributes), with their bounds when `bounds`.
    fn scalars(&mut self, values: &[f32], bounds: bool) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut accessor = json!({"componentType": FLOAT, "count": values.len(), "type": "SCALAR"});
        if bounds {
            let lo = values.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            accessor["min"] = json!([lo]);
            accessor["max"] = json!([hi]);
        }
        self.push(&bytes, None, accessor)
    }

    fn indices(&mut self, triangles: &[[u32; 3]]) -> usize {
        let bytes: Vec<u8> = triangles
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect();
        let accessor = json!({"componentType": UNSIGNED_INT, "count": triangles.len() * 3,
                              "type": "SCALAR"});
        self.push(&bytes, Some(ELEMENT_ARRAY_BUFFER), accessor)
    }

    /// The triangle primitive of `mesh`: positions, normals, colours where it has them.
    fn primitive(&mut self, mesh: &Mesh) -> Value {
        let normals = vertex_normals(&mesh.positions, &mesh.triangles);
        let mut attributes = json!({
            "POSITION": self.vec3s(&mesh.positions, true),
            "NORMAL": self.vec3s(&normals, false),
        });
        if let Some(colors) = &mesh.colors {
            // COLOR_0 is linear; a mesh's colours are display values.
            let linear: Vec<Vec3> = colors.iter().map(|c| c.map(srgb_to_linear)).collect();
            attributes["COLOR_0"] = self.vec3s(&linear, false).into();
        }
        for (name, accessor) in self.custom_attributes(mesh) {
            attributes[format!("_{name}")] = accessor.into();
        }
        json!({"attributes": attributes, "indices": self.indices(&mesh.triangles),
               "mode": TRIANGLES})
    }

    /// `mesh`'s other attributes as custom ones (glTF 2.0 §3.7.2.1), the way the reader takes
    /// them back: each triple `NAME_x NAME_y NAME_z` as a VEC3 `NAME` (a direction, which a
    /// reader turns with its node) unless an attribute `NAME` exists too, every other attribute
    /// as a SCALAR; (name, accessor) pairs.
    fn custom_attributes(&mut self, mesh: &Mesh) -> Vec<(String, usize)> {
        let attributes = &mesh.attributes;
        let component = |name: &str, axis: &str| attributes.get(&format!("{name}_{axis}"));
        let mut written = Vec::new();
        for (name, values) in attributes {
            if let Some(stem) = name.strip_suffix("_x")
                && let (Some(y), Some(z)) = (component(stem, "y"), component(stem, "z"))
                && !attributes.contains_key(stem)
            {
                let vectors: Vec<Vec3> = (0..values.len())
                    .map(|i| Vec3::new(values[i], y[i], z[i]))
                    .collect();
                written.push((stem.to_string(), self.vec3s(&vectors, false)));
            } else if !is_vector_component(name, |n| attributes.contains_key(n)) {
                // A triple beside a scalar of its stem's name stays three scalars: one `_NAME`
                // each.
                written.push((name.clone(), self.scalars(values, false)));
            }
        }
        written
    }
}

/// Serialises `mesh` as glTF: binary `.glb` when `binary`, else JSON with the buffer embedded
/// as a base64 data URI (one self-contained file either way).
pub fn serialize(mesh: &Mesh, binary: bool) -> Vec<u8> {
    let mut buffers = Buffers::default();
    let primitive = buffers.primitive(mesh);
    let node = json!({"mesh": 0, "name": "stylized"});
    document(
        buffers,
        json!({"primitives": [primitive]}),
        node,
        None,
        binary,
    )
}

/// Serialises the frames of one topology, shown at `times` (seconds, increasing), as an
/// animated `.glb` of morph targets (see the module's documentation).
pub fn serialize_animation(frames: &[Mesh], times: &[f32]) -> Result<Vec<u8>> {
    let Some(first) = frames.first() else {
        return Err(GeomError::InvalidArgument(
            "an animation needs at least one frame".into(),
        ));
    };
    check_animation(frames, times)?;
    let mut buffers = Buffers::default();
    let primitive = buffers.primitive(first);
    let base_normals = vertex_normals(&first.positions, &first.triangles);
    let targets: Vec<Value> = frames[1..]
        .iter()
        .map(|frame| {
            let normals = vertex_normals(&frame.positions, &frame.triangles);
            let positions = difference(&frame.positions, &first.positions);
            json!({"POSITION": buffers.vec3s(&positions, true),
                   "NORMAL": buffers.vec3s(&difference(&normals, &base_normals), false)})
        })
        .collect();
    let count = targets.len();
    let mut primitive = primitive;
    primitive["targets"] = targets.into();
    let input = buffers.scalars(times, true);
    let output = buffers.scalars(&one_hot_weights(frames.len()), false);
    let animation = json!({
        "name": "stylized",
        "samplers": [{"input": input, "output": output, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
    });
    let mesh = json!({"primitives": [primitive], "weights": vec![0.0; count]});
    let node = json!({"mesh": 0, "name": "stylized"});
    Ok(document(buffers, mesh, node, Some(animation), true))
}

/// Frames of one topology with one finite, increasing time each.
fn check_animation(frames: &[Mesh], times: &[f32]) -> Result<()> {
    if times.len() != frames.len() {
        return Err(GeomError::InvalidArgument(format!(
            "an animation of {} frames needs as many times, got {}",
            frames.len(),
            times.len()
        )));
    }
    if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
        return Err(GeomError::InvalidArgument(
            "an animation's times must be finite and increasing".into(),
        ));
    }
    let first = &frames[0];
    if let Some(k) = frames
        .iter()
        .position(|f| f.positions.len() != first.positions.len() || f.triangles != first.triangles)
    {
        return Err(GeomError::InvalidArgument(format!(
            "frame {k} has other vertices or triangles than frame 0: morph targets need one \
             topology"
        )));
    }
    Ok(())
}

/// Whether `name` is the `_y` or `_z` of a triple `NAME_x NAME_y NAME_z` of attributes that
/// `has` names, written as one vector (where no attribute `NAME` takes that name).
fn is_vector_component(name: &str, has: impl Fn(&str) -> bool) -> bool {
    ["_y", "_z"].iter().any(|axis| {
        name.strip_suffix(axis).is_some_and(|stem| {
            !has(stem) && ["x", "y", "z"].iter().all(|a| has(&format!("{stem}_{a}")))
        })
    })
}

fn difference(a: &[Vec3], b: &[Vec3]) -> Vec<Vec3> {
    a.iter().zip(b).map(|(a, b)| *a - *b).collect()
}

/// The weights of targets 1..n at each of the n keyframes: all zero at frame 0 (the base),
/// target k alone at frame k.
fn one_hot_weights(frames: usize) -> Vec<f32> {
    let targets = frames - 1;
    let mut weights = vec![0.0; frames * targets];
    for k in 1..frames {
        weights[k * targets + (k - 1)] = 1.0;
    }
    weights
}

/// The glTF document of one node showing `mesh`, with an optional animation, as `.glb` when
/// `binary`, else as JSON with the buffer as a data URI.
fn document(
    buffers: Buffers,
    mesh: Value,
    node: Value,
    animation: Option<Value>,
    binary: bool,
) -> Vec<u8> {
    let mut buffer = json!({"byteLength": buffers.bin.len()});
    if !binary {
        let encoded = base64::engine::general_purpose::STANDARD.encode(&buffers.bin);
        buffer["uri"] = format!("data:application/octet-stream;base64,{encoded}").into();
    }
    let mut document = json!({
        "asset": {"version": "2.0", "generator": "meshstyle"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [node],
        "meshes": [mesh],
        "accessors": buffers.accessors,
        "bufferViews": buffers.views,
        "buffers": [buffer],
    });
    if let Some(animation) = animation {
        document["animations"] = json!([animation]);
    }
    let json = serde_json::to_vec(&document).expect("JSON of plain values");
    if binary {
        glb_container(json, buffers.bin)
    } else {
        json
    }
}

/// The GLB container: a 12-byte header, the JSON chunk padded with spaces and the binary chunk
/// padded with zeros, each to 4 bytes.
fn glb_container(json: Vec<u8>, bin: Vec<u8>) -> Vec<u8> {
    let pad = |mut v: Vec<u8>, fill: u8| {
        while !v.len().is_multiple_of(4) {
            v.push(fill);
        }
        v
    };
    let (json, bin) = (pad(json, b' '), pad(bin, 0));
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}
