// The style losses' element-wise parts (DESIGN.md "Neural-neighbour style loss"): centring the
// evaluated render columns with the style mean, their norms, and the gradient with the nearest
// neighbours held fixed; and the pixel-weighted features of the Gram loss. Every entry point
// uses the same bindings.

struct Params {
    channels: u32,        // C
    rows: u32,            // R: evaluated render columns
    columns: u32,         // N: all render columns (h · W + w)
    style_columns: u32,   // M
    groups: u32,          // K rotation groups
    groups_x: u32,        // workgroups along x (2-D dispatch of long arrays)
    scale: f32,           // the gradient's factor: 1 / (R · |Λ|)
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> first: array<f32>;
@group(0) @binding(2) var<storage, read> second: array<f32>;
@group(0) @binding(3) var<storage, read> third: array<u32>;
@group(0) @binding(4) var<storage, read_write> result: array<f32>;

const EPS: f32 = 1e-8;

fn linear_index(id: vec3<u32>) -> u32 {
    return id.y * params.groups_x * 256u + id.x;
}

// F̃[c, q] = F[c, rows[q]] − μ[c]: `first` = F (C × N), `second` = μ, `third` = rows,
// `result` = F̃ (C × R).
@compute @workgroup_size(256, 1, 1)
fn centre(@builtin(global_invocation_id) id: vec3<u32>) {
    let e = linear_index(id);
    if e >= params.channels * params.rows {
        return;
    }
    let c = e / params.rows;
    let q = e % params.rows;
    result[e] = first[c * params.columns + third[q]] - second[c];
}

// |F̃_q| for every evaluated column: `first` = F̃, `result` = the norms (R).
@compute @workgroup_size(256, 1, 1)
fn norms(@builtin(global_invocation_id) id: vec3<u32>) {
    let q = linear_index(id);
    if q >= params.rows {
        return;
    }
    var sum = 0.0;
    for (var c = 0u; c < params.channels; c++) {
        let v = first[c * params.rows + q];
        sum = fma(v, v, sum);
    }
    result[q] = sqrt(sum);
}

// ∂L/∂F[c, rows[q]] = −scale · Σ_k w_qk (ŝ_k − cos_qk · F̃_q / |F̃_q|) / max(|F̃_q|, ε), with
// ŝ_k the normalised style column j*_k(q) (the cos term is dropped where |F̃_q| ≤ ε).
// `first` = F̃ (C × R), `second` = Ŝ (C × M), `third` = per row q: rows[q] at q, then per
// group k the words (j*, bits of the dot product F̃_q · ŝ, bits of w_qk) at R + 3 (k R + q);
// norms (as bits) at R + 3 K R + q. `result` = ∂L/∂F (C × N), zero-initialised.
@compute @workgroup_size(256, 1, 1)
fn nn_gradient(@builtin(global_invocation_id) id: vec3<u32>) {
    let e = linear_index(id);
    let r = params.rows;
    if e >= params.channels * r {
        return;
    }
    let c = e / r;
    let q = e % r;
    let norm = bitcast<f32>(third[r + 3u * params.groups * r + q]);
    let inverse = 1.0 / max(norm, EPS);
    let f = first[e];
    var sum = 0.0;
    for (var k = 0u; k < params.groups; k++) {
        let at = r + 3u * (k * r + q);
        let j = third[at];
        let dot = bitcast<f32>(third[at + 1u]);
        let w = bitcast<f32>(third[at + 2u]);
        var along = 0.0;
        if norm > EPS {
            along = dot * inverse * inverse;
        }
        sum += w * (second[c * params.style_columns + j] - along * f);
    }
    result[c * params.columns + third[q]] = -params.scale * inverse * sum;
}

// F W, the features with each column scaled by its pixel's weight (the weighted Gram matrix's
// factor): `first` = F (C × N), `second` = w (N), `result` = F W (C × N).
@compute @workgroup_size(256, 1, 1)
fn weigh_columns(@builtin(global_invocation_id) id: vec3<u32>) {
    let e = linear_index(id);
    if e >= params.channels * params.columns {
        return;
    }
    result[e] = first[e] * second[e % params.columns];
}
