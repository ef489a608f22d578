//! The kernels' uniform blocks: one `#[repr(C)]` plain-old-data struct beside each WGSL struct
//! of the same name, field for field (16-byte rows where the WGSL has vectors or matrices), so
//! the bytes a kernel reads are the struct's and no word is packed by hand.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};

use crate::scene::Material;

/// `Camera` in `shaders/common.wgsl`: the view-projection matrix and the image size.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct CameraUniform {
    pub view_projection: [f32; 16],
    /// x: the image size in pixels.
    pub size: [u32; 4],
}

impl CameraUniform {
    pub fn new(view_projection: Mat4, size: u32) -> Self {
        Self {
            view_projection: view_projection.to_cols_array(),
            size: [size, 0, 0, 0],
        }
    }
}

/// `Uniforms` in `shaders/rasterize.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct RasterUniform {
    pub view_projection: [f32; 16],
}

/// `Shading` in `shaders/shade.wgsl`: Blinn–Phong with the light at the camera.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct ShadingUniform {
    /// xyz: unit vector towards the camera; w: ambient.
    pub towards_camera: [f32; 4],
    /// xyz: background colour; w: diffuse.
    pub background: [f32; 4],
    /// x: specular, y: shininess.
    pub specular: [f32; 4],
}

impl ShadingUniform {
    pub fn new(towards_camera: Vec3, material: &Material) -> Self {
        let (d, b) = (towards_camera, material.background);
        Self {
            towards_camera: [d.x, d.y, d.z, material.ambient],
            background: [b.x, b.y, b.z, material.diffuse],
            specular: [material.specular, material.shininess, 0.0, 0.0],
        }
    }
}

/// `Backward` in `shaders/render_backward.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct BackwardUniform {
    /// x: vertex count, y: 1 when the scene has vertex colours.
    pub counts: [u32; 4],
    /// xyz: unit vector towards the camera; w: ambient.
    pub towards_camera: [f32; 4],
    /// x: diffuse, y: specular, z: shininess.
    pub material: [f32; 4],
}

impl BackwardUniform {
    pub fn new(vertices: usize, colored: bool, towards_camera: Vec3, material: &Material) -> Self {
        let d = towards_camera;
        Self {
            counts: [vertices as u32, colored as u32, 0, 0],
            towards_camera: [d.x, d.y, d.z, material.ambient],
            material: [material.diffuse, material.specular, material.shininess, 0.0],
        }
    }
}

/// `Params` in `shaders/vgg.wgsl`; fields a kernel does not read stay zero.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct VggUniform {
    /// Input channels C.
    pub channels: u32,
    /// Output channels O (convolution).
    pub out_channels: u32,
    /// Input height H.
    pub height: u32,
    /// Input width W.
    pub width: u32,
    /// Convolution: 1 adds the bias and applies the ReLU.
    pub relu: u32,
    /// Element-wise kernels: the number of elements.
    pub count: u32,
    /// Element-wise kernels: workgroups along x (2-D dispatch of long arrays).
    pub groups_x: u32,
    /// `conv3x3_small`: invocations per channel slice, a power of two ≥ H·W.
    pub slice_pixels: u32,
}

/// `Product` in `shaders/matmul.wgsl`: out = α A B with A[i, l] = a[i · a_row + l · a_col] and
/// B[l, j] = b[l · b_row + j · b_col].
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct ProductUniform {
    pub m: u32,
    pub n: u32,
    pub k: u32,
    pub a_row: u32,
    pub a_col: u32,
    pub b_row: u32,
    pub b_col: u32,
    pub alpha: f32,
    /// The row search's column range.
    pub column_start: u32,
    pub column_end: u32,
    /// out[i, j] = out[i · out_row + j].
    pub out_row: u32,
    pub _pad: u32,
}

/// `Params` in `shaders/style.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct StyleUniform {
    /// C.
    pub channels: u32,
    /// R: the render columns evaluated.
    pub rows: u32,
    /// N: all render columns.
    pub columns: u32,
    /// M.
    pub style_columns: u32,
    /// K rotation groups.
    pub groups: u32,
    /// Workgroups along x (2-D dispatch of long arrays).
    pub groups_x: u32,
    /// The gradient's factor 1 / (R · |Λ|).
    pub scale: f32,
    pub _pad: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wgpu_backend::shaders::*;

    /// The size and member offsets naga lays out for WGSL struct `name` in `sources` (joined
    /// as the kernels join them).
    fn wgsl_layout(sources: &[&str], name: &str) -> (usize, Vec<usize>) {
        let module = naga::front::wgsl::parse_str(&sources.join("\n")).expect("WGSL parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("WGSL lays out");
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, ty)| ty.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"));
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        let offsets = members.iter().map(|m| m.offset as usize).collect();
        (layouter[handle].size as usize, offsets)
    }

    /// The size and field offsets of a Rust struct, fields in declaration order.
    macro_rules! rust_layout {
        ($ty:ty; $($field:ident),+) => {
            (size_of::<$ty>(), vec![$(std::mem::offset_of!($ty, $field)),+])
        };
    }

    /// Each Rust struct has the byte size of its WGSL struct, and its fields lie at the WGSL
    /// members' offsets, one to one.
    #[test]
    fn every_uniform_struct_matches_its_wgsl_struct() {
        let backward = [COMMON, ANTIALIAS_PAIRS, ATOMICS_EXCHANGE, RENDER_BACKWARD];
        let cases = [
            (
                "Camera",
                wgsl_layout(&[COMMON], "Camera"),
                rust_layout!(CameraUniform; view_projection, size),
            ),
            (
                "Uniforms",
                wgsl_layout(&[RASTERIZE], "Uniforms"),
                rust_layout!(RasterUniform; view_projection),
            ),
            (
                "Shading",
                wgsl_layout(&[COMMON, SHADE], "Shading"),
                rust_layout!(ShadingUniform; towards_camera, background, specular),
            ),
            (
                "Backward",
                wgsl_layout(&backward, "Backward"),
                rust_layout!(BackwardUniform; counts, towards_camera, material),
            ),
            (
                "Params (VGG)",
                wgsl_layout(&[VGG], "Params"),
                rust_layout!(VggUniform; channels, out_channels, height, width, relu, count,
                    groups_x, slice_pixels),
            ),
            (
                "Product",
                wgsl_layout(&[MATMUL], "Product"),
                rust_layout!(ProductUniform; m, n, k, a_row, a_col, b_row, b_col, alpha,
                    column_start, column_end, out_row, _pad),
            ),
            (
                "Params (style)",
                wgsl_layout(&[STYLE], "Params"),
                rust_layout!(StyleUniform; channels, rows, columns, style_columns, groups,
                    groups_x, scale, _pad),
            ),
        ];
        for (name, wgsl, rust) in cases {
            assert_eq!(wgsl, rust, "{name}: (size, offsets) in WGSL and in Rust");
        }
    }
}
