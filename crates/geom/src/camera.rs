//! Orthographic cameras and their Poisson-disk sampling on the sphere (Sec. 3, Algorithm 1).
//!
//! # Convention
//! World space is right-handed with **+Y up**. A view is given by **azimuth** φ and **elevation**
//! θ in **degrees**: the camera sits in direction
//! d(φ, θ) = (cos θ sin φ, sin θ, cos θ cos φ) from the target and looks along −d. So
//! (0°, 0°) looks from +Z towards −Z (a front view), φ = 90° looks from +X, θ = 90° looks
//! straight down. The image's up vector is world +Y projected onto the image plane (for
//! |θ| = 90°, −Z for a top view and +Z for a bottom view); the image's right vector is
//! up × d. Image x grows to the right and y grows downwards (row 0 is the top), as in PNG.

use glam::{Mat4, Vec3};
use kiddo::SquaredEuclidean;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::error::{GeomError, Result};

/// A viewing direction on the sphere, in degrees (see the module's convention).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewDirection {
    pub azimuth: f32,
    pub elevation: f32,
}

impl ViewDirection {
    /// A direction from azimuth and elevation in degrees.
    pub const fn new(azimuth: f32, elevation: f32) -> Self {
        Self { azimuth, elevation }
    }

    /// The unit vector d from the target towards the camera.
    pub fn to_vector(self) -> Vec3 {
        let (phi, theta) = (self.azimuth.to_radians(), self.elevation.to_radians());
        Vec3::new(
            theta.cos() * phi.sin(),
            theta.sin(),
            theta.cos() * phi.cos(),
        )
    }

    /// The direction of the unit vector `d` (azimuth in (−180°, 180°]).
    pub fn from_vector(d: Vec3) -> Self {
        let d = d.normalize();
        Self {
            azimuth: d.x.atan2(d.z).to_degrees(),
            elevation: d.y.clamp(-1.0, 1.0).asin().to_degrees(),
        }
    }
}

/// An orthographic camera framing a bounding sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrthoCamera {
    /// The point the camera looks at (the bounding sphere's centre).
    pub target: Vec3,
    /// Unit vector from the target towards the camera.
    pub direction: Vec3,
    /// Unit image-right vector in world space.
    pub right: Vec3,
    /// Unit image-up vector in world space.
    pub up: Vec3,
    /// Half the width (and height) of the square view volume, in world units.
    pub half_extent: f32,
    /// Half the depth of the view volume: depth 0 and 1 lie at ∓`half_depth` along −direction.
    pub half_depth: f32,
}

/// How far the view volume reaches in depth each way, in radii of the framed sphere: relief
/// that grows past the sphere towards the camera (a preset without a relief bound) is still
/// drawn, where at the image's margin of 5% the GPU clipped it and the CPU did not.
pub const DEPTH_REACH: f32 = 4.0;

impl OrthoCamera {
    /// A camera looking at a sphere (`centre`, `radius`) from `view`, with the sphere filling
    /// the image up to a relative `margin` (0.1 leaves 10% of the half-width free on each side).
    pub fn framing(view: ViewDirection, centre: Vec3, radius: f32, margin: f32) -> Self {
        let direction = view.to_vector();
        let world_up = if direction.y.abs() > 0.9999 {
            Vec3::new(0.0, 0.0, -direction.y.signum())
        } else {
            Vec3::Y
        };
        let right = world_up.cross(direction).normalize();
        let up = direction.cross(right);
        let radius = radius.max(f32::MIN_POSITIVE);
        Self {
            target: centre,
            direction,
            right,
            up,
            half_extent: radius * (1.0 + margin),
            half_depth: radius * DEPTH_REACH,
        }
    }

    /// The world → normalised-device matrix: x, y ∈ [−1, 1] (y up), depth z ∈ [0, 1] with 0 the
    /// nearest point of the view volume (wgpu's clip-space convention).
    pub fn view_projection(&self) -> Mat4 {
        let s = 1.0 / self.half_extent;
        let dz = 0.5 / self.half_depth;
        // Rows: x = s·right·(p − t), y = s·up·(p − t), z = ½ − dz·direction·(p − t).
        Mat4::from_cols_array_2d(&[
            [s * self.right.x, s * self.up.x, -dz * self.direction.x, 0.0],
            [s * self.right.y, s * self.up.y, -dz * self.direction.y, 0.0],
            [s * self.right.z, s * self.up.z, -dz * self.direction.z, 0.0],
            [
                -s * self.right.dot(self.target),
                -s * self.up.dot(self.target),
                0.5 + dz * self.direction.dot(self.target),
                1.0,
            ],
        ])
    }

    /// Pixel coordinates (x right, y down, pixel centres at half-integers) and depth of a
    /// world point in a `size`×`size` image.
    pub fn project(&self, point: Vec3, size: u32) -> Vec3 {
        let ndc = self.view_projection().project_point3(point);
        let s = size as f32;
        Vec3::new((ndc.x + 1.0) * 0.5 * s, (1.0 - ndc.y) * 0.5 * s, ndc.z)
    }
}

