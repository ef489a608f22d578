//! The WGSL sources of the GPU renderer (in `shaders/`), compiled into the binary.

/// Projection, barycentrics and the common bindings 0–3.
pub const COMMON: &str = include_str!("../../../../shaders/common.wgsl");
/// Stage 1: the rasterization render pipeline.
pub const RASTERIZE: &str = include_str!("../../../../shaders/rasterize.wgsl");
/// Stage 2: attribute interpolation.
pub const INTERPOLATE: &str = include_str!("../../../../shaders/interpolate.wgsl");
/// Stage 3: Blinn–Phong shading.
pub const SHADE: &str = include_str!("../../../../shaders/shade.wgsl");
/// Stage 4: the antialiasing transfers of a pixel pair, shared by forward and backward.
pub const ANTIALIAS_PAIRS: &str = include_str!("../../../../shaders/antialias_pairs.wgsl");
/// Stage 4 forward.
pub const ANTIALIAS: &str = include_str!("../../../../shaders/antialias.wgsl");
/// Stages 4 → 2 backward.
pub const RENDER_BACKWARD: &str = include_str!("../../../../shaders/render_backward.wgsl");
/// Float scatter-add with a compare-exchange loop (every adapter).
pub const ATOMICS_EXCHANGE: &str = include_str!("../../../../shaders/atomics_exchange.wgsl");
/// Float scatter-add with native f32 atomics.
pub const ATOMICS_NATIVE: &str = include_str!("../../../../shaders/atomics_native.wgsl");
/// VGG16: the tiled convolution, max-pool, ReLU mask and preprocessing kernels.
pub const VGG: &str = include_str!("../../../../shaders/vgg.wgsl");
/// Tiled matrix products and the nearest-neighbour row argmax.
pub const MATMUL: &str = include_str!("../../../../shaders/matmul.wgsl");
/// The neural-neighbour loss's element-wise kernels.
pub const STYLE: &str = include_str!("../../../../shaders/style.wgsl");
