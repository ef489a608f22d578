//! Algorithm 1 for one frame: per level, M = I + λL factored once, the style set resized to the
//! level's render size, then AdamW on the parametrised vertices u = M x with the gradient
//! M⁻¹ ∂L/∂x, masked vertices pinned in u-space; each level's output starts the next. The
//! colour stage (Sec. 4.1) runs the same loop on per-vertex colours.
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
use meshstyle_geom::camera::{OrthoCamera, bounding_sphere, poisson_views};
use meshstyle_geom::laplacian::combinatorial;
use meshstyle_geom::mask::{pin, stochastic, union};
use meshstyle_geom::smoothing::SmoothingOperator;
use meshstyle_geom::topology::opposite_across_edges;
use meshstyle_gpu::style::{LossKind, PixelWeights, StyleBackend, Subsample, layer_index};
use meshstyle_gpu::{DifferentiableRenderer, Image, Material, Scene, View};
use serde::Serialize;

use super::config::{Config, LossChoice, Stage};
use crate::style_image::style_set;

/// Margin around the bounding sphere in every view, as a fraction of its radius.
pub const MARGIN: f32 = 0.05;

/// Reports the optimisation's progress (a progress bar, plain lines, or nothing).
pub trait Progress {
    /// A level of a stage starts.
    fn start(&self, label: &str, iterations: usize);
    /// One iteration finished with this loss.
    fn iteration(&self, loss: f64);
    /// The level finished.
    fn finish(&self);
}

/// What one level did.
#[derive(Clone, Debug, Serialize)]
pub struct LevelRecord {
    pub stage: Stage,
    pub level: usize,
    pub render_size: u32,
    pub lambda: f64,
    pub learning_rate: f32,
    pub mask_ratio: f32,
    /// The mean style loss of each iteration's views.
    pub losses: Vec<f64>,
    /// The mean loss over the level's first four views, at its start and its end (each
    /// iteration's loss is that of its own random view, so the curve is noisy; these two are
    /// comparable).
    pub evaluation_before: f64,
    pub evaluation_after: f64,
    /// Seconds spent factoring M and building the style target.
    pub setup_seconds: f64,
    /// Seconds of the whole level.
    pub seconds: f64,
}

/// The optimisation's inputs besides the backends.
pub struct Job<'a> {
    pub mesh: &'a Mesh,
    pub style: &'a RgbImage,
    pub config: &'a Config,
    /// Per-vertex user weights in [0, 1] (1 keeps the input; Sec. 4.3).
    pub user_mask: Option<&'a [f32]>,
    pub seed: u64,
}

/// AdamW (Loshchilov & Hutter; β1 = 0.9, β2 = 0.999, ε = 1e-8), its decoupled weight decay
/// acting on the displacement from `origin`. With `uniform`, the second moment normalises by
/// its largest entry instead of per coordinate (Nicolet et al. 2021, "Large Steps"): per-entry
/// normalisation would blow the smooth tail of M⁻¹ ∂L/∂x, far from the visible part of the
/// mesh, up to full-size steps, and the mesh would drift (inflate) as a whole.
struct AdamW {
    m: Vec<Vec3>,
    v: Vec<Vec3>,
    step: i32,
    uniform: bool,
}

impl AdamW {
    const BETA1: f32 = 0.9;
    const BETA2: f32 = 0.999;
    const EPS: f32 = 1e-8;

    fn new(n: usize, uniform: bool) -> Self {
        Self {
            m: vec![Vec3::ZERO; n],
            v: vec![Vec3::ZERO; n],
            step: 0,
            uniform,
        }
    }

