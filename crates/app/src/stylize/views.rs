//! The cameras of a run (Algorithm 1, line 1): the Poisson-disk directions that the iterations
//! step through in order, every view framing the input's bounding sphere, and fixed view sets
//! that the optimisation never uses (the held-out measure and the preview).

use anyhow::Result;
use meshstyle_geom::camera::{OrthoCamera, ViewDirection, bounding_sphere, poisson_views};
use meshstyle_gpu::View;

/// Margin around the bounding sphere in every view, as a fraction of its radius.
pub const MARGIN: f32 = 0.05;

/// The framing of every view: the input's bounding sphere, so that the cameras do not follow
/// the stylized mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Framing {
    pub centre: glam::Vec3,
    pub radius: f32,
}

impl Framing {
    /// The bounding sphere of `positions`.
    pub fn of(positions: &[glam::Vec3]) -> Self {
        let (centre, radius) = bounding_sphere(positions);
        Self { centre, radius }
    }

    /// The side of one pixel, in world units, in views of `size` pixels.
    pub fn pixel(&self, size: u32) -> f32 {
        2.0 * self.radius * (1.0 + MARGIN) / size as f32
    }

    /// The view from `direction` at `size` pixels.
    pub fn view(&self, direction: ViewDirection, size: u32) -> View {
        View {
            camera: OrthoCamera::framing(direction, self.centre, self.radius, MARGIN),
            size,
        }
    }

    /// The views from `directions` at `size` pixels.
    pub fn views(&self, directions: &[ViewDirection], size: u32) -> Vec<View> {
        directions.iter().map(|&d| self.view(d, size)).collect()
    }
}

/// The Poisson-disk directions of a run, handed out in sampling order.
pub struct ViewSchedule {
    directions: Vec<ViewDirection>,
    next: usize,
}

impl ViewSchedule {
    /// `count` seeded Poisson-disk directions with elevations in `elevation` (degrees).
    pub fn new(count: usize, elevation: [f32; 2], seed: u64) -> Result<Self> {
        let directions = poisson_views(count.max(1), elevation[0], elevation[1], seed)?.directions;
        Ok(Self {
            directions,
            next: 0,
        })
    }

    /// The next `count` directions (wrapping around when the schedule is spent).
    pub fn take(&mut self, count: usize) -> Vec<ViewDirection> {
        let taken = self.peek(count);
        self.next += count;
        taken
    }

    /// How many directions have been handed out.
    pub fn position(&self) -> usize {
        self.next
    }

    /// The next `count` directions without consuming them.
    pub fn peek(&self, count: usize) -> Vec<ViewDirection> {
        (0..count)
            .map(|k| self.directions[(self.next + k) % self.directions.len()])
            .collect()
    }
}

/// Mixed into the run's seed for [`evaluation_directions`].
const EVALUATION_SEED: u64 = 0x6576_616c_7561_7465;

/// `count` fixed directions on which every level measures its loss over its course (the thick
/// line of loss.png): Poisson-disk directions within the run's `elevation` range, of their own
/// seed, so that none is a view an iteration steps on (they were the schedule's first views, so
/// the first steps lowered exactly the loss that measured them). With hundreds of iterations
/// some training view still lies within a few degrees of each.
pub fn evaluation_directions(
    count: usize,
    elevation: [f32; 2],
    seed: u64,
) -> Result<Vec<ViewDirection>> {
    Ok(poisson_views(count, elevation[0], elevation[1], seed ^ EVALUATION_SEED)?.directions)
}

/// `count` directions evenly spaced in azimuth, offset by half a step from 0°, at elevations
/// alternating between +20° and −10°: a fixed set for measuring and showing results, which a
/// run's random Poisson directions never coincide with.
pub fn fixed_directions(count: usize) -> Vec<ViewDirection> {
    (0..count)
        .map(|k| {
            let azimuth = 360.0 * (k as f32 + 0.5) / count as f32;
            let elevation = if k % 2 == 0 { 20.0 } else { -10.0 };
            ViewDirection::new(azimuth, elevation)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// No iteration trains on an evaluation view: they are not among the schedule's
    /// directions, and lie within the run's elevations.
    #[test]
    fn evaluation_views_are_not_the_schedules() {
        for seed in 0..4 {
            let elevation = [-10.0, 40.0];
            let evaluation = evaluation_directions(4, elevation, seed).unwrap();
            let schedule = ViewSchedule::new(700, elevation, seed).unwrap();
            for d in &evaluation {
                assert!(
                    !schedule.peek(700).contains(d),
                    "seed {seed}: {d:?} is trained on"
                );
                let el = d.elevation;
                assert!((-10.0..=40.0).contains(&el), "elevation {el}");
            }
        }
    }
}
