//! glTF 2.0 (`.gltf` with external or embedded buffers, and `.glb`).
//!
//! Reading takes every triangle primitive (lists, strips and fans) of the default scene with
//! node transforms applied. Morph-target (`weights`) and skinned (joint TRS) animations are
//! sampled into a [`Sequence`]: at the union of all keyframe times, or at a fixed frame rate.
//! glTF splits vertices at UV and normal seams; vertices whose positions agree bit for bit in
//! every frame are welded back together, so the surface is one piece for the Laplacian.
//!
//! Writing is in [`super::gltf_write`].

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use glam::{Mat4, Quat, Vec3, Vec4};
use gltf::animation::util::ReadOutputs;
use gltf::animation::{Interpolation, Property};

use super::Input;
use crate::colour::linear_to_srgb;
use crate::error::{GeomError, Result, ordinal};
use crate::mesh::{Mesh, Sequence};
use crate::weld::Welding;

/// When to sample a glTF animation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Sampling {
    /// At every keyframe time of any channel.
    #[default]
    Keyframes,
    /// At t₀, t₀ + 1/fps, t₀ + 2/fps, … from the first keyframe t₀ (0 in most files; before
    /// it every channel holds its first value) up to the animation's end.
    FrameRate(f32),
}

/// The animatable state of one node.
#[derive(Clone, Debug)]
struct NodeState {
    translation: Vec3,
    rotation: Quat,
    scale: Vec3,
    weights: Vec<f32>,
}

impl NodeState {
    fn local_matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// One animation channel's keyframes, decoded.
struct Channel {
    node: usize,
    property: Property,
    interpolation: Interpolation,
    times: Vec<f32>,
    /// Output values, `width` floats per key (×3 for cubic splines: in-tangent, value, out-tangent).
    values: Vec<f32>,
    width: usize,
}

impl Channel {
    /// The channel's value at time `t`, clamped to its first and last keys.
    fn sample(&self, t: f32) -> Vec<f32> {
        let w = self.width;
        let cubic = self.interpolation == Interpolation::CubicSpline;
        let stride = if cubic { 3 * w } else { w };
        let value_at = |k: usize| {
            let start = k * stride + if cubic { w } else { 0 };
            self.values[start..start + w].to_vec()
        };
        let last = self.times.len() - 1;
        if t <= self.times[0] {
            return value_at(0);
        }
        if t >= self.times[last] {
            return value_at(last);
        }
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let s = if dt > 0.0 { (t - t0) / dt } else { 0.0 };
        match self.interpolation {
            Interpolation::Step => value_at(k),
            Interpolation::Linear => {
                let (a, b) = (value_at(k), value_at(k + 1));
                if self.property == Property::Rotation {
                    let qa = Quat::from_slice(&a);
                    let qb = Quat::from_slice(&b);
                    qa.slerp(qb, s).to_array().to_vec()
                } else {
                    a.iter().zip(&b).map(|(a, b)| a + (b - a) * s).collect()
                }
            }
            Interpolation::CubicSpline => {
                // Hermite spline with tangents scaled by the key interval (glTF 2.0 spec, App. C).
                let v0 = &self.values[k * stride + w..k * stride + 2 * w];
                let b0 = &self.values[k * stride + 2 * w..k * stride + 3 * w];
                let a1 = &self.values[(k + 1) * stride..(k + 1) * stride + w];
                let v1 = &self.values[(k + 1) * stride + w..(k + 1) * stride + 2 * w];
                let (s2, s3) = (s * s, s * s * s);
                let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
                let h10 = s3 - 2.0 * s2 + s;
                let h01 = -2.0 * s3 + 3.0 * s2;
                let h11 = s3 - s2;
                let mut out: Vec<f32> = (0..w)
                    .map(|i| h00 * v0[i] + h10 * dt * b0[i] + h01 * v1[i] + h11 * dt * a1[i])
                    .collect();
                if self.property == Property::Rotation {
                    let q = Quat::from_slice(&out).normalize();
                    out = q.to_array().to_vec();
                }
                out
            }
        }
    }
}

/// Per-vertex joint indices and weights (`JOINTS_0`, `WEIGHTS_0`).
type SkinWeights = (Vec<[u16; 4]>, Vec<[f32; 4]>);

/// Geometry of one primitive, in its mesh's local space.
struct Primitive {
    node: usize,
    positions: Vec<Vec3>,
    targets: Vec<Vec<Vec3>>,
    colors: Option<Vec<Vec3>>,
    skin: Option<SkinWeights>,
    triangles: Vec<[u32; 3]>,
    /// Custom float attributes (`_NAME`): scalars, and 3-vectors (directions, turned by
    /// the node's transform).
    scalars: BTreeMap<String, Vec<f32>>,
    vectors: BTreeMap<String, Vec<Vec3>>,
}

/// A primitive's custom float attributes `_NAME` (glTF 2.0 §3.7.2.1), by their names without
/// the underscore: SCALAR ones as scalars, VEC3 ones as vectors; other types are skipped.
fn custom_attributes<'a, 's, F>(
    primitive: &gltf::Primitive<'a>,
    get: F,
) -> (BTreeMap<String, Vec<f32>>, BTreeMap<String, Vec<Vec3>>)
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    use gltf::accessor::{DataType, Dimensions, Iter};
    let (mut scalars, mut vectors) = (BTreeMap::new(), BTreeMap::new());
    for (semantic, accessor) in primitive.attributes() {
        let gltf::Semantic::Extras(name) = semantic else {
            continue;
        };
        if accessor.data_type() != DataType::F32 || accessor.normalized() {
            continue;
        }
        match accessor.dimensions() {
            Dimensions::Scalar => {
                if let Some(values) = Iter::<f32>::new(accessor, get.clone()) {
                    scalars.insert(name, values.collect());
                }
            }
            Dimensions::Vec3 => {
                if let Some(values) = Iter::<[f32; 3]>::new(accessor, get.clone()) {
                    vectors.insert(name, values.map(Vec3::from).collect());
                }
            }
            _ => {}
        }
    }
    (scalars, vectors)
}

