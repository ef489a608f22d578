// The renderer's backward pass on the GPU (stages 4 → 2), the same formulas as the CPU
// backend's (crates/gpu/src/cpu/*: antialias_vjp, shade_vjp, barycentrics_vjp).
// Per-vertex gradients are scatter-added by add_gradient (binding 9) from atomics_native.wgsl
// (atomic<f32>, where the adapter has SHADER_FLOAT32_ATOMIC) or atomics_exchange.wgsl (a
// compare-exchange loop on atomic<u32>, everywhere); the result depends on scheduling only
// through float rounding.
// Prefixed with common.wgsl, antialias_pairs.wgsl and one of the atomics files.

struct Backward {
    // x: vertex count n, y: 1 when the scene has vertex colours.
    counts: vec4<u32>,
    // xyz: unit vector towards the camera; w: ambient.
    towards_camera: vec4<f32>,
    // x: diffuse, y: specular, z: shininess.
    material: vec4<f32>,
}

@group(0) @binding(7) var<storage, read> grad_image: array<f32>;
@group(0) @binding(8) var<storage, read_write> grad_shaded: array<f32>;
@group(0) @binding(10) var<storage, read> vertex_normals: array<f32>;
@group(0) @binding(11) var<storage, read> vertex_albedo: array<f32>;
@group(0) @binding(12) var<uniform> backward: Backward;

fn add_screen_gradient(v: u32, g: vec2<f32>) {
    add_gradient(2u * v, g.x);
    add_gradient(2u * v + 1u, g.y);
}

fn grad_image_at(p: u32) -> vec3<f32> {
    return vec3<f32>(grad_image[3u * p], grad_image[3u * p + 1u], grad_image[3u * p + 2u]);
}

// Stage 4 backward. Colour gradients are gathered per pixel (race-free); the edge vertices'
// screen gradients are scattered once per transfer, by the pair's first pixel.
@compute @workgroup_size(8, 8)
fn antialias_backward_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = camera.size.x;
    if id.x >= size || id.y >= size {
        return;
    }
    let p = id.y * size + id.x;
    let g = grad_image_at(p);
    var total = g;
    let pairs = pairs_of(id.x, id.y);
    for (var i = 0u; i < 4u; i++) {
        if pairs[i].x == BACKGROUND {
            continue;
        }
        let horizontal = pairs[i].z == 1u;
        let transfer = pair_transfer(pairs[i].x, pairs[i].y, horizontal);
        if transfer.receiver == BACKGROUND {
            continue;
        }
        let g_receiver = grad_image_at(transfer.receiver);
        if transfer.receiver == p {
            total -= transfer.alpha * g;
        }
        if transfer.source == p {
            total += transfer.alpha * g_receiver;
        }
        if pairs[i].x != p {
            continue;
        }
        // α = sign (t − ½), t = (hit − near) / step, hit = a_along + r (b_along − a_along),
        // r = (near_across − a_across) / (b_across − a_across).
        let grad_alpha = dot(g_receiver, shaded_at(transfer.source) - shaded_at(transfer.receiver));
        var near = transfer.receiver;
        var far = transfer.source;
        if transfer.sign > 0.0 {
            near = transfer.source;
            far = transfer.receiver;
        }
        var step = -1.0;
        if near < far {
            step = 1.0;
        }
        let grad_hit = transfer.sign * grad_alpha / step;
        let a = along_across(screen_position(vertex_position(transfer.a)), horizontal);
        let b = along_across(screen_position(vertex_position(transfer.b)), horizontal);
        let across = along_across(centre_of(near), horizontal).y;
        let span = b.y - a.y;
        let r = (across - a.y) / span;
        let slope = b.x - a.x;
        let grad_a = along_across(vec2<f32>(1.0 - r, slope * (across - b.y) / (span * span)), horizontal);
        let grad_b = along_across(vec2<f32>(r, -slope * (across - a.y) / (span * span)), horizontal);
        add_screen_gradient(transfer.a, grad_hit * grad_a);
        add_screen_gradient(transfer.b, grad_hit * grad_b);
    }
    grad_shaded[3u * p] = total.x;
    grad_shaded[3u * p + 1u] = total.y;
    grad_shaded[3u * p + 2u] = total.z;
}

fn load_vertex(buffer_index: u32, v: u32) -> vec3<f32> {
    if buffer_index == 0u {
        return vec3<f32>(vertex_normals[3u * v], vertex_normals[3u * v + 1u], vertex_normals[3u * v + 2u]);
    }
    return vec3<f32>(vertex_albedo[3u * v], vertex_albedo[3u * v + 1u], vertex_albedo[3u * v + 2u]);
}

// ∂(u × v)/∂u = (v.y, −v.x) and ∂(u × v)/∂v = (−u.y, u.x).
fn d_left(v: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(v.y, -v.x);
}

fn d_right(u: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(-u.y, u.x);
}

