//! Algorithm 1 for one frame: per level, M = I + λL factored once, the style set resized to the
//! level's render size, then AdamW on the parametrised vertices u = M x with the gradient
//! M⁻¹ ∂L/∂x, masked vertices pinned in u-space; each level's output starts the next. The
//! colour stage (Sec. 4.1) runs the same loop on per-vertex colours.
//!
//! [`optimise`] runs every stage and level; [`run_level`] is one level of one stage; what differs
//! between stages lives in [`super::stage`], the cameras in [`super::views`], the loss of a set
//! of views in [`super::evaluate`].
//!
//! Masks: the stochastic mask pins u only, as the paper does, so its scattered vertices still
//! follow their neighbours smoothly. The user mask (Sec. 4.3) pins u and also blends the solved
//! x towards the input with the same weights, x ← w x₀ + (1 − w) x: a vertex of weight 1 keeps
//! its input position exactly, and the file's smooth weights give the smooth transition.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use glam::Vec3;
use image::RgbImage;
use meshstyle_geom::Mesh;
use meshstyle_geom::camera::ViewDirection;
use meshstyle_geom::laplacian::{self, LaplacianKind, SparseMatrix};
use meshstyle_geom::mask::{pin, unpin};
use meshstyle_geom::shepard::ShepardInterpolator;
use meshstyle_geom::smoothing::{SmoothingOperator, smoothing_product};
use meshstyle_geom::subdivision::mean_edge_length;
use meshstyle_geom::thickness::local_thickness;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_geom::transport::semi_lagrangian;
use meshstyle_gpu::style::{LossKind, StyleBackend, Subsample};
use meshstyle_gpu::{DifferentiableRenderer, Material, Scene, View};
use serde::Serialize;

use super::adam::AdamW;
use super::config::{Config, Level, LossChoice, Stage};
use super::constraints::{ShapeBound, ShapeConstraints, VolumeConstraint};
use super::evaluate::{Weighting, mean_loss, view_losses};
use super::orientation::OrientationGuide;
use super::stage::MeshState;
use super::views::{Framing, ViewSchedule, evaluation_directions};
use crate::style_image::style_set;

/// Follows the optimisation: a progress bar, plain lines, nothing, or the live viewer, which
/// also shows the mesh as it changes and can pause or stop the run.
pub trait Progress {
    /// Frame `frame` of a sequence starts: the `done`-th of `count` frames of the run.
    fn frame(&self, _frame: usize, _done: usize, _count: usize) {}
    /// The frame announced last is done (stylized, or kept by `--resume`).
    fn frame_finished(&self) {}
    /// Something the user should know before the run goes on (it is also in the report).
    fn warning(&self, _text: &str) {}
    /// Something worth saying about the run that is not a warning (a frame made again, and
    /// why).
    fn note(&self, _text: &str) {}
    /// The optimisation starts on `mesh` (the input after refinement).
    fn input(&self, _mesh: &Mesh) {}
    /// A level of a stage starts.
    fn start(&self, label: &str, iterations: usize);
    /// One iteration finished with this loss; `current` gives the mesh's state after it. The
    /// answer says whether to go on (blocking in here pauses the run).
    fn iteration(&self, loss: f64, current: &dyn Fn() -> MeshState) -> Flow;
    /// The level finished.
    fn finish(&self);
}

/// Whether the optimisation goes on after an iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// Stop here: the state so far is the result, and the remaining levels are skipped.
    Stop,
}

/// What one level did.
#[derive(Clone, Debug, Serialize)]
pub struct LevelRecord {
    pub stage: Stage,
    pub level: usize,
    pub render_size: u32,
    /// The λ of M = I + λL: the level's, scaled up for a mesh denser than `lambda_edge_pixels`.
    pub lambda: f64,
    pub learning_rate: f32,
    pub mask_ratio: f32,
    /// The mean style loss of each iteration's views.
    pub losses: Vec<f64>,
    /// (iteration, loss) on the level's fixed evaluation views, at its start, every
    /// `evaluation_points`-th of the way and at its end: each iteration sees its own random
    /// view, so `losses` is noisy; these are comparable with each other.
    pub evaluations: Vec<(usize, f64)>,
    /// Seconds spent factoring M and building the style target.
    pub setup_seconds: f64,
    /// Seconds of the whole level.
    pub seconds: f64,
}

