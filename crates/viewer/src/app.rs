//! The viewer window: one or two mesh panes (orbit with the left button, pan with the right
//! or with shift, zoom with the wheel), a wireframe toggle, the panes side by side or toggled,
//! the style image, a timeline for sequences and, for a live stylization, its level,
//! iteration, ETA, loss curve and pause / resume / stop-and-save.

use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use meshstyle_app::stylize::views::Framing;
use meshstyle_geom::Mesh;

use crate::frames::Frames;
use crate::live::{Control, Update};
use crate::orbit::Orbit;
use crate::picture::Drawable;
use crate::screenshot::Screenshot;

/// The longest side a pane renders at: the CPU renderer redraws it on every camera change.
const MAX_PANE_PIXELS: u32 = 640;

/// One mesh pane: what it shows, its picture of the last camera and a version that changes
/// with the mesh.
pub struct Pane {
    title: String,
    drawable: Option<Drawable>,
    version: u64,
    picture: Option<(PictureKey, egui::TextureHandle)>,
}

#[derive(Clone, Copy, PartialEq)]
struct PictureKey {
    orbit: Orbit,
    size: u32,
    version: u64,
}

impl Pane {
    pub fn new(title: &str, mesh: Option<Mesh>) -> Self {
        Self {
            title: title.to_string(),
            drawable: mesh.map(Drawable::new),
            version: 0,
            picture: None,
        }
    }

    fn set_mesh(&mut self, mesh: Mesh) {
        self.drawable = Some(Drawable::new(mesh));
        self.version += 1;
    }

    fn update(&mut self, positions: Vec<glam::Vec3>, colors: Option<Vec<glam::Vec3>>) {
        if let Some(drawable) = &mut self.drawable {
            drawable.update(positions, colors);
            self.version += 1;
        }
    }

    /// The texture of the pane from `orbit` at `size`, rendered again only when the camera,
    /// the size or the mesh changed.
    fn texture(
        &mut self,
        ctx: &egui::Context,
        framing: Framing,
        orbit: Orbit,
        size: u32,
    ) -> Option<egui::TextureHandle> {
        let key = PictureKey {
            orbit,
            size,
            version: self.version,
        };
        if let Some((cached, texture)) = &self.picture
            && *cached == key
        {
            return Some(texture.clone());
        }
        let drawable = self.drawable.as_ref()?;
        let image = drawable.render(orbit.view(framing, size)).ok()?;
        let texture = ctx.load_texture(&self.title, image, egui::TextureOptions::LINEAR);
        self.picture = Some((key, texture.clone()));
        Some(texture)
    }
}

/// How two panes share the window.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Layout {
    SideBySide,
    /// One at a time; `true` shows the second.
    Toggle(bool),
}

/// A sequence's timeline.
struct Timeline {
    frames: Frames,
    compare: Option<Frames>,
    frame: usize,
    /// The frame the panes hold.
    shown: Option<usize>,
    playing: bool,
    fps: f32,
    stepped: Instant,
}

/// A live stylization's state in the window.
pub struct Live {
    pub updates: Receiver<Update>,
    pub control: Arc<Control>,
    level: String,
    iteration: usize,
    iterations: usize,
    level_started: Instant,
    losses: Vec<[f64; 2]>,
    finished: Option<Result<String, String>>,
}

impl Live {
    pub fn new(updates: Receiver<Update>, control: Arc<Control>) -> Self {
        Self {
            updates,
            control,
            level: "starting".into(),
            iteration: 0,
            iterations: 0,
            level_started: Instant::now(),
            losses: Vec::new(),
            finished: None,
        }
    }

    pub fn is_finished(&self) -> bool {
        self.finished.is_some()
    }

    /// Seconds left in the current level, from its pace so far.
    fn eta(&self) -> Option<f64> {
        (self.iteration > 0).then(|| {
            let per = self.level_started.elapsed().as_secs_f64() / self.iteration as f64;
            per * (self.iterations - self.iteration) as f64
        })
    }
}

/// The viewer's state.
pub struct Viewer {
    panes: Vec<Pane>,
    framing: Framing,
    orbit: Orbit,
    wireframe: bool,
    layout: Layout,
    style: Option<egui::ColorImage>,
    style_texture: Option<egui::TextureHandle>,
    timeline: Option<Timeline>,
    live: Option<Live>,
    screenshot: Option<Screenshot>,
    /// What went wrong that the caller should hear of (a failed screenshot).
    pub error: Arc<Mutex<Option<String>>>,
}

impl Viewer {
    /// A viewer of `panes` framed on the bounding sphere of `framing_of`'s positions.
    pub fn new(
        panes: Vec<Pane>,
        framing_of: &[glam::Vec3],
        style: Option<egui::ColorImage>,
    ) -> Self {
        Self {
            panes,
            framing: Framing::of(framing_of),
            orbit: Orbit::default(),
            wireframe: false,
            layout: Layout::SideBySide,
            style,
            style_texture: None,
            timeline: None,
            live: None,
            screenshot: None,
            error: Arc::default(),
        }
    }

