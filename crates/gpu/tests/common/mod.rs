//! Reading the float64 reference fixtures (tests/fixtures, and the directory named by
//! MESHSTYLE_FIXTURES_DIR when set; see tests/fixtures/README.md) for the VGG and style tests,
//! and the wgpu context of the GPU tests.
#![allow(dead_code)] // each test binary uses a subset

/// The wgpu context of a GPU test; without an adapter the test fails, naming the entry point
/// that installs one.
pub fn gpu_context() -> meshstyle_gpu::GpuContext {
    meshstyle_gpu::GpuContext::new().unwrap_or_else(|e| {
        panic!("{e}\nRun the tests with scripts/test: it installs a software adapter and sets XDG_RUNTIME_DIR")
    })
}

use std::path::{Path, PathBuf};

use meshstyle_gpu::style::PixelWeights;
use meshstyle_gpu::vgg::FeatureMap;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// The project's fixture directory, plus MESHSTYLE_FIXTURES_DIR when set (an error, not a skip,
/// when it names no directory).
pub fn fixture_dirs() -> Vec<PathBuf> {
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

/// The fixture files whose names start with `prefix` (and not with any of `exclude`).
pub fn fixtures(prefix: &str, exclude: &[&str]) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fixture_dirs()
        .iter()
        .flat_map(|d| std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()))
        .filter(|p| {
            let name = p.file_name().unwrap().to_string_lossy();
            name.starts_with(prefix)
                && !exclude.iter().any(|e| name.starts_with(e))
                && name.ends_with(".safetensors")
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no {prefix}* fixtures");
    files
}

/// One fixture file: its bytes, parsed on demand.
pub struct Fixture {
    pub path: PathBuf,
    bytes: Vec<u8>,
}

impl Fixture {
    pub fn open(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            bytes: std::fs::read(path).unwrap(),
        }
    }

    fn file(&self) -> safetensors::SafeTensors<'_> {
        safetensors::SafeTensors::deserialize(&self.bytes).unwrap()
    }

    /// A tensor's shape and its values (f32, or i32 converted).
    pub fn tensor(&self, name: &str) -> (Vec<usize>, Vec<f32>) {
        let file = self.file();
        let view = file
            .tensor(name)
            .unwrap_or_else(|_| panic!("{}: fixture tensor {name}", self.path.display()));
        let words = view
            .data()
            .chunks_exact(4)
            .map(|b| [b[0], b[1], b[2], b[3]]);
        let data = match view.dtype() {
            safetensors::Dtype::I32 => words.map(|w| i32::from_le_bytes(w) as f32).collect(),
            _ => words.map(f32::from_le_bytes).collect(),
        };
        (view.shape().to_vec(), data)
    }

    /// An NCHW (batch 1) tensor as a feature map.
    pub fn map(&self, name: &str) -> FeatureMap {
        let (shape, data) = self.tensor(name);
        assert_eq!((shape.len(), shape[0]), (4, 1), "NCHW with batch 1");
        FeatureMap {
            channels: shape[1],
            height: shape[2],
            width: shape[3],
            data,
        }
    }

    /// The layer sets of a loss file: (prefix, layer names) from `__metadata__` `<P>.layers`.
    pub fn layer_sets(&self) -> Vec<(String, Vec<String>)> {
        let (_, metadata) = safetensors::SafeTensors::read_metadata(&self.bytes).unwrap();
        let mut sets: Vec<(String, Vec<String>)> = metadata
            .metadata()
            .as_ref()
            .expect("loss fixtures carry metadata")
            .iter()
            .filter_map(|(key, value)| {
                let prefix = key.strip_suffix(".layers")?;
                let layers = value.split(',').map(|l| l.trim().to_string()).collect();
                Some((prefix.to_string(), layers))
            })
            .collect();
        sets.sort();
        assert!(
            !sets.is_empty(),
            "{}: no <P>.layers metadata",
            self.path.display()
        );
        sets
    }
}

/// max |a − b| relative to max |b|: the fixtures' error measure.
pub fn relative_max_error(ours: &[f32], reference: &[f32]) -> f32 {
    assert_eq!(ours.len(), reference.len(), "lengths differ");
    let scale = reference.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let worst = ours
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    worst / scale
}
pub mod style_checks;

/// An RGB image of uniform noise in [0.1, 0.9). Noise, not a smooth image: smooth images give
/// near-tied max-pool windows everywhere, so finite differences would cross routing switches.
pub fn noise_image(height: usize, width: usize, seed: u64) -> FeatureMap {
    let mut rng = Pcg64::seed_from_u64(seed);
    FeatureMap {
        channels: 3,
        height,
        width,
        data: (0..3 * height * width)
            .map(|_| rng.random_range(0.1..0.9))
            .collect(),
    }
}

/// Per-pixel weights uniform in [0, 1), `groups` × `height` × `width`.
pub fn random_pixel_weights(groups: usize, height: usize, width: usize, seed: u64) -> PixelWeights {
    let mut rng = Pcg64::seed_from_u64(seed);
    PixelWeights {
        groups,
        height,
        width,
        data: (0..groups * height * width)
            .map(|_| rng.random_range(0.0..1.0))
            .collect(),
    }
}

/// The left, right, upper and lower neighbours of pixel `p` of a `width`-wide image of
/// `height` rows (`None` past an edge).
pub fn four_neighbours(p: usize, width: usize, height: usize) -> [Option<usize>; 4] {
    let (x, y) = (p % width, p / width);
    [
        (x > 0).then(|| p - 1),
        (x + 1 < width).then(|| p + 1),
        (y > 0).then(|| p - width),
        (y + 1 < height).then(|| p + width),
    ]
}
