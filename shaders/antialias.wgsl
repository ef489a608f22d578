// Stage 4 forward on the GPU: each invocation computes one output pixel by examining the four
// pixel pairs it belongs to and adding the transfers that target it, so there are no write
// races and the result does not depend on scheduling.
// Prefixed with common.wgsl and antialias_pairs.wgsl.

@group(0) @binding(7) var<storage, read_write> antialiased: array<f32>;

@compute @workgroup_size(8, 8)
fn antialias_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = camera.size.x;
    if id.x >= size || id.y >= size {
        return;
    }
    let p = id.y * size + id.x;
    let own = shaded_at(p);
    var colour = own;
    let pairs = pairs_of(id.x, id.y);
    for (var i = 0u; i < 4u; i++) {
        if pairs[i].x == BACKGROUND {
            continue;
        }
        let transfer = pair_transfer(pairs[i].x, pairs[i].y, pairs[i].z == 1u);
        if transfer.receiver == p {
            colour += transfer.alpha * (shaded_at(transfer.source) - own);
        }
    }
    antialiased[3u * p] = colour.x;
    antialiased[3u * p + 1u] = colour.y;
    antialiased[3u * p + 2u] = colour.z;
}
