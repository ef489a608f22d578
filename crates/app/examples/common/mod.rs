//! What the measuring examples share: their mesh and style arguments.

use std::path::Path;

use anyhow::Result;
use image::RgbImage;
use meshstyle_app::style_image::{default_style, load_style};
use meshstyle_geom::Mesh;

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
