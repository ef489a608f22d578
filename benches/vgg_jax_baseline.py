"""The same computations as `cargo bench --bench style` (CPU part) in JAX on the CPU, as the
mainstream-framework baseline: VGG16 to relu4_3 forward, and forward + input gradient of
sum over all ten ReLU outputs, at 128² and 256², and the cosine nearest-neighbour search of
4096 x 4096 unit columns at C = 256 (matmul + argmax). Weights from the project's safetensors
file, f32, NCHW. Median of repeated runs after a compile warm-up.

    pip install "jax[cpu]" numpy
    python3 benches/vgg_jax_baseline.py
"""
import json
import os
import statistics
import struct
import time

import jax
import jax.numpy as jnp
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
WEIGHTS = os.path.join(HERE, "..", "assets", "weights", "vgg16_conv1_1-conv4_3.safetensors")
CONVS = ["conv1_1", "conv1_2", "conv2_1", "conv2_2", "conv3_1", "conv3_2", "conv3_3",
         "conv4_1", "conv4_2", "conv4_3"]
POOL_AFTER = {1, 3, 6}
MEAN = np.array([103.939, 116.779, 123.68], np.float32)


def load_safetensors(path):
    data = open(path, "rb").read()
    (length,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8:8 + length])
    body = data[8 + length:]
    tensors = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        start, end = info["data_offsets"]
        tensors[name] = np.frombuffer(body[start:end], np.float32).reshape(info["shape"])
    return tensors


def relus(params, rgb):
    x = 255.0 * rgb[:, ::-1] - MEAN[None, :, None, None]
    outputs = []
    for index, name in enumerate(CONVS):
        w, b = params[name]
        x = jax.lax.conv_general_dilated(x, w, (1, 1), ((1, 1), (1, 1)),
                                         dimension_numbers=("NCHW", "OIHW", "NCHW"))
        x = jax.nn.relu(x + b[None, :, None, None])
        outputs.append(x)
        if index in POOL_AFTER:
            x = jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 1, 2, 2), (1, 1, 2, 2), "VALID")
    return outputs


def timed(fn, *args):
    jax.block_until_ready(fn(*args))
    times = []
    start = time.perf_counter()
    while len(times) < 3 or (time.perf_counter() - start < 5 and len(times) < 50):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def vgg_flops(size):
    channels = [(3, 64), (64, 64), (64, 128), (128, 128), (128, 256), (256, 256), (256, 256),
                (256, 512), (512, 512), (512, 512)]
    side, flops = size, 0.0
    for index, (i, o) in enumerate(channels):
        flops += 2.0 * side * side * i * o * 9
        if index in POOL_AFTER:
            side //= 2
    return flops


def main():
    tensors = load_safetensors(WEIGHTS)
    params = {n: (jnp.asarray(tensors[n + ".weight"]), jnp.asarray(tensors[n + ".bias"])) for n in CONVS}
    forward = jax.jit(lambda rgb: relus(params, rgb)[-1])
    gradient = jax.jit(jax.grad(lambda rgb: sum(jnp.sum(r) for r in relus(params, rgb))))
    print(f"JAX {jax.__version__} on {jax.devices()[0].device_kind}, {os.cpu_count()} cores")
    rng = np.random.default_rng(1)
    for size in (128, 256):
        rgb = jnp.asarray(rng.random((1, 3, size, size), dtype=np.float32))
        flops = vgg_flops(size)
        t = timed(forward, rgb)
        print(f"jax vgg16 forward {size}²  {t * 1e3:10.1f} ms {flops / t / 1e9:8.2f} GFLOP/s")
        t = timed(gradient, rgb)
        print(f"jax vgg16 forward+backward {size}²  {t * 1e3:10.1f} ms {2 * flops / t / 1e9:8.2f} GFLOP/s")
    n, m, c = 4096, 4096, 256
    q = rng.standard_normal((c, n), dtype=np.float32)
    s = rng.standard_normal((c, m), dtype=np.float32)
    q /= np.linalg.norm(q, axis=0)
    s /= np.linalg.norm(s, axis=0)
    search = jax.jit(lambda q, s: jnp.argmax(q.T @ s, axis=1))
    t = timed(search, jnp.asarray(q), jnp.asarray(s))
    print(f"jax nn search {n}x{m} C={c}  {t * 1e3:10.1f} ms {2 * n * m * c / t / 1e9:8.2f} GFLOP/s")


if __name__ == "__main__":
    main()
