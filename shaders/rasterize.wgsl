// Stage 1 of the differentiable renderer on the GPU: triangle id and depth per pixel.
//
// A non-indexed draw of 3·T vertices pulls positions through the index buffer, so the triangle
// id is vertex_index / 3 on every adapter (no primitive_index needed); it is passed flat.
// Depth test LESS with triangles drawn in index order gives ties to the smaller id, like the
// CPU backend.

struct Uniforms {
    view_projection: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> uniforms: Uniforms;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> indices: array<u32>;

struct VertexOutput {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) triangle: u32,
}

@vertex
fn vertex_main(@builtin(vertex_index) corner: u32) -> VertexOutput {
    let v = indices[corner];
    let p = vec3<f32>(positions[3u * v], positions[3u * v + 1u], positions[3u * v + 2u]);
    var out: VertexOutput;
    out.clip = uniforms.view_projection * vec4<f32>(p, 1.0);
    out.triangle = corner / 3u;
    return out;
}

// The depth also goes to a colour target, as the bits of the f32 in an R32Uint texture:
// not every adapter can copy a depth texture to a buffer (GL), nor render to R32Float (GLES).
struct FragmentOutput {
    @location(0) triangle: u32,
    @location(1) depth_bits: u32,
}

@fragment
fn fragment_main(in: VertexOutput) -> FragmentOutput {
    return FragmentOutput(in.triangle, bitcast<u32>(in.clip.z));
}
