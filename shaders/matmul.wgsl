// Tiled matrix products for the style losses: out = α · A B, with A (m × k) and B (k × n) read
// through strides (so transposes are free), and the cosine nearest-neighbour search: for each
// row of A B, the column of largest value in [column_start, column_end) (first on ties).
// A workgroup of 16 × 16 invocations owns a 64 × 64 tile, 4 × 4 outputs per invocation, and
// stages 16-deep slices of A and B in workgroup memory.

struct Product {
    m: u32,
    n: u32,
    k: u32,
    a_row: u32,         // A[i, l] = a[i · a_row + l · a_col]
    a_col: u32,
    b_row: u32,         // B[l, j] = b[l · b_row + j · b_col]
    b_col: u32,
    alpha: f32,
    column_start: u32,  // the search's column range
    column_end: u32,
    out_row: u32,       // out[i, j] = out[i · out_row + j]
    _pad: u32,
}

@group(0) @binding(0) var<uniform> product: Product;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
@group(0) @binding(4) var<storage, read_write> best_index: array<u32>;

const BLOCK: u32 = 64u;
const DEPTH: u32 = 16u;

var<workgroup> a_tile: array<f32, 1024>;  // DEPTH × BLOCK, a_tile[l][i]
var<workgroup> b_tile: array<f32, 1024>;  // DEPTH × BLOCK, b_tile[l][j]
var<workgroup> reduce_value: array<f32, 1024>;  // BLOCK rows × 16 candidates
var<workgroup> reduce_index: array<u32, 1024>;

// The 4 × 4 outputs of invocation `local` in the tile at (row0, col0).
fn tile_product(row0: u32, col0: u32, local: vec2<u32>, lane: u32) -> array<f32, 16> {
    var acc: array<f32, 16>;
    for (var l0 = 0u; l0 < product.k; l0 += DEPTH) {
        for (var e = lane; e < DEPTH * BLOCK; e += 256u) {
            let l = l0 + e / BLOCK;
            let i = row0 + e % BLOCK;
            let j = col0 + e % BLOCK;
            var va = 0.0;
            var vb = 0.0;
            if l < product.k && i < product.m {
                va = a[i * product.a_row + l * product.a_col];
            }
            if l < product.k && j < product.n {
                vb = b[l * product.b_row + j * product.b_col];
            }
            a_tile[e] = va;
            b_tile[e] = vb;
        }
        workgroupBarrier();
        for (var l = 0u; l < DEPTH; l++) {
            var ra: array<f32, 4>;
            var rb: array<f32, 4>;
            for (var r = 0u; r < 4u; r++) {
                ra[r] = a_tile[l * BLOCK + local.y * 4u + r];
                rb[r] = b_tile[l * BLOCK + local.x * 4u + r];
            }
            for (var r = 0u; r < 4u; r++) {
                for (var c = 0u; c < 4u; c++) {
                    acc[r * 4u + c] = fma(ra[r], rb[c], acc[r * 4u + c]);
                }
            }
        }
        workgroupBarrier();
    }
    return acc;
}

// out = α A B.
@compute @workgroup_size(16, 16, 1)
fn matmul(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let row0 = group.y * BLOCK;
    let col0 = group.x * BLOCK;
    let acc = tile_product(row0, col0, local.xy, lane);
    for (var r = 0u; r < 4u; r++) {
        for (var c = 0u; c < 4u; c++) {
            let i = row0 + local.y * 4u + r;
            let j = col0 + local.x * 4u + c;
            if i < product.m && j < product.n {
                out[i * product.out_row + j] = product.alpha * acc[r * 4u + c];
            }
        }
    }
}

fn better(value: f32, index: u32, best: f32, best_at: u32) -> bool {
    return value > best || (value == best && index < best_at);
}

// For each row i of A B in this workgroup's 64 rows: best_index[i] = argmax_j over the column
// range, out[i] = that maximum.
@compute @workgroup_size(16, 16, 1)
fn row_argmax(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let row0 = group.x * BLOCK;
    var best: array<f32, 4>;
    var best_at: array<u32, 4>;
    for (var r = 0u; r < 4u; r++) {
        best[r] = -3.0e38;
        best_at[r] = 0xffffffffu;
    }
    for (var col0 = product.column_start; col0 < product.column_end; col0 += BLOCK) {
        let acc = tile_product(row0, col0, local.xy, lane);
        for (var c = 0u; c < 4u; c++) {
            let j = col0 + local.x * 4u + c;
            if j < product.column_end {
                for (var r = 0u; r < 4u; r++) {
                    if better(acc[r * 4u + c], j, best[r], best_at[r]) {
                        best[r] = acc[r * 4u + c];
                        best_at[r] = j;
                    }
                }
            }
        }
    }
    for (var r = 0u; r < 4u; r++) {
        reduce_value[(local.y * 4u + r) * 16u + local.x] = best[r];
        reduce_index[(local.y * 4u + r) * 16u + local.x] = best_at[r];
    }
    workgroupBarrier();
    if lane < BLOCK && row0 + lane < product.m {
        var value = reduce_value[lane * 16u];
        var index = reduce_index[lane * 16u];
        for (var t = 1u; t < 16u; t++) {
            let v = reduce_value[lane * 16u + t];
            let at = reduce_index[lane * 16u + t];
            if better(v, at, value, index) {
                value = v;
                index = at;
            }
        }
        out[row0 + lane] = value;
        best_index[row0 + lane] = index;
    }
}
