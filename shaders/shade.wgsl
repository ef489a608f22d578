// Stage 3 on the GPU: Blinn–Phong with the light at the camera, per pixel, from the
// interpolated (unnormalised) normal and albedo; the background colour where no triangle is.
// c = albedo (ambient + diffuse κ) + specular κ^shininess, κ = |n̂ · d| (two-sided).
// Prefixed with common.wgsl.

struct Shading {
    // xyz: unit vector towards the camera; w: ambient.
    towards_camera: vec4<f32>,
    // xyz: background colour; w: diffuse.
    background: vec4<f32>,
    // x: specular, y: shininess.
    specular: vec4<f32>,
}

@group(0) @binding(4) var<uniform> shading: Shading;
@group(0) @binding(5) var<storage, read> normals: array<f32>;
@group(0) @binding(6) var<storage, read> albedo: array<f32>;
@group(0) @binding(7) var<storage, read_write> colours: array<f32>;

fn normal_at(p: u32) -> vec3<f32> {
    return vec3<f32>(normals[3u * p], normals[3u * p + 1u], normals[3u * p + 2u]);
}

fn albedo_at(p: u32) -> vec3<f32> {
    return vec3<f32>(albedo[3u * p], albedo[3u * p + 1u], albedo[3u * p + 2u]);
}

@compute @workgroup_size(8, 8)
fn shade_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = camera.size.x;
    if id.x >= size || id.y >= size {
        return;
    }
    let p = id.y * size + id.x;
    var colour = shading.background.xyz;
    if triangle_ids[p] != BACKGROUND {
        let m = normal_at(p);
        let length_m = length(m);
        var cosine = 0.0;
        if length_m > 0.0 {
            cosine = abs(dot(m / length_m, shading.towards_camera.xyz));
        }
        let a = albedo_at(p);
        let ambient = shading.towards_camera.w;
        let diffuse = shading.background.w;
        var highlight = 0.0;
        if cosine > 0.0 {
            highlight = shading.specular.x * pow(cosine, shading.specular.y);
        }
        colour = a * (ambient + diffuse * cosine) + vec3<f32>(highlight);
    }
    colours[3u * p] = colour.x;
    colours[3u * p + 1u] = colour.y;
    colours[3u * p + 2u] = colour.z;
}
