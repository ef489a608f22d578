//! VGG16 and the style losses on the GPU: against the fixtures (tolerances of
//! tests/fixtures/README.md §6, 1e-4 for GPU losses) and against the CPU backend on the same
//! inputs (odd sizes, rotation groups with per-pixel weights, subsampling). They need a wgpu
//! adapter; without one they fail with the message of `GpuContext::new` and a pointer to
//! scripts/test, which installs one (Debian: mesa-vulkan-drivers libvulkan1), so CI always runs
//! them on lavapipe.

mod common;

use std::sync::Arc;

use common::style_checks::check_loss_fixtures;
use common::{Fixture, fixtures, relative_max_error};
use common::{noise_image, random_pixel_weights};
use meshstyle_gpu::GpuContext;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::style::{LossKind, StyleBackend, Subsample, rotate90};
use meshstyle_gpu::vgg::{FeatureMap, LAYERS, VggWeights};
use meshstyle_gpu::wgpu_backend::style::GpuStyle;
use meshstyle_gpu::wgpu_backend::vgg::GpuVgg;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn context() -> Arc<GpuContext> {
    Arc::new(common::gpu_context())
}

#[test]
fn gpu_activations_and_input_gradients_match_the_vgg_fixtures() {
    let context = context();
    let vgg = GpuVgg::new(&context, &VggWeights::embedded()).unwrap();
    for path in fixtures("vgg_", &[]) {
        let fixture = Fixture::open(&path);
        let tape = vgg
            .forward(&context, &fixture.map("input"), LAYERS.len() - 1)
            .unwrap();
        for (index, layer) in LAYERS.iter().enumerate() {
            let ours = tape.output(index).download(&context).unwrap();
            let reference = fixture.map(layer);
            assert_eq!(
                [ours.channels, ours.height, ours.width],
                [reference.channels, reference.height, reference.width]
            );
            let error = relative_max_error(&ours.data, &reference.data);
            assert!(
                error <= 1e-4,
                "{}: {layer}: relative error {error}",
                path.display()
            );
        }
        let r: Vec<(usize, FeatureMap)> = LAYERS
            .iter()
            .enumerate()
            .map(|(i, layer)| (i, fixture.map(&format!("R.{layer}"))))
            .collect();
        let buffers: Vec<wgpu::Buffer> = r
            .iter()
            .map(|(_, map)| {
                meshstyle_gpu::wgpu_backend::buffers::storage(
                    &context,
                    "R",
                    &meshstyle_gpu::wgpu_backend::buffers::float_words(&map.data),
                )
                .unwrap()
            })
            .collect();
        let grads: Vec<(usize, &wgpu::Buffer)> = buffers.iter().enumerate().collect();
        let ours = vgg.backward(&context, &tape, &grads).unwrap();
        let error = relative_max_error(&ours.data, &fixture.map("grad_input").data);
        assert!(
            error <= 1e-3,
            "{}: grad_input relative error {error}",
            path.display()
        );
    }
}

#[test]
fn gpu_neural_neighbour_loss_matches_the_fixtures() {
    let backend = GpuStyle::new(context(), &VggWeights::embedded()).unwrap();
    check_loss_fixtures(&backend, LossKind::NeuralNeighbour, 1e-4);
}

#[test]
fn gpu_gram_loss_matches_the_fixtures() {
    let backend = GpuStyle::new(context(), &VggWeights::embedded()).unwrap();
    check_loss_fixtures(&backend, LossKind::Gram, 1e-4);
}

/// The same weighted, rotated, subsampled loss at an odd size on both backends: the same
/// matches, losses to 1e-4, gradients to 1e-3 of their largest entry.
#[test]
fn gpu_matches_cpu_on_weighted_rotations_at_an_odd_size() {
    let weights = VggWeights::embedded();
    let gpu = GpuStyle::new(context(), &weights).unwrap();
    let cpu = CpuStyle::new(&weights);
    let style = noise_image(22, 30, 1);
    let rotations: Vec<FeatureMap> = (0..4).map(|k| rotate90(&style, k)).collect();
    let image = noise_image(37, 29, 2);
    let pixel_weights = random_pixel_weights(4, 37, 29, 3);
    let subsample = Subsample {
        max_style_columns: Some(700),
        max_render_columns: Some(500),
        seed: 4,
    };
    for kind in [LossKind::NeuralNeighbour, LossKind::Gram] {
        let layers = [0, 2, 4, 7];
        let groups = [0, 1, 2, 3];
        let gpu_target = gpu
            .target(kind, &layers, &rotations, &groups, subsample)
            .unwrap();
        let cpu_target = cpu
            .target(kind, &layers, &rotations, &groups, subsample)
            .unwrap();
        assert_eq!(gpu_target.target.layers.len(), cpu_target.layers.len());
        let weights = Some(&pixel_weights);
        let (gpu_value, gpu_gradient) = gpu.loss(&gpu_target, &image, weights, 9).unwrap();
        let (cpu_value, cpu_gradient) = cpu.loss(&cpu_target, &image, weights, 9).unwrap();
        for (layer, (g, c)) in gpu_value
            .per_layer
            .iter()
            .zip(&cpu_value.per_layer)
            .enumerate()
        {
            assert!(
                (g - c).abs() <= 1e-4 * c.abs(),
                "{kind:?} layer {layer}: {g} vs {c}"
            );
        }
        // Noise inputs have no near ties, so the matches agree exactly.
        assert_eq!(gpu_value.indices, cpu_value.indices, "{kind:?} matches");
        let error = relative_max_error(&gpu_gradient.data, &cpu_gradient.data);
        assert!(error <= 1e-3, "{kind:?}: gradient relative error {error}");
        // The value-only op gives the same value as the op with the gradient, on each backend.
        let gpu_alone = gpu.loss_value(&gpu_target, &image, weights, 9).unwrap();
        let cpu_alone = cpu.loss_value(&cpu_target, &image, weights, 9).unwrap();
        assert_eq!(gpu_alone, gpu_value, "{kind:?}: GPU loss_value");
        assert_eq!(cpu_alone, cpu_value, "{kind:?}: CPU loss_value");
    }
}

