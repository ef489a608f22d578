//! Every kernel's binding numbers, named as the `@binding` declarations of its WGSL source.
//! Kernels built from several sources (the renderer's passes all include `common.wgsl`) use the
//! numbers of each; one number may mean different buffers in different pipelines.

/// `common.wgsl`: what every renderer pass reads.
pub mod common {
    pub const CAMERA: u32 = 0;
    pub const POSITIONS: u32 = 1;
    pub const INDICES: u32 = 2;
    pub const TRIANGLE_IDS: u32 = 3;
}

/// `rasterize.wgsl`.
pub mod rasterize {
    pub const UNIFORMS: u32 = 0;
    pub const POSITIONS: u32 = 1;
    pub const INDICES: u32 = 2;
}

/// `interpolate.wgsl`: per-vertex values interpolated at each pixel.
pub mod interpolate {
    pub const VERTEX_VALUES: u32 = 4;
    pub const INTERPOLATED: u32 = 5;
}

/// `shade.wgsl`.
pub mod shade {
    pub const SHADING: u32 = 4;
    pub const NORMALS: u32 = 5;
    pub const ALBEDO: u32 = 6;
    pub const COLOURS: u32 = 7;
}

/// `antialias_pairs.wgsl` and `antialias.wgsl`.
pub mod antialias {
    pub const DEPTHS: u32 = 4;
    pub const OPPOSITE: u32 = 5;
    pub const SHADED: u32 = 6;
    pub const ANTIALIASED: u32 = 7;
}

/// `render_backward.wgsl` with `atomics_*.wgsl`.
pub mod backward {
    pub const GRAD_IMAGE: u32 = 7;
    pub const GRAD_SHADED: u32 = 8;
    pub const GRADIENTS: u32 = 9;
    pub const VERTEX_NORMALS: u32 = 10;
    pub const VERTEX_ALBEDO: u32 = 11;
    pub const BACKWARD: u32 = 12;
}

/// `matmul.wgsl`.
pub mod matmul {
    pub const PRODUCT: u32 = 0;
    pub const A: u32 = 1;
    pub const B: u32 = 2;
    pub const OUT: u32 = 3;
    pub const BEST_INDEX: u32 = 4;
}

/// `vgg.wgsl` and `style.wgsl`: a uniform block, up to three inputs and a result.
pub mod elementwise {
    pub const PARAMS: u32 = 0;
    pub const FIRST: u32 = 1;
    pub const SECOND: u32 = 2;
    pub const THIRD: u32 = 3;
    pub const RESULT: u32 = 4;
}
