//! The style-loss fixture checks, for any [`StyleBackend`]: NN (`nn_`), rotation-union NN
//! (`nn_rot4_`) and Gram (`gram_`) files, with the tolerances of tests/fixtures/README.md §6
//! (`loss_tolerance` is 1e-5 on the CPU, 1e-4 on the GPU with its reordered reductions).

use meshstyle_gpu::style::{LossKind, StyleBackend, Subsample, layer_index, rotate90};
use meshstyle_gpu::vgg::FeatureMap;

use super::{Fixture, fixtures, relative_max_error};

fn check_relative(what: &str, ours: f64, reference: f64, tolerance: f64) {
    assert!(
        (ours - reference).abs() <= tolerance * reference.abs(),
        "{what}: {ours} vs {reference}"
    );
}

/// The style images of a fixture: `style`, or its four rotations (checked against
/// [`rotate90`]) for `nn_rot4_` files.
fn style_images(fixture: &Fixture, rotations: bool) -> Vec<FeatureMap> {
    let style = fixture.map("style");
    if !rotations {
        return vec![style];
    }
    (0..4)
        .map(|k| {
            let stored = fixture.map(&format!("style_rot{k}"));
            assert_eq!(rotate90(&style, k), stored, "rotation {k}");
            stored
        })
        .collect()
}

/// Every loss fixture of `kind` (NN files with and without rotations) against `backend`.
pub fn check_loss_fixtures<B: StyleBackend>(backend: &B, kind: LossKind, loss_tolerance: f64) {
    let files = match kind {
        LossKind::NeuralNeighbour => fixtures("nn_", &[]),
        LossKind::Gram => fixtures("gram_", &[]),
    };
    for path in files {
        let fixture = Fixture::open(&path);
        let rotations = path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("nn_rot4_");
        let images = style_images(&fixture, rotations);
        let groups = vec![0; images.len()];
        let content = fixture.map("content");
        for (prefix, names) in fixture.layer_sets() {
            let what = format!("{}: {prefix}", path.display());
            let layers: Vec<usize> = names.iter().map(|n| layer_index(n).unwrap()).collect();
            let target = backend
                .target(kind, &layers, &images, &groups, Subsample::default())
                .unwrap();
            let (value, gradient) = backend.loss(&target, &content, None, 0).unwrap();
            check_relative(
                &format!("{what} loss"),
                value.total,
                fixture.tensor(&format!("{prefix}.loss")).1[0] as f64,
                loss_tolerance,
            );
            let per_layer = fixture.tensor(&format!("{prefix}.loss_per_layer")).1;
            for ((name, ours), reference) in names.iter().zip(&value.per_layer).zip(&per_layer) {
                check_relative(
                    &format!("{what} {name}"),
                    *ours,
                    *reference as f64,
                    loss_tolerance,
                );
            }
            if kind == LossKind::NeuralNeighbour {
                check_matches(&fixture, &what, &prefix, &names, &value);
            }
            let reference = fixture.map(&format!("{prefix}.grad_content"));
            let error = relative_max_error(&gradient.data, &reference.data);
            assert!(error <= 1e-3, "{what}: grad_content relative error {error}");
        }
    }
}

/// j* exactly, except in rows whose top-2 cosine gap is below 1e-5 (ties, README §6), and the
/// best cosines to 1e-5.
fn check_matches(
    fixture: &Fixture,
    what: &str,
    prefix: &str,
    names: &[String],
    value: &meshstyle_gpu::style::LossValue,
) {
    for (n, name) in names.iter().enumerate() {
        let indices = fixture.tensor(&format!("{prefix}.idx.{name}")).1;
        let best = fixture.tensor(&format!("{prefix}.best_cos.{name}")).1;
        let gaps = fixture.tensor(&format!("{prefix}.top2_gap.{name}")).1;
        assert_eq!(value.indices[n].len(), 1, "one group");
        for (i, (&ours, &reference)) in value.indices[n][0].iter().zip(&indices).enumerate() {
            assert!(
                ours as f32 == reference || gaps[i] < 1e-5,
                "{what} {name}: row {i} matched {ours}, reference {reference} (gap {})",
                gaps[i]
            );
            if ours as f32 == reference {
                let cos = value.cosines[n][0][i];
                assert!(
                    (cos - best[i]).abs() <= 1e-5,
                    "{what} {name}: cos {cos} vs {}",
                    best[i]
                );
            }
        }
    }
}