impl LevelRecord {
    /// The evaluation loss at the level's start and end.
    pub fn evaluation_change(&self) -> (f64, f64) {
        let first = self.evaluations.first().map_or(f64::NAN, |e| e.1);
        let last = self.evaluations.last().map_or(f64::NAN, |e| e.1);
        (first, last)
    }
}

/// The optimisation's inputs besides the backends.
pub struct Job<'a> {
    pub mesh: &'a Mesh,
    pub style: &'a RgbImage,
    pub config: &'a Config,
    /// Per-vertex user weights in [0, 1] (1 keeps the input; Sec. 4.3).
    pub user_mask: Option<&'a [f32]>,
    pub seed: u64,
    /// The seed of the stochastic masks: `seed`, or a sequence's first frame's with
    /// `fixed_mask`.
    pub mask_seed: u64,
    /// The enclosed volume `keep_volume` keeps: the input's before any refinement (Loop
    /// subdivision shrinks a coarse mesh).
    pub input_volume: f64,
    /// The cameras' sphere: the whole sequence's for a frame of one, so that views do not
    /// jump between frames; the mesh's own where `None`.
    pub framing: Option<Framing>,
    /// The previous frame, for temporal coherency (Sec. 3.4); `None` for a still mesh or the
    /// first frame.
    pub coherency: Option<Coherency>,
    /// The orientation field (Sec. 3.3): a unit tangent vector per vertex of `mesh`, zero
    /// where there is no preference.
    pub orientation: Option<&'a [Vec3]>,
}

/// Temporal coherency (Sec. 3.4, Eq. 5–6) from frame t − 1: its displacement in the
/// parametrised space, d_{t−1} = M_{t−1}(x̂_{t−1} − x_{t−1}) = Δ + λ L_{t−1} Δ with
/// Δ = x̂_{t−1} − x_{t−1} (so a resumed run needs only the previous output), transported to
/// this frame's vertices semi-Lagrangianly by Shepard interpolation from the k nearest
/// vertices of frame t − 1. The transport is linear, so T(Δ) and T(LΔ) are computed once and
/// combined per level's λ.
pub struct Coherency {
    displacement: Vec<Vec3>,
    laplacian_of_displacement: Vec<Vec3>,
    /// α of γ_μ(α) = max(α(1 − m/μ), 0).
    pub alpha: f32,
    /// μ, in iterations.
    pub period: usize,
}

/// Frame t − 1 as coherency reads it: its input (its own topology), its stylized positions and
/// the user mask they were blended by.
pub struct PreviousFrame<'a> {
    pub input: &'a Mesh,
    pub stylized: &'a [Vec3],
    pub user_mask: Option<&'a [f32]>,
}

impl Coherency {
    /// From frame t − 1 (`previous`, with the run's `kind` of Laplacian) to this frame's
    /// vertices `positions`, moving with `velocities` (units per frame). Its displacement is
    /// taken with the user mask's blend undone ([`unpin`]), as the parameters hold it: this
    /// frame's blend applies the mask once.
    pub fn new(
        previous: PreviousFrame,
        positions: &[Vec3],
        velocities: &[Vec3],
        kind: LaplacianKind,
        alpha: f32,
        period: usize,
    ) -> Result<Self> {
        let PreviousFrame {
            input: previous,
            stylized,
            user_mask,
        } = previous;
        let stylized = match user_mask {
            Some(weights) => unpin(stylized, &previous.positions, weights),
            None => stylized.to_vec(),
        };
        let displacement: Vec<Vec3> = stylized
            .iter()
            .zip(&previous.positions)
            .map(|(a, b)| *a - *b)
            .collect();
        let laplacian = laplacian::build(kind, &previous.positions, &previous.triangles)?;
        let smoothed = smoothing_product(&laplacian, 1.0, &displacement);
        let laplacian_part: Vec<Vec3> = smoothed
            .iter()
            .zip(&displacement)
            .map(|(s, d)| *s - *d)
            .collect();
        let interpolator = ShepardInterpolator::new(&previous.positions)?;
        let transport =
            |values: &[Vec3]| semi_lagrangian(&interpolator, values, positions, velocities, 1.0);
        Ok(Self {
            displacement: transport(&displacement)?,
            laplacian_of_displacement: transport(&laplacian_part)?,
            alpha,
            period,
        })
    }

