// Stage 4 forward on the GPU: analytic edge antialiasing (see crates/gpu/src/cpu/antialias.rs
// for the definition). Each invocation computes one output pixel by examining the four pixel
// pairs it belongs to and adding the transfers that target it, so there are no write races and
// the result does not depend on scheduling. Prefixed with common.wgsl.

@group(0) @binding(4) var<storage, read> depths: array<f32>;
@group(0) @binding(5) var<storage, read> opposite: array<u32>;
@group(0) @binding(6) var<storage, read> shaded: array<f32>;
@group(0) @binding(7) var<storage, read_write> antialiased: array<f32>;

fn shaded_at(p: u32) -> vec3<f32> {
    return vec3<f32>(shaded[3u * p], shaded[3u * p + 1u], shaded[3u * p + 2u]);
}

fn centre_of(p: u32) -> vec2<f32> {
    let size = camera.size.x;
    return pixel_centre(p % size, p / size);
}

// (along, across) coordinates of a point for a horizontal or vertical pair.
fn along_across(v: vec2<f32>, horizontal: bool) -> vec2<f32> {
    if horizontal {
        return v;
    }
    return v.yx;
}

// The transfer of the pair (first, second) (first < second): x = target pixel, y = source
// pixel, z = bits of α; x = BACKGROUND when there is none.
fn pair_transfer(first: u32, second: u32, horizontal: bool) -> vec3<u32> {
    let none = vec3<u32>(BACKGROUND, 0u, 0u);
    let t_first = triangle_ids[first];
    let t_second = triangle_ids[second];
    if t_first == t_second {
        return none;
    }
    let first_is_near = t_second == BACKGROUND || (t_first != BACKGROUND && depths[first] <= depths[second]);
    var near = second;
    var far = first;
    if first_is_near {
        near = first;
        far = second;
    }
    let t = triangle_ids[near];
    let near_centre = along_across(centre_of(near), horizontal);
    var step = -1.0;
    if near < far {
        step = 1.0;
    }
    for (var k = 0u; k < 3u; k++) {
        let a = indices[3u * t + (k + 1u) % 3u];
        let b = indices[3u * t + (k + 2u) % 3u];
        let c = indices[3u * t + k];
        let sa = screen_position(vertex_position(a));
        let sb = screen_position(vertex_position(b));
        let d = sb - sa;
        if (abs(d.y) > abs(d.x)) != horizontal {
            continue;
        }
        let o = opposite[3u * t + k];
        if o != BACKGROUND {
            let so = screen_position(vertex_position(o));
            let sc = screen_position(vertex_position(c));
            if cross2(d, so - sa) * cross2(d, sc - sa) <= 0.0 {
                continue; // the neighbour does not fold behind: not a silhouette edge
            }
        }
        let ea = along_across(sa, horizontal);
        let eb = along_across(sb, horizontal);
        let span = eb.y - ea.y;
        if span == 0.0 {
            continue;
        }
        let r = (near_centre.y - ea.y) / span;
        if r < 0.0 || r > 1.0 {
            continue;
        }
        let hit = ea.x + r * (eb.x - ea.x);
        let fraction = (hit - near_centre.x) / step;
        if fraction < 0.0 || fraction > 1.0 {
            continue;
        }
        if fraction > 0.5 {
            return vec3<u32>(far, near, bitcast<u32>(fraction - 0.5));
        }
        return vec3<u32>(near, far, bitcast<u32>(0.5 - fraction));
    }
    return none;
}

@compute @workgroup_size(8, 8)
fn antialias_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = camera.size.x;
    if id.x >= size || id.y >= size {
        return;
    }
    let p = id.y * size + id.x;
    let own = shaded_at(p);
    var colour = own;
    // The four pairs p belongs to, each as (first, second) with first < second.
    var pairs: array<vec3<u32>, 4>;
    var count = 0u;
    if id.x > 0u {
        pairs[count] = vec3<u32>(p - 1u, p, 1u);
        count++;
    }
    if id.x + 1u < size {
        pairs[count] = vec3<u32>(p, p + 1u, 1u);
        count++;
    }
    if id.y > 0u {
        pairs[count] = vec3<u32>(p - size, p, 0u);
        count++;
    }
    if id.y + 1u < size {
        pairs[count] = vec3<u32>(p, p + size, 0u);
        count++;
    }
    for (var i = 0u; i < count; i++) {
        let transfer = pair_transfer(pairs[i].x, pairs[i].y, pairs[i].z == 1u);
        if transfer.x == p {
            colour += bitcast<f32>(transfer.z) * (shaded_at(transfer.y) - own);
        }
    }
    antialiased[3u * p] = colour.x;
    antialiased[3u * p + 1u] = colour.y;
    antialiased[3u * p + 2u] = colour.z;
}