    /// Shows `frames` (and `compare`'s frame of the same index in the second pane) with a
    /// timeline when there is more than one frame.
    pub fn with_frames(mut self, frames: Frames, compare: Option<Frames>) -> Self {
        if frames.len() > 1 {
            self.timeline = Some(Timeline {
                frames,
                compare,
                frame: 0,
                shown: None,
                playing: false,
                fps: 24.0,
                stepped: Instant::now(),
            });
        }
        self
    }

    pub fn with_live(mut self, live: Live) -> Self {
        self.live = Some(live);
        self
    }

    pub fn with_screenshot(mut self, screenshot: Option<Screenshot>) -> Self {
        self.screenshot = screenshot;
        self
    }

    /// Applies what the worker sent since the last frame.
    fn receive(&mut self) {
        let Some(live) = &mut self.live else { return };
        while let Ok(update) = live.updates.try_recv() {
            match update {
                Update::Input(mesh) => self.panes[0].set_mesh(mesh),
                Update::Level { label, iterations } => {
                    (live.level, live.iterations, live.iteration) = (label, iterations, 0);
                    live.level_started = Instant::now();
                }
                Update::Iteration { loss, state } => {
                    live.iteration += 1;
                    live.losses.push([live.losses.len() as f64, loss]);
                    if let Some(state) = state {
                        self.panes[0].update(state.positions, state.colors);
                    }
                }
                Update::Finished(result) => {
                    live.finished = Some(result.map(|(summary, output)| {
                        self.panes[0].set_mesh(output);
                        let stopped = if summary.stopped_early {
                            "stopped early; "
                        } else {
                            ""
                        };
                        let measure = summary.held_out.map_or(String::new(), |h| {
                            format!(" (held-out style distance ratio {:.3})", h.ratio)
                        });
                        format!("{stopped}saved {}{measure}", summary.mesh_path.display())
                    }));
                }
            }
        }
    }

    /// Moves the timeline on when playing, and loads the frame shown into the panes.
    fn advance_timeline(&mut self, ctx: &egui::Context) {
        let Some(timeline) = &mut self.timeline else {
            return;
        };
        timeline.frames.rescan();
        if let Some(compare) = &mut timeline.compare {
            compare.rescan();
        }
        if timeline.playing && timeline.stepped.elapsed().as_secs_f32() >= 1.0 / timeline.fps {
            timeline.frame = (timeline.frame + 1) % timeline.frames.len().max(1);
            timeline.stepped = Instant::now();
        }
        if timeline.playing {
            ctx.request_repaint();
        }
        let frame = timeline.frame;
        if timeline.shown == Some(frame) {
            return;
        }
        timeline.shown = Some(frame);
        match timeline.frames.frame(frame) {
            Ok(mesh) => self.panes[0].set_mesh(mesh.clone()),
            Err(error) => *self.error.lock().expect("not poisoned") = Some(format!("{error:#}")),
        }
        if let (Some(compare), Some(pane)) = (&mut timeline.compare, self.panes.get_mut(1))
            && let Ok(mesh) = compare.frame(frame)
        {
            pane.set_mesh(mesh.clone());
        }
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.wireframe, "Wireframe");
            if self.panes.len() > 1 {
                let mut side = self.layout == Layout::SideBySide;
                if ui.checkbox(&mut side, "Side by side").changed() {
                    self.layout = if side {
                        Layout::SideBySide
                    } else {
                        Layout::Toggle(false)
                    };
                }
                if let Layout::Toggle(second) = &mut self.layout
                    && ui
                        .button(format!("Show {}", self.panes[usize::from(!*second)].title))
                        .clicked()
                {
                    *second = !*second;
                }
            }
            if ui.button("Reset view").clicked() {
                self.orbit = Orbit::default();
            }
            if let Some(live) = &self.live {
                live_controls(ui, live);
            }
        });
    }

    /// The panes shown now, in order.
    fn visible_panes(&self) -> Vec<usize> {
        match self.layout {
            _ if self.panes.len() == 1 => vec![0],
            Layout::SideBySide => (0..self.panes.len()).collect(),
            Layout::Toggle(second) => vec![usize::from(second)],
        }
    }

    fn mesh_panes(&mut self, ui: &mut egui::Ui) {
        let visible = self.visible_panes();
        let gaps = ui.spacing().item_spacing.x * (visible.len() - 1) as f32;
        let width = (ui.available_width() - gaps) / visible.len() as f32;
        let side = width.min(ui.available_height() - 24.0).max(64.0);
        let size = (side * ui.ctx().pixels_per_point())
            .round()
            .min(MAX_PANE_PIXELS as f32) as u32;
        ui.horizontal(|ui| {
            for index in visible {
                ui.vertical(|ui| {
                    ui.label(&self.panes[index].title);
                    self.mesh_pane(ui, index, side, size);
                });
            }
        });
    }

    fn mesh_pane(&mut self, ui: &mut egui::Ui, index: usize, side: f32, size: u32) {
        let (rect, response) = ui.allocate_exact_size(egui::vec2(side, side), egui::Sense::drag());
        self.steer(ui, &response, side);
        let (framing, orbit) = (self.framing, self.orbit);
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, egui::Color32::WHITE);
        let pane = &mut self.panes[index];
        if let Some(texture) = pane.texture(ui.ctx(), framing, orbit, size) {
            let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            painter.image(texture.id(), rect, uv, egui::Color32::WHITE);
        }
        if self.wireframe
            && let Some(drawable) = &pane.drawable
        {
            let scale = side / size as f32;
            let stroke = egui::Stroke::new(0.5, egui::Color32::from_rgb(30, 60, 160));
            for [a, b] in drawable.wireframe(orbit.view(framing, size)) {
                let at = |p: egui::Pos2| rect.min + p.to_vec2() * scale;
                painter.line_segment([at(a), at(b)], stroke);
            }
        }
    }

    /// Orbit, pan and zoom from the pointer over a pane.
    fn steer(&mut self, ui: &egui::Ui, response: &egui::Response, side: f32) {
        let delta = response.drag_delta();
        let delta = glam::Vec2::new(delta.x, delta.y);
        let panning = response.dragged_by(egui::PointerButton::Secondary)
            || (response.dragged() && ui.input(|i| i.modifiers.shift));
        if panning {
            self.orbit.translate(delta, side);
        } else if response.dragged_by(egui::PointerButton::Primary) {
            self.orbit.rotate(delta, side);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.orbit.scale((scroll / 200.0).exp());
            }
        }
    }

    fn style_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("Style");
        if let Some(image) = self.style.take() {
            self.style_texture = Some(ui.ctx().load_texture(
                "style",
                image,
                egui::TextureOptions::LINEAR,
            ));
        }
        if let Some(texture) = &self.style_texture {
            let [w, h] = texture.size().map(|v| v as f32);
            let width = ui.available_width();
            ui.image((texture.id(), egui::vec2(width, width * h / w)));
        }
    }

    fn timeline_bar(&mut self, ui: &mut egui::Ui) {
        let Some(timeline) = &mut self.timeline else {
            return;
        };
        ui.horizontal(|ui| {
            let label = if timeline.playing { "Pause" } else { "Play" };
            if ui.button(label).clicked() {
                timeline.playing = !timeline.playing;
                timeline.stepped = Instant::now();
            }
            let last = timeline.frames.len().saturating_sub(1);
            ui.add(egui::Slider::new(&mut timeline.frame, 0..=last).text("frame"));
            ui.add(egui::Slider::new(&mut timeline.fps, 1.0..=60.0).text("fps"));
        });
    }
}