    /// T(d_{t−1}) at this frame's vertices for smoothing weight λ.
    fn transported(&self, lambda: f64) -> Vec<Vec3> {
        let lambda = lambda as f32;
        self.displacement
            .iter()
            .zip(&self.laplacian_of_displacement)
            .map(|(d, l)| *d + lambda * *l)
            .collect()
    }

    /// γ_μ(α) at iteration m, counted from 0: the level's first step blends with weight α
    /// (Algorithm 1 counts from 1, whose first step has α(1 − 1/μ); μ is hundreds of steps).
    fn weight(&self, m: usize) -> f32 {
        (self.alpha * (1.0 - m as f32 / self.period.max(1) as f32)).max(0.0)
    }
}

/// A level's coherency: the transported displacement and the blending schedule.
struct Blend<'a> {
    towards: Vec<Vec3>,
    coherency: &'a Coherency,
}

/// How many views measure a level's loss over its course.
const EVALUATION_VIEWS: usize = 4;

/// The result: the final positions and colours and what every level did.
pub struct Optimised {
    pub state: MeshState,
    pub records: Vec<LevelRecord>,
    /// Whether [`Progress::iteration`] stopped the run before its last iteration.
    pub stopped: bool,
}

/// From this many vertices the preparation of a run takes seconds, and says what it is doing.
const LARGE_MESH: usize = 100_000;

/// What a run holds fixed: the backends, the job, the loss settings, the framing and the
/// mesh's topology.
struct Plan<'a, R, S> {
    renderer: &'a R,
    style: &'a S,
    job: &'a Job<'a>,
    progress: &'a dyn Progress,
    layers: Vec<usize>,
    kind: LossKind,
    subsample: Subsample,
    framing: Framing,
    opposite: Vec<[Option<u32>; 3]>,
    laplacian: SparseMatrix,
    material: Material,
    /// The input's enclosed volume.
    volume: f64,
    /// The smoothing S of the shape bound (`shape_scale`).
    shape_smoothing: Option<SmoothingOperator>,
    /// The input's local thickness, where the relief bound uses it.
    thickness: Option<Vec<f32>>,
    /// The orientation field with the style set's rotations, where there is a field.
    orientation: Option<OrientationGuide>,
    /// The optimised mesh's mean edge length (after any refinement).
    edge: f32,
    /// The directions of every level's evaluation views ([`evaluation_directions`]).
    evaluation: Vec<ViewDirection>,
}

/// What each level builds once and the stages share: M = I + λ_ℓ L (one symbolic analysis for
/// every λ) and the style target.
struct LevelCache<T> {
    operators: Vec<Option<SmoothingOperator>>,
    targets: Vec<Option<T>>,
}

