//! Temporal coherency (Sec. 3.4, Eq. 5–6) in the optimiser: a frame identical to the previous
//! one, blended fully towards the previous frame's displacement, reproduces the previous
//! frame's result (the transport, the M_{t−1} product and the blend compose to the identity);
//! with α = 0 the frame is optimised as if alone.

use glam::Vec3;
use meshstyle_app::style_image::default_style;
use meshstyle_app::stylize::config::{Config, Level, preset};
use meshstyle_app::stylize::optimize::{Coherency, Job, PreviousFrame, optimise};
use meshstyle_app::stylize::progress::{Mode, Reporter};
use meshstyle_geom::measure::enclosed_volume;
use meshstyle_geom::{Mesh, shapes};
use meshstyle_gpu::CpuRenderer;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::vgg::VggWeights;

/// `levels` levels at 48 px, λ 0.5 then 2, 0.5, …
fn config(levels: usize) -> Config {
    let level = |l: usize| Level {
        scale: 1.0,
        lambda: if l.is_multiple_of(2) { 0.5 } else { 2.0 },
        learning_rate: 0.004,
        iterations: 12,
        mask_ratio: 0.0,
        color_iterations: 0,
    };
    Config {
        resolution: 48,
        levels: (0..levels).map(level).collect(),
        keep_volume: false,
        relief_depth: 0.0,
        evaluation_points: 1,
        ..preset("tiny").unwrap()
    }
}

/// What a run is: its seed (views and masks), its levels and the user mask of every frame.
#[derive(Clone, Copy)]
struct Run<'a> {
    seed: u64,
    levels: usize,
    user_mask: Option<&'a [f32]>,
}

/// The stylized positions of `mesh` under `run`, after `previous` (input, stylized) when given.
fn stylize(mesh: &Mesh, run: Run, previous: Option<(&Mesh, &[Vec3])>, alpha: f32) -> Vec<Vec3> {
    let (config, style) = (config(run.levels), default_style());
    let velocities = vec![Vec3::ZERO; mesh.positions.len()];
    let job = Job {
        mesh,
        style: &style,
        config: &config,
        user_mask: run.user_mask,
        seed: run.seed,
        mask_seed: run.seed,
        input_volume: enclosed_volume(mesh),
        framing: None,
        orientation: None,
        coherency: previous.map(|(input, stylized)| {
            let previous = PreviousFrame {
                input,
                stylized,
                user_mask: run.user_mask,
            };
            let (kind, period) = (config.laplacian, 1_000_000);
            Coherency::new(previous, &mesh.positions, &velocities, kind, alpha, period).unwrap()
        }),
    };
    let backend = CpuStyle::new(&VggWeights::embedded());
    optimise(&CpuRenderer, &backend, &job, &Reporter::new(Mode::Quiet))
        .unwrap()
        .state
        .positions
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f32::max)
}

/// At every level, not only the first, and under a user mask: the blend is of the displacement
/// from the frame's input (Eq. 5), so a later level does not add the previous frame's
/// displacement to its own start's, and the previous frame's displacement is taken with the
/// mask's blend undone, so that this frame's blend applies it once (it halved under w = 0.5).
#[test]
fn full_coherency_on_a_still_frame_reproduces_the_previous_result() {
    let mesh = shapes::icosphere(3);
    let half = vec![0.5; mesh.positions.len()];
    for (levels, user_mask) in [(1, None), (2, None), (2, Some(half.as_slice()))] {
        let run = |seed| Run {
            seed,
            levels,
            user_mask,
        };
        let first = stylize(&mesh, run(3), None, 0.0);
        let moved = max_distance(&first, &mesh.positions);
        assert!(moved > 1e-3, "the first frame moved by {moved}");
        // Other views: on its own the second frame comes out differently.
        let uncoupled = stylize(&mesh, run(4), None, 0.0);
        let apart = max_distance(&uncoupled, &first);
        assert!(
            apart > 0.2 * moved,
            "other views give another result ({apart})"
        );
        let followed = stylize(&mesh, run(4), Some((&mesh, &first)), 1.0);
        let error = max_distance(&followed, &first);
        let masked = user_mask.is_some();
        assert!(
            error < 0.02 * moved,
            "{levels} levels (masked: {masked}), γ ≈ 1: {error} from the previous result (moved \
             {moved}, uncoupled {apart})"
        );
        let alone = stylize(&mesh, run(4), Some((&mesh, &first)), 0.0);
        let error = max_distance(&alone, &uncoupled);
        assert!(
            error < 1e-4,
            "α = 0 is the frame alone: {error} from the uncoupled run"
        );
    }
}
