// Stage 2 on the GPU: a per-vertex vec3 attribute (normals, colours, any vector field)
// interpolated with analytic barycentrics at every covered pixel centre; zero on background.
// Prefixed with common.wgsl.

@group(0) @binding(4) var<storage, read> vertex_values: array<f32>;
@group(0) @binding(5) var<storage, read_write> interpolated: array<f32>;

fn value_of(v: u32) -> vec3<f32> {
    return vec3<f32>(vertex_values[3u * v], vertex_values[3u * v + 1u], vertex_values[3u * v + 2u]);
}

@compute @workgroup_size(8, 8)
fn interpolate_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = camera.size.x;
    if id.x >= size || id.y >= size {
        return;
    }
    let p = id.y * size + id.x;
    let t = triangle_ids[p];
    var value = vec3<f32>(0.0);
    if t != BACKGROUND {
        let v0 = indices[3u * t];
        let v1 = indices[3u * t + 1u];
        let v2 = indices[3u * t + 2u];
        let b = barycentrics(
            pixel_centre(id.x, id.y),
            screen_position(vertex_position(v0)),
            screen_position(vertex_position(v1)),
            screen_position(vertex_position(v2)),
        );
        value = b.x * value_of(v0) + b.y * value_of(v1) + b.z * value_of(v2);
    }
    interpolated[3u * p] = value.x;
    interpolated[3u * p + 1u] = value.y;
    interpolated[3u * p + 2u] = value.z;
}
