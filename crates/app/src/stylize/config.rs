//! What a stylization run does: the levels of Algorithm 1 (scale, λ, learning rate, iterations,
//! stochastic mask ratio), the loss, the stages; the presets of the paper's Table 1, and TOML
//! files that override any field (unknown keys are errors).

use std::path::Path;

use anyhow::{Context, Result, bail};
use meshstyle_geom::laplacian::LaplacianKind;
use serde::{Deserialize, Serialize};

use crate::style_image::MAX_ROTATIONS;
use crate::words::shown;

/// One level of the coarse-to-fine optimisation (Algorithm 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Level {
    /// Image scale: renders are `resolution · scale` pixels square, and the style image is
    /// resized to `style_scale` × that long side ([`Config::style_size`],
    /// [`crate::style_image::style_long_side`]).
    pub scale: f32,
    /// λ of M = I + λL (Eq. 3).
    pub lambda: f64,
    /// AdamW step size, in units of the mesh's bounding-sphere radius: with per-coordinate
    /// AdamW a coordinate whose gradient keeps its sign moves about this much per iteration.
    /// Table 1's rates (10⁻³ to 10⁻²; the paper does not state its scenes' units) are
    /// sensible fractions of it.
    pub learning_rate: f32,
    /// Displacement iterations.
    pub iterations: usize,
    /// Fraction of vertices pinned by the stochastic mask (Sec. 3.5).
    pub mask_ratio: f32,
    /// Colour-stage iterations at this level (0 skips the level in that stage).
    pub color_iterations: usize,
}

/// How often to refine the mesh before stylizing (see [`crate::refine`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Subdivide {
    /// Loop subdivision this many times.
    Times(u32),
    /// Until the mean edge is at most `edge_pixels` pixels at the finest level: `auto` is one
    /// pixel, `auto:N` N pixels.
    Auto { edge_pixels: f32 },
    /// `auto:style`: `auto:2` for a textured style, `auto:4` for one with flat regions
    /// ([`Subdivide::for_style`]).
    AutoForStyle,
}

impl Subdivide {
    /// `auto`: edges of about a pixel, the density the paper's meshes have for their renders.
    pub const TO_PIXELS: Subdivide = Subdivide::Auto { edge_pixels: 1.0 };
    /// A style whose [`crate::style_image::flat_share`] at the finest level's size is under
    /// this counts as textured for `auto:style`.
    pub const TEXTURED_FLAT_SHARE: f32 = 0.05;

    /// The rule `auto:style` stands for with a style of this flat share; other rules as they
    /// are. Relief needs vertices at about the scale of the style's cells, so a mesh much
    /// coarser than the relief carves nothing, while a style with flat regions is matched by
    /// flat facets and finer vertices only shred thin parts. Measured on `draft` (the judge's
    /// fg_ratio, README "What the optimiser does"), unrefined → refined (the refinement's
    /// sharp creases, added later, move these by −0.013 to +0.006):
    /// - textured styles, refined to 2 px: bob (250 vertices, 12 px edges, three times) with
    ///   gravel 1.000 → 0.842; Spot (2.8 px, once) with gravel 0.933 → 0.863, grass 0.939 →
    ///   0.910, van Gogh 0.940 → 0.939; the elephant (2.4 px, once) with gravel 0.952 → 0.910,
    ///   brick 0.932 → 0.920;
    /// - styles with flat regions: refined to 2 px they lose (Spot with the Great Wave 0.923 →
    ///   0.926 and its horns shredded, the elephant with Kandinsky 0.954 → 0.964, bob three
    ///   times with the Great Wave 0.979 → 0.989); to 4 px only bob is refined (twice), and
    ///   gains: the Great Wave 0.979 → 0.957, Kandinsky 0.990 → 0.975;
    /// - to a pixel is too far: Spot with gravel twice 0.867 (once 0.863), the camel (1.2 px)
    ///   with brick once 0.955 (unrefined 0.921).
    pub fn for_style(self, flat_share: f32) -> Subdivide {
        match self {
            Subdivide::AutoForStyle if flat_share < Self::TEXTURED_FLAT_SHARE => {
                Subdivide::Auto { edge_pixels: 2.0 }
            }
            Subdivide::AutoForStyle => Subdivide::Auto { edge_pixels: 4.0 },
            other => other,
        }
    }
}