impl<'a, R: DifferentiableRenderer, S: StyleBackend> Plan<'a, R, S> {
    fn new(
        renderer: &'a R,
        style: &'a S,
        job: &'a Job<'a>,
        progress: &'a dyn Progress,
    ) -> Result<Self> {
        let config = job.config;
        let layers = config.layer_indices()?;
        let kind = match config.loss {
            LossChoice::Nn => LossKind::NeuralNeighbour,
            LossChoice::Gram => LossKind::Gram,
        };
        let subsample = config.subsample(job.seed);
        let mesh = job.mesh;
        if mesh.positions.len() >= LARGE_MESH {
            progress.note(&preparation_said(config, mesh.positions.len()));
        }
        // A stop is looked for between the steps, each seconds long on a large mesh.
        let laplacian = laplacian::build(config.laplacian, &mesh.positions, &mesh.triangles)?;
        crate::interrupt::check_before_work()?;
        let framing = job.framing.unwrap_or_else(|| Framing::of(&mesh.positions));
        let edge = mean_edge_length(mesh);
        let shape_smoothing = shape_smoothing(config, &laplacian, edge, &framing)?;
        crate::interrupt::check_before_work()?;
        let thickness = thickness(config, mesh, &framing)?;
        crate::interrupt::check_before_work()?;
        Ok(Self {
            thickness,
            renderer,
            style,
            job,
            progress,
            layers,
            kind,
            subsample,
            framing,
            opposite: opposite_across_edges(&mesh.triangles),
            laplacian,
            material: Material::default(),
            volume: job.input_volume,
            shape_smoothing,
            orientation: job
                .orientation
                .map(|field| OrientationGuide::new(field.to_vec(), config.rotations(true))),
            edge,
            evaluation: evaluation_directions(EVALUATION_VIEWS, config.elevation, job.seed)?,
        })
    }

    /// How the loss weighs the pixels of a render.
    fn weighting(&self) -> Weighting<'_> {
        Weighting {
            background: self.job.config.background_in_loss,
            orientation: self.orientation.as_ref(),
        }
    }

    /// λ of level `l` (Eq. 3) for this mesh: the level's, scaled by (e / ℓ)² where the mean
    /// edge ℓ spans fewer pixels of the level's render than `lambda_edge_pixels` = e.
    fn lambda(&self, l: usize) -> f64 {
        let config = self.job.config;
        let edge_pixels = self.edge / self.framing.pixel(config.render_size(l));
        let share = config.lambda_edge_pixels / edge_pixels;
        config.levels[l].lambda * f64::from(share * share).max(1.0)
    }

    /// The displacement stage's shape constraints at a render size of `size` pixels.
    fn constraints(&self, size: u32) -> ShapeConstraints<'_> {
        let config = self.job.config;
        let pixel = self.framing.pixel(size);
        ShapeConstraints {
            triangles: &self.job.mesh.triangles,
            input: &self.job.mesh.positions,
            volume: config
                .keep_volume
                .then(|| VolumeConstraint::new(self.volume)),
            depth: (config.relief_depth > 0.0).then(|| {
                let depth = config.relief_depth * pixel;
                match &self.thickness {
                    Some(t) => t
                        .iter()
                        .map(|t| depth.min(config.relief_thickness_share * t))
                        .collect(),
                    None => vec![depth; self.job.mesh.positions.len()],
                }
            }),
            shape: self.shape_smoothing.as_ref().map(|smoothing| ShapeBound {
                smoothing,
                bound: config.shape_bound * self.framing.pixel(config.finest_render_size()),
            }),
            user: self.job.user_mask,
        }
    }

    fn scene<'s>(&'s self, state: &'s MeshState) -> Scene<'s> {
        Scene {
            positions: &state.positions,
            triangles: &self.job.mesh.triangles,
            colors: state.colors.as_deref(),
            opposite: &self.opposite,
        }
    }

    /// The mean loss of `views` of `state`, without its gradient.
    fn loss_of(&self, target: &S::Target, state: &MeshState, views: &[View]) -> Result<f64> {
        let scene = self.scene(state);
        mean_loss(
            self.renderer,
            self.style,
            target,
            &scene,
            views,
            self.weighting(),
        )
    }
}

impl<T> LevelCache<T> {
    fn new(levels: usize) -> Self {
        Self {
            operators: (0..levels).map(|_| None).collect(),
            targets: (0..levels).map(|_| None).collect(),
        }
    }