/// Each node's parent. glTF's node hierarchy is a set of disjoint trees: a node with two
/// parents, or a cycle (which would make every walk of the scene endless), is an error.
fn node_parents(document: &gltf::Document) -> std::result::Result<Vec<Option<usize>>, String> {
    let count = document.nodes().len();
    let mut parent = vec![None; count];
    for node in document.nodes() {
        for child in node.children() {
            if parent[child.index()].replace(node.index()).is_some() {
                return Err(format!("node {} has more than one parent", child.index()));
            }
        }
    }
    for start in 0..count {
        let (mut at, mut steps) = (start, 0);
        while let Some(p) = parent[at] {
            steps += 1;
            if steps > count {
                return Err(format!(
                    "the node hierarchy has a cycle through node {start}"
                ));
            }
            at = p;
        }
    }
    Ok(parent)
}

/// Reads a `.gltf` or `.glb` file's bytes, the primitives' vertices welded by position over
/// every frame; `path` names it in errors and locates external buffers.
pub fn parse(bytes: &[u8], path: &Path, sampling: Sampling) -> Result<Input> {
    guarded(bytes, path, sampling, true)
}

/// [`parse`] at the keyframes, each vertex as the file holds it (none welded to another).
pub fn parse_as_written(bytes: &[u8], path: &Path) -> Result<Input> {
    guarded(bytes, path, Sampling::Keyframes, false)
}

/// [`parse_unguarded`], with a panic inside the gltf crate as an error: it validates the
/// document, but a reader deep inside it may still assert on inconsistent accessors.
fn guarded(bytes: &[u8], path: &Path, sampling: Sampling, weld: bool) -> Result<Input> {
    std::panic::catch_unwind(|| parse_unguarded(bytes, path, sampling, weld)).unwrap_or_else(|_| {
        Err(GeomError::parse(
            path,
            "malformed glTF (inconsistent accessors or buffers)",
        ))
    })
}

/// The posed `frames`, their vertices welded by position over all of them where `weld`, each
/// checked (`path` names the file).
fn welded(mut frames: Vec<Mesh>, weld: bool, path: &Path) -> Result<Vec<Mesh>> {
    let welding = weld.then(|| Welding::of_frames(&frames));
    for frame in &mut frames {
        // In place: a long animation of a large mesh is held once, not twice.
        if let Some(welding) = &welding {
            *frame = welding.mesh(frame);
        }
        frame.validate(path)?;
    }
    Ok(frames)
}