    fn update(
        &mut self,
        u: &mut [Vec3],
        gradient: &[Vec3],
        origin: &[Vec3],
        rate: f32,
        decay: f32,
    ) {
        self.step += 1;
        let c1 = 1.0 - Self::BETA1.powi(self.step);
        let c2 = 1.0 - Self::BETA2.powi(self.step);
        for ((m, v), &g) in self.m.iter_mut().zip(&mut self.v).zip(gradient) {
            *m = Self::BETA1 * *m + (1.0 - Self::BETA1) * g;
            *v = Self::BETA2 * *v + (1.0 - Self::BETA2) * g * g;
        }
        let largest = self.v.iter().fold(0.0f32, |a, v| a.max(v.max_element()));
        for i in 0..u.len() {
            let second = if self.uniform {
                Vec3::splat(largest)
            } else {
                self.v[i]
            };
            let denominator = (second / c2).map(f32::sqrt) + Vec3::splat(Self::EPS);
            u[i] -= rate * (self.m[i] / c1 / denominator + decay * (u[i] - origin[i]));
        }
    }
}

/// How many of a level's first views measure its loss before and after it.
const EVALUATION_VIEWS: usize = 4;

/// The pixels the loss sees: everything, or (by default) only those the mesh covers, so that
/// the background's mismatch with the style does not reward growing the silhouette.
fn pixel_weights<R: DifferentiableRenderer>(
    renderer: &R,
    rendered: &R::Rendered,
    size: u32,
    background_in_loss: bool,
) -> Option<PixelWeights> {
    (!background_in_loss).then(|| PixelWeights {
        groups: 1,
        height: size as usize,
        width: size as usize,
        data: renderer
            .coverage(rendered)
            .iter()
            .map(|&c| if c { 1.0 } else { 0.0 })
            .collect(),
    })
}

/// Renders `views` of the scene and takes the style loss of each: the mean loss, the per-view
/// image gradients (of that mean) and what the renderer's backward pass needs. `seed` advances
/// once per view (it varies the render subsampling).
#[allow(clippy::too_many_arguments)]
fn view_losses<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style: &S,
    target: &S::Target,
    scene: &Scene,
    views: &[View],
    background_in_loss: bool,
    seed: &mut u64,
) -> Result<(f64, Vec<Image>, Vec<R::Rendered>)> {
    let rendered = renderer.render(scene, views, &Material::default())?;
    let share = 1.0 / views.len() as f32;
    let mut loss = 0.0;
    let mut grad_images = Vec::with_capacity(views.len());
    for (r, view) in rendered.iter().zip(views) {
        *seed = seed.wrapping_add(1);
        let weights = pixel_weights(renderer, r, view.size, background_in_loss);
        let image = renderer.image(r).to_feature_map();
        let (value, gradient) = style.loss(target, &image, weights.as_ref(), *seed)?;
        loss += value.total * share as f64;
        let mut gradient = Image::from_feature_map(&gradient);
        gradient.pixels.iter_mut().for_each(|g| *g *= share);
        grad_images.push(gradient);
    }
    Ok((loss, grad_images, rendered))
}

/// The scene's positions and colours while `stage` optimises `x` (colours clamped to [0, 1]).
fn stage_scene(stage: Stage, x: &[Vec3], state: &Optimised) -> (Vec<Vec3>, Option<Vec<Vec3>>) {
    match stage {
        Stage::Displacement => (x.to_vec(), state.colors.clone()),
        Stage::Color => (
            state.positions.clone(),
            Some(x.iter().map(|c| c.clamp(Vec3::ZERO, Vec3::ONE)).collect()),
        ),
    }
}

/// The state the levels hand on: the current positions and colours.
pub struct Optimised {
    pub positions: Vec<Vec3>,
    pub colors: Option<Vec<Vec3>>,
    pub records: Vec<LevelRecord>,
}