    fn prepare<R: DifferentiableRenderer, S: StyleBackend<Target = T>>(
        &mut self,
        plan: &Plan<R, S>,
        l: usize,
    ) -> Result<()> {
        let config = plan.job.config;
        if self.operators[l].is_none() {
            let lambda = plan.lambda(l);
            let vertices = plan.job.mesh.positions.len();
            if vertices >= LARGE_MESH {
                let note = format!(
                    "level {}: factorising I + λL for {vertices} vertices",
                    l + 1
                );
                plan.progress.note(&note);
            }
            // Every operator here and the shape bound's share L, so one symbolic analysis.
            let factored =
                (self.operators.iter().flatten().next()).or(plan.shape_smoothing.as_ref());
            self.operators[l] = Some(match factored {
                Some(op) => op.with_lambda(lambda)?,
                None => SmoothingOperator::new(plan.laplacian.clone(), lambda)?,
            });
        }
        if self.targets[l].is_none() {
            let size = config.style_size(config.render_size(l));
            let guided = plan.orientation.is_some();
            let (images, groups) =
                style_set(plan.job.style, size, config.rotations(guided), guided)
                    .with_context(|| format!("level {}", l + 1))?;
            let target =
                plan.style
                    .target(plan.kind, &plan.layers, &images, &groups, plan.subsample)?;
            self.targets[l] = Some(target);
        }
        Ok(())
    }
}

/// What [`Plan::new`] prepares for a mesh of `vertices`, in words: the Laplacian, and the shape
/// bound's factorisation and the local thickness where `config` uses them.
fn preparation_said(config: &Config, vertices: usize) -> String {
    let parts = [
        (true, "the Laplacian"),
        (config.shape_scale > 0.0, "the shape bound's factorisation"),
        (uses_thickness(config), "the local thickness"),
    ];
    let said: Vec<&str> = parts
        .iter()
        .filter(|(used, _)| *used)
        .map(|(_, p)| *p)
        .collect();
    let said = match said.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
        _ => said.join(""),
    };
    format!("preparing {vertices} vertices: {said}")
}

/// Whether the relief bound takes a share of the local thickness ([`thickness`]).
fn uses_thickness(config: &Config) -> bool {
    config.relief_depth > 0.0 && config.relief_thickness_share > 0.0
}

/// The input's local thickness, looked for as far as it can tighten the relief bound of the
/// coarsest level (its pixels are the largest), where the bound uses it, and found to about a
/// pixel of the finest level: the bound takes a share of it, so an error of a pixel moves the
/// bound by that share of a pixel, while a dense mesh (600K vertices at 128 px) searched vertex
/// by vertex took longer than its optimisation.
fn thickness(config: &Config, mesh: &Mesh, framing: &Framing) -> Result<Option<Vec<f32>>> {
    if !uses_thickness(config) {
        return Ok(None);
    }
    let coarsest = (0..config.levels.len())
        .map(|l| config.render_size(l))
        .min()
        .unwrap_or(config.resolution);
    let finest = config.finest_render_size();
    let radius = config.relief_depth * framing.pixel(coarsest) / config.relief_thickness_share;
    Ok(Some(local_thickness(
        &mesh.positions,
        &mesh.triangles,
        radius,
        framing.pixel(finest),
    )?))
}

/// S = (I + λ_s L)⁻¹ of the shape bound, λ_s = (s / ℓ)² for a scale of s pixels of the finest
/// render and a mean edge of ℓ pixels: the screened Poisson kernel of (I + λL) decays over
/// about √λ edges, so S keeps what is smoother than s pixels.
fn shape_smoothing(
    config: &Config,
    laplacian: &SparseMatrix,
    edge: f32,
    framing: &Framing,
) -> Result<Option<SmoothingOperator>> {
    if config.shape_scale <= 0.0 {
        return Ok(None);
    }
    let edge_pixels = edge / framing.pixel(config.finest_render_size());
    let lambda = f64::from(config.shape_scale / edge_pixels).powi(2);
    Ok(Some(SmoothingOperator::new(laplacian.clone(), lambda)?))
}

