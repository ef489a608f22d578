// VGG16 on the GPU (DESIGN.md "Feature net"): the tiled 3×3 convolution (+ bias + ReLU), 2×2
// max-pool forward and backward, the ReLU mask, accumulation and the Caffe preprocessing with
// its adjoint. Maps are CHW f32. Every entry point uses the same bindings; each says what its
// `first`, `second`, `third` and `result` hold.

struct Params {
    channels: u32,      // input channels C
    out_channels: u32,  // output channels O (convolution)
    height: u32,        // input height H
    width: u32,         // input width W
    relu: u32,          // convolution: 1 adds the bias and applies the ReLU
    count: u32,         // element-wise kernels: the number of elements
    groups_x: u32,      // element-wise kernels: workgroups along x (2-D dispatch of long arrays)
    slice_pixels: u32,  // conv3x3_small: invocations per channel slice, a power of two ≥ H·W
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> first: array<f32>;
@group(0) @binding(2) var<storage, read> second: array<f32>;
@group(0) @binding(3) var<storage, read> third: array<f32>;
@group(0) @binding(4) var<storage, read_write> result: array<f32>;

const TILE: u32 = 16u;          // output pixels per workgroup side
const PATCH: u32 = 18u;         // the tile plus its one-pixel halo
const CHUNK: u32 = 8u;          // input channels staged per pass
const OUT_PER: u32 = 16u;       // output channels per invocation

var<workgroup> staged: array<f32, 2592>;   // CHUNK × PATCH × PATCH
var<workgroup> taps: array<f32, 1152>;    // OUT_PER × CHUNK × 9

// y[o] = Σ_c Σ_ij w[o, c, i, j] · x[c, y + i − 1, x + j − 1] (+ bias, ReLU): `first` = x,
// `second` = weights (O × C × 3 × 3), `third` = bias, `result` = y (O × H × W). A workgroup
// computes a 16 × 16 tile for 16 output channels (one per accumulator of each invocation),
// staging 8 input channels of the haloed tile and their weights in workgroup memory per pass.
@compute @workgroup_size(16, 16, 1)
fn conv3x3(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let h = params.height;
    let w = params.width;
    let c_total = params.channels;
    let o_total = params.out_channels;
    let o0 = group.z * OUT_PER;
    let x = group.x * TILE + local.x;
    let y = group.y * TILE + local.y;
    var acc: array<f32, 16>;
    for (var c0 = 0u; c0 < c_total; c0 += CHUNK) {
        for (var i = lane; i < CHUNK * PATCH * PATCH; i += 256u) {
            let c = c0 + i / (PATCH * PATCH);
            let r = i % (PATCH * PATCH);
            let gy = i32(group.y * TILE + r / PATCH) - 1;
            let gx = i32(group.x * TILE + r % PATCH) - 1;
            var v = 0.0;
            if c < c_total && gy >= 0 && gy < i32(h) && gx >= 0 && gx < i32(w) {
                v = first[(c * h + u32(gy)) * w + u32(gx)];
            }
            staged[i] = v;
        }
        for (var i = lane; i < OUT_PER * CHUNK * 9u; i += 256u) {
            let o = o0 + i / (CHUNK * 9u);
            let c = c0 + (i % (CHUNK * 9u)) / 9u;
            var v = 0.0;
            if o < o_total && c < c_total {
                v = second[(o * c_total + c) * 9u + i % 9u];
            }
            taps[i] = v;
        }
        workgroupBarrier();
        for (var c = 0u; c < CHUNK; c++) {
            for (var t = 0u; t < 9u; t++) {
                let v = staged[(c * PATCH + local.y + t / 3u) * PATCH + local.x + t % 3u];
                for (var o = 0u; o < OUT_PER; o++) {
                    acc[o] = fma(v, taps[(o * CHUNK + c) * 9u + t], acc[o]);
                }
            }
        }
        workgroupBarrier();
    }
    if x >= w || y >= h {
        return;
    }
    for (var o = 0u; o < OUT_PER; o++) {
        if o0 + o < o_total {
            var v = acc[o];
            if params.relu == 1u {
                v = max(v + third[o0 + o], 0.0);
            }
            result[((o0 + o) * h + y) * w + x] = v;
        }
    }
}

const SMALL_OUT: u32 = 8u;       // output channels per invocation of conv3x3_small

// The convolution of `conv3x3` on maps smaller than its 16 × 16 tile (the deep layers of small
// renders), where most of a tile's invocations would idle (15 of 16 on a 4 × 4 map). The 256
// invocations of a workgroup are 256 / slice_pixels channel slices, an invocation per pixel in
// each; an invocation computes SMALL_OUT consecutive output channels, reading the map and the
// weights directly (both small enough to stay in cache).
@compute @workgroup_size(256, 1, 1)
fn conv3x3_small(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let h = params.height;
    let w = params.width;
    let c_total = params.channels;
    let pixel = lane % params.slice_pixels;
    let o0 = (group.x * (256u / params.slice_pixels) + lane / params.slice_pixels) * SMALL_OUT;
    if pixel >= h * w || o0 >= params.out_channels {
        return;
    }
    let count = min(SMALL_OUT, params.out_channels - o0);
    let y = pixel / w;
    let x = pixel % w;
    var acc: array<f32, 8>;
    for (var c = 0u; c < c_total; c++) {
        for (var t = 0u; t < 9u; t++) {
            let gy = i32(y + t / 3u) - 1;
            let gx = i32(x + t % 3u) - 1;
            if gy < 0 || gy >= i32(h) || gx < 0 || gx >= i32(w) {
                continue;
            }
            let v = first[(c * h + u32(gy)) * w + u32(gx)];
            for (var o = 0u; o < count; o++) {
                acc[o] = fma(v, second[((o0 + o) * c_total + c) * 9u + t], acc[o]);
            }
        }
    }
    for (var o = 0u; o < count; o++) {
        var v = acc[o];
        if params.relu == 1u {
            v = max(v + third[o0 + o], 0.0);
        }
        result[((o0 + o) * h + y) * w + x] = v;
    }
}

// The first maximum (reading order) of the 2 × 2 window at pooled pixel (px, py) of channel c.
fn window_argmax(c: u32, px: u32, py: u32) -> u32 {
    let base = (c * params.height + 2u * py) * params.width + 2u * px;
    var best = base;
    for (var k = 1u; k < 4u; k++) {
        let at = base + (k / 2u) * params.width + k % 2u;
        if first[at] > first[best] {
            best = at;
        }
    }
    return best;
}

// 2 × 2 max-pool, stride 2, floor: `first` = x (C × H × W), `result` = (C × ⌊H/2⌋ × ⌊W/2⌋).
@compute @workgroup_size(8, 8, 1)
fn max_pool(@builtin(global_invocation_id) id: vec3<u32>) {
    let pw = params.width / 2u;
    let ph = params.height / 2u;
    if id.x >= pw || id.y >= ph || id.z >= params.channels {
        return;
    }
    result[(id.z * ph + id.y) * pw + id.x] = first[window_argmax(id.z, id.x, id.y)];
}

// The max-pool backward: each window's gradient goes to its maximum. `first` = x, `second` =
// the pooled gradient, `result` = ∂/∂x, zero-initialised (an odd last row or column stays 0).
@compute @workgroup_size(8, 8, 1)
fn max_pool_backward(@builtin(global_invocation_id) id: vec3<u32>) {
    let pw = params.width / 2u;
    let ph = params.height / 2u;
    if id.x >= pw || id.y >= ph || id.z >= params.channels {
        return;
    }
    result[window_argmax(id.z, id.x, id.y)] = second[(id.z * ph + id.y) * pw + id.x];
}

fn linear_index(id: vec3<u32>) -> u32 {
    return id.y * params.groups_x * 256u + id.x;
}

// ∂/∂z = ∂/∂y ⊙ [y > 0] in place: `first` = y, `result` = the gradient.
@compute @workgroup_size(256, 1, 1)
fn relu_mask(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = linear_index(id);
    if i < params.count && first[i] <= 0.0 {
        result[i] = 0.0;
    }
}

// result += first.
@compute @workgroup_size(256, 1, 1)
fn accumulate(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = linear_index(id);
    if i < params.count {
        result[i] += first[i];
    }
}

// RGB [0, 1] → BGR · 255 − mean; `first` = RGB, count = pixels.
@compute @workgroup_size(256, 1, 1)
fn preprocess(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = linear_index(id);
    let n = params.count;
    var mean = array<f32, 3>(103.939, 116.779, 123.68);
    if i < n {
        for (var c = 0u; c < 3u; c++) {
            result[c * n + i] = 255.0 * first[(2u - c) * n + i] - mean[c];
        }
    }
}

// The adjoint of `preprocess`: ∂/∂RGB = 255 · flip(∂/∂BGR).
@compute @workgroup_size(256, 1, 1)
fn preprocess_backward(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = linear_index(id);
    let n = params.count;
    if i < n {
        for (var c = 0u; c < 3u; c++) {
            result[c * n + i] = 255.0 * first[(2u - c) * n + i];
        }
    }
}