/// The gltf crate's error as a sentence: its validation errors start with "invalid glTF"
/// themselves and end with a stray ';'.
fn invalid(e: &gltf::Error) -> String {
    let text = e.to_string();
    let text = text.trim_end().trim_end_matches(';');
    if text.starts_with("invalid glTF") {
        text.to_string()
    } else {
        format!("invalid glTF: {text}")
    }
}

/// The buffers of `gltf` (read from `path`): its binary chunk and the files beside it, a
/// missing one named.
fn load_buffers(gltf: &gltf::Gltf, path: &Path) -> Result<Vec<gltf::buffer::Data>> {
    gltf::import_buffers(&gltf.document, path.parent(), gltf.blob.clone()).map_err(|e| {
        let message = match missing_buffer(&gltf.document, path) {
            Some(file) => format!("its buffer {} does not exist", file.display()),
            None => format!("cannot load buffers: {e}"),
        };
        GeomError::parse(path, message)
    })
}

/// The first external buffer of `document` (beside `path`) whose file is not there.
fn missing_buffer(document: &gltf::Document, path: &Path) -> Option<std::path::PathBuf> {
    let folder = path.parent().unwrap_or(Path::new(""));
    document.buffers().find_map(|buffer| match buffer.source() {
        gltf::buffer::Source::Uri(uri) if !uri.starts_with("data:") => {
            let file = folder.join(percent_decoded(uri));
            (!file.exists()).then_some(file)
        }
        _ => None,
    })
}

