//! VGG16 on the CPU against the float64 reference fixtures (tests/fixtures, and the directory
//! named by MESHSTYLE_FIXTURES_DIR when set), within the fixtures' recommended f32 tolerance:
//! max |a − ref| ≤ 1e-4 · max |ref| per layer.

use std::path::{Path, PathBuf};

use meshstyle_gpu::cpu::vgg;
use meshstyle_gpu::vgg::{FeatureMap, LAYERS, VggWeights};

fn fixture_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures")];
    if let Some(extra) = std::env::var_os("MESHSTYLE_FIXTURES_DIR") {
        let extra = PathBuf::from(extra);
        assert!(
            extra.is_dir(),
            "MESHSTYLE_FIXTURES_DIR={} is not a directory",
            extra.display()
        );
        dirs.push(extra);
    }
    dirs
}

fn tensor(file: &safetensors::SafeTensors, name: &str) -> (Vec<usize>, Vec<f32>) {
    let view = file
        .tensor(name)
        .unwrap_or_else(|_| panic!("fixture tensor {name}"));
    let data = view
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    (view.shape().to_vec(), data)
}

fn feature_map(shape: &[usize], data: Vec<f32>) -> FeatureMap {
    assert_eq!((shape.len(), shape[0]), (4, 1), "NCHW with batch 1");
    FeatureMap {
        channels: shape[1],
        height: shape[2],
        width: shape[3],
        data,
    }
}

fn vgg_fixtures() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fixture_dirs()
        .iter()
        .flat_map(|d| std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()))
        .filter(|p| {
            let name = p.file_name().unwrap().to_string_lossy();
            name.starts_with("vgg_") && name.ends_with(".safetensors")
        })
        .collect();
    files.sort();
    files
}

/// max |a − b| relative to max |b|: the fixtures' error measure.
fn relative_max_error(ours: &[f32], reference: &[f32]) -> f32 {
    let scale = reference.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let worst = ours
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    worst / scale
}

fn check_activations(weights: &VggWeights, path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (shape, data) = tensor(&file, "input");
    let input = feature_map(&shape, data);
    let outputs = vgg::forward(weights, &input, &LAYERS);
    for (layer, ours) in LAYERS.iter().zip(&outputs) {
        let (shape, reference) = tensor(&file, layer);
        assert_eq!(
            [ours.channels, ours.height, ours.width],
            [shape[1], shape[2], shape[3]],
            "{layer} shape"
        );
        let error = relative_max_error(&ours.data, &reference);
        assert!(
            error <= 1e-4,
            "{}: {layer}: relative error {error}",
            path.display()
        );
    }
}

#[test]
fn activations_match_every_vgg_fixture() {
    let weights = VggWeights::embedded();
    let files = vgg_fixtures();
    assert!(files.len() >= 2, "the project's fixtures are present");
    for path in &files {
        check_activations(&weights, path);
    }
}

#[test]
fn misshapen_or_missing_weights_are_clear_errors() {
    let error = VggWeights::from_safetensors(b"not safetensors", "junk.safetensors")
        .unwrap_err()
        .to_string();
    assert!(error.contains("junk.safetensors"), "{error}");
    // A real safetensors file without the VGG tensors: a fixture.
    let fixture = std::fs::read(fixture_dirs()[0].join("gram_32x32.safetensors")).unwrap();
    let error = VggWeights::from_safetensors(&fixture, "gram.safetensors")
        .unwrap_err()
        .to_string();
    assert!(error.contains("missing tensor conv1_1.weight"), "{error}");
    let missing = VggWeights::load(Path::new("/no/weights.safetensors"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("/no/weights.safetensors"), "{missing}");
}

#[test]
fn input_gradients_match_every_vgg_fixture() {
    let weights = VggWeights::embedded();
    for path in vgg_fixtures() {
        let bytes = std::fs::read(&path).unwrap();
        let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let (shape, data) = tensor(&file, "input");
        let input = feature_map(&shape, data);
        let tape = vgg::forward_with_tape(&weights, &input, LAYERS.len() - 1);
        let grads: Vec<(usize, FeatureMap)> = LAYERS
            .iter()
            .enumerate()
            .map(|(i, layer)| {
                let (shape, data) = tensor(&file, &format!("R.{layer}"));
                (i, feature_map(&shape, data))
            })
            .collect();
        // J = Σ_l ⟨relu_l, R_l⟩ (fixture tolerance 1e-4 relative: it has cancellation).
        let j: f64 = grads
            .iter()
            .map(|(i, r)| {
                tape.output(*i)
                    .data
                    .iter()
                    .zip(&r.data)
                    .map(|(a, b)| (*a as f64) * (*b as f64))
                    .sum::<f64>()
            })
            .sum();
        let (_, j_ref) = tensor(&file, "J");
        assert!(
            (j - j_ref[0] as f64).abs() <= 1e-4 * (j_ref[0] as f64).abs(),
            "{}: J {j} vs {}",
            path.display(),
            j_ref[0]
        );
        let ours = vgg::backward(&weights, &tape, &grads);
        let (_, reference) = tensor(&file, "grad_input");
        let error = relative_max_error(&ours.data, &reference);
        assert!(
            error <= 1e-3,
            "{}: grad_input relative error {error}",
            path.display()
        );
    }
}
