//! `--screenshot PNG [--after N]`: after N frames (and, for a live stylization, after the run)
//! the window's image is saved, atomically, and the window closes. For tests and the README.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use anyhow::Context;
use meshstyle_app::render::write_encoded_png;

/// A pending screenshot.
pub struct Screenshot {
    path: PathBuf,
    after: u32,
    frames: u32,
    requested: bool,
    /// Set by the capture callback: `Ok` once the PNG is written.
    saved: Arc<Mutex<Option<Result<(), String>>>>,
}

impl Screenshot {
    pub fn new(path: PathBuf, after: u32) -> Self {
        Self {
            path,
            after,
            frames: 0,
            requested: false,
            saved: Arc::default(),
        }
    }

    /// Called once per frame: counts frames while `ready` (keeping frames coming), asks for
    /// the capture after N of them, and closes the window once it is written; a failure goes
    /// to `error`.
    pub fn frame(&mut self, ctx: &egui::Context, ready: bool, error: &Arc<Mutex<Option<String>>>) {
        if ready {
            ctx.request_repaint();
        }
        if let Some(result) = self.saved.lock().expect("not poisoned").take() {
            if let Err(message) = result {
                *error.lock().expect("not poisoned") = Some(message);
            }
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        if !ready || self.requested {
            return;
        }
        self.frames += 1;
        if self.frames < self.after {
            return;
        }
        self.requested = true;
        let (path, saved, repaint) = (self.path.clone(), Arc::clone(&self.saved), ctx.clone());
        ctx.request_screenshot(move |image| {
            let result = write_png(&path, &image).map_err(|e| meshstyle_app::describe_error(&e));
            *saved.lock().expect("not poisoned") = Some(result);
            repaint.request_repaint();
        });
    }
}

fn write_png(path: &std::path::Path, image: &egui::ColorImage) -> anyhow::Result<()> {
    let [width, height] = image.size;
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
    let buffer = image::RgbaImage::from_raw(width as u32, height as u32, bytes)
        .context("screenshot size")?;
    write_encoded_png(path, &buffer.into())
}