/// `uri` with its %XX escapes decoded (a relative URI's file name, e.g. `my%20mesh.bin`).
fn percent_decoded(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(byte)) => {
                out.push(byte);
                i += 3;
            }
            (byte, _) => {
                out.push(byte);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn parse_unguarded(bytes: &[u8], path: &Path, sampling: Sampling, weld: bool) -> Result<Input> {
    let error = |m: String| GeomError::parse(path, m);
    let gltf = gltf::Gltf::from_slice(super::without_bom(bytes)).map_err(|e| error(invalid(&e)))?;
    let buffers = load_buffers(&gltf, path)?;
    let document = &gltf.document;
    // The hierarchy is checked first: the scene's nodes are collected by walking it.
    let parent = node_parents(document).map_err(error)?;
    let nodes = scene_nodes(document).map_err(error)?;
    super::gltf_check::check_document(document, &nodes, |b| {
        buffers.get(b).map_or(0, |d| d.0.len())
    })
    .map_err(error)?;
    let get = |buffer: gltf::Buffer| buffers.get(buffer.index()).map(|d| d.0.as_slice());
    let (primitives, skins) = read_meshes(nodes, get, path)?;
    if primitives.iter().all(|p| p.triangles.is_empty()) {
        return Err(GeomError::NoTriangles { path: path.into() });
    }
    let channels = read_channels(document, get, path)?;
    let times = sample_times(&channels, sampling).map_err(error)?;
    check_posed_size(&primitives, times.len()).map_err(error)?;
    let base = base_states(document);
    if channels.is_empty() {
        check_still_transforms(&primitives, &base, &parent).map_err(error)?;
    }
    let frames = times
        .iter()
        .map(|&t| {
            pose(
                &primitives,
                &posed_states(&base, &channels, t),
                &parent,
                &skins,
                path,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let frames = welded(frames, weld, path)?;
    if channels.is_empty() {
        return Ok(Input::Mesh(frames.into_iter().next().expect("one frame")));
    }
    let fps = match sampling {
        Sampling::FrameRate(fps) => Some(fps),
        Sampling::Keyframes => None,
    };
    Ok(Input::Sequence(Sequence {
        frames,
        fps,
        times: Some(times),
    }))
}

/// The primitives of `nodes`' meshes, and the skins of the skinned ones by node index.
fn read_meshes<'s, F>(
    nodes: Vec<gltf::Node>,
    get: F,
    path: &Path,
) -> Result<(Vec<Primitive>, Skins)>
where
    F: Copy + for<'b> Fn(gltf::Buffer<'b>) -> Option<&'s [u8]>,
{
    let mut primitives = Vec::new();
    let mut skins: Skins = HashMap::new();
    for node in nodes {
        let Some(mesh) = node.mesh() else { continue };
        if let Some(skin) = read_skin(&node, get, path)? {
            skins.insert(node.index(), skin);
        }
        for primitive in mesh.primitives() {
            primitives.extend(read_primitive(&primitive, &node, get, path)?);
        }
    }
    Ok((primitives, skins))
}

/// A skinned node's joints and their inverse bind matrices.
type Skins = HashMap<usize, (Vec<usize>, Vec<Mat4>)>;

/// Every node's own transform and morph weights (the node's, else its mesh's), unanimated.
fn base_states(document: &gltf::Document) -> Vec<NodeState> {
    document
        .nodes()
        .map(|node| {
            let (t, r, s) = node.transform().decomposed();
            let weights = node
                .weights()
                .or_else(|| node.mesh().and_then(|m| m.weights()))
                .map(<[f32]>::to_vec)
                .unwrap_or_default();
            NodeState {
                translation: Vec3::from(t),
                // Checked non-zero (`gltf_check::check_rotation`); exporters round off unit.
                rotation: Quat::from_array(r).normalize(),
                scale: Vec3::from(s),
                weights,
            }
        })
        .collect()
}

/// The nodes' states at time t: `base` with every animation channel sampled there.
fn posed_states(base: &[NodeState], channels: &[Channel], t: f32) -> Vec<NodeState> {
    let mut state = base.to_vec();
    for channel in channels {
        let value = channel.sample(t);
        let node = &mut state[channel.node];
        match channel.property {
            Property::Translation => node.translation = Vec3::from_slice(&value),
            Property::Rotation => node.rotation = Quat::from_slice(&value).normalize(),
            Property::Scale => node.scale = Vec3::from_slice(&value),
            Property::MorphTargetWeights => node.weights = value,
        }
    }
    state
}

/// The nodes of the default scene (else the first), each once, in index order.
fn scene_nodes(document: &gltf::Document) -> std::result::Result<Vec<gltf::Node<'_>>, String> {
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| "the file has no scene".to_string())?;
    let mut in_scene = Vec::new();
    let mut stack: Vec<gltf::Node> = scene.nodes().collect();
    while let Some(node) = stack.pop() {
        in_scene.push(node.index());
        stack.extend(node.children());
    }
    in_scene.sort_unstable();
    in_scene.dedup();
    let nodes: Vec<gltf::Node> = document.nodes().collect();
    Ok(in_scene.into_iter().map(|i| nodes[i].clone()).collect())
}

/// A node's skin: its joints' node indices and their inverse bind matrices (identity where
/// the file gives none).
fn read_skin<'s, F>(
    node: &gltf::Node,
    get: F,
    path: &Path,
) -> Result<Option<(Vec<usize>, Vec<Mat4>)>>
where
    F: Clone + for<'b> Fn(gltf::Buffer<'b>) -> Option<&'s [u8]>,
{
    let Some(skin) = node.skin() else {
        return Ok(None);
    };
    let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
    let inverse_bind: Vec<Mat4> = match skin.reader(get).read_inverse_bind_matrices() {
        Some(m) => m.map(|c| Mat4::from_cols_array_2d(&c)).collect(),
        None => vec![Mat4::IDENTITY; joints.len()],
    };
    if inverse_bind.len() < joints.len() {
        return Err(GeomError::parse(
            path,
            format!(
                "skin {} has fewer inverse bind matrices than joints",
                skin.index()
            ),
        ));
    }
    Ok(Some((joints, inverse_bind)))
}

/// A primitive's `COLOR_0` as display values: glTF's colours are linear.
fn display_colours(colours: gltf::mesh::util::ReadColors) -> Vec<Vec3> {
    (colours.into_rgb_f32())
        .map(|rgb| Vec3::from(rgb.map(linear_to_srgb)))
        .collect()
}

