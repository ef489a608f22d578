//! What one level hands the next: its result, as it is. Under a user mask the positions are
//! blended, x = x₀ + (1 − w)(M⁻¹u − x₀); the next level's parameter must undo that blend
//! before its own, or every level boundary shrinks a partly kept vertex's change by 1 − w.

use std::cell::RefCell;

use glam::Vec3;
use meshstyle_app::style_image::default_style;
use meshstyle_app::stylize::config::{Config, Level, preset};
use meshstyle_app::stylize::optimize::{Flow, Job, Progress, optimise};
use meshstyle_app::stylize::stage::MeshState;
use meshstyle_geom::measure::enclosed_volume;
use meshstyle_geom::shapes;
use meshstyle_gpu::CpuRenderer;
use meshstyle_gpu::cpu::style::CpuStyle;
use meshstyle_gpu::vgg::VggWeights;

/// The state at the end of each level.
#[derive(Default)]
struct LevelEnds {
    last: RefCell<Option<MeshState>>,
    ends: RefCell<Vec<MeshState>>,
}

impl Progress for LevelEnds {
    fn start(&self, _: &str, _: usize) {}

    fn iteration(&self, _: f64, current: &dyn Fn() -> MeshState) -> Flow {
        *self.last.borrow_mut() = Some(current());
        Flow::Continue
    }

    fn finish(&self) {
        let last = self
            .last
            .borrow_mut()
            .take()
            .expect("a level ran an iteration");
        self.ends.borrow_mut().push(last);
    }
}

/// A level of 12 steps, then one that cannot move (a step of 10⁻¹² of the radius).
fn config() -> Config {
    let level = |learning_rate, iterations| Level {
        scale: 1.0,
        lambda: 0.5,
        learning_rate,
        iterations,
        mask_ratio: 0.0,
        color_iterations: 0,
    };
    Config {
        resolution: 48,
        levels: vec![level(0.004, 12), level(1e-12, 1)],
        keep_volume: false,
        relief_depth: 0.0,
        shape_scale: 0.0,
        evaluation_points: 1,
        ..preset("tiny").unwrap()
    }
}

#[test]
fn a_level_hands_the_next_its_result_under_a_partial_user_mask() {
    let mesh = shapes::icosphere(3);
    let (config, style) = (config(), default_style());
    let weights: Vec<f32> = (0..mesh.positions.len())
        .map(|i| [0.0, 0.5, 0.9][i % 3])
        .collect();
    let job = Job {
        mesh: &mesh,
        style: &style,
        config: &config,
        user_mask: Some(&weights),
        seed: 5,
        mask_seed: 5,
        input_volume: enclosed_volume(&mesh),
        framing: None,
        coherency: None,
        orientation: None,
    };
    let backend = CpuStyle::new(&VggWeights::embedded());
    let progress = LevelEnds::default();
    optimise(&CpuRenderer, &backend, &job, &progress).unwrap();
    let ends = progress.ends.into_inner();
    let (first, second) = (&ends[0].positions, &ends[1].positions);
    let change = |x: &[Vec3], w: f32| -> f32 {
        (x.iter().zip(&mesh.positions).zip(&weights))
            .filter(|(_, u)| **u == w)
            .map(|((p, q), _)| p.distance(*q))
            .sum()
    };
    for w in [0.5, 0.9] {
        let (before, after) = (change(first, w), change(second, w));
        assert!(
            before > 1e-3,
            "weight {w}: the first level moved by {before}"
        );
        assert!(
            (after / before - 1.0).abs() < 1e-3,
            "weight {w}: the level boundary took the change from {before} to {after}"
        );
    }
}