impl std::str::FromStr for Subdivide {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let expected = || {
            format!(
                "expected a number of times, \"auto\", \"auto:PIXELS\" or \"auto:style\", got {text:?}"
            )
        };
        match text {
            "auto" => Ok(Subdivide::TO_PIXELS),
            "auto:style" => Ok(Subdivide::AutoForStyle),
            _ => match text.strip_prefix("auto:").map(str::parse::<f32>) {
                Some(Ok(edge_pixels)) if edge_pixels.is_finite() && edge_pixels > 0.0 => {
                    Ok(Subdivide::Auto { edge_pixels })
                }
                Some(Ok(_)) => Err(format!(
                    "auto:PIXELS needs a finite mean edge length in pixels above 0, got {text:?}"
                )),
                Some(Err(_)) => Err(expected()),
                None => text.parse().map(Subdivide::Times).map_err(|_| expected()),
            },
        }
    }
}

impl Serialize for Subdivide {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match *self {
            Subdivide::Times(n) => serializer.serialize_u32(n),
            Subdivide::Auto { edge_pixels: 1.0 } => serializer.serialize_str("auto"),
            Subdivide::AutoForStyle => serializer.serialize_str("auto:style"),
            Subdivide::Auto { edge_pixels } => {
                serializer.serialize_str(&format!("auto:{edge_pixels}"))
            }
        }
    }
}

impl<'de> Deserialize<'de> for Subdivide {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Times(u32),
            Text(String),
            Other(serde::de::IgnoredAny),
        }
        match Raw::deserialize(deserializer)? {
            Raw::Times(n) => Ok(Subdivide::Times(n)),
            Raw::Text(text) => text.parse().map_err(serde::de::Error::custom),
            Raw::Other(_) => Err(serde::de::Error::custom(
                "expected a whole number of Loop steps (0 or more), \"auto\", \"auto:N\" or \
                 \"auto:style\"",
            )),
        }
    }
}

/// Which style loss (Sec. 3.1; Fig. 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum LossChoice {
    /// Neural neighbour (Eq. 2), the default.
    Nn,
    /// Gram matrices (Gatys; Paparazzi).
    Gram,
}

/// An optimisation stage (Sec. 4.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Stage {
    /// Vertex positions through the Laplacian parametrisation.
    Displacement,
    /// Per-vertex colours, through the same parametrisation.
    Color,
}

