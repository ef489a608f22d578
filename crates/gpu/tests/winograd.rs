//! The Winograd convolution against the direct 3×3 cross-correlation with zero padding 1 (float64
//! loops here), at sizes that are and are not multiples of the tile, at 1 × 1, and wide enough
//! that the transforms take eight tile columns at a time and then the rest one by one; and its
//! adjoint kernels with a ReLU mask against the input gradient by definition.

use meshstyle_gpu::cpu::winograd::{Epilogue, WinogradKernels, convolve};
use meshstyle_gpu::vgg::FeatureMap;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn random(len: usize, seed: u64) -> Vec<f32> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn random_map(channels: usize, height: usize, width: usize, seed: u64) -> FeatureMap {
    FeatureMap {
        channels,
        height,
        width,
        data: random(channels * height * width, seed),
    }
}

/// y[o, p] = Σ_{c, i, j} w[o, c, i, j] x[c, p + (i − 1, j − 1)], in f64.
fn direct(x: &FeatureMap, weight: &[f32], out_channels: usize) -> Vec<f64> {
    let (c_in, h, w) = (x.channels, x.height as isize, x.width as isize);
    let mut y = vec![0.0f64; out_channels * x.pixels()];
    for o in 0..out_channels {
        for py in 0..h {
            for px in 0..w {
                let mut sum = 0.0;
                for c in 0..c_in {
                    for i in 0..3 {
                        for j in 0..3 {
                            let (sy, sx) = (py + i as isize - 1, px + j as isize - 1);
                            if (0..h).contains(&sy) && (0..w).contains(&sx) {
                                let k = weight[((o * c_in + c) * 3 + i) * 3 + j] as f64;
                                sum += k * x.data
                                    [(c as isize * h + sy) as usize * w as usize + sx as usize]
                                    as f64;
                            }
                        }
                    }
                }
                y[(o * h as usize + py as usize) * w as usize + px as usize] = sum;
            }
        }
    }
    y
}

fn max_abs(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(0.0, |m, v| m.max(v.abs()))
}

#[test]
fn winograd_matches_direct_convolution_at_odd_and_even_sizes() {
    for (seed, (c, o, h, w)) in [
        (3, 5, 7, 9),
        (4, 3, 8, 6),
        (2, 2, 1, 1),
        (6, 7, 5, 2),
        (2, 3, 6, 41),
    ]
    .into_iter()
    .enumerate()
    {
        let x = random_map(c, h, w, seed as u64);
        let weight = random(o * c * 9, 100 + seed as u64);
        let bias = random(o, 200 + seed as u64);
        let reference = direct(&x, &weight, o);
        let kernels = WinogradKernels::new(&weight, c, o);
        let plain = convolve(&x, None, &kernels, Epilogue::Identity);
        assert_eq!([plain.channels, plain.height, plain.width], [o, h, w]);
        let scale = max_abs(reference.iter().copied());
        let error = max_abs(
            plain
                .data
                .iter()
                .zip(&reference)
                .map(|(a, b)| *a as f64 - b),
        );
        assert!(
            error <= 1e-5 * scale,
            "{c}→{o} at {h}×{w}: error {error} of {scale}"
        );
        let relu = convolve(&x, None, &kernels, Epilogue::BiasRelu(&bias));
        for (index, (&ours, &r)) in relu.data.iter().zip(&reference).enumerate() {
            let expected = (r + bias[index / (h * w)] as f64).max(0.0);
            assert!(
                (ours as f64 - expected).abs() <= 1e-5 * scale,
                "ReLU at {index}"
            );
        }
    }
}

/// Convolutions of several sizes started from a parallel loop, more of them than threads: a
/// thread that waits inside one convolution's parallel transforms may be handed another
/// convolution, and each must still equal its result alone. (Scheduling decides whether that
/// happens: with the scratch borrowed across the transforms, this failed in 2 of 4 runs.)
#[test]
fn convolutions_inside_a_parallel_loop_match_their_results_alone() {
    use rayon::prelude::*;
    let (c, o) = (16, 16);
    let kernels = WinogradKernels::new(&random(o * c * 9, 7), c, o);
    let inputs: Vec<FeatureMap> = (0..64)
        .map(|s| {
            let size = 16 * (1 + s as usize % 5);
            random_map(c, size, size, 300 + s)
        })
        .collect();
    let alone: Vec<FeatureMap> = inputs
        .iter()
        .map(|x| convolve(x, None, &kernels, Epilogue::Identity))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    let together: Vec<FeatureMap> = pool.install(|| {
        inputs
            .par_iter()
            .map(|x| convolve(x, None, &kernels, Epilogue::Identity))
            .collect()
    });
    assert_eq!(together, alone);
}

/// The input gradient by its definition, scattering each output's gradient to its 3×3
/// window: ∂/∂x[c, p + (i − 1, j − 1)] += w[o, c, i, j] g[o, p], in f64.
fn direct_input_gradient(
    g: &[f64],
    weight: &[f32],
    c_in: usize,
    o_count: usize,
    h: usize,
    w: usize,
) -> Vec<f64> {
    let mut grad = vec![0.0f64; c_in * h * w];
    for o in 0..o_count {
        for py in 0..h {
            for px in 0..w {
                let go = g[(o * h + py) * w + px];
                for c in 0..c_in {
                    for i in 0..3 {
                        for j in 0..3 {
                            let (sy, sx) = (py + i, px + j);
                            if (1..=h).contains(&sy) && (1..=w).contains(&sx) {
                                let k = weight[((o * c_in + c) * 3 + i) * 3 + j] as f64;
                                grad[(c * h + sy - 1) * w + sx - 1] += k * go;
                            }
                        }
                    }
                }
            }
        }
    }
    grad
}

#[test]
fn adjoint_kernels_give_the_masked_input_gradient() {
    for (c, o, h, w) in [
        (3, 4, 7, 5),
        (5, 2, 12, 10),
        (2, 3, 6, 5),
        (16, 8, 24, 20),
        (3, 64, 48, 40),
        (64, 64, 12, 10),
    ] {
        check_adjoint(c, o, h, w);
    }
}

fn check_adjoint(c: usize, o: usize, h: usize, w: usize) {
    let g = random_map(o, h, w, 2);
    let mask = random_map(o, h, w, 3);
    let weight = random(o * c * 9, 4);
    let masked: Vec<f64> = g
        .data
        .iter()
        .zip(&mask.data)
        .map(|(&g, &m)| if m > 0.0 { g as f64 } else { 0.0 })
        .collect();
    let reference = direct_input_gradient(&masked, &weight, c, o, h, w);
    let adjoint = WinogradKernels::adjoint(&weight, c, o);
    assert_eq!([adjoint.in_channels(), adjoint.out_channels()], [o, c]);
    let grad = convolve(&g, Some(&mask), &adjoint, Epilogue::Identity);
    assert_eq!([grad.channels, grad.height, grad.width], [c, h, w]);
    let scale = max_abs(reference.iter().copied());
    let error = max_abs(grad.data.iter().zip(&reference).map(|(a, b)| *a as f64 - b));
    assert!(
        error <= 1e-5 * scale,
        "{c}→{o} at {h}×{w}: error {error} of {scale}"
    );
}