/// One primitive of `node`'s mesh with all its attributes, checked; `None` for points and
/// lines.
fn read_primitive<'s, F>(
    primitive: &gltf::Primitive,
    node: &gltf::Node,
    get: F,
    path: &Path,
) -> Result<Option<Primitive>>
where
    F: Clone + for<'b> Fn(gltf::Buffer<'b>) -> Option<&'s [u8]>,
{
    let mesh = node.mesh().expect("a mesh node");
    let error = |m: String| GeomError::parse(path, format!("mesh {}{m}", mesh.index()));
    let reader = primitive.reader(get.clone());
    let positions: Vec<Vec3> = reader
        .read_positions()
        .ok_or_else(|| error(" has a primitive without POSITION".into()))?
        .map(Vec3::from)
        .collect();
    let Some(triangles) = primitive_triangles(primitive.mode(), &reader, positions.len(), path)?
    else {
        return Ok(None);
    };
    let targets = reader
        .read_morph_targets()
        .map(|(p, _, _)| match p {
            Some(p) => p.map(Vec3::from).collect(),
            None => vec![Vec3::ZERO; positions.len()],
        })
        .collect::<Vec<Vec<Vec3>>>();
    let colors = reader.read_colors(0).map(display_colours);
    let skin: Option<SkinWeights> = match (reader.read_joints(0), reader.read_weights(0)) {
        (Some(j), Some(w)) if node.skin().is_some() => {
            Some((j.into_u16().collect(), w.into_f32().collect()))
        }
        _ => None,
    };
    let (scalars, vectors) = custom_attributes(primitive, get);
    let n = positions.len();
    let lengths_ok = targets.iter().all(|t| t.len() == n)
        && scalars.values().all(|v| v.len() == n)
        && vectors.values().all(|v| v.len() == n)
        && colors.as_ref().is_none_or(|c| c.len() == n)
        && skin
            .as_ref()
            .is_none_or(|(j, w)| j.len() == n && w.len() == n);
    if !lengths_ok {
        return Err(error(": attribute lengths differ from POSITION".into()));
    }
    Ok(Some(Primitive {
        node: node.index(),
        positions,
        targets,
        colors,
        skin,
        triangles,
        scalars,
        vectors,
    }))
}

/// The triangles of a primitive of `count` vertices: its indices (or 0, 1, 2, … without)
/// checked in range and read as a list, strip or fan; `None` for points and lines.
fn primitive_triangles<'r, 's, F>(
    mode: gltf::mesh::Mode,
    reader: &gltf::mesh::Reader<'r, 's, F>,
    count: usize,
    path: &Path,
) -> Result<Option<Vec<[u32; 3]>>>
where
    F: Clone + Fn(gltf::Buffer<'r>) -> Option<&'s [u8]>,
{
    use gltf::mesh::Mode;
    if !matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    ) {
        return Ok(None);
    }
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..count as u32).collect(),
    };
    if let Some(&bad) = indices.iter().find(|&&i| i as usize >= count) {
        return Err(GeomError::IndexOutOfRange {
            path: path.into(),
            triangle: 0,
            index: bad.into(),
            count,
        });
    }
    if mode == Mode::Triangles && !indices.len().is_multiple_of(3) {
        return Err(GeomError::parse(
            path,
            format!(
                "a triangle list has {} corners, not a whole number of triangles (its last \
                 would be lost)",
                indices.len()
            ),
        ));
    }
    Ok(Some(match mode {
        Mode::Triangles => indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        Mode::TriangleStrip => (2..indices.len())
            .map(|k| {
                let (a, b, c) = (indices[k - 2], indices[k - 1], indices[k]);
                if k % 2 == 0 { [a, b, c] } else { [b, a, c] }
            })
            .collect(),
        _ => (2..indices.len())
            .map(|k| [indices[0], indices[k - 1], indices[k]])
            .collect(),
    }))
}

/// Every animation channel of the document, checked (glTF 2.0 §3.11).
fn read_channels<'a>(
    document: &'a gltf::Document,
    get: impl Clone + Fn(gltf::Buffer<'a>) -> Option<&'a [u8]>,
    path: &Path,
) -> Result<Vec<Channel>> {
    let mut channels = Vec::new();
    for animation in document.animations() {
        for channel in animation.channels() {
            channels.extend(read_channel(&animation, &channel, get.clone(), path)?);
        }
    }
    Ok(channels)
}