/// Which sphere a sequence's cameras frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SequenceFraming {
    /// Each frame's own bounding sphere: the style's features keep one size on the screen
    /// however the shape grows or moves.
    Frame,
    /// The bounding sphere of every frame: one camera rig for the whole shot, the features
    /// one size in the world.
    Shot,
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
    #[serde(deserialize_with = "two_angles")]
    pub elevation: [f32; 2],
    /// The VGG16 layers Λ of the loss.
    pub layers: Vec<String>,
    pub loss: LossChoice,
    /// The discrete Laplacian L of M = I + λL (Eq. 3): the paper's combinatorial D − A, or the
    /// cotangent Laplace–Beltrami operator, whose weights follow the triangles' shapes (Sec. 4
    /// found little difference between the two).
    pub laplacian: LaplacianKind,
    /// K, the rotated copies of the style image in the style set, turned by 2πk/K (Sec. 3.3;
    /// 1 to 36). Unset: 8 with an orientation field (as in Fig. 6), 1 without. With a field,
    /// each pixel weighs the copies by how well their direction matches the field; without
    /// one, K > 1 just enlarges the style set.
    pub orientation_rotations: Option<usize>,
    /// The size of the style's features on the surface, as a multiple of the default: at every
    /// level the style image is resized to a long side of `style_scale` × the render size
    /// ([`Config::style_size`]). On draft at 2 the bunny's gravel pebbles come out about twice
    /// as large, while styles with flat regions and outlines (cells, cracks, brick) give larger
    /// flat facets rather than their outlines (README, "Stylize"). The loss costs about
    /// s² as much at the style's side.
    pub style_scale: f32,
    /// Keep at most this many style feature columns per layer (0: all).
    pub max_style_columns: usize,
    /// Evaluate the loss on at most this many render columns per layer (0: all).
    pub max_render_columns: usize,
    /// Normalise AdamW's steps by the largest second moment instead of per coordinate
    /// (Nicolet et al. 2021), which keeps the smooth direction of M⁻¹ ∂L/∂x.
    pub uniform_adam: bool,
    /// The step size at a level's last iteration as a fraction of its `learning_rate`: the
    /// rate follows a half cosine from the full rate down to this (1: constant).
    pub final_rate: f32,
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
    /// Keep only the normal component of the position gradient: relief is displacement along
    /// the normal, and the tangential part (5–20% of the gradient, measured) only slides the
    /// surface over itself and tangles it at the silhouettes.
    pub along_normals: bool,
    /// Keep the enclosed volume at the input's after every displacement step
    /// ([`super::constraints`]).
    pub keep_volume: bool,
    /// Bound every vertex's displacement from its input position to this many pixels of the
    /// level's render size (0: unbounded).
    pub relief_depth: f32,
    /// Where the relief is bounded, bound it also by this share of the local thickness (the
    /// depth through the shape to the opposite surface, [`meshstyle_geom::thickness`]), so
    /// that thin parts are not carved through or merged (0: the depth alone).
    pub relief_thickness_share: f32,
    /// The mean edge length, in pixels of a level's render, for which the levels' λ are given
    /// (0: λ as given whatever the mesh). A denser mesh gets λ · (this / its edge)², so that the
    /// smoothing of Eq. 3, whose reach grows as √λ edges, reaches as far in the image.
    pub lambda_edge_pixels: f32,
    /// Bound the shape's change: the part of the displacement smoother than this many pixels of
    /// the finest render, S(x − x₀) with S = (I + λ_s L)⁻¹ and λ_s = (scale / mean edge)² so
    /// that S reaches about that far, may move a vertex at most `shape_bound` pixels; the excess
    /// is removed after every step. Relief finer than the scale is left free (0: off).
    pub shape_scale: f32,
    /// How far (pixels of the finest render) the smooth part may move a vertex (0: it is
    /// removed entirely, a high-pass).
    pub shape_bound: f32,
    /// Refine the mesh before stylizing: Loop subdivision N times, `"auto"` until the mean edge
    /// is at most one pixel of the finest level's render size, `"auto:N"` at most N pixels,
    /// `"auto:style"` as the style asks ([`Subdivide::for_style`]).
    pub subdivide: Subdivide,
    /// How many times each level measures its loss on its fixed evaluation views (besides its
    /// start), for `loss.png`.
    pub evaluation_points: usize,
    /// Fixed views, never used by the optimisation, of the held-out measure in `report.json`.
    pub held_out_views: usize,
    /// α of temporal coherency's weight γ = max(α(1 − m/μ), 0) (Sec. 3.4, Eq. 5); 0 turns it
    /// off. Sequences only.
    pub temporal_alpha: f32,
    /// μ of that weight, in iterations: the blend fades out over a level's first μ iterations.
    pub temporal_period: usize,
    /// Sample each level's stochastic mask once, at the sequence's first frame, and pin the
    /// same vertices in every frame (as the paper did for the cloth, Sec. 3.5), instead of a
    /// new mask per frame. Needs constant topology; a sequence whose vertices change from
    /// frame to frame samples a mask per frame, with a warning. Sequences only.
    pub fixed_mask: bool,
    /// What a sequence's cameras frame: each frame's bounding sphere, or the whole shot's.
    /// Sequences only.
    pub sequence_framing: SequenceFraming,
}

/// K with an orientation field where `orientation_rotations` is unset (Fig. 6 uses 8).
const GUIDED_ROTATIONS: usize = 8;

/// The most views per iteration or held out: each is a render and a pass of the feature net.
const MAX_VIEW_COUNT: usize = 64;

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

/// The largest λ of a level: Table 1's reach 20. The solves keep their accuracy well beyond
/// (M⁻¹(M x) returns x to 3·10⁻⁷ of the radius at 10⁴ and 9·10⁻⁵ at 10⁷ with the f32 factor,
/// on Spot refined once), so a dense mesh's λ scaled past this (`lambda_edge_pixels`) is kept.
const MAX_LAMBDA: f64 = 1e4;

/// The most iterations a level's stage may take: a million, over a day at draft's speed. More
/// would only exhaust the memory that the level's views and losses take.
const MAX_ITERATIONS: usize = 1_000_000;

/// The most views a run may take in all ([`Config::views_needed`]): they are Poisson-sampled
/// before it starts: 64 views × a million iterations would be 64M directions.
const MAX_SCHEDULED_VIEWS: usize = 2_000_000;

