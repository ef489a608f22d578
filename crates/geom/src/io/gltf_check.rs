//! Checks of a glTF document's accessors before anything reads them (glTF 2.0 §3.6.2): each
//! lies within its buffer view and the view within its buffer, and each attribute the reader
//! takes from the scene's meshes has a type its semantic allows. The gltf crate's readers
//! assume both: out of bounds they return nothing (a primitive read without its indices), of
//! a wrong type they panic.

use gltf::Semantic;
use gltf::accessor::Accessor;
use gltf::accessor::DataType::{self, F32, I8, I16, U8, U16, U32};
use gltf::accessor::Dimensions::{self, Mat2, Mat3, Mat4, Scalar, Vec2, Vec3, Vec4};

/// Why the accessors of `document` that the scene's `nodes` use cannot be read, if they
/// cannot. `buffer_len(b)` is the length of buffer b's loaded data.
pub fn check_document(
    document: &gltf::Document,
    nodes: &[gltf::Node],
    buffer_len: impl Fn(usize) -> usize,
) -> Result<(), String> {
    for view in document.views() {
        let end = view.offset().checked_add(view.length());
        if end.is_none_or(|end| end > buffer_len(view.buffer().index())) {
            return Err(format!(
                "buffer view {} lies beyond the end of buffer {}",
                view.index(),
                view.buffer().index()
            ));
        }
    }
    for accessor in document.accessors() {
        check_bounds(&accessor)?;
    }
    for node in document.nodes() {
        let (_, rotation, _) = node.transform().decomposed();
        check_rotation(rotation).map_err(|m| format!("node {}: {m}", node.index()))?;
    }
    for node in nodes {
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                check_primitive(&primitive).map_err(|m| {
                    format!("mesh {} primitive {}: {m}", mesh.index(), primitive.index())
                })?;
            }
        }
        if let Some(matrices) = node.skin().and_then(|skin| skin.inverse_bind_matrices()) {
            check_type(&matrices, "inverseBindMatrices", &[F32], &[Mat4])?;
        }
    }
    for animation in document.animations() {
        for channel in animation.channels() {
            check_channel(&channel).map_err(|m| {
                format!(
                    "animation {} channel {}: {m}",
                    animation.index(),
                    channel.index()
                )
            })?;
        }
    }
    Ok(())
}

/// Whether `q` (x, y, z, w) can be a rotation once normalised: finite and not zero (glTF 2.0
/// §3.5.3 asks for a unit quaternion; zero has no direction to normalise to).
pub fn check_rotation(q: [f32; 4]) -> Result<(), String> {
    let norm = q.iter().map(|c| c * c).sum::<f32>().sqrt();
    if norm.is_finite() && norm > 0.0 {
        Ok(())
    } else {
        let [x, y, z, w] = q;
        Err(format!(
            "its rotation ({x}, {y}, {z}, {w}) is not a unit quaternion"
        ))
    }
}

/// Whether a channel's keyframe times and values have the types the reader takes (glTF 2.0
/// §3.11: rotations and weights may be normalised integers).
fn check_channel(channel: &gltf::animation::Channel) -> Result<(), String> {
    use gltf::animation::Property;
    let sampler = channel.sampler();
    check_type(&sampler.input(), "the keyframe times", &[F32], &[Scalar])?;
    let integers = [F32, I8, U8, I16, U16];
    let (types, dimensions): (&[DataType], &[Dimensions]) = match channel.target().property() {
        Property::Translation | Property::Scale => (&[F32], &[Vec3]),
        Property::Rotation => (&integers, &[Vec4]),
        Property::MorphTargetWeights => (&integers, &[Scalar]),
    };
    check_type(&sampler.output(), "the keyframe values", types, dimensions)
}

