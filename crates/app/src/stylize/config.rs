//! What a stylization run does: the levels of Algorithm 1 (scale, λ, learning rate, iterations,
//! stochastic mask ratio), the loss, the stages; the presets of the paper's Table 1, and TOML
//! files that override any field (unknown keys are errors).

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// One level of the coarse-to-fine optimisation (Algorithm 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Level {
    /// Image scale: renders are `resolution · scale` pixels square, and the style image is
    /// resized to the same long side.
    pub scale: f32,
    /// λ of M = I + λL (Eq. 3).
    pub lambda: f64,
    /// AdamW step size, in units of the mesh's bounding-sphere radius: with the uniform
    /// normalisation it is the largest step any vertex takes per iteration, and Table 1's rates
    /// (10⁻³ to 10⁻²; the paper does not state its scenes' units) are sensible fractions of it.
    pub learning_rate: f32,
    /// Displacement iterations.
    pub iterations: usize,
    /// Fraction of vertices pinned by the stochastic mask (Sec. 3.5).
    pub mask_ratio: f32,
    /// Colour-stage iterations at this level (0 skips the level in that stage).
    pub color_iterations: usize,
}

/// Which style loss (Sec. 3.1; Fig. 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossChoice {
    /// Neural neighbour (Eq. 2), the default.
    Nn,
    /// Gram matrices (Gatys; Paparazzi).
    Gram,
}

/// An optimisation stage (Sec. 4.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Vertex positions through the Laplacian parametrisation.
    Displacement,
    /// Per-vertex colours, through the same parametrisation.
    Color,
}

/// Every parameter of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Render resolution at scale 1, in pixels.
    pub resolution: u32,
    pub levels: Vec<Level>,
    /// Views rendered per iteration (their losses are averaged).
    pub views_per_iteration: usize,
    /// Camera elevation range in degrees: views are Poisson-disk samples of this band.
    pub elevation: [f32; 2],
    /// The VGG16 layers Λ of the loss.
    pub layers: Vec<String>,
    pub loss: LossChoice,
    /// Rotated copies of the style image in the style set (1, 2 or 4; Sec. 3.3).
    pub style_rotations: usize,
    /// Keep at most this many style feature columns per layer (0: all).
    pub max_style_columns: usize,
    /// Evaluate the loss on at most this many render columns per layer (0: all).
    pub max_render_columns: usize,
    /// Normalise AdamW's steps by the largest second moment instead of per coordinate
    /// (Nicolet et al. 2021), which keeps the smooth direction of M⁻¹ ∂L/∂x.
    pub uniform_adam: bool,
    /// AdamW's decoupled weight decay, applied to the displacement from the input in the
    /// parametrised space (so it pulls towards the input mesh, not the origin).
    pub weight_decay: f32,
    /// The stages, in order.
    pub stages: Vec<Stage>,
    /// AdamW step size of the colour stage (colours in [0, 1]).
    pub color_learning_rate: f32,
    /// Include the background pixels in the loss (off: only the pixels the mesh covers count,
    /// so the loss does not reward growing the silhouette over the background).
    pub background_in_loss: bool,
    /// Match the stylized colours to the style image's palette (mean and covariance in
    /// Oklab) after the colour stage.
    pub palette_matching: bool,
}

/// The names of the presets, in the order `--help` lists them.
pub const PRESETS: [&str; 10] = [
    "draft",
    "tiny",
    "manticore",
    "manticore-fig1",
    "panda",
    "cloth",
    "liquids",
    "viscous-sheet",
    "spot",
    "lost-soul",
];

/// Levels from Table 1's columns (learning rates there are × 10⁻³). Iterations grow towards the
/// finer levels (Sec. 4: "more iterations are used when scales go finer"); the two coarsest
/// levels pin 20% and 10% of the vertices (Sec. 3.5, Fig. 8(d)); the finest pins none.
fn table_levels(scales: [f32; 3], lambdas: [f64; 3], rates: [f32; 3]) -> Vec<Level> {
    let iterations = [150, 250, 400];
    let masks = [0.2, 0.1, 0.0];
    (0..3)
        .map(|l| Level {
            scale: scales[l],
            lambda: lambdas[l],
            learning_rate: rates[l] * 1e-3,
            iterations: iterations[l],
            mask_ratio: masks[l],
            color_iterations: iterations[l] / 2,
        })
        .collect()
}

/// The `draft` and `tiny` levels: a 0.75-scale level at λ = 5 pinning 20% of the vertices, then
/// the full scale at λ = 0.5, both at 1% of the radius per step. On a 2-core CPU, coarser
/// levels at λ = 20 mostly swell the mesh within draft budgets, so draft starts at λ = 5.
fn draft_levels(coarse: usize, fine: usize) -> Vec<Level> {
    let level = |scale, lambda, iterations, mask_ratio| Level {
        scale,
        lambda,
        learning_rate: 0.01,
        iterations,
        mask_ratio,
        color_iterations: iterations / 2,
    };
    vec![level(0.75, 5.0, coarse, 0.2), level(1.0, 0.5, fine, 0.0)]
}