/// One channel's keyframes; `None` where it has no input or output to read. Keyframe counts
/// must agree with the values and times must be finite and increasing.
fn read_channel<'a>(
    animation: &gltf::Animation<'a>,
    channel: &gltf::animation::Channel<'a>,
    get: impl Clone + Fn(gltf::Buffer<'a>) -> Option<&'a [u8]>,
    path: &Path,
) -> Result<Option<Channel>> {
    let reader = channel.reader(get);
    let Some(times) = reader.read_inputs().map(|t| t.collect::<Vec<f32>>()) else {
        return Ok(None);
    };
    let interpolation = channel.sampler().interpolation();
    let per_key = if interpolation == Interpolation::CubicSpline {
        3
    } else {
        1
    };
    let (values, width): (Vec<f32>, usize) = match reader.read_outputs() {
        Some(ReadOutputs::Translations(v)) => (v.flatten().collect(), 3),
        Some(ReadOutputs::Scales(v)) => (v.flatten().collect(), 3),
        Some(ReadOutputs::Rotations(v)) => (v.into_f32().flatten().collect(), 4),
        Some(ReadOutputs::MorphTargetWeights(v)) => {
            let values: Vec<f32> = v.into_f32().collect();
            let width = values.len() / (times.len().max(1) * per_key);
            (values, width)
        }
        None => return Ok(None),
    };
    let bad = |problem: &str| {
        let (a, c) = (animation.index(), channel.index());
        GeomError::parse(path, format!("animation {a} channel {c}: {problem}"))
    };
    if times.is_empty() || width == 0 || values.len() != times.len() * width * per_key {
        return Err(bad("keyframe counts do not match"));
    }
    if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
        return Err(bad("keyframe times are not increasing"));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(bad("a keyframe value is not finite"));
    }
    if channel.target().property() == Property::Rotation {
        // A cubic spline's keys are (in-tangent, value, out-tangent): only values are rotations.
        let value = usize::from(per_key == 3);
        for (key, chunk) in values.chunks_exact(width * per_key).enumerate() {
            let q = &chunk[value * width..(value + 1) * width];
            super::gltf_check::check_rotation([q[0], q[1], q[2], q[3]])
                .map_err(|m| bad(&format!("keyframe {key}: {m}")))?;
        }
    }
    Ok(Some(Channel {
        node: channel.target().node().index(),
        property: channel.target().property(),
        interpolation,
        times,
        values,
        width,
    }))
}

/// The most frames an animation may be sampled into: a bad file's hour-long (or endless)
/// timeline must be an error, not hours of posing.
const MAX_FRAMES: usize = 100_000;

/// The most vertices all the posed frames together may hold (some 40 bytes each with their
/// attributes): 2,000 frames of a 41K-vertex mesh hold 82M.
const MAX_POSED_VERTICES: usize = 250_000_000;

/// Refuses an animation whose frames, each holding every primitive's vertices, would not fit
/// in memory, before any is posed.
fn check_posed_size(primitives: &[Primitive], frames: usize) -> std::result::Result<(), String> {
    let vertices: usize = primitives.iter().map(|p| p.positions.len()).sum();
    let posed = vertices as u128 * frames as u128;
    if posed > MAX_POSED_VERTICES as u128 {
        return Err(format!(
            "{frames} frames of its {vertices} vertices would hold {:.0}M posed vertices, more \
             than the {}M that fit in memory; sample it at a lower frame rate or \
             shorten the animation",
            posed as f64 / 1e6,
            MAX_POSED_VERTICES / 1_000_000
        ));
    }
    Ok(())
}

