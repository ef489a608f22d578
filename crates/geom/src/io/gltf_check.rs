//! Checks of a glTF document's accessors before anything reads them (glTF 2.0 §3.6.2): each
//! lies within its buffer view and the view within its buffer, and each attribute a mesh
//! uses has a type its semantic allows. The gltf crate's readers assume both: out of bounds
//! they return nothing (a primitive read without its indices), of a wrong type they panic.

use gltf::Semantic;
use gltf::accessor::{Accessor, DataType, Dimensions};
use gltf::mesh::Mode;

/// Why the document's accessors cannot be read, if they cannot. `buffer_len(b)` is the
/// length of buffer b's loaded data.
pub fn check_document(
    document: &gltf::Document,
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
    for mesh in document.meshes() {
        for primitive in mesh.primitives() {
            check_primitive(&primitive).map_err(|m| {
                format!("mesh {} primitive {}: {m}", mesh.index(), primitive.index())
            })?;
        }
    }
    for skin in document.skins() {
        if let Some(matrices) = skin.inverse_bind_matrices() {
            expect(
                &matrices,
                "inverseBindMatrices",
                &[DataType::F32],
                &[Dimensions::Mat4],
                false,
            )
            .map_err(|m| format!("skin {}: {m}", skin.index()))?;
        }
    }
    Ok(())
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

/// Whether the attributes and indices of `primitive` have the types the readers take.
fn check_primitive(primitive: &gltf::Primitive) -> Result<(), String> {
    use DataType::{F32, U8, U16, U32};
    use Dimensions::{Scalar, Vec3, Vec4};
    for (semantic, accessor) in primitive.attributes() {
        let name = semantic.to_string();
        match semantic {
            Semantic::Positions | Semantic::Normals => {
                expect(&accessor, &name, &[F32], &[Vec3], false)?
            }
            Semantic::Colors(_) => expect(&accessor, &name, &[F32, U8, U16], &[Vec3, Vec4], true)?,
            Semantic::Joints(_) => expect(&accessor, &name, &[U8, U16], &[Vec4], false)?,
            Semantic::Weights(_) => expect(&accessor, &name, &[F32, U8, U16], &[Vec4], true)?,
            _ => {}
        }
    }
    for (k, target) in primitive.morph_targets().enumerate() {
        if let Some(positions) = target.positions() {
            expect(
                &positions,
                &format!("morph target {k}'s POSITION"),
                &[F32],
                &[Vec3],
                false,
            )?;
        }
    }
    if let Some(indices) = primitive.indices() {
        expect(&indices, "the indices", &[U8, U16, U32], &[Scalar], false)?;
        if primitive.mode() == Mode::Triangles && indices.count() % 3 != 0 {
            return Err(format!(
                "{} indices do not make whole triangles",
                indices.count()
            ));
        }
    }
    Ok(())
}

/// Whether `accessor`, used as `what`, has one of `types` (integers normalised where
/// `normalised_ints`) and one of `dimensions`.
fn expect(
    accessor: &Accessor,
    what: &str,
    types: &[DataType],
    dimensions: &[Dimensions],
    normalised_ints: bool,
) -> Result<(), String> {
    let ty = accessor.data_type();
    let integer_ok = ty == DataType::F32 || !normalised_ints || accessor.normalized();
    if !types.contains(&ty) || !dimensions.contains(&accessor.dimensions()) || !integer_ok {
        return Err(format!(
            "{what} (accessor {}) is {:?} {:?}{}, which cannot be read as {what}",
            accessor.index(),
            ty,
            accessor.dimensions(),
            if accessor.normalized() {
                " normalized"
            } else {
                ""
            }
        ));
    }
    Ok(())
}
