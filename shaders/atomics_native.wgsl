// Float scatter-add with native f32 atomics (SHADER_FLOAT32_ATOMIC). The gradient buffer is
// [screen x, y per vertex (2n) | normals (3n) | colours (3n)].

@group(0) @binding(9) var<storage, read_write> gradients: array<atomic<f32>>;

fn add_gradient(index: u32, value: f32) {
    if value != 0.0 {
        atomicAdd(&gradients[index], value);
    }
}