/// The times at which to pose the scene: `[0]` for a still scene.
fn sample_times(channels: &[Channel], sampling: Sampling) -> std::result::Result<Vec<f32>, String> {
    if channels.is_empty() {
        return Ok(vec![0.0]);
    }
    let start = channels
        .iter()
        .map(|c| c.times[0])
        .fold(f32::INFINITY, f32::min);
    let end = channels
        .iter()
        .map(|c| *c.times.last().expect("non-empty"))
        .fold(f32::NEG_INFINITY, f32::max);
    match sampling {
        Sampling::Keyframes => {
            let mut times: Vec<f32> = channels
                .iter()
                .flat_map(|c| c.times.iter().copied())
                .collect();
            times.sort_by(f32::total_cmp);
            times.dedup_by(|a, b| (*a - *b).abs() <= 1e-5 * b.abs().max(1.0));
            if times.len() > MAX_FRAMES {
                return Err(format!(
                    "the animation has {} keyframe times (at most {MAX_FRAMES} frames)",
                    times.len()
                ));
            }
            Ok(times)
        }
        Sampling::FrameRate(fps) => {
            let frames = ((end - start) as f64 * fps as f64).floor() + 1.0;
            if !(1.0..=MAX_FRAMES as f64).contains(&frames) {
                return Err(format!(
                    "the animation runs from {start} s to {end} s: at {fps} fps that is {frames} \
                     frames (at most {MAX_FRAMES})"
                ));
            }
            Ok((0..frames as usize)
                .map(|i| start + i as f32 / fps)
                .collect())
        }
    }
}

/// One primitive posed: its positions in the scene, whether its winding flips (a mirroring
/// node transform) and the transform its vector attributes turn by.
struct PosedPrimitive {
    positions: Vec<Vec3>,
    flip: bool,
    turn: Mat4,
}

/// Poses every primitive for one node state and concatenates them into a mesh.
fn pose(
    primitives: &[Primitive],
    state: &[NodeState],
    parent: &[Option<usize>],
    skins: &Skins,
    path: &Path,
) -> Result<Mesh> {
    let with_colors = primitives.iter().any(|p| p.colors.is_some());
    let mut mesh = Mesh::default();
    let mut colors = Vec::new();
    let mut attributes = CustomAttributes::of(primitives);
    for primitive in primitives {
        let posed = pose_primitive(primitive, state, parent, skins, path)?;
        let offset = mesh.positions.len() as u32;
        attributes.extend(primitive, posed.turn);
        mesh.positions.extend(posed.positions);
        mesh.triangles
            .extend(primitive.triangles.iter().map(|&[a, b, c]| {
                if posed.flip {
                    [a + offset, c + offset, b + offset]
                } else {
                    [a + offset, b + offset, c + offset]
                }
            }));
        if with_colors {
            match &primitive.colors {
                Some(c) => colors.extend_from_slice(c),
                None => colors.extend(std::iter::repeat_n(Vec3::ONE, primitive.positions.len())),
            }
        }
    }
    mesh.colors = with_colors.then_some(colors);
    mesh.attributes = attributes.into_mesh_attributes();
    Ok(mesh)
}

/// Refuses a still scene where a node's transform (with its ancestors') flattens its mesh:
/// a zero scale along an axis leaves no solid shape to stylize. An animation may scale a node
/// to zero for a while (to hide it), so only still scenes are checked.
fn check_still_transforms(
    primitives: &[Primitive],
    state: &[NodeState],
    parent: &[Option<usize>],
) -> std::result::Result<(), String> {
    for primitive in primitives {
        let m = global_matrix(state, parent, primitive.node).as_dmat4();
        // In f64: a legitimately tiny mesh's determinant does not underflow to zero.
        if m.determinant() == 0.0 {
            let [x, y, z] = state[primitive.node].scale.to_array();
            return Err(format!(
                "node {}'s transform (its scale is ({x}, {y}, {z}), with its parents') flattens \
                 its mesh to zero thickness along an axis",
                primitive.node
            ));
        }
    }
    Ok(())
}

/// The node's global transform: its local matrix under its ancestors' (glTF 2.0 §3.5.3).
fn global_matrix(state: &[NodeState], parent: &[Option<usize>], mut node: usize) -> Mat4 {
    let mut m = state[node].local_matrix();
    // Finite: `node_parents` rejected cycles.
    while let Some(p) = parent[node] {
        m = state[p].local_matrix() * m;
        node = p;
    }
    m
}