/// Runs every stage of `job.config` with `renderer` and `style`, reporting to `progress`.
pub fn optimise<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style: &S,
    job: &Job,
    progress: &dyn Progress,
) -> Result<Optimised> {
    let config = job.config;
    let plan = Plan::new(renderer, style, job, progress)?;
    let mut schedule = ViewSchedule::new(config.views_needed(), config.elevation, job.seed)?;
    let mut cache = LevelCache::new(config.levels.len());
    let mut state = MeshState {
        positions: job.mesh.positions.clone(),
        colors: job.mesh.colors.clone(),
    };
    let mut records = Vec::new();
    progress.input(job.mesh);
    for &stage in &config.stages {
        for (l, level) in config.levels.iter().enumerate() {
            if stage.iterations(level) == 0 {
                continue;
            }
            if crate::interrupt::stop_here() {
                return stopped_after(state, records);
            }
            let started = Instant::now();
            cache.prepare(&plan, l)?;
            if crate::interrupt::stop_here() {
                return stopped_after(state, records);
            }
            let setup = Setup {
                stage,
                l,
                level,
                operator: cache.operators[l].as_ref().expect("prepared"),
                target: cache.targets[l].as_ref().expect("prepared"),
                started,
            };
            let (next, record, flow) = run_level(&plan, &setup, &mut schedule, &state)?;
            state = next;
            records.push(record);
            if flow == Flow::Stop {
                return stopped_after(state, records);
            }
        }
    }
    Ok(Optimised {
        state,
        records,
        stopped: false,
    })
}

/// The outcome of a run stopped early (by its progress, or by a stop request between levels):
/// the state after the levels done, or an error when none was, as there is nothing to write.
fn stopped_after(state: MeshState, records: Vec<LevelRecord>) -> Result<Optimised> {
    if records.is_empty() {
        return Err(crate::interrupt::NothingDone.into());
    }
    Ok(Optimised {
        state,
        records,
        stopped: true,
    })
}

/// One level of one stage, ready to run.
struct Setup<'a, T> {
    stage: Stage,
    l: usize,
    level: &'a Level,
    operator: &'a SmoothingOperator,
    target: &'a T,
    started: Instant,
}

impl<T> Setup<'_, T> {
    /// The level's name in progress lines and errors: "displacement level 2/2 (128²)".
    fn label(&self, levels: usize, size: u32) -> String {
        let stage = self.stage.label();
        format!("{stage} level {}/{levels} ({size}²)", self.l + 1)
    }
}

/// The optimisation variable of a level: u = M x with x = M⁻¹ u kept solved, its AdamW state,
/// what it is pinned to and the shape constraints it keeps.
struct Parameter<'a> {
    operator: &'a SmoothingOperator,
    u: Vec<Vec3>,
    x: Vec<Vec3>,
    origin: Vec<Vec3>,
    /// The input's values, which the user mask pins x to.
    original: Vec<Vec3>,
    /// Their parameter u_in = M x_in, from which the weight decay and the coherency blend
    /// measure the displacement.
    original_param: Vec<Vec3>,
    mask: Vec<f32>,
    user_mask: Option<&'a [f32]>,
    constraints: Option<ShapeConstraints<'a>>,
    blend: Option<Blend<'a>>,
    adam: AdamW,
    rate: f32,
    decay: f32,
}

impl Parameter<'_> {
    /// x = M⁻¹ u (Eq. 3), with the user mask's vertices blended back towards the input:
    /// x₀ + (1 − w)(M⁻¹u − x₀), so that a weight w keeps that share of the input.
    fn solve(&mut self) {
        self.x = self.operator.from_param(&self.u);
        self.pin_user();
    }

    fn pin_user(&mut self) {
        if let Some(user) = self.user_mask {
            pin(&mut self.x, &self.original, user);
        }
    }

    /// Iteration m's AdamW step on u with M⁻¹ g (Eq. 4); temporal coherency blends the
    /// displacement from the frame's input, d = u − u_in, towards the previous frame's (Eq. 5:
    /// at every level, not only from the level's start); the mask pins u
    /// (Algorithm 1, line 13); x is solved and the shape constraints projected, the shape bound
    /// every [`SHAPE_BOUND_EVERY`] steps and at the `last`.
    fn step(&mut self, gradient: &[Vec3], m: usize, last: bool) {
        let gradient_u = match self.user_mask {
            // Through the blend of `solve`: ∂x/∂(M⁻¹u) = 1 − w.
            Some(user) => {
                let free: Vec<Vec3> = gradient
                    .iter()
                    .zip(user)
                    .map(|(g, w)| *g * (1.0 - w))
                    .collect();
                self.operator.gradient_to_param(&free)
            }
            None => self.operator.gradient_to_param(gradient),
        };
        self.adam.update(
            &mut self.u,
            &gradient_u,
            &self.original_param,
            self.rate,
            self.decay,
        );
        if let Some(blend) = &self.blend {
            let gamma = blend.coherency.weight(m);
            let inputs = self.original_param.iter();
            for ((u, input), towards) in self.u.iter_mut().zip(inputs).zip(&blend.towards) {
                *u = *input + (1.0 - gamma) * (*u - *input) + gamma * *towards;
            }
        }
        pin(&mut self.u, &self.origin, &self.mask);
        self.solve();
        if let Some(constraints) = &mut self.constraints {
            let shape_due = (m + 1).is_multiple_of(SHAPE_BOUND_EVERY) || last;
            constraints.project(
                self.operator,
                &self.mask,
                &mut self.u,
                &mut self.x,
                shape_due,
            );
        }
    }
}