/// Whether `accessor`'s elements (and its sparse parts) lie within their buffer views.
fn check_bounds(accessor: &Accessor) -> Result<(), String> {
    let fail = |what: &str| Err(format!("accessor {}: {what}", accessor.index()));
    let size = accessor.size();
    if let Some(view) = accessor.view() {
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return fail(&format!(
                "a byte stride of {stride} is less than its {size}-byte elements"
            ));
        }
        if !fits(
            accessor.offset(),
            accessor.count(),
            stride,
            size,
            view.length(),
        ) {
            return fail("its elements lie beyond the end of its buffer view");
        }
    }
    if let Some(sparse) = accessor.sparse() {
        let (indices, values) = (sparse.indices(), sparse.values());
        let index_size = indices.index_type().size();
        if !fits(
            indices.offset(),
            sparse.count(),
            index_size,
            index_size,
            indices.view().length(),
        ) || !fits(
            values.offset(),
            sparse.count(),
            size,
            size,
            values.view().length(),
        ) {
            return fail("its sparse indices or values lie beyond their buffer views");
        }
    }
    Ok(())
}

/// Whether `count` elements of `size` bytes, `stride` apart from `offset`, end within `length`.
fn fits(offset: usize, count: usize, stride: usize, size: usize, length: usize) -> bool {
    if count == 0 {
        return offset <= length;
    }
    (count - 1)
        .checked_mul(stride)
        .and_then(|s| s.checked_add(offset))
        .and_then(|s| s.checked_add(size))
        .is_some_and(|end| end <= length)
}

/// Whether the attributes and indices of `primitive` that the reader takes have the types
/// it can read.
fn check_primitive(primitive: &gltf::Primitive) -> Result<(), String> {
    for (semantic, accessor) in primitive.attributes() {
        let allowed: (&[DataType], &[Dimensions]) = match semantic {
            Semantic::Positions => (&[F32], &[Vec3]),
            Semantic::Colors(0) => (&[F32, U8, U16], &[Vec3, Vec4]),
            Semantic::Joints(0) => (&[U8, U16], &[Vec4]),
            Semantic::Weights(0) => (&[F32, U8, U16], &[Vec4]),
            _ => continue,
        };
        check_type(&accessor, &semantic.to_string(), allowed.0, allowed.1)?;
    }
    for (k, target) in primitive.morph_targets().enumerate() {
        if let Some(positions) = target.positions() {
            check_type(
                &positions,
                &format!("morph target {k}'s POSITION"),
                &[F32],
                &[Vec3],
            )?;
        }
    }
    if let Some(indices) = primitive.indices() {
        check_type(&indices, "the indices", &[U8, U16, U32], &[Scalar])?;
    }
    Ok(())
}

/// Whether `accessor`, used as `what`, has one of the component `types` and `dimensions`.
fn check_type(
    accessor: &Accessor,
    what: &str,
    types: &[DataType],
    dimensions: &[Dimensions],
) -> Result<(), String> {
    let (ty, dims) = (accessor.data_type(), accessor.dimensions());
    if types.contains(&ty) && dimensions.contains(&dims) {
        return Ok(());
    }
    let names = |list: Vec<&str>| list.join(" or ");
    Err(format!(
        "{what} must be {} {}, but accessor {} is {} {}",
        names(types.iter().map(|&t| type_name(t)).collect()),
        names(dimensions.iter().map(|&d| dimensions_name(d)).collect()),
        accessor.index(),
        type_name(ty),
        dimensions_name(dims)
    ))
}

/// A component type's name in the glTF specification.
fn type_name(ty: DataType) -> &'static str {
    match ty {
        I8 => "BYTE",
        U8 => "UNSIGNED_BYTE",
        I16 => "SHORT",
        U16 => "UNSIGNED_SHORT",
        U32 => "UNSIGNED_INT",
        F32 => "FLOAT",
    }
}

/// An accessor type's name in the glTF specification.
fn dimensions_name(dimensions: Dimensions) -> &'static str {
    match dimensions {
        Scalar => "SCALAR",
        Vec2 => "VEC2",
        Vec3 => "VEC3",
        Vec4 => "VEC4",
        Mat2 => "MAT2",
        Mat3 => "MAT3",
        Mat4 => "MAT4",
    }
}
