//! The VGG16 feature extractor of the style loss (Sec. 3.1; DESIGN.md "Feature net"):
//! conv1_1 … conv4_3 with ImageNet weights (Simonyan & Zisserman, Visual Geometry Group,
//! University of Oxford, CC BY 4.0), Caffe convention: RGB in [0, 1] → BGR · 255 − mean.
//!
//! This module holds the architecture and the weights; the operations are in [`crate::cpu::vgg`].

mod header;

use std::mem::MaybeUninit;
use std::path::Path;

use rayon::prelude::*;

/// The ReLU outputs that can be requested, in network order.
pub const LAYERS: [&str; 10] = [
    "relu1_1", "relu1_2", "relu2_1", "relu2_2", "relu3_1", "relu3_2", "relu3_3", "relu4_1",
    "relu4_2", "relu4_3",
];

/// The convolutions' names and channel counts (in, out), in network order.
pub const CONVOLUTIONS: [(&str, usize, usize); 10] = [
    ("conv1_1", 3, 64),
    ("conv1_2", 64, 64),
    ("conv2_1", 64, 128),
    ("conv2_2", 128, 128),
    ("conv3_1", 128, 256),
    ("conv3_2", 256, 256),
    ("conv3_3", 256, 256),
    ("conv4_1", 256, 512),
    ("conv4_2", 512, 512),
    ("conv4_3", 512, 512),
];

/// Whether a 2×2 max-pool follows convolution `index` (after conv1_2, conv2_2, conv3_3).
pub fn pool_after(index: usize) -> bool {
    matches!(index, 1 | 3 | 6)
}

/// The Caffe ImageNet mean, in B, G, R order, subtracted after scaling to 0–255.
pub const BGR_MEAN: [f32; 3] = [103.939, 116.779, 123.68];

/// The embedded default weights (assets/weights, 30.5 MB).
pub const DEFAULT_WEIGHTS: &[u8] =
    include_bytes!("../../../../assets/weights/vgg16_conv1_1-conv4_3.safetensors");

/// What can go wrong loading weights.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("{source_name}: {message}")]
    Invalid {
        source_name: String,
        message: String,
    },
    #[error("cannot read the VGG16 weights {}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
}

/// One 3×3 convolution: weights in OIHW order and one bias per output channel.
#[derive(Clone, Debug, PartialEq)]
pub struct Convolution {
    pub in_channels: usize,
    pub out_channels: usize,
    /// `out_channels × in_channels × 3 × 3`, row-major (OIHW).
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// The ten convolutions of VGG16 up to conv4_3.
#[derive(Clone, Debug, PartialEq)]
pub struct VggWeights {
    pub convolutions: Vec<Convolution>,
}

impl VggWeights {
    /// The embedded default weights.
    pub fn embedded() -> Self {
        Self::from_safetensors(DEFAULT_WEIGHTS, "the embedded VGG16 weights")
            .expect("the embedded weights are valid")
    }

    /// Weights from a safetensors file of the same layout (`conv1_1.weight` OIHW f32,
    /// `conv1_1.bias`, …).
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_safetensors(&bytes, &path.display().to_string())
    }

    /// Parses safetensors bytes; `source_name` names them in errors.
    pub fn from_safetensors(bytes: &[u8], source_name: &str) -> Result<Self, WeightsError> {
        let invalid = |message: String| WeightsError::Invalid {
            source_name: source_name.to_string(),
            message,
        };
        let tensors =
            safetensors::SafeTensors::deserialize(bytes).map_err(|e| {
                invalid(header::diagnose(bytes, &tensor_names()).unwrap_or_else(|| match e {
                safetensors::SafeTensorError::MetadataIncompleteBuffer => format!(
                    "its tensors do not end where the file ends ({} bytes): the file is cut \
                     short, or has bytes after its last tensor",
                    bytes.len()
                ),
                other => format!("not a safetensors file: {other}"),
            }))
            })?;
        let read = |name: &str, shape: &[usize]| -> Result<Vec<f32>, WeightsError> {
            let view = tensors
                .tensor(name)
                .map_err(|_| invalid(format!("missing tensor {name}")))?;
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(invalid(format!(
                    "tensor {name} is {:?}, expected F32",
                    view.dtype()
                )));
            }
            if view.shape() != shape {
                return Err(invalid(format!(
                    "tensor {name} has shape {:?}, expected {shape:?}",
                    view.shape()
                )));
            }
            let values: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if values.iter().any(|v| !v.is_finite()) {
                return Err(invalid(format!("tensor {name} has non-finite values")));
            }
            check_trained(name, &values).map_err(invalid)?;
            Ok(values)
        };
        let convolutions = CONVOLUTIONS
            .iter()
            .map(|&(name, in_channels, out_channels)| {
                Ok(Convolution {
                    in_channels,
                    out_channels,
                    weight: read(
                        &format!("{name}.weight"),
                        &[out_channels, in_channels, 3, 3],
                    )?,
                    bias: read(&format!("{name}.bias"), &[out_channels])?,
                })
            })
            .collect::<Result<Vec<_>, WeightsError>>()?;
        Ok(Self { convolutions })
    }
}

/// The tensors a weights file must hold: each convolution's weight and bias.
fn tensor_names() -> Vec<String> {
    (CONVOLUTIONS.iter())
        .flat_map(|(name, _, _)| [format!("{name}.weight"), format!("{name}.bias")])
        .collect()
}

/// The largest |value| a weight or bias may have: VGG16's largest is 2.06 (conv1_1's bias),
/// and values hundreds of times that (a file scaled or corrupted) give features that overflow
/// f32 within the network, or a loss that no render changes.
const MAX_WEIGHT: f32 = 1e3;

/// Refuses a tensor no trained network has: a kernel of exact zeros (its layer's features are
/// its biases whatever the image, so the style loss cannot change) or values beyond
/// [`MAX_WEIGHT`]. Kernels that are merely tiny pass.
fn check_trained(name: &str, values: &[f32]) -> Result<(), String> {
    let largest = values.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    if largest == 0.0 && name.ends_with(".weight") {
        return Err(format!(
            "tensor {name} is all zeros: its layer would give the same features for any image"
        ));
    }
    if largest > MAX_WEIGHT {
        return Err(format!(
            "tensor {name} has values up to {largest:e}, beyond the {MAX_WEIGHT:e} allowed (a \
             trained VGG16's are under 3)"
        ));
    }
    Ok(())
}

/// Values from which [`FeatureMap::zeros`] clears in parallel, and the share of one task.
const PARALLEL_ZEROS: usize = 1 << 16;

/// A stack of feature maps, channel-major: `channels × height × width` (CHW), row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMap {
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub data: Vec<f32>,
}

impl FeatureMap {
    /// A map of zeros, written by all threads where it is large (the allocator hands back
    /// freed memory, which a single thread's memset would then clear alone).
    pub fn zeros(channels: usize, height: usize, width: usize) -> Self {
        let len = channels * height * width;
        let data = if len < PARALLEL_ZEROS {
            vec![0.0; len]
        } else {
            let mut data = Vec::with_capacity(len);
            data.spare_capacity_mut()[..len]
                .par_chunks_mut(PARALLEL_ZEROS)
                .for_each(|chunk| chunk.fill(MaybeUninit::new(0.0)));
            // SAFETY: the loop above initialised all `len` values of the capacity.
            unsafe { data.set_len(len) };
            data
        };
        Self {
            channels,
            height,
            width,
            data,
        }
    }

    /// Pixels per channel.
    pub fn pixels(&self) -> usize {
        self.height * self.width
    }
}
