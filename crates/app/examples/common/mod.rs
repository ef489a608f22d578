//! What the measuring examples share: their mesh and style arguments, and the style loss they
//! measure with.

use std::path::Path;

use anyhow::Result;
use image::RgbImage;
use meshstyle_app::style_image::{default_style, load_style, style_set};
use meshstyle_geom::Mesh;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::style::{LossKind, StyleBackend, StyleTarget, Subsample, layer_index};
use meshstyle_gpu::vgg::{FeatureMap, VggWeights};

/// The mesh at `args[0]` and the style at `args[1]`, or the embedded Spot and Great Wave.
pub fn mesh_and_style(args: &[String]) -> Result<(Mesh, RgbImage)> {
    let mesh = match args.first() {
        Some(p) => meshstyle_geom::io::read_mesh(Path::new(p))?,
        None => meshstyle_geom::io::obj::parse(
            meshstyle_app::stylize::DEFAULT_MESH,
            Path::new("spot.obj"),
        )?,
    };
    let style = match args.get(1) {
        Some(p) => load_style(Path::new(p))?,
        None => default_style(),
    };
    Ok((mesh, style))
}

/// The neural-neighbour loss at relu2_1, relu3_1 and relu4_1 (the judge's layers) on the CPU,
/// against a style image resized for renders of one size.
pub struct JudgeLayersLoss {
    pub style: CpuStyle,
    pub target: StyleTarget,
    /// The layers, as positions in VGG16's list.
    pub layers: Vec<usize>,
}

impl JudgeLayersLoss {
    /// The loss, and the style image resized as its target saw it.
    pub fn new(style_image: &RgbImage, size: u32) -> Result<(Self, FeatureMap)> {
        let layers: Vec<usize> = ["relu2_1", "relu3_1", "relu4_1"]
            .iter()
            .map(|l| layer_index(l).map_err(anyhow::Error::msg))
            .collect::<Result<_>>()?;
        let style = CpuStyle::new(&VggWeights::embedded());
        let (mut images, groups) = style_set(style_image, size, 1, false)?;
        let kind = LossKind::NeuralNeighbour;
        let target = style.target(kind, &layers, &images, &groups, Subsample::default())?;
        let loss = Self {
            style,
            target,
            layers,
        };
        Ok((loss, images.swap_remove(0)))
    }
}