/// How often the shape bound is applied: it costs a sparse solve, which at 600K vertices made an
/// iteration 0.26 s (35%) longer when applied at every step; between applications the steps
/// (0.2% of the radius, a fraction of a pixel) cannot take the smooth part far past the bound.
const SHAPE_BOUND_EVERY: usize = 4;

/// Runs one level of one stage from `state`; returns the new state, the level's record and
/// whether the progress stopped the run.
fn run_level<R: DifferentiableRenderer, S: StyleBackend>(
    plan: &Plan<R, S>,
    setup: &Setup<S::Target>,
    schedule: &mut ViewSchedule,
    state: &MeshState,
) -> Result<(MeshState, LevelRecord, Flow)> {
    let config = plan.job.config;
    let (stage, level) = (setup.stage, setup.level);
    let size = config.render_size(setup.l);
    let (mut parameter, rate) = level_parameter(plan, setup, state, size)?;
    let setup_seconds = setup.started.elapsed().as_secs_f64();
    let label = setup.label(config.levels.len(), size);
    let iterations = stage.iterations(level);
    let evaluation_views = plan.framing.views(&plan.evaluation, size);
    let evaluate = |x: &[Vec3]| {
        plan.loss_of(
            setup.target,
            &stage.with_parameter(state, x),
            &evaluation_views,
        )
    };
    let every = iterations.div_ceil(config.evaluation_points.max(1)).max(1);
    let mut evaluations = vec![(0, evaluate(&parameter.x)?)];
    let mut losses = Vec::with_capacity(iterations);
    let mut seed = plan.job.seed.wrapping_add(schedule.position() as u64);
    plan.progress.start(&label, iterations);
    let mut flow = Flow::Continue;
    for m in 0..iterations {
        let current = stage.with_parameter(state, &parameter.x);
        let views = plan
            .framing
            .views(&schedule.take(config.views_per_iteration), size);
        let (loss, gradient) = descent_direction(plan, setup, &current, &views, &mut seed)
            .with_context(|| format!("{label}, iteration {}", m + 1))?;
        parameter.rate = rate * config.rate_factor(m, iterations);
        parameter.step(&gradient, m, m + 1 == iterations);
        losses.push(loss);
        let current = || stage.with_parameter(state, &parameter.x);
        flow = flow_after(plan.progress, loss, &current, m + 1 == iterations);
        if (m + 1) % every == 0 || m + 1 == iterations || flow == Flow::Stop {
            evaluations.push((m + 1, evaluate(&parameter.x)?));
        }
        if flow == Flow::Stop {
            break;
        }
    }
    plan.progress.finish();
    let next = stage.with_parameter(state, &parameter.x);
    let record = LevelRecord::of(
        setup,
        plan.job.config,
        size,
        (losses, evaluations),
        setup_seconds,
    );
    Ok((next, record, flow))
}

/// Whether the level goes on after an iteration of `loss` (`current` gives the state after
/// it): what `progress` answers, and a stop request (Ctrl-C) unless it was the `last`.
fn flow_after(
    progress: &dyn Progress,
    loss: f64,
    current: &dyn Fn() -> MeshState,
    last: bool,
) -> Flow {
    let flow = progress.iteration(loss, current);
    match !last && crate::interrupt::stop_here() {
        true => Flow::Stop,
        false => flow,
    }
}