/// Runs every stage of `job.config` with `renderer` and `style`, reporting to `progress`.
pub fn optimise<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style: &S,
    job: &Job,
    progress: &dyn Progress,
) -> Result<Optimised> {
    let config = job.config;
    let mesh = job.mesh;
    let n = mesh.positions.len();
    let layers: Vec<usize> = config
        .layers
        .iter()
        .map(|l| layer_index(l).map_err(anyhow::Error::msg))
        .collect::<Result<_>>()?;
    let kind = match config.loss {
        LossChoice::Nn => LossKind::NeuralNeighbour,
        LossChoice::Gram => LossKind::Gram,
    };
    let subsample = Subsample {
        max_style_columns: (config.max_style_columns > 0).then_some(config.max_style_columns),
        max_render_columns: (config.max_render_columns > 0).then_some(config.max_render_columns),
        seed: job.seed,
    };
    // The framing is the input's, so the cameras do not follow the stylized mesh.
    let (centre, radius) = bounding_sphere(&mesh.positions);
    let views_needed: usize = config
        .stages
        .iter()
        .map(|stage| {
            config
                .levels
                .iter()
                .map(|l| match stage {
                    Stage::Displacement => l.iterations,
                    Stage::Color => l.color_iterations,
                })
                .sum::<usize>()
        })
        .sum::<usize>()
        * config.views_per_iteration;
    let directions = poisson_views(
        views_needed.max(1),
        config.elevation[0],
        config.elevation[1],
        job.seed,
    )?
    .directions;
    let mut view_index = 0;
    let laplacian = combinatorial(n, &mesh.triangles)?;
    let opposite = opposite_across_edges(&mesh.triangles);
    let material = Material::default();
    let mut state = Optimised {
        positions: mesh.positions.clone(),
        colors: mesh.colors.clone(),
        records: Vec::new(),
    };
    // Per level, shared by the stages: M = I + λ_ℓ L (the symbolic analysis shared across λ)
    // and the style target.
    let mut operators: Vec<Option<SmoothingOperator>> =
        config.levels.iter().map(|_| None).collect();
    let mut targets: Vec<Option<S::Target>> = config.levels.iter().map(|_| None).collect();
    let mut iteration_seed = job.seed;
    for &stage in &config.stages {
        if stage == Stage::Color && state.colors.is_none() {
            state.colors = Some(vec![material.base_color; n]);
        }
        for (l, level) in config.levels.iter().enumerate() {
            let iterations = match stage {
                Stage::Displacement => level.iterations,
                Stage::Color => level.color_iterations,
            };
            if iterations == 0 {
                continue;
            }
            let started = Instant::now();
            let size = config.render_size(l);
            if operators[l].is_none() {
                let factored = operators.iter().flatten().next();
                operators[l] = Some(match factored {
                    Some(op) => op.with_lambda(level.lambda)?,
                    None => SmoothingOperator::new(laplacian.clone(), level.lambda)?,
                });
            }
            let op = operators[l].as_ref().expect("factored above");
            if targets[l].is_none() {
                let (images, groups) = style_set(job.style, size, config.style_rotations, false)
                    .with_context(|| format!("level {}", l + 1))?;
                targets[l] = Some(style.target(kind, &layers, &images, &groups, subsample)?);
            }
            let target = targets[l].as_ref().expect("built above");
            let mask = match stage {
                Stage::Displacement => {
                    let random = stochastic(n, level.mask_ratio, job.seed ^ (l as u64 + 1))?;
                    match job.user_mask {
                        Some(user) => union(&[&random, user]),
                        None => random,
                    }
                }
                Stage::Color => job.user_mask.map_or(vec![0.0; n], <[f32]>::to_vec),
            };
            let setup_seconds = started.elapsed().as_secs_f64();
            let label = format!(
                "{} level {}/{} ({size}²)",
                match stage {
                    Stage::Displacement => "displacement",
                    Stage::Color => "colour",
                },
                l + 1,
                config.levels.len()
            );
            progress.start(&label, iterations);
            let initial = match stage {
                Stage::Displacement => state.positions.clone(),
                Stage::Color => state.colors.clone().expect("set above"),
            };
            let origin = op.to_param(&initial);
            let mut u = origin.clone();
            let mut adam = AdamW::new(n, config.uniform_adam);
            let (rate, decay) = match stage {
                Stage::Displacement => (level.learning_rate * radius, config.weight_decay),
                Stage::Color => (config.color_learning_rate, 0.0),
            };
            let original = match stage {
                Stage::Displacement => mesh.positions.clone(),
                Stage::Color => mesh.colors.clone().unwrap_or(initial.clone()),
            };
            let solve = |u: &[Vec3]| {
                let mut x = op.from_param(u);
                if let Some(user) = job.user_mask {
                    pin(&mut x, &original, user);
                }
                x
            };
            let evaluation_views: Vec<View> = (0..EVALUATION_VIEWS)
                .map(|k| directions[(view_index + k) % directions.len()])
                .map(|d| View {
                    camera: OrthoCamera::framing(d, centre, radius, MARGIN),
                    size,
                })
                .collect();
            let evaluate_at = |x: &[Vec3]| {
                let (positions, colors) = stage_scene(stage, x, &state);
                let scene = Scene {
                    positions: &positions,
                    triangles: &mesh.triangles,
                    colors: colors.as_deref(),
                    opposite: &opposite,
                };
                // A fixed seed: the same subsampling before and after the level.
                let (loss, ..) = view_losses(
                    renderer,
                    style,
                    target,
                    &scene,
                    &evaluation_views,
                    config.background_in_loss,
                    &mut 0,
                )?;
                Ok::<f64, anyhow::Error>(loss)
            };
            let evaluation_before = evaluate_at(&solve(&u))?;
            let mut losses = Vec::with_capacity(iterations);
            for m in 0..iterations {
                let (positions, colors) = stage_scene(stage, &solve(&u), &state);
                let scene = Scene {
                    positions: &positions,
                    triangles: &mesh.triangles,
                    colors: colors.as_deref(),
                    opposite: &opposite,
                };
                let views: Vec<View> = (0..config.views_per_iteration)
                    .map(|k| View {
                        camera: OrthoCamera::framing(
                            directions[(view_index + k) % directions.len()],
                            centre,
                            radius,
                            MARGIN,
                        ),
                        size,
                    })
                    .collect();
                view_index += views.len();
                let (loss, grad_images, rendered) = view_losses(
                    renderer,
                    style,
                    target,
                    &scene,
                    &views,
                    config.background_in_loss,
                    &mut iteration_seed,
                )?;
                let gradient =
                    renderer.backward(&scene, &views, &material, &rendered, &grad_images)?;
                let gradient = match stage {
                    Stage::Displacement => gradient.positions,
                    Stage::Color => gradient.colors,
                };
                if !loss.is_finite() || gradient.iter().any(|g| !g.is_finite()) {
                    bail!(
                        "{label}: the optimisation diverged at iteration {} (non-finite loss or \
                         gradient); lower the learning rate",
                        m + 1
                    );
                }
                let gradient_u = op.gradient_to_param(&gradient);
                adam.update(&mut u, &gradient_u, &origin, rate, decay);
                pin(&mut u, &origin, &mask);
                losses.push(loss);
                progress.iteration(loss);
            }
            let mut result = solve(&u);
            if stage == Stage::Color {
                result
                    .iter_mut()
                    .for_each(|c| *c = c.clamp(Vec3::ZERO, Vec3::ONE));
            }
            let evaluation_after = evaluate_at(&result)?;
            match stage {
                Stage::Displacement => state.positions = result,
                Stage::Color => state.colors = Some(result),
            }
            progress.finish();
            state.records.push(LevelRecord {
                stage,
                level: l + 1,
                render_size: size,
                lambda: level.lambda,
                learning_rate: level.learning_rate,
                mask_ratio: match stage {
                    Stage::Displacement => level.mask_ratio,
                    Stage::Color => 0.0,
                },
                losses,
                evaluation_before,
                evaluation_after,
                setup_seconds,
                seconds: started.elapsed().as_secs_f64(),
            });
        }
    }
    Ok(state)
}
