// The transfers of the analytic edge antialiasing (see crates/gpu/src/cpu/antialias.rs for the
// definition), shared by its forward and backward kernels. Prefixed with common.wgsl.

@group(0) @binding(4) var<storage, read> depths: array<f32>;
@group(0) @binding(5) var<storage, read> opposite: array<u32>;
@group(0) @binding(6) var<storage, read> shaded: array<f32>;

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

struct Transfer {
    // The pixel that moves a share alpha of the way towards source; BACKGROUND if none.
    receiver: u32,
    source: u32,
    alpha: f32,
    // +1 when alpha = t − ½ (the receiver is the far pixel), −1 when alpha = ½ − t.
    sign: f32,
    // The silhouette edge's vertices.
    a: u32,
    b: u32,
}

// The transfer of the pair (first, second), first < second, horizontal or vertical neighbours.
fn pair_transfer(first: u32, second: u32, horizontal: bool) -> Transfer {
    var none: Transfer;
    none.receiver = BACKGROUND;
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
            return Transfer(far, near, fraction - 0.5, 1.0, a, b);
        }
        return Transfer(near, far, 0.5 - fraction, -1.0, a, b);
    }
    return none;
}

// The (up to four) pairs of pixel (x, y) as (first, second, horizontal), first < second.
fn pairs_of(x: u32, y: u32) -> array<vec3<u32>, 4> {
    let size = camera.size.x;
    let p = y * size + x;
    var pairs: array<vec3<u32>, 4>;
    for (var i = 0u; i < 4u; i++) {
        pairs[i] = vec3<u32>(BACKGROUND, BACKGROUND, 0u);
    }
    if x > 0u {
        pairs[0] = vec3<u32>(p - 1u, p, 1u);
    }
    if x + 1u < size {
        pairs[1] = vec3<u32>(p, p + 1u, 1u);
    }
    if y > 0u {
        pairs[2] = vec3<u32>(p - size, p, 0u);
    }
    if y + 1u < size {
        pairs[3] = vec3<u32>(p, p + size, 0u);
    }
    return pairs;
}