// ∂f/∂albedo and ∂f/∂m of the shading (shade_vjp), from ∂f/∂colour `g` at the interpolated
// normal `m` and albedo.
struct ShadeGradient {
    albedo: vec3<f32>,
    m: vec3<f32>,
}

fn shade_vjp(g: vec3<f32>, m: vec3<f32>, albedo: vec3<f32>) -> ShadeGradient {
    let ambient = backward.towards_camera.w;
    let diffuse = backward.material.x;
    let specular = backward.material.y;
    let shininess = backward.material.z;
    let d = backward.towards_camera.xyz;
    let length_m = length(m);
    var n = vec3<f32>(0.0);
    if length_m > 0.0 {
        n = m / length_m;
    }
    let raw = dot(n, d);
    let cosine = abs(raw);
    var grad = ShadeGradient(g * (ambient + diffuse * cosine), vec3<f32>(0.0));
    if raw != 0.0 && length_m > 0.0 {
        let slope = specular * shininess * pow(cosine, shininess - 1.0);
        let grad_cosine = diffuse * dot(g, albedo) + slope * (g.x + g.y + g.z);
        let grad_n = d * (grad_cosine * sign(raw));
        grad.m = (grad_n - n * dot(n, grad_n)) / length_m;
    }
    return grad;
}

// The interpolation's VJP into the vertices: b_k ∂f/∂m to corner k's normal and, with
// colours, b_k ∂f/∂albedo to its colour.
fn add_interpolation_vjp(corners: vec3<u32>, b: vec3<f32>, grad: ShadeGradient) {
    let count = backward.counts.x;
    for (var k = 0u; k < 3u; k++) {
        let gn = b[k] * grad.m;
        add_gradient(2u * count + 3u * corners[k], gn.x);
        add_gradient(2u * count + 3u * corners[k] + 1u, gn.y);
        add_gradient(2u * count + 3u * corners[k] + 2u, gn.z);
        if backward.counts.y == 1u {
            let gc = b[k] * grad.albedo;
            add_gradient(5u * count + 3u * corners[k], gc.x);
            add_gradient(5u * count + 3u * corners[k] + 1u, gc.y);
            add_gradient(5u * count + 3u * corners[k] + 2u, gc.z);
        }
    }
}

// The barycentrics' VJP (barycentrics_vjp): ∂f/∂b at `centre` into the corners' screen
// positions s0, s1, s2.
fn add_barycentric_vjp(v: vec3<u32>, s0: vec2<f32>, s1: vec2<f32>, s2: vec2<f32>, centre: vec2<f32>, b: vec3<f32>, grad_b: vec3<f32>) {
    let d0 = s0 - centre;
    let d1 = s1 - centre;
    let d2 = s2 - centre;
    let area = cross2(d1, d2) + cross2(d2, d0) + cross2(d0, d1);
    let mean = dot(b, grad_b);
    let gw = (grad_b - vec3<f32>(mean)) / area;
    add_screen_gradient(v.x, gw.y * d_right(d2) + gw.z * d_left(d1));
    add_screen_gradient(v.y, gw.x * d_left(d2) + gw.z * d_right(d0));
    add_screen_gradient(v.z, gw.x * d_right(d1) + gw.y * d_left(d0));
}

// Stages 3 and 2 backward, per covered pixel.
@compute @workgroup_size(8, 8)
fn shade_backward_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = camera.size.x;
    if id.x >= size || id.y >= size {
        return;
    }
    let p = id.y * size + id.x;
    let t = triangle_ids[p];
    let g = vec3<f32>(grad_shaded[3u * p], grad_shaded[3u * p + 1u], grad_shaded[3u * p + 2u]);
    if t == BACKGROUND || all(g == vec3<f32>(0.0)) {
        return;
    }
    let v = vec3<u32>(indices[3u * t], indices[3u * t + 1u], indices[3u * t + 2u]);
    let s0 = screen_position(vertex_position(v.x));
    let s1 = screen_position(vertex_position(v.y));
    let s2 = screen_position(vertex_position(v.z));
    let centre = pixel_centre(id.x, id.y);
    let b = barycentrics(centre, s0, s1, s2);
    let n0 = load_vertex(0u, v.x);
    let n1 = load_vertex(0u, v.y);
    let n2 = load_vertex(0u, v.z);
    let c0 = load_vertex(1u, v.x);
    let c1 = load_vertex(1u, v.y);
    let c2 = load_vertex(1u, v.z);
    let grad = shade_vjp(g, b.x * n0 + b.y * n1 + b.z * n2, b.x * c0 + b.y * c1 + b.z * c2);
    add_interpolation_vjp(v, b, grad);
    var grad_b = vec3<f32>(dot(grad.m, n0), dot(grad.m, n1), dot(grad.m, n2));
    if backward.counts.y == 1u {
        grad_b += vec3<f32>(dot(grad.albedo, c0), dot(grad.albedo, c1), dot(grad.albedo, c2));
    }
    add_barycentric_vjp(v, s0, s1, s2, centre, b, grad_b);
}
