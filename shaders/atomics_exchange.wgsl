// Float scatter-add for adapters without native f32 atomics: a compare-exchange loop on the
// bits. The gradient buffer is [screen x, y per vertex (2n) | normals (3n) | colours (3n)].

@group(0) @binding(9) var<storage, read_write> gradients: array<atomic<u32>>;

fn add_gradient(index: u32, value: f32) {
    if value == 0.0 {
        return;
    }
    var old = atomicLoad(&gradients[index]);
    loop {
        let result = atomicCompareExchangeWeak(&gradients[index], old, bitcast<u32>(bitcast<f32>(old) + value));
        if result.exchanged {
            break;
        }
        old = result.old_value;
    }
}