/// The largest style scale: the style's features 16 times as large as at 1, at about 256
/// times the cost of the style side.
const MAX_STYLE_SCALE: f32 = 16.0;

/// The longest length in pixels `lambda_edge_pixels`, `shape_scale` and `shape_bound` may
/// give: more than most renders are across, and short enough that the λ they imply, which
/// grows with their square, leaves I + λL well conditioned.
const MAX_PIXEL_LENGTH: f32 = 1000.0;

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

/// The relief bound of `draft` and `tiny`, in pixels: unbounded, the loss flattens thin meshes
/// (camel, elephant) into slabs at these render sizes; within 2 px their shapes stay (README,
/// "What the optimiser does").
const DRAFT_RELIEF_DEPTH: f32 = 2.0;

/// The share of the local thickness that `draft` and `tiny` let the relief take: 2 px would
/// carve through a bunny's ears or a camel's legs at 128 px.
const DRAFT_THICKNESS_SHARE: f32 = 0.2;

/// The shape bound of `draft` and `tiny`, in pixels of the finest render: what is smoother than
/// 10 px moves at most 1 px, the relief under it up to `DRAFT_RELIEF_DEPTH`. It trims the 4–6%
/// of vertices whose smooth displacement went further (the elephant's haunch stays round rather
/// than a slab), and the judge's fg_ratio moves by −0.003 to +0.006 on four of the issue's
/// pairs (README, "The shape kept").
const DRAFT_SHAPE_SCALE: f32 = 10.0;
const DRAFT_SHAPE_BOUND: f32 = 1.0;

/// The step size at the end of each `draft` and `tiny` level, as a fraction of the level's rate:
/// the steps that follow one view's noisy gradient shrink as the level ends, so the relief the
/// views agree on stays (the judge's fg_ratio on the five pairs: −0.011 to +0.002,
/// README "What the optimiser does"). Table 1's presets keep the paper's constant rate.
const DRAFT_FINAL_RATE: f32 = 0.1;

/// The edge length, in pixels, that every preset's λ is given for. Table 1's presets refine
/// their meshes to about a pixel (`subdivide = "auto"`), and draft's λ were chosen on meshes of
/// 0.8–2.8 px. Denser, the relief became vertex-scale noise that each view undoes: the bunny
/// refined once (0.4 px at 128 px) scored 0.903 with the judge on draft against 0.866 unrefined,
/// and 0.869 with λ four times larger (README, "What the optimiser does").
const LAMBDA_EDGE_PIXELS: f32 = 1.0;

/// The `draft` and `tiny` levels: a 0.75-scale level at λ = 5 pinning 20% of the vertices, then
/// the full scale at λ = 0.5, both at 0.2% of the radius per step with per-coordinate AdamW.
/// Draft gives its finest level 600 iterations: against 200, the judge's fg_ratio falls by
/// 0.008–0.013 on each of the five pairs, and Spot still takes under two minutes on
/// 2 cores (README, "What the optimiser does").
/// Coarser levels at λ = 20 mostly flatten the mesh into large facets within draft budgets
/// (README, "What the optimiser does"), so draft starts at λ = 5.
fn draft_levels(coarse: usize, fine: usize) -> Vec<Level> {
    let level = |scale, lambda, iterations, mask_ratio| Level {
        scale,
        lambda,
        learning_rate: 0.002,
        iterations,
        mask_ratio,
        color_iterations: iterations / 2,
    };
    vec![level(0.75, 5.0, coarse, 0.2), level(1.0, 0.5, fine, 0.0)]
}

/// A row of Table 1: its resolution and levels, on a mesh refined until its edges are about a
/// pixel at the finest level (the paper's meshes have 160K–760K vertices for such renders).
fn table(resolution: u32, scales: [f32; 3], lambdas: [f64; 3], rates: [f32; 3]) -> Config {
    Config {
        subdivide: Subdivide::TO_PIXELS,
        ..base(resolution, table_levels(scales, lambdas, rates))
    }
}