impl LevelRecord {
    /// The record of `setup`'s level of `config` at render `size`, with every iteration's loss
    /// and the evaluations, timed from the level's start (its setup took `setup_seconds`).
    fn of<T>(
        setup: &Setup<T>,
        config: &Config,
        size: u32,
        (losses, evaluations): (Vec<f64>, Vec<(usize, f64)>),
        setup_seconds: f64,
    ) -> Self {
        let (stage, level) = (setup.stage, setup.level);
        Self {
            stage,
            level: setup.l + 1,
            render_size: size,
            lambda: setup.operator.lambda(),
            learning_rate: stage.learning_rate(level, config),
            mask_ratio: stage.mask_ratio(level),
            losses,
            evaluations,
            setup_seconds,
            seconds: setup.started.elapsed().as_secs_f64(),
        }
    }
}

/// The level's parameter u = M x₀ of the stage's variable, solved, with its masks, constraints
/// and coherency blend, and the level's learning rate.
fn level_parameter<'a, R: DifferentiableRenderer, S: StyleBackend>(
    plan: &'a Plan<R, S>,
    setup: &Setup<'a, S::Target>,
    state: &MeshState,
    size: u32,
) -> Result<(Parameter<'a>, f32)> {
    let (job, config) = (plan.job, plan.job.config);
    let (stage, level) = (setup.stage, setup.level);
    let n = job.mesh.positions.len();
    let original = stage.original(job.mesh, plan.material.base_color);
    // The earlier level's result with the user mask's blend undone, which `solve` applies once.
    let initial = stage.parameter(state, plan.material.base_color);
    let free = match job.user_mask {
        Some(user) => unpin(&initial, &original, user),
        None => initial,
    };
    let origin = setup.operator.to_param(&free);
    let (rate, decay) = stage.step(level, config, plan.framing.radius);
    let mut parameter = Parameter {
        operator: setup.operator,
        u: origin.clone(),
        x: Vec::new(),
        origin,
        original_param: setup.operator.to_param(&original),
        original,
        mask: stage.mask(level, setup.l, job.user_mask, n, job.mask_seed)?,
        user_mask: job.user_mask,
        constraints: stage.moves_vertices().then(|| plan.constraints(size)),
        blend: match (&job.coherency, stage.moves_vertices()) {
            (Some(coherency), true) => Some(Blend {
                towards: coherency.transported(setup.operator.lambda()),
                coherency,
            }),
            _ => None,
        },
        adam: AdamW::new(
            n,
            config.uniform_adam,
            stage.adam_epsilon(plan.framing.radius),
        ),
        rate,
        decay,
    };
    parameter.solve();
    Ok((parameter, rate))
}

/// One iteration's loss on `views` of `current` and its gradient w.r.t. the stage's variable
/// (Eq. 1–2 through the renderer's backward pass), checked finite.
fn descent_direction<R: DifferentiableRenderer, S: StyleBackend>(
    plan: &Plan<R, S>,
    setup: &Setup<S::Target>,
    current: &MeshState,
    views: &[View],
    seed: &mut u64,
) -> Result<(f64, Vec<Vec3>)> {
    let scene = plan.scene(current);
    let result = view_losses(
        plan.renderer,
        plan.style,
        setup.target,
        &scene,
        views,
        plan.weighting(),
        seed,
    )?;
    let gradient = plan.renderer.backward(
        &scene,
        views,
        &plan.material,
        &result.rendered,
        &result.grad_images,
    )?;
    let gradient = setup.stage.gradient(
        gradient,
        current,
        &plan.job.mesh.triangles,
        plan.job.config.along_normals,
    );
    if !result.loss.is_finite() || gradient.iter().any(|g| !g.is_finite()) {
        bail!("the optimisation diverged (non-finite loss or gradient); lower the learning rate");
    }
    Ok((result.loss, gradient))
}