/// The bounding sphere used for framing: the bounding box centre and the largest distance from
/// it to any point.
pub fn bounding_sphere(points: &[Vec3]) -> (Vec3, f32) {
    let Some((lo, hi)) = crate::measure::bounding_box(points) else {
        return (Vec3::ZERO, 1.0);
    };
    let centre = (lo + hi) * 0.5;
    let radius = points
        .iter()
        .map(|p| p.distance(centre))
        .fold(0.0, f32::max);
    (centre, radius)
}

/// Refuses an elevation band outside [-90°, 90°] or with its minimum above its maximum.
pub fn check_elevation_range(min_elevation: f32, max_elevation: f32) -> Result<()> {
    let within = |e: f32| (-90.0..=90.0).contains(&e);
    if !(within(min_elevation) && within(max_elevation) && min_elevation <= max_elevation) {
        return Err(GeomError::InvalidArgument(format!(
            "elevation range [{min_elevation}, {max_elevation}] must lie within [-90, 90] with min ≤ max"
        )));
    }
    Ok(())
}

/// Seeded Poisson-disk sampling of `count` view directions on the sphere, with elevations in
/// `[min_elevation, max_elevation]` degrees.
///
/// Dart throwing: uniform candidates on the spherical band are accepted when their angle to
/// every accepted direction is at least the current minimum angle, which starts from the
/// packing estimate 0.75·√(band area / count) and shrinks by 10% whenever 30 candidates per
/// missing sample fail. Every returned pair of directions is at least [`PoissonViews::min_angle`]
/// apart.
pub fn poisson_views(
    count: usize,
    min_elevation: f32,
    max_elevation: f32,
    seed: u64,
) -> Result<PoissonViews> {
    check_elevation_range(min_elevation, max_elevation)?;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let (z_lo, z_hi) = (
        min_elevation.to_radians().sin(),
        max_elevation.to_radians().sin(),
    );
    let band_area = 2.0 * std::f32::consts::PI * (z_hi - z_lo);
    let mut min_angle = if count == 0 {
        0.0
    } else {
        0.75 * (band_area / count as f32).sqrt()
    };
    let mut accepted = AcceptedDirections::default();
    while accepted.directions.len() < count {
        // Chord length between unit vectors at angle α is 2 sin(α/2).
        let chord = 2.0 * (0.5 * min_angle).sin();
        let mut failures = 0;
        while accepted.directions.len() < count
            && failures < 30 * (count - accepted.directions.len())
        {
            // Uniform on the band: height uniform in [sin θ_lo, sin θ_hi] (Archimedes).
            let y: f32 = rng.random_range(z_lo..=z_hi);
            let phi: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            let r = (1.0 - y * y).max(0.0).sqrt();
            let candidate = Vec3::new(r * phi.sin(), y, r * phi.cos());
            if accepted.all_at_least(candidate, chord) {
                accepted.add(candidate)?;
                failures = 0;
            } else {
                failures += 1;
            }
        }
        if accepted.directions.len() < count {
            min_angle *= 0.9;
        }
    }
    Ok(PoissonViews {
        directions: accepted
            .directions
            .into_iter()
            .map(ViewDirection::from_vector)
            .collect(),
        min_angle: min_angle.to_degrees(),
    })
}

/// The directions dart throwing has accepted, with a k-d tree over them.
#[derive(Default)]
struct AcceptedDirections {
    directions: Vec<Vec3>,
    tree: Option<kiddo::MutableKdTree<f32, 3>>,
}

impl AcceptedDirections {
    /// Whether `candidate` is at least `chord` from every accepted direction.
    fn all_at_least(&self, candidate: Vec3, chord: f32) -> bool {
        self.tree.as_ref().is_none_or(|tree| {
            let nearest = tree
                .query(&candidate.to_array())
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute();
            nearest.distance >= chord * chord
        })
    }

    fn add(&mut self, direction: Vec3) -> Result<()> {
        let (point, id) = (direction.to_array(), self.directions.len() as u32);
        let added = match &mut self.tree {
            Some(tree) => tree.add(&point, id),
            None => kiddo::MutableKdTree::new_from_slice(&[point]).map(|t| self.tree = Some(t)),
        };
        added.map_err(|e| GeomError::InvalidArgument(format!("view sampling: {e:?}")))?;
        self.directions.push(direction);
        Ok(())
    }
}

/// The result of [`poisson_views`].
#[derive(Clone, Debug, PartialEq)]
pub struct PoissonViews {
    /// The sampled directions, in sampling order.
    pub directions: Vec<ViewDirection>,
    /// The minimum angle, in degrees, that every pair of directions respects.
    pub min_angle: f32,
}