fn base(resolution: u32, levels: Vec<Level>) -> Config {
    Config {
        resolution,
        levels,
        views_per_iteration: 1,
        elevation: [-30.0, 60.0],
        layers: ["relu2_1", "relu3_1", "relu4_1"].map(String::from).to_vec(),
        loss: LossChoice::Nn,
        laplacian: LaplacianKind::Combinatorial,
        orientation_rotations: None,
        style_scale: 1.0,
        max_style_columns: 16_384,
        max_render_columns: 16_384,
        uniform_adam: false,
        final_rate: 1.0,
        weight_decay: 0.0,
        stages: vec![Stage::Displacement],
        color_learning_rate: 0.02,
        background_in_loss: false,
        palette_matching: true,
        along_normals: true,
        keep_volume: true,
        relief_depth: 0.0,
        relief_thickness_share: 0.0,
        lambda_edge_pixels: LAMBDA_EDGE_PIXELS,
        shape_scale: 0.0,
        shape_bound: 0.0,
        subdivide: Subdivide::Times(0),
        evaluation_points: 8,
        held_out_views: 8,
        temporal_alpha: TEMPORAL_ALPHA,
        temporal_period: TEMPORAL_PERIOD,
        fixed_mask: true,
        sequence_framing: SequenceFraming::Frame,
    }
}

/// Defaults of temporal coherency, from cloth_drape's and liquid_splash's frames 0–7 on
/// `draft` (README, "Sequences"): without it the displacement changes by 74% (cloth) and 111%
/// (liquid) of itself from frame to frame. A blend that fades out within a level's first
/// iterations (α 0.15, μ 10) only halves that, since the level's remaining iterations redraw
/// the pattern; a weak pull over 200 iterations (α 0.05, μ 200) brings it to 28% and 31% on
/// the earlier 200-iteration draft, and the cloth to 31% (of 71%) on the current 600-iteration one,
/// with the judge's fg_ratio within 0.02 of the uncoupled frames'. A pull over the whole
/// 600-iteration level (μ 600) steadies more, but carries each frame's creases into the next
/// and costs the cloth 0.10–0.17 of fg_ratio.
const TEMPORAL_ALPHA: f32 = 0.05;
const TEMPORAL_PERIOD: usize = 200;