/// One primitive morphed by its node's weights (x + Σ_k w_k t_k), then skinned by its skin's
/// joints (Σ_k w_k J_k B_k⁻¹ x) or else moved by its node's global transform.
fn pose_primitive(
    primitive: &Primitive,
    state: &[NodeState],
    parent: &[Option<usize>],
    skins: &Skins,
    path: &Path,
) -> Result<PosedPrimitive> {
    let weights = &state[primitive.node].weights;
    let morphed = primitive.positions.iter().enumerate().map(|(i, &p)| {
        primitive
            .targets
            .iter()
            .zip(weights)
            .fold(p, |acc, (target, &w)| acc + w * target[i])
    });
    if let (Some(skin), Some((joints, inverse_bind))) =
        (&primitive.skin, skins.get(&primitive.node))
    {
        let matrices: Vec<Mat4> = joints
            .iter()
            .zip(inverse_bind)
            .map(|(&j, ibm)| global_matrix(state, parent, j) * *ibm)
            .collect();
        return Ok(PosedPrimitive {
            positions: skinned(morphed, skin, &matrices, path)?,
            flip: false,
            turn: Mat4::IDENTITY,
        });
    }
    let m = global_matrix(state, parent, primitive.node);
    Ok(PosedPrimitive {
        positions: morphed.map(|p| m.transform_point3(p)).collect(),
        flip: m.determinant() < 0.0,
        turn: m,
    })
}

/// Linear blend skinning: each vertex by its four joints' `matrices`, weighted.
fn skinned(
    positions: impl Iterator<Item = Vec3>,
    (joints, weights): &SkinWeights,
    matrices: &[Mat4],
    path: &Path,
) -> Result<Vec<Vec3>> {
    positions
        .enumerate()
        .map(|(i, p)| {
            let mut sum = Vec4::ZERO;
            for k in 0..4 {
                let m = matrices.get(joints[i][k] as usize).ok_or_else(|| {
                    let joint = joints[i][k];
                    GeomError::parse(
                        path,
                        format!(
                            "the {} vertex uses joint {joint} outside its skin",
                            ordinal(i + 1)
                        ),
                    )
                })?;
                sum += weights[i][k] * (*m * p.extend(1.0));
            }
            Ok(sum.truncate())
        })
        .collect()
}

/// The custom attributes of a posed mesh, gathered over its primitives (zero where a primitive
/// lacks one).
struct CustomAttributes {
    scalars: BTreeMap<String, Vec<f32>>,
    vectors: BTreeMap<String, Vec<Vec3>>,
}

impl CustomAttributes {
    fn of(primitives: &[Primitive]) -> Self {
        let names = |f: fn(&Primitive) -> Vec<String>| -> Vec<String> {
            let mut all: Vec<String> = primitives.iter().flat_map(f).collect();
            all.sort();
            all.dedup();
            all
        };
        Self {
            scalars: names(|p| p.scalars.keys().cloned().collect())
                .into_iter()
                .map(|n| (n, Vec::new()))
                .collect(),
            vectors: names(|p| p.vectors.keys().cloned().collect())
                .into_iter()
                .map(|n| (n, Vec::new()))
                .collect(),
        }
    }

    /// Appends `primitive`'s values, its vectors turned by `transform`'s linear part.
    fn extend(&mut self, primitive: &Primitive, transform: Mat4) {
        let n = primitive.positions.len();
        for (name, values) in &mut self.scalars {
            match primitive.scalars.get(name) {
                Some(v) => values.extend_from_slice(v),
                None => values.extend(std::iter::repeat_n(0.0, n)),
            }
        }
        for (name, values) in &mut self.vectors {
            match primitive.vectors.get(name) {
                Some(v) => values.extend(v.iter().map(|d| transform.transform_vector3(*d))),
                None => values.extend(std::iter::repeat_n(Vec3::ZERO, n)),
            }
        }
    }

    /// As [`Mesh::attributes`]: scalars by name, vectors as `NAME_x`, `NAME_y`, `NAME_z`.
    fn into_mesh_attributes(self) -> BTreeMap<String, Vec<f32>> {
        let mut out = self.scalars;
        for (name, values) in self.vectors {
            for (axis, component) in ["x", "y", "z"].into_iter().zip(0..3) {
                out.insert(
                    format!("{name}_{axis}"),
                    values.iter().map(|v| v[component]).collect(),
                );
            }
        }
        out
    }
}