fn base(resolution: u32, levels: Vec<Level>) -> Config {
    Config {
        resolution,
        levels,
        views_per_iteration: 1,
        elevation: [-30.0, 60.0],
        layers: ["relu2_1", "relu3_1", "relu4_1"].map(String::from).to_vec(),
        loss: LossChoice::Nn,
        style_rotations: 1,
        max_style_columns: 16_384,
        max_render_columns: 16_384,
        uniform_adam: true,
        weight_decay: 0.0,
        stages: vec![Stage::Displacement],
        color_learning_rate: 0.02,
        background_in_loss: false,
        palette_matching: true,
    }
}

/// A preset by name: Table 1's rows, `draft` (a clearly stylized result on a 2-core CPU in
/// about two minutes) and `tiny` (seconds; for tests and CI).
pub fn preset(name: &str) -> Result<Config> {
    let t = table_levels;
    Ok(match name {
        "manticore" => base(800, t([0.5, 0.5, 1.25], [20.0, 5.0, 1.0], [8.0, 1.0, 5.0])),
        "manticore-fig1" => base(700, t([0.5, 1.0, 1.5], [20.0, 5.0, 0.5], [9.0, 4.0, 1.0])),
        "panda" => base(800, t([0.5, 1.0, 1.5], [20.0, 5.0, 0.5], [10.0, 5.0, 0.5])),
        "cloth" => base(400, t([0.5, 1.0, 1.5], [20.0, 5.0, 2.0], [10.0, 5.0, 1.5])),
        "liquids" => Config {
            stages: vec![Stage::Displacement, Stage::Color],
            ..base(400, t([0.5, 1.0, 1.5], [20.0, 5.0, 0.5], [3.5, 0.8, 0.4]))
        },
        "viscous-sheet" => base(700, t([0.5, 0.8, 1.0], [20.0, 5.0, 3.0], [5.0, 1.0, 0.25])),
        "spot" => base(1000, t([0.4, 0.8, 1.5], [20.0, 5.0, 1.0], [8.0, 2.0, 0.5])),
        "lost-soul" => Config {
            stages: vec![Stage::Displacement, Stage::Color],
            ..base(800, t([0.25, 0.5, 1.0], [20.0, 5.0, 1.0], [4.0, 3.0, 1.0]))
        },
        "draft" => base(128, draft_levels(60, 100)),
        "tiny" => base(64, draft_levels(8, 8)),
        _ => bail!(
            "unknown preset {name:?}; the presets are {}",
            PRESETS.join(", ")
        ),
    })
}

/// Overrides `config` with the keys of a TOML document (top-level keys replace whole fields,
/// `levels` included); unknown keys and ill-typed values are errors naming `source`.
pub fn apply_toml(config: &Config, text: &str, source: &str) -> Result<Config> {
    let overrides: toml::Table =
        toml::from_str(text).with_context(|| format!("{source}: not valid TOML"))?;
    let mut merged = toml::Table::try_from(config).context("serialising the preset")?;
    for (key, value) in overrides {
        merged.insert(key, value);
    }
    let config: Config = merged
        .try_into()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{source}: {}", e.message()))?;
    config.validate().with_context(|| source.to_string())?;
    Ok(config)
}

/// [`apply_toml`] with a file.
pub fn apply_file(config: &Config, path: &Path) -> Result<Config> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the config file {}", path.display()))?;
    apply_toml(config, &text, &path.display().to_string())
}

impl Config {
    /// Checks ranges, so that a bad value fails before any work starts.
    pub fn validate(&self) -> Result<()> {
        if self.levels.is_empty() {
            bail!("levels: at least one level is needed");
        }
        if !(16..=8192).contains(&self.resolution) {
            bail!(
                "resolution must be between 16 and 8192 pixels, got {}",
                self.resolution
            );
        }
        for (l, level) in self.levels.iter().enumerate() {
            let size = self.render_size(l);
            if !(16..=8192).contains(&size) {
                bail!(
                    "level {}: the render size resolution × scale = {size} px must be between 16 and 8192",
                    l + 1
                );
            }
            if !(level.lambda >= 0.0 && level.lambda.is_finite()) {
                bail!("level {}: lambda must be ≥ 0, got {}", l + 1, level.lambda);
            }
            if !(level.learning_rate > 0.0 && level.learning_rate.is_finite()) {
                bail!("level {}: learning_rate must be > 0", l + 1);
            }
            if !(0.0..=1.0).contains(&level.mask_ratio) {
                bail!(
                    "level {}: mask_ratio must be in [0, 1], got {}",
                    l + 1,
                    level.mask_ratio
                );
            }
        }
        if self.views_per_iteration == 0 {
            bail!("views_per_iteration must be at least 1");
        }
        if self.layers.is_empty() {
            bail!("layers: at least one VGG16 layer is needed");
        }
        for layer in &self.layers {
            meshstyle_gpu::style::layer_index(layer).map_err(anyhow::Error::msg)?;
        }
        if ![1, 2, 4].contains(&self.style_rotations) {
            bail!(
                "style_rotations must be 1, 2 or 4, got {}",
                self.style_rotations
            );
        }
        if self.stages.is_empty() {
            bail!("stages: at least one stage is needed");
        }
        Ok(())
    }

    /// The render size of level `l`, in pixels.
    pub fn render_size(&self, l: usize) -> u32 {
        (self.resolution as f32 * self.levels[l].scale).round() as u32
    }
}