/// The search kernel alone against the CPU's blocked GEMMs, at sizes that are not multiples of
/// its 64 × 64 tiles or its 16-deep slices: the same matches and best dot products.
#[test]
fn gpu_nearest_neighbours_match_the_cpu_search() {
    let gpu = GpuStyle::new(context(), &VggWeights::embedded()).unwrap();
    let (n, m, c) = (301, 517, 37);
    let columns = |count: usize, seed: u64| {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..c * count)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect::<Vec<f32>>()
    };
    let (queries, style) = (columns(n, 1), columns(m, 2));
    let (gpu_indices, gpu_dots) = gpu.nearest_neighbours(&queries, n, &style, m).unwrap();
    let (cpu_indices, cpu_dots) =
        meshstyle_gpu::cpu::style::nearest_neighbours(&queries, n, &style, m, 0..m);
    assert_eq!(gpu_indices, cpu_indices);
    for (g, c) in gpu_dots.iter().zip(&cpu_dots) {
        assert!((g - c).abs() <= 1e-4 * c.abs().max(1.0), "{g} vs {c}");
    }
}

/// A search over more render columns than one axis of workgroups can cover (64 rows each) is
/// refused with the limit's name, instead of wgpu's panic.
#[test]
fn a_search_past_the_workgroup_limit_is_an_error() {
    let gpu = GpuStyle::new(context(), &VggWeights::embedded()).unwrap();
    let limit = gpu.context.limits.max_compute_workgroups_per_dimension as usize;
    let n = 64 * limit + 1;
    let error = gpu
        .nearest_neighbours(&vec![1.0; n], n, &[1.0], 1)
        .unwrap_err();
    let message = error.to_string();
    assert!(
        message.contains("max_compute_workgroups_per_dimension")
            && message.contains(&format!("needs {} workgroups along one axis", limit + 1)),
        "{message}"
    );
}

/// Style inputs and renders a target cannot be built or measured from are errors naming the
/// problem on both backends (the CPU indexed past the end, the GPU dispatched garbage).
#[test]
fn unusable_style_inputs_are_errors_on_both_backends() {
    let weights = VggWeights::embedded();
    let gpu = GpuStyle::new(context(), &weights).unwrap();
    let cpu = CpuStyle::new(&weights);
    let image = noise_image(16, 16, 1);
    let two_channels = FeatureMap::zeros(2, 16, 16);
    let nn = LossKind::NeuralNeighbour;
    // (layers, images, groups, the error)
    type Case<'a> = (&'a [usize], Vec<FeatureMap>, &'a [usize], &'a str);
    let cases: [Case; 6] = [
        (&[0], vec![], &[], "0 style images in 0 rotation groups"),
        (&[], vec![image.clone()], &[0], "no VGG16 layers"),
        (&[10], vec![image.clone()], &[0], "past VGG16's 10 layers"),
        (
            &[0],
            vec![image.clone(), image.clone()],
            &[0, 2],
            "rotation group 1 has no style image",
        ),
        (&[0], vec![two_channels], &[0], "it takes RGB"),
        (
            &[7],
            vec![noise_image(4, 4, 2)],
            &[0],
            "style image 0 is 4×4 px: relu4_1 needs at least 8×8",
        ),
    ];
    for (layers, images, groups, expected) in &cases {
        let subsample = Subsample::default();
        let cpu_error = cpu
            .target(nn, layers, images, groups, subsample)
            .unwrap_err();
        let gpu_error = gpu
            .target(nn, layers, images, groups, subsample)
            .err()
            .unwrap();
        for error in [cpu_error.to_string(), gpu_error.to_string()] {
            assert!(error.contains(expected), "{error}");
        }
    }
    let small = noise_image(6, 6, 3);
    let expected = "the render is 6×6 px: relu4_1 needs at least 8×8";
    let cpu_target = cpu.target(
        nn,
        &[7],
        std::slice::from_ref(&image),
        &[0],
        Subsample::default(),
    );
    let cpu_error = cpu.loss(&cpu_target.unwrap(), &small, None, 0).unwrap_err();
    let gpu_target = gpu.target(nn, &[7], &[image], &[0], Subsample::default());
    let gpu_error = gpu.loss_value(&gpu_target.ok().unwrap(), &small, None, 0);
    for error in [cpu_error.to_string(), gpu_error.unwrap_err().to_string()] {
        assert!(error.contains(expected), "{error}");
    }
}
