//! The style loss of rendered views (Eq. 2 over the mesh's pixels), for the iterations'
//! gradients, for the fixed evaluation views of every level, and for the held-out measure of a
//! result: the neural-neighbour distance over the mesh's own pixels on fixed views the
//! optimisation never uses.

use anyhow::Result;
use meshstyle_gpu::style::{PixelWeights, StyleBackend};
use meshstyle_gpu::vgg::FeatureMap;
use meshstyle_gpu::{DifferentiableRenderer, Image, Material, Scene, View};

use super::orientation::OrientationGuide;

/// How the loss weighs a render's pixels.
#[derive(Clone, Copy, Default)]
pub struct Weighting<'a> {
    /// Whether the background enters the loss; by default only the pixels the mesh covers do,
    /// so that the background's mismatch with the style does not reward growing the
    /// silhouette.
    pub background: bool,
    /// The orientation field that weighs the style's rotation groups per pixel (Sec. 3.3).
    pub orientation: Option<&'a OrientationGuide>,
}

/// The pixel weights of one rendered view: none (every pixel, one group), the coverage (one
/// group), or the orientation guide's K groups (times the coverage).
fn pixel_weights<R: DifferentiableRenderer>(
    renderer: &R,
    rendered: &R::Rendered,
    scene: &Scene,
    view: &View,
    weighting: Weighting,
) -> Result<Option<PixelWeights>> {
    let coverage = (!weighting.background).then(|| renderer.coverage(rendered));
    Ok(match weighting.orientation {
        Some(guide) => {
            let screen = renderer.vector_field(rendered, scene, &guide.field, view)?;
            Some(guide.weights(&screen, coverage.as_deref(), view.size))
        }
        None => coverage.map(|covered| PixelWeights {
            groups: 1,
            height: view.size as usize,
            width: view.size as usize,
            data: covered.iter().map(|&c| if c { 1.0 } else { 0.0 }).collect(),
        }),
    })
}

/// What the loss of one rendered view takes: its pixel weights and its image (CHW).
struct LossInput {
    weights: Option<PixelWeights>,
    image: FeatureMap,
}

/// Renders `views` of the scene; returns the renders and, for each, the loss's input.
fn render_for_loss<R: DifferentiableRenderer>(
    renderer: &R,
    scene: &Scene,
    views: &[View],
    weighting: Weighting,
) -> Result<(Vec<R::Rendered>, Vec<LossInput>)> {
    let rendered = renderer.render(scene, views, &Material::default())?;
    let inputs = rendered
        .iter()
        .zip(views)
        .map(|(r, view)| {
            Ok(LossInput {
                weights: pixel_weights(renderer, r, scene, view, weighting)?,
                image: renderer.image(r).to_feature_map(),
            })
        })
        .collect::<Result<_>>()?;
    Ok((rendered, inputs))
}

/// The mean loss of some views, the image gradient of each (of that mean) and what the
/// renderer's backward pass needs.
pub struct ViewLosses<R: DifferentiableRenderer> {
    pub loss: f64,
    pub grad_images: Vec<Image>,
    pub rendered: Vec<R::Rendered>,
}

/// Renders `views` of the scene and takes the style loss of each. `seed` advances once per view
/// (it varies the render subsampling).
pub fn view_losses<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style: &S,
    target: &S::Target,
    scene: &Scene,
    views: &[View],
    weighting: Weighting,
    seed: &mut u64,
) -> Result<ViewLosses<R>> {
    let (rendered, inputs) = render_for_loss(renderer, scene, views, weighting)?;
    let share = 1.0 / views.len() as f32;
    let mut loss = 0.0;
    let mut grad_images = Vec::with_capacity(views.len());
    for input in &inputs {
        *seed = seed.wrapping_add(1);
        let (value, gradient) = style.loss(target, &input.image, input.weights.as_ref(), *seed)?;
        loss += value.total * share as f64;
        let mut gradient = Image::from_feature_map(&gradient);
        gradient.pixels.iter_mut().for_each(|g| *g *= share);
        grad_images.push(gradient);
    }
    Ok(ViewLosses {
        loss,
        grad_images,
        rendered,
    })
}

/// The mean loss of `views` of the scene, without gradients (a fixed seed: the same
/// subsampling on every call).
pub fn mean_loss<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style: &S,
    target: &S::Target,
    scene: &Scene,
    views: &[View],
    weighting: Weighting,
) -> Result<f64> {
    let (_, inputs) = render_for_loss(renderer, scene, views, weighting)?;
    let mut total = 0.0;
    for input in &inputs {
        total += style
            .loss_value(target, &input.image, input.weights.as_ref(), 0)?
            .total;
    }
    Ok(total / views.len().max(1) as f64)
}

/// The neural-neighbour distance over the mesh's own pixels, averaged over `views` and the
/// target's layers: per layer, the mean of 1 − cos(F̃_i, S̃_{j*(i)}) over the columns the mesh
/// covers (coverage pooled to the layer's grid as the loss pools its weights). `target` must
/// not subsample render columns. `None` where a stop is asked for before the last view is
/// measured: the measure is left out, so that the outputs are written at once.
pub fn held_out_distance<R: DifferentiableRenderer, S: StyleBackend>(
    renderer: &R,
    style: &S,
    target: &S::Target,
    layers: &[usize],
    scene: &Scene,
    views: &[View],
) -> Result<Option<f64>> {
    let (_, inputs) = render_for_loss(renderer, scene, views, Weighting::default())?;
    let mut total = 0.0;
    for input in &inputs {
        if crate::interrupt::stop_requested() {
            return Ok(None);
        }
        let weights = input
            .weights
            .as_ref()
            .expect("coverage weights without the background");
        total += covered_distance(style, target, layers, &input.image, weights)?;
    }
    Ok(Some(total / views.len().max(1) as f64))
}

/// One image's neural-neighbour distance over the pixels `coverage` weighs, averaged over the
/// target's layers: per layer, the loss divided by the covered share of the layer's grid.
pub fn covered_distance<S: StyleBackend>(
    style: &S,
    target: &S::Target,
    layers: &[usize],
    image: &FeatureMap,
    coverage: &PixelWeights,
) -> Result<f64> {
    let value = style.loss_value(target, image, Some(coverage), 0)?;
    let total: f64 = layers
        .iter()
        .zip(&value.per_layer)
        .map(|(&layer, loss)| {
            let pooled = coverage.at_layer(layer);
            let covered: f64 = pooled.data.iter().map(|&w| w as f64).sum();
            loss * pooled.data.len() as f64 / covered.max(1e-9)
        })
        .sum();
    Ok(total / layers.len().max(1) as f64)
}
