// Shared by the renderer's compute kernels: the camera projection to pixel coordinates and the
// analytic barycentrics of a pixel centre, exactly as the CPU backend computes them.

const BACKGROUND: u32 = 0xffffffffu;

struct Camera {
    view_projection: mat4x4<f32>,
    // x: image size in pixels.
    size: vec4<u32>,
}

@group(0) @binding(0) var<uniform> camera: Camera;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> indices: array<u32>;
@group(0) @binding(3) var<storage, read> triangle_ids: array<u32>;

fn vertex_position(v: u32) -> vec3<f32> {
    return vec3<f32>(positions[3u * v], positions[3u * v + 1u], positions[3u * v + 2u]);
}

// Pixel coordinates (x right, y down) of a world point, as OrthoCamera::project.
fn screen_position(p: vec3<f32>) -> vec2<f32> {
    let ndc = camera.view_projection * vec4<f32>(p, 1.0);
    let size = f32(camera.size.x);
    return vec2<f32>((ndc.x + 1.0) * 0.5 * size, (1.0 - ndc.y) * 0.5 * size);
}

fn cross2(u: vec2<f32>, v: vec2<f32>) -> f32 {
    return u.x * v.y - u.y * v.x;
}

// b_i = w_i / (w_0 + w_1 + w_2) with w_0 = (s1 − p) × (s2 − p) and cyclically.
fn barycentrics(p: vec2<f32>, s0: vec2<f32>, s1: vec2<f32>, s2: vec2<f32>) -> vec3<f32> {
    let w = vec3<f32>(cross2(s1 - p, s2 - p), cross2(s2 - p, s0 - p), cross2(s0 - p, s1 - p));
    return w / (w.x + w.y + w.z);
}

fn pixel_centre(x: u32, y: u32) -> vec2<f32> {
    return vec2<f32>(f32(x) + 0.5, f32(y) + 0.5);
}
