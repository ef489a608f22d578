//! preview.png and preview.gif of a sequence run.

use std::ops::RangeInclusive;
use std::path::Path;

use anyhow::{Context, Result};
use meshstyle_geom::Mesh;
use meshstyle_geom::camera::ViewDirection;
use meshstyle_geom::io::write_atomically;
use meshstyle_gpu::{Image, Material};

use crate::render::{grid, write_png};
use crate::stylize::Session;
use crate::stylize::views::Framing;

/// The GIF's frame rate where the source does not give one (file sequences).
pub(super) const DEFAULT_FPS: f32 = 24.0;

/// Frames on the contact sheet.
const SHEET_FRAMES: usize = 8;

/// Side of each picture, in pixels.
const PICTURE_SIZE: u32 = 256;

/// Where the pictures are seen from.
const PICTURE_DIRECTION: ViewDirection = ViewDirection::new(30.0, 20.0);

/// preview.png, a contact sheet of about 8 frames (input row above output row), each seen as
/// its cameras framed it, and preview.gif, the stylized animation from one fixed camera on the
/// sequence's sphere.
pub(super) struct Pictures {
    /// The animation's camera.
    view: meshstyle_gpu::View,
    sheet_frames: Vec<usize>,
    inputs: Vec<Image>,
    outputs: Vec<Image>,
    animation: Vec<Image>,
}

impl Pictures {
    pub(super) fn new(framing: Framing, range: RangeInclusive<usize>) -> Self {
        let (first, count) = (*range.start(), range.end() - range.start() + 1);
        let shown = count.min(SHEET_FRAMES);
        let sheet_frames = (0..shown)
            .map(|k| first + k * (count - 1) / (shown - 1).max(1))
            .collect();
        Self {
            view: framing.view(PICTURE_DIRECTION, PICTURE_SIZE),
            sheet_frames,
            inputs: Vec::new(),
            outputs: Vec::new(),
            animation: Vec::new(),
        }
    }

    /// Frame t's pictures; `sphere` is what its cameras framed.
    pub(super) fn add(
        &mut self,
        session: &Session,
        (t, sphere): (usize, Framing),
        input: &Mesh,
        output: &Mesh,
    ) -> Result<()> {
        let animated = session.render(output, self.view)?;
        if self.sheet_frames.contains(&t) {
            let view = sphere.view(PICTURE_DIRECTION, PICTURE_SIZE);
            self.inputs.push(session.render(input, view)?);
            // Under the shot's rig the sheet's view is the animation's: render it once.
            let sheet = if view == self.view {
                animated.clone()
            } else {
                session.render(output, view)?
            };
            self.outputs.push(sheet);
        }
        self.animation.push(animated);
        Ok(())
    }

    pub(super) fn write(&self, out: &Path, fps: f32) -> Result<()> {
        if self.animation.is_empty() {
            return Ok(());
        }
        let mut sheet = self.inputs.clone();
        sheet.extend(self.outputs.iter().cloned());
        let background = Material::default().background;
        write_png(
            &out.join("preview.png"),
            &grid(&sheet, self.inputs.len(), background),
        )?;
        write_gif(&out.join("preview.gif"), &self.animation, fps)
    }
}

/// An endlessly looping GIF of `images` at `fps`, written atomically.
fn write_gif(path: &Path, images: &[Image], fps: f32) -> Result<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let delay = image::Delay::from_numer_denom_ms(1000, fps.round().max(1.0) as u32);
    let mut encoded = Vec::new();
    {
        let mut encoder = GifEncoder::new_with_speed(&mut encoded, 10);
        encoder.set_repeat(Repeat::Infinite)?;
        for image in images {
            let rgb = image::RgbImage::from_raw(image.width, image.height, image.to_rgb8())
                .context("picture size")?;
            let frame =
                image::Frame::from_parts(image::DynamicImage::from(rgb).to_rgba8(), 0, 0, delay);
            encoder
                .encode_frame(frame)
                .with_context(|| format!("{}: cannot encode GIF", path.display()))?;
        }
    }
    write_atomically(path, &encoded)?;
    Ok(())
}