/// A preset by name: Table 1's rows, `draft` (a clearly stylized result on a 2-core CPU in
/// about two minutes) and `tiny` (seconds; for tests and CI).
pub fn preset(name: &str) -> Result<Config> {
    let t = table;
    Ok(match name {
        "manticore" => t(800, [0.5, 0.5, 1.25], [20.0, 5.0, 1.0], [8.0, 1.0, 5.0]),
        "manticore-fig1" => t(700, [0.5, 1.0, 1.5], [20.0, 5.0, 0.5], [9.0, 4.0, 1.0]),
        "panda" => t(800, [0.5, 1.0, 1.5], [20.0, 5.0, 0.5], [10.0, 5.0, 0.5]),
        "cloth" => t(400, [0.5, 1.0, 1.5], [20.0, 5.0, 2.0], [10.0, 5.0, 1.5]),
        "liquids" => Config {
            stages: vec![Stage::Displacement, Stage::Color],
            ..t(400, [0.5, 1.0, 1.5], [20.0, 5.0, 0.5], [3.5, 0.8, 0.4])
        },
        "viscous-sheet" => t(700, [0.5, 0.8, 1.0], [20.0, 5.0, 3.0], [5.0, 1.0, 0.25]),
        "spot" => t(1000, [0.4, 0.8, 1.5], [20.0, 5.0, 1.0], [8.0, 2.0, 0.5]),
        "lost-soul" => Config {
            stages: vec![Stage::Displacement, Stage::Color],
            ..t(800, [0.25, 0.5, 1.0], [20.0, 5.0, 1.0], [4.0, 3.0, 1.0])
        },
        "draft" => Config {
            subdivide: Subdivide::AutoForStyle,
            relief_depth: DRAFT_RELIEF_DEPTH,
            relief_thickness_share: DRAFT_THICKNESS_SHARE,
            shape_scale: DRAFT_SHAPE_SCALE,
            shape_bound: DRAFT_SHAPE_BOUND,
            final_rate: DRAFT_FINAL_RATE,
            ..base(128, draft_levels(100, 600))
        },
        "tiny" => Config {
            relief_depth: DRAFT_RELIEF_DEPTH,
            relief_thickness_share: DRAFT_THICKNESS_SHARE,
            shape_scale: DRAFT_SHAPE_SCALE,
            shape_bound: DRAFT_SHAPE_BOUND,
            final_rate: DRAFT_FINAL_RATE,
            ..base(64, draft_levels(8, 8))
        },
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
    let base = toml::Table::try_from(config).context("serialising the preset")?;
    let config: Config = with_overrides(&base, &overrides).map_err(|e| {
        let message = e.message();
        match failing_key(&base, &overrides) {
            Some(key) if !message.contains(&format!("`{key}`")) => {
                anyhow::anyhow!("{source}: {key}: {message}")
            }
            _ => anyhow::anyhow!("{source}: {message}"),
        }
    })?;
    config.validate().with_context(|| source.to_string())?;
    Ok(config)
}

/// The config `base` with the keys of `overrides` replaced.
fn with_overrides(base: &toml::Table, overrides: &toml::Table) -> Result<Config, toml::de::Error> {
    let mut merged = base.clone();
    merged.extend(overrides.iter().map(|(k, v)| (k.clone(), v.clone())));
    merged.try_into()
}

/// The first key of `overrides` that fails on `base` alone, to name in the error (the merged
/// table has no line numbers to point at); within `levels`, the level and its key.
fn failing_key(base: &toml::Table, overrides: &toml::Table) -> Option<String> {
    overrides.iter().find_map(|(key, value)| {
        let single = toml::Table::from_iter([(key.clone(), value.clone())]);
        with_overrides(base, &single).is_err().then(|| {
            match value {
                toml::Value::Array(levels) if key == "levels" => failing_level_key(levels),
                _ => None,
            }
            .unwrap_or_else(|| key.clone())
        })
    })
}

/// "level N: KEY" for the first key of the first level in `levels` whose value no level can
/// take: each key's value is tried alone in a valid level.
fn failing_level_key(levels: &[toml::Value]) -> Option<String> {
    let valid = Level {
        scale: 1.0,
        lambda: 1.0,
        learning_rate: 0.01,
        iterations: 1,
        mask_ratio: 0.0,
        color_iterations: 0,
    };
    let valid = toml::Table::try_from(valid).ok()?;
    levels.iter().enumerate().find_map(|(l, level)| {
        level.as_table()?.iter().find_map(|(key, value)| {
            let mut tried = valid.clone();
            tried.insert(key.clone(), value.clone());
            let fails = Level::deserialize(toml::Value::Table(tried)).is_err();
            fails.then(|| format!("level {}: {key}", l + 1))
        })
    })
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
        if !(0.0..=1.0).contains(&self.temporal_alpha) || self.temporal_period == 0 {
            bail!(
                "temporal_alpha must be in [0, 1] and temporal_period at least 1 (iterations), \
                 got {} and {}",
                self.temporal_alpha,
                self.temporal_period
            );
        }
        if !(16..=8192).contains(&self.resolution) {
            bail!(
                "resolution must be between 16 and 8192 pixels, got {}",
                self.resolution
            );
        }
        self.validate_levels()?;
        self.validate_constraints()?;
        self.validate_views()?;
        if let Subdivide::Times(n) = self.subdivide {
            crate::refine::check_times(n)?;
        }
        if self.layers.is_empty() {
            bail!("layers: at least one VGG16 layer is needed");
        }
        if let Some(layer) = first_repeated(&self.layers) {
            bail!("layers: {layer} is listed twice");
        }
        self.layer_indices()?;
        if let Some(k) = self.orientation_rotations
            && !(1..=MAX_ROTATIONS).contains(&k)
        {
            bail!("orientation_rotations must be between 1 and {MAX_ROTATIONS}, got {k}");
        }
        self.validate_stages()
    }

    /// At least one stage, each with iterations at some level (a stage with none would leave
    /// its parameter as it was, and the colour stage has no colours to hand on).
    fn validate_stages(&self) -> Result<()> {
        if self.stages.is_empty() {
            bail!("stages: at least one stage is needed");
        }
        if let Some((name, _)) = first_repeated(&self.stages).map(|&s| stage_keys(s)) {
            bail!(
                "stages: {name} is listed twice (each stage runs every level once: give the \
                 levels more iterations instead)"
            );
        }
        for &stage in &self.stages {
            if self.levels.iter().all(|level| stage.iterations(level) == 0) {
                let (name, key) = stage_keys(stage);
                bail!(
                    "stages: the {name} stage has no iterations ({key} is 0 at every level): \
                     give it some, or leave it out of stages"
                );
            }
        }
        if self.evaluation_points == 0 {
            bail!("evaluation_points must be at least 1");
        }
        Ok(())
    }

    /// The view counts and the elevation band.
    fn validate_views(&self) -> Result<()> {
        for (name, count) in [
            ("held_out_views", self.held_out_views),
            ("views_per_iteration", self.views_per_iteration),
        ] {
            if !(1..=MAX_VIEW_COUNT).contains(&count) {
                bail!("{name} must be between 1 and {MAX_VIEW_COUNT}, got {count}");
            }
        }
        let views = self.views_needed();
        if views > MAX_SCHEDULED_VIEWS {
            bail!(
                "the run would take {views} views (every stage's iterations at every level × \
                 views_per_iteration), more than the {MAX_SCHEDULED_VIEWS} that are sampled \
                 before it starts"
            );
        }
        let [low, high] = self.elevation;
        Ok(meshstyle_geom::camera::check_elevation_range(low, high)?)
    }

    /// The views every stage and level take, which the run samples before it starts.
    pub fn views_needed(&self) -> usize {
        let iterations: usize = (self.stages.iter())
            .flat_map(|stage| self.levels.iter().map(|l| stage.iterations(l)))
            .sum();
        iterations * self.views_per_iteration
    }

    /// Each level's render size, λ, learning rate and mask ratio.
    fn validate_levels(&self) -> Result<()> {
        for (l, level) in self.levels.iter().enumerate() {
            if !(level.scale > 0.0 && level.scale.is_finite()) {
                bail!(
                    "level {}: scale must be a finite number > 0, got {}",
                    l + 1,
                    shown(level.scale)
                );
            }
            let size = self.exact_render_size(l);
            if !(16.0..=8192.0).contains(&size) {
                let size = match size < 1e9 {
                    true => format!("{size}"),
                    false => format!("{size:.3e}"),
                };
                bail!(
                    "level {}: the render size resolution × scale = {size} px must be between 16 \
                     and 8192",
                    l + 1
                );
            }
            if !(0.0..=MAX_LAMBDA).contains(&level.lambda) {
                bail!(
                    "level {}: lambda must be between 0 and {MAX_LAMBDA}, got {}",
                    l + 1,
                    shown(level.lambda)
                );
            }
            if !(level.learning_rate > 0.0 && level.learning_rate <= 1.0) {
                bail!(
                    "level {}: learning_rate must be > 0 and at most 1 (bounding-sphere radii \
                     per step), got {}",
                    l + 1,
                    shown(level.learning_rate)
                );
            }
            for (key, count) in [
                ("iterations", level.iterations),
                ("color_iterations", level.color_iterations),
            ] {
                if count > MAX_ITERATIONS {
                    bail!(
                        "level {}: {key} must be at most {MAX_ITERATIONS}, got {count}",
                        l + 1
                    );
                }
            }
            if !(0.0..1.0).contains(&level.mask_ratio) {
                bail!(
                    "level {}: mask_ratio must be in [0, 1) (at 1 every vertex is pinned and the \
                     level moves nothing), got {}",
                    l + 1,
                    shown(level.mask_ratio)
                );
            }
        }
        Ok(())
    }

    /// The shape constraints and the step size's decay.
    fn validate_constraints(&self) -> Result<()> {
        if !(self.relief_depth >= 0.0 && self.relief_depth.is_finite()) {
            bail!(
                "relief_depth must be ≥ 0 pixels, got {}",
                shown(self.relief_depth)
            );
        }
        if !(0.0..=1.0).contains(&self.relief_thickness_share) {
            bail!(
                "relief_thickness_share must be in [0, 1], got {}",
                shown(self.relief_thickness_share)
            );
        }
        if !(self.style_scale > 0.0 && self.style_scale <= MAX_STYLE_SCALE) {
            bail!(
                "style_scale must be > 0 and at most {MAX_STYLE_SCALE}, got {}",
                shown(self.style_scale)
            );
        }
        if !(self.color_learning_rate > 0.0 && self.color_learning_rate <= 1.0) {
            bail!(
                "color_learning_rate must be > 0 and at most 1 (colours lie in [0, 1]), got {}",
                shown(self.color_learning_rate)
            );
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            bail!(
                "weight_decay must be a finite number ≥ 0, got {}",
                shown(self.weight_decay)
            );
        }
        if !(self.final_rate > 0.0 && self.final_rate <= 1.0) {
            bail!(
                "final_rate must be in (0, 1], got {}",
                shown(self.final_rate)
            );
        }
        for (name, value) in [
            ("lambda_edge_pixels", self.lambda_edge_pixels),
            ("shape_scale", self.shape_scale),
            ("shape_bound", self.shape_bound),
        ] {
            if !(0.0..=MAX_PIXEL_LENGTH).contains(&value) {
                bail!(
                    "{name} must be between 0 and {MAX_PIXEL_LENGTH} pixels, got {}",
                    shown(value)
                );
            }
        }
        Ok(())
    }

    /// K, the style set's rotated copies, for a run with (`guided`) or without an orientation
    /// field.
    pub fn rotations(&self, guided: bool) -> usize {
        self.orientation_rotations
            .unwrap_or(if guided { GUIDED_ROTATIONS } else { 1 })
    }

    /// The positions of `layers` in VGG16's ReLU outputs.
    pub fn layer_indices(&self) -> Result<Vec<usize>> {
        self.layers
            .iter()
            .map(|l| meshstyle_gpu::style::layer_index(l).map_err(anyhow::Error::msg))
            .collect()
    }

    /// The column subsampling of the loss (0 in the config: all columns), seeded.
    pub fn subsample(&self, seed: u64) -> meshstyle_gpu::style::Subsample {
        meshstyle_gpu::style::Subsample {
            max_style_columns: (self.max_style_columns > 0).then_some(self.max_style_columns),
            max_render_columns: (self.max_render_columns > 0).then_some(self.max_render_columns),
            seed,
        }
    }

    /// The largest render size of the levels, in pixels.
    pub fn finest_render_size(&self) -> u32 {
        self.finest_level().map_or(0, |l| self.render_size(l))
    }

    /// The level with the largest renders (the first of equals), if there is a level.
    pub fn finest_level(&self) -> Option<usize> {
        (0..self.levels.len())
            .rev()
            .max_by_key(|&l| self.render_size(l))
    }

    /// The step-size factor at iteration m of n: ½(1 + cos(πm/(n − 1))) blended from 1 down to
    /// `final_rate`.
    pub fn rate_factor(&self, m: usize, n: usize) -> f32 {
        let t = m as f32 / n.saturating_sub(1).max(1) as f32;
        let cosine = 0.5 * (1.0 + (std::f32::consts::PI * t).cos());
        self.final_rate + (1.0 - self.final_rate) * cosine
    }

    /// The render size of level `l`, in pixels.
    pub fn render_size(&self, l: usize) -> u32 {
        self.exact_render_size(l) as u32
    }

    /// [`Config::render_size`] before it is a pixel count, in 64 bits: validation compares it
    /// with the limits (a vast scale's size saturated u32 to 4294967295 px).
    fn exact_render_size(&self, l: usize) -> f64 {
        (f64::from(self.resolution) * f64::from(self.levels[l].scale)).round()
    }

    /// The size the style image is resized for, with renders of `render_size` px: `style_scale`
    /// × the render size ([`crate::style_image::style_long_side`] adjusts it for narrow
    /// images and caps the upscaling).
    pub fn style_size(&self, render_size: u32) -> u32 {
        ((render_size as f32 * self.style_scale).round() as u32).max(1)
    }
}

/// The first item of `items` that an earlier one equals.
fn first_repeated<T: PartialEq>(items: &[T]) -> Option<&T> {
    (1..items.len())
        .find(|&i| items[..i].contains(&items[i]))
        .map(|i| &items[i])
}

/// A stage's name in `stages` and its iteration key in a level.
fn stage_keys(stage: Stage) -> (&'static str, &'static str) {
    match stage {
        Stage::Displacement => ("displacement", "iterations"),
        Stage::Color => ("color", "color_iterations"),
    }
}

/// `[low, high]`, in degrees; any other count of numbers is an error that says so.
fn two_angles<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<[f32; 2], D::Error> {
    let angles = Vec::<f32>::deserialize(deserializer)?;
    <[f32; 2]>::try_from(angles.as_slice()).map_err(|_| {
        serde::de::Error::custom(format!(
            "expected two angles [low, high] in degrees, got {} number{}",
            angles.len(),
            if angles.len() == 1 { "" } else { "s" }
        ))
    })
}
