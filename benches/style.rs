//! Feature-net and style-loss benchmarks: VGG16 forward, and forward + backward (input
//! gradient), to relu4_3 at 128² and 256², and the cosine nearest-neighbour search of 4096
//! render against 4096 style features at C = 256, on the CPU backend and on the wgpu adapter
//! present (its name is printed), in ms and GFLOP/s (2 · multiply-adds; the backward counts the
//! input-gradient convolutions only, as the weights are frozen).
//!
//! A software adapter (lavapipe) takes tens of seconds per 256² pass, so each case runs a
//! warm-up and then repeats until 3 runs or 5 s (once, when the warm-up took over 5 s),
//! reporting the median: a plain harness rather
//! than criterion's 10+ samples. GPU figures include the upload of the image and the readback
//! of the gradient.
//!
//! The `iteration` rows time one whole draft iteration on the CPU backends (Spot, the Great
//! Wave, the draft preset's finest level at 128² and 256²): render, the style loss with its
//! gradient through VGG16, the renderer's backward, the two solves with M and the shape
//! constraints. It is the difference between runs of 12 and 2 iterations over 10, so the
//! level's setup (factorisation, style target, evaluations) cancels. The `guided` rows are the
//! same at 128² with an `around:0,1,0` orientation field over K = 1 and K = 8 rotations of the
//! style (Sec. 3.3): the field's flat render, the per-pixel weights and K searches per layer.
//!
//! `cargo bench --bench style` (`-- cpu`, `-- gpu` or `-- iteration` for one part).

use std::sync::Arc;
use std::time::{Duration, Instant};

use meshstyle_app::style_image::default_style;
use meshstyle_app::stylize::DEFAULT_MESH;
use meshstyle_app::stylize::config::{Level, preset};
use meshstyle_app::stylize::optimize::{Job, optimise};
use meshstyle_app::stylize::progress::{Mode, Reporter};
use meshstyle_geom::measure::enclosed_volume;
use meshstyle_geom::orientation::{OrientationSpec, orientation_field};
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::cpu::style::nearest_neighbours;
use meshstyle_gpu::cpu::vgg;
use meshstyle_gpu::vgg::{CONVOLUTIONS, FeatureMap, LAYERS, VggWeights, pool_after};
use meshstyle_gpu::wgpu_backend::style::GpuStyle;
use meshstyle_gpu::wgpu_backend::vgg::GpuVgg;
use meshstyle_gpu::{CpuRenderer, GpuContext};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Median wall time of `run` after one warm-up, over at least 3 runs or 5 s; a single run when
/// the warm-up alone took over 5 s (software adapters).
fn time(mut run: impl FnMut()) -> Duration {
    let warm_up = Instant::now();
    run();
    let minimum = if warm_up.elapsed() > Duration::from_secs(5) {
        1
    } else {
        3
    };
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < minimum || (start.elapsed() < Duration::from_secs(5) && times.len() < 50) {
        let t = Instant::now();
        run();
        times.push(t.elapsed());
    }
    times.sort();
    times[times.len() / 2]
}

/// Floating-point operations of VGG16's convolutions to relu4_3 on a size² input.
fn vgg_flops(size: usize) -> f64 {
    let mut side = size;
    let mut flops = 0.0;
    for (index, (_, inputs, outputs)) in CONVOLUTIONS.iter().enumerate() {
        flops += 2.0 * (side * side * inputs * outputs * 9) as f64;
        if pool_after(index) {
            side /= 2;
        }
    }
    flops
}

fn report(name: &str, elapsed: Duration, flops: f64) {
    println!(
        "{name:<44} {:>10.1} ms {:>8.2} GFLOP/s",
        elapsed.as_secs_f64() * 1e3,
        flops / elapsed.as_secs_f64() / 1e9
    );
}

fn image(size: usize) -> FeatureMap {
    let mut rng = Pcg64::seed_from_u64(1);
    FeatureMap {
        channels: 3,
        height: size,
        width: size,
        data: (0..3 * size * size)
            .map(|_| rng.random_range(0.0..1.0))
            .collect(),
    }
}

/// Unit-length random columns, `channels × n` row-major.
fn unit_columns(channels: usize, n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut data: Vec<f32> = (0..channels * n)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    for j in 0..n {
        let norm = (0..channels)
            .map(|c| data[c * n + j].powi(2))
            .sum::<f32>()
            .sqrt();
        (0..channels).for_each(|c| data[c * n + j] /= norm);
    }
    data
}

/// All ten layers' gradients: ones, as a stand-in for ∂L/∂relu.
fn unit_grads(tape: &vgg::Tape) -> Vec<(usize, FeatureMap)> {
    (0..LAYERS.len())
        .map(|i| {
            let y = tape.output(i);
            let mut g = FeatureMap::zeros(y.channels, y.height, y.width);
            g.data.fill(1.0);
            (i, g)
        })
        .collect()
}

const SEARCH: (usize, usize, usize) = (4096, 4096, 256);

