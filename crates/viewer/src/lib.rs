//! meshstyle-viewer: the interactive egui preview (eframe, drawn with wgpu; the meshes by
//! meshstyle's own renderer). `view` shows a mesh or a sequence beside its style and an
//! optional comparison; `stylize … --view` runs the optimisation on a worker thread and shows
//! the mesh as it changes, with its loss curve and controls.

mod app;
mod frames;
mod live;
mod orbit;
mod picture;
mod screenshot;

use std::path::{Path, PathBuf};
use std::sync::mpsc::channel;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow, bail};
use meshstyle_app::style_image::{default_style, load_style};
use meshstyle_app::stylize::{self, Options, Summary};
use meshstyle_geom::io::read_mesh;

use app::{Live, Pane, Viewer};
use frames::Frames;
use live::{Control, LiveProgress, Update};
use screenshot::Screenshot;

/// How the window runs: interactively, or (`screenshot`) saving its image after `after`
/// frames and closing.
#[derive(Clone, Debug, Default)]
pub struct Window {
    pub screenshot: Option<PathBuf>,
    pub after: u32,
}

/// `meshstyle view MESH|PATTERN [--style IMAGE] [--compare OTHER]`.
pub fn view(
    mesh: &str,
    style: Option<&Path>,
    compare: Option<&str>,
    window: &Window,
) -> Result<()> {
    let mut frames = Frames::open(mesh)?;
    let compare_spec = compare;
    let mut compare = compare.map(Frames::open).transpose()?;
    let first = frames.frame(0)?.clone();
    // Framed on the first and the last frame together, so that the camera holds still and
    // the motion stays in view without reading every frame first.
    let mut framed = first.positions.clone();
    framed.extend_from_slice(&frames.frame(frames.len() - 1)?.positions);
    let mut panes = vec![Pane::new(mesh, Some(first))];
    if let (Some(spec), Some(frames)) = (compare_spec, &mut compare) {
        panes.push(Pane::new(spec, Some(frames.frame(0)?.clone())));
    }
    let style = style
        .map(load_style)
        .transpose()?
        .map(|s| to_color_image(&s));
    // The files first: a missing mesh is named whether or not there is a display.
    check_display()?;
    let viewer = Viewer::new(panes, &framed, style)
        .with_frames(frames, compare)
        .with_screenshot(screenshot(window));
    run_window(viewer, |_| {})
}

/// `meshstyle stylize … --view`: the run on a worker thread, followed in the window. Closing
/// the window stops the run and waits for it to write its outputs.
pub fn stylize(options: &Options, window: &Window) -> Result<Summary> {
    check_display()?;
    let input = stylize::load_mesh(options.mesh.as_deref())?.0;
    let style = match &options.style {
        Some(path) => load_style(path)?,
        None => default_style(),
    };
    let panes = vec![
        Pane::new("stylized", None),
        Pane::new("input", Some(input.clone())),
    ];
    let worker: Arc<Mutex<Option<JoinHandle<Result<Summary>>>>> = Arc::default();
    let (updates, received) = channel();
    let control = Arc::new(Control::default());
    let viewer = Viewer::new(panes, &input.positions, Some(to_color_image(&style)))
        .with_live(Live::new(received, Arc::clone(&control)))
        .with_screenshot(screenshot(window));
    let (options, slot) = (options.clone(), Arc::clone(&worker));
    run_window(viewer, move |ctx| {
        let progress = LiveProgress::new(updates, control, ctx.clone());
        let handle = std::thread::spawn(move || {
            let result = stylize::run_observed(&options, &progress);
            let shown = result
                .as_ref()
                .map_err(|e| format!("{e:#}"))
                .and_then(|summary| {
                    let output = read_mesh(&summary.mesh_path).map_err(|e| format!("{e:#}"))?;
                    Ok((summary.clone(), output))
                });
            progress.send(Update::Finished(shown));
            result
        });
        *slot.lock().expect("not poisoned") = Some(handle);
    })?;
    let handle = worker.lock().expect("not poisoned").take();
    handle
        .context("the window closed before the run started")?
        .join()
        .map_err(|_| anyhow!("the stylization thread panicked"))?
}

fn screenshot(window: &Window) -> Option<Screenshot> {
    window
        .screenshot
        .clone()
        .map(|path| Screenshot::new(path, window.after.max(1)))
}

/// Opens the window on `viewer`, calling `started` with its context first; returns once it
/// closes, with any error it recorded (a failed screenshot).
fn run_window(viewer: Viewer, started: impl FnOnce(&egui::Context) + 'static) -> Result<()> {
    let error = Arc::clone(&viewer.error);
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("meshstyle"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "meshstyle",
        options,
        Box::new(move |cc| {
            started(&cc.egui_ctx);
            Ok(Box::new(viewer))
        }),
    )
    .map_err(|e| anyhow!("cannot open the viewer window: {e}"))?;
    if let Some(message) = error.lock().expect("not poisoned").take() {
        bail!("{message}");
    }
    Ok(())
}

/// A clear error where there is no display to open a window on (instead of winit's panic).
fn check_display() -> Result<()> {
    #[cfg(all(unix, not(target_os = "macos")))]
    {
        let set = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty());
        if !set("DISPLAY") {
            let session = if set("WAYLAND_DISPLAY") {
                "this is a Wayland session without XWayland, and the viewer is built for X11"
            } else {
                "no display"
            };
            bail!(
                "{session}: the viewer needs an X11 display (DISPLAY; under Wayland, XWayland \
                 provides one); on a headless machine run it under Xvfb, e.g. \
                 `xvfb-run -a meshstyle view …`"
            );
        }
    }
    Ok(())
}

fn to_color_image(image: &image::RgbImage) -> egui::ColorImage {
    egui::ColorImage::from_rgb(
        [image.width() as usize, image.height() as usize],
        image.as_raw(),
    )
}
