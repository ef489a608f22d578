//! VGG16 on the CPU against the float64 reference fixtures (tests/fixtures, and the directory
//! named by MESHSTYLE_FIXTURES_DIR when set), within the fixtures' recommended f32 tolerances:
//! max |a − ref| ≤ 1e-4 · max |ref| per layer, 1e-3 for the input gradient.

mod common;

use std::path::Path;

use common::{Fixture, fixture_dirs, fixtures, relative_max_error};
use meshstyle_gpu::cpu::vgg::{CpuVgg, Tape};
use meshstyle_gpu::vgg::{FeatureMap, LAYERS, VggWeights};

#[test]
fn activations_match_every_vgg_fixture() {
    let net = CpuVgg::new(&VggWeights::embedded());
    let files = fixtures("vgg_", &[]);
    assert!(files.len() >= 2, "the project's fixtures are present");
    for path in &files {
        let fixture = Fixture::open(path);
        let outputs = net.forward(&fixture.map("input"), &LAYERS);
        for (layer, ours) in LAYERS.iter().zip(&outputs) {
            let reference = fixture.map(layer);
            assert_eq!(
                [ours.channels, ours.height, ours.width],
                [reference.channels, reference.height, reference.width],
                "{layer} shape"
            );
            let error = relative_max_error(&ours.data, &reference.data);
            assert!(
                error <= 1e-4,
                "{}: {layer}: relative error {error}",
                path.display()
            );
        }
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
    let net = CpuVgg::new(&VggWeights::embedded());
    for path in fixtures("vgg_", &[]) {
        let fixture = Fixture::open(&path);
        let tape = net.forward_with_tape(&fixture.map("input"), LAYERS.len() - 1);
        let grads: Vec<(usize, FeatureMap)> = LAYERS
            .iter()
            .enumerate()
            .map(|(i, layer)| (i, fixture.map(&format!("R.{layer}"))))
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
        let j_ref = fixture.tensor("J").1[0] as f64;
        assert!(
            (j - j_ref).abs() <= 1e-4 * j_ref.abs(),
            "{}: J {j} vs {j_ref}",
            path.display()
        );
        // The backward pass alone, through the reference's ReLU masks and pool routing: our
        // own forward can differ at a pre-activation within rounding of 0 (the 48×40 fixture
        // has one at relu1_2, 2e-4 against a range of 1e3), which moves that pixel's gradient.
        let reference_tape = Tape::from_outputs(LAYERS.iter().map(|l| fixture.map(l)).collect());
        let ours = net.backward(&reference_tape, &grads);
        let error = relative_max_error(&ours.data, &fixture.map("grad_input").data);
        assert!(
            error <= 1e-3,
            "{}: grad_input relative error {error}",
            path.display()
        );
    }
}

/// The embedded weights with `change` applied to each tensor's values (by name), serialised
/// again as safetensors.
fn rewritten_weights(change: impl Fn(&str, &mut [f32])) -> Vec<u8> {
    use meshstyle_gpu::vgg::DEFAULT_WEIGHTS;
    use safetensors::tensor::{Dtype, SafeTensors, TensorView};
    let tensors = SafeTensors::deserialize(DEFAULT_WEIGHTS).unwrap();
    let tensors: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .tensors()
        .into_iter()
        .map(|(name, view)| {
            let mut values: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                .collect();
            change(&name, &mut values);
            let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            (name, view.shape().to_vec(), bytes)
        })
        .collect();
    let views = tensors.iter().map(|(name, shape, bytes)| {
        let view = TensorView::new(Dtype::F32, shape.clone(), bytes).unwrap();
        (name.clone(), view)
    });
    safetensors::serialize(views, None).unwrap()
}

/// Why `bytes` are refused as weights (empty where they are not).
fn message(bytes: &[u8]) -> String {
    VggWeights::from_safetensors(bytes, "w.safetensors")
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default()
}

/// Weights no trained VGG16 has, and a file cut short, are refused naming the problem (a
/// kernel of zeros or one scaled by 1e30 ran with a loss no render changed; a cut file was
/// "incomplete metadata, file not fully covered").
#[test]
fn untrained_or_cut_weights_are_refused_naming_the_problem() {
    let unchanged = rewritten_weights(|_, _| {});
    assert!(VggWeights::from_safetensors(&unchanged, "w").is_ok());
    let zeros = rewritten_weights(|name, v| {
        if name == "conv2_1.weight" {
            v.fill(0.0);
        }
    });
    assert!(
        message(&zeros).contains("conv2_1.weight is all zeros"),
        "{}",
        message(&zeros)
    );
    let scaled = rewritten_weights(|name, v| {
        if name == "conv1_1.weight" {
            v.iter_mut().for_each(|w| *w *= 1e30);
        }
    });
    assert!(
        message(&scaled).contains("conv1_1.weight has values up to"),
        "{}",
        message(&scaled)
    );
    let cut = &unchanged[..unchanged.len() - 1000];
    assert!(
        message(cut).contains("the file is cut short"),
        "{}",
        message(cut)
    );
}

/// The embedded weights with their header's JSON changed by `edit`, the data left as it is.
fn with_header(edit: impl Fn(&mut serde_json::Map<String, serde_json::Value>)) -> Vec<u8> {
    use meshstyle_gpu::vgg::DEFAULT_WEIGHTS;
    let length = u64::from_le_bytes(DEFAULT_WEIGHTS[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&DEFAULT_WEIGHTS[8..8 + length]).unwrap();
    edit(&mut header);
    let json = serde_json::to_vec(&header).unwrap();
    let mut bytes = (json.len() as u64).to_le_bytes().to_vec();
    bytes.extend(json);
    bytes.extend(&DEFAULT_WEIGHTS[8 + length..]);
    bytes
}

/// A header that the safetensors crate refuses as a whole names the tensor at fault and how:
/// a shape that disagrees with its offsets, a tensor overlapping another, and one left out of
/// the header with its bytes still there (they said "invalid shape, data type, or offset for
/// tensor" with none named, named the wrong one, and said the file was cut short).
#[test]
fn a_broken_weights_header_names_the_tensor_at_fault() {
    let reshaped = with_header(|h| h["conv2_1.bias"]["shape"] = serde_json::json!([64]));
    let said = message(&reshaped);
    assert!(
        said.contains(
            "tensor conv2_1.bias: its shape [64] of F32 takes 256 bytes, and its data_offsets"
        ),
        "{said}"
    );
    // A shape whose size passes 64 bits is named too, and one past 128 bits as such (it
    // overflowed the reckoning).
    let huge =
        with_header(|h| h["conv2_1.bias"]["shape"] = serde_json::json!([1u64 << 40, 1u64 << 40]));
    let said = message(&huge);
    assert!(said.contains("tensor conv2_1.bias: its shape"), "{said}");
    let beyond = with_header(|h| {
        h["conv2_1.bias"]["shape"] = serde_json::json!([1u64 << 63, 1u64 << 63, 4])
    });
    let said = message(&beyond);
    assert!(
        said.contains("takes more bytes than any file holds"),
        "{said}"
    );
    let mut listed = 2u64.to_le_bytes().to_vec();
    listed.extend(b"[]");
    let said = message(&listed);
    assert!(
        said.contains("its header is JSON but not an object"),
        "{said}"
    );
    let negative = with_header(|h| h["conv2_1.bias"]["shape"] = serde_json::json!([-64]));
    let said = message(&negative);
    assert!(
        said.contains("tensor conv2_1.bias: its header entry is not a tensor's"),
        "{said}"
    );
    let overlapping = with_header(|h| {
        let mut extra = h["conv1_1.bias"].clone();
        extra["shape"] = serde_json::json!([64]);
        h.insert("extra".into(), extra);
    });
    let said = message(&overlapping);
    assert!(
        said.contains("starts at byte")
            && said.contains("without gaps or overlaps")
            && said.contains("extra"),
        "{said}"
    );
    let left_out = with_header(|h| {
        h.remove("conv4_3.weight");
    });
    let said = message(&left_out);
    assert!(said.contains("missing tensor conv4_3.weight"), "{said}");
}