fn bench_cpu(weights: &VggWeights) {
    println!("CPU ({} threads)", rayon::current_num_threads());
    let net = vgg::CpuVgg::new(weights);
    for size in [128, 256] {
        let input = image(size);
        let flops = vgg_flops(size);
        report(
            &format!("cpu vgg16 forward {size}²"),
            time(|| drop(net.forward_with_tape(&input, 9))),
            flops,
        );
        report(
            &format!("cpu vgg16 forward+backward {size}²"),
            time(|| {
                let tape = net.forward_with_tape(&input, 9);
                drop(net.backward(&tape, &unit_grads(&tape)));
            }),
            2.0 * flops,
        );
    }
    let (n, m, c) = SEARCH;
    let (queries, style) = (unit_columns(c, n, 2), unit_columns(c, m, 3));
    report(
        &format!("cpu nn search {n}x{m} C={c}"),
        time(|| drop(nearest_neighbours(&queries, n, &style, m, 0..m))),
        2.0 * (n * m * c) as f64,
    );
}

fn bench_gpu(weights: &VggWeights) {
    let context = match GpuContext::new() {
        Ok(context) => Arc::new(context),
        Err(error) => {
            println!("no GPU benchmarks: {error}");
            return;
        }
    };
    println!("GPU: {}", context.describe());
    let vgg = GpuVgg::new(&context, weights).unwrap();
    for size in [128, 256] {
        let input = image(size);
        let flops = vgg_flops(size);
        report(
            &format!("gpu vgg16 forward {size}²"),
            time(|| {
                let tape = vgg.forward(&context, &input, 9).unwrap();
                drop(tape.output(9).download(&context).unwrap());
            }),
            flops,
        );
        let tape = vgg.forward(&context, &input, 9).unwrap();
        let ones: Vec<meshstyle_gpu::wgpu::Buffer> = (0..LAYERS.len())
            .map(|i| {
                let y = tape.output(i);
                let words = vec![1.0f32.to_bits(); y.channels * y.pixels()];
                meshstyle_gpu::wgpu_backend::buffers::storage(&context, "ones", &words).unwrap()
            })
            .collect();
        let grads: Vec<(usize, &meshstyle_gpu::wgpu::Buffer)> = ones.iter().enumerate().collect();
        report(
            &format!("gpu vgg16 forward+backward {size}²"),
            time(|| {
                let tape = vgg.forward(&context, &input, 9).unwrap();
                drop(vgg.backward(&context, &tape, &grads).unwrap());
            }),
            2.0 * flops,
        );
    }
    let style = GpuStyle::new(context, weights).unwrap();
    let (n, m, c) = SEARCH;
    let (queries, normalised) = (unit_columns(c, n, 2), unit_columns(c, m, 3));
    report(
        &format!("gpu nn search {n}x{m} C={c}"),
        time(|| {
            drop(
                style
                    .nearest_neighbours(&queries, n, &normalised, m)
                    .unwrap(),
            )
        }),
        2.0 * (n * m * c) as f64,
    );
}

/// One draft iteration at `size`², from the difference of a 12- and a 2-iteration level;
/// guided by an `around:0,1,0` orientation field over K = `rotations` copies of the style
/// where `rotations` is given.
fn draft_iteration(style: &CpuStyle, size: u32, rotations: Option<usize>) -> Duration {
    let mesh = meshstyle_geom::io::obj::parse(DEFAULT_MESH, std::path::Path::new("spot.obj"))
        .expect("the embedded mesh");
    let image = default_style();
    let finest = preset("draft").expect("a preset").levels[1].clone();
    let field = rotations.map(|_| {
        orientation_field(&mesh, &OrientationSpec::Around(glam::Vec3::Y)).expect("a field")
    });
    let run = |iterations: usize| {
        let config = meshstyle_app::stylize::config::Config {
            resolution: size,
            levels: vec![Level {
                iterations,
                scale: 1.0,
                ..finest.clone()
            }],
            evaluation_points: 1,
            orientation_rotations: rotations,
            ..preset("draft").expect("a preset")
        };
        let job = Job {
            mesh: &mesh,
            style: &image,
            config: &config,
            user_mask: None,
            seed: 7,
            mask_seed: 7,
            input_volume: enclosed_volume(&mesh),
            framing: None,
            coherency: None,
            orientation: field.as_deref(),
        };
        optimise(&CpuRenderer, style, &job, &Reporter::new(Mode::Quiet)).expect("optimises");
    };
    let (short, long) = (time(|| run(2)), time(|| run(12)));
    long.saturating_sub(short) / 10
}

fn bench_iteration(weights: &VggWeights) {
    let style = CpuStyle::new(weights);
    let row = |name: String, elapsed: Duration| {
        println!("{name:<44} {:>10.1} ms", elapsed.as_secs_f64() * 1e3);
    };
    for size in [128, 256] {
        row(
            format!("cpu draft iteration {size}²"),
            draft_iteration(&style, size, None),
        );
    }
    // Orientation control's cost (Sec. 3.3): K searches per layer and the flat field render.
    for rotations in [1, 8] {
        row(
            format!("cpu draft iteration 128² guided K={rotations}"),
            draft_iteration(&style, 128, Some(rotations)),
        );
    }
}

fn main() {
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let wanted = |name: &str| only.is_empty() || only.iter().any(|o| o == name);
    let weights = VggWeights::embedded();
    if wanted("cpu") {
        bench_cpu(&weights);
    }
    if wanted("cpu") || wanted("iteration") {
        bench_iteration(&weights);
    }
    if wanted("gpu") {
        bench_gpu(&weights);
    }
}