fn live_controls(ui: &mut egui::Ui, live: &Live) {
    ui.separator();
    if let Some(finished) = &live.finished {
        match finished {
            Ok(message) => ui.label(message),
            Err(error) => ui.colored_label(egui::Color32::RED, error),
        };
        return;
    }
    let paused = live.control.is_paused();
    if ui.button(if paused { "Resume" } else { "Pause" }).clicked() {
        live.control.set_paused(!paused);
    }
    if ui.button("Stop and save").clicked() {
        live.control.stop();
    }
    let eta = live
        .eta()
        .map_or(String::new(), |s| format!(", ETA {s:.0} s"));
    ui.label(format!(
        "{}: {}/{}{eta}",
        live.level, live.iteration, live.iterations
    ));
}

fn loss_plot(ui: &mut egui::Ui, live: &Live) {
    let line = egui_plot::Line::new("loss", egui_plot::PlotPoints::from(live.losses.clone()));
    egui_plot::Plot::new("loss")
        .height(ui.available_height())
        .x_axis_label("iteration")
        .y_axis_label("style loss")
        .show(ui, |plot| plot.line(line));
}

impl eframe::App for Viewer {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.receive();
        self.advance_timeline(&ctx);
        if ctx.input(|i| i.viewport().close_requested())
            && let Some(live) = &self.live
        {
            // Closing stops the run; the caller waits for it to write its outputs.
            live.control.stop();
        }
        egui::Panel::top("controls").show(ui, |ui| self.controls(ui));
        if self.timeline.is_some() {
            egui::Panel::bottom("timeline").show(ui, |ui| self.timeline_bar(ui));
        }
        if let Some(live) = &self.live {
            egui::Panel::bottom("loss")
                .exact_size(160.0)
                .show(ui, |ui| loss_plot(ui, live));
        }
        if self.style.is_some() || self.style_texture.is_some() {
            egui::Panel::right("style")
                .default_size(260.0)
                .show(ui, |ui| self.style_panel(ui));
        }
        egui::CentralPanel::default().show(ui, |ui| self.mesh_panes(ui));
        let running = self.live.as_ref().is_some_and(|l| !l.is_finished());
        if let Some(screenshot) = &mut self.screenshot {
            screenshot.frame(&ctx, !running, &self.error);
        }
    }
}
