//! Shepard (inverse-distance-weighted) interpolation of per-vertex values, over the k nearest
//! samples found with a k-d tree (kiddo), as the interpolant I of Eq. 6 (Sec. 3.4: k = 50).
//!
//! f(q) = Σ_i w_i f_i / Σ_i w_i with w_i = ‖q − p_i‖^(−p) over the k nearest samples p_i; a
//! query that coincides with a sample returns that sample's value exactly.

use std::num::NonZeroUsize;
use std::ops::{Add, Mul};

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use crate::error::{GeomError, Result};

/// Default neighbourhood size (the paper's 50).
pub const DEFAULT_NEIGHBOURS: usize = 50;
/// Default inverse-distance power.
pub const DEFAULT_POWER: f32 = 2.0;

/// A set of sample points prepared for k-nearest Shepard interpolation.
pub struct ShepardInterpolator {
    tree: ImmutableKdTree<f32, 3>,
    samples: usize,
    neighbours: NonZeroUsize,
    power: f32,
}

impl ShepardInterpolator {
    /// Builds the k-d tree over `samples` with the default k and power.
    pub fn new(samples: &[Vec3]) -> Result<Self> {
        Self::with_parameters(samples, DEFAULT_NEIGHBOURS, DEFAULT_POWER)
    }

    /// Builds the k-d tree over `samples`, interpolating from `neighbours` nearest samples with
    /// weights ‖q − p‖^(−`power`).
    pub fn with_parameters(samples: &[Vec3], neighbours: usize, power: f32) -> Result<Self> {
        if samples.is_empty() {
            return Err(GeomError::InvalidArgument(
                "Shepard interpolation needs at least one sample".into(),
            ));
        }
        if !(power.is_finite() && power > 0.0) {
            return Err(GeomError::InvalidArgument(format!(
                "Shepard power must be positive, got {power}"
            )));
        }
        let neighbours = NonZeroUsize::new(neighbours.min(samples.len())).ok_or_else(|| {
            GeomError::InvalidArgument("Shepard interpolation needs k ≥ 1".into())
        })?;
        Ok(Self {
            tree: kd_tree(samples)?,
            samples: samples.len(),
            neighbours,
            power,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples
    }

    /// Always false: an interpolator has at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Interpolates `values` (one per sample) at each of `queries`, in parallel.
    pub fn interpolate<T>(&self, values: &[T], queries: &[Vec3]) -> Vec<T>
    where
        T: Copy + Send + Sync + Add<Output = T> + Mul<f32, Output = T>,
    {
        assert_eq!(values.len(), self.samples, "one value per Shepard sample");
        queries
            .par_iter()
            .map(|q| self.interpolate_one(values, *q))
            .collect()
    }

    fn interpolate_one<T>(&self, values: &[T], query: Vec3) -> T
    where
        T: Copy + Add<Output = T> + Mul<f32, Output = T>,
    {
        let nearest = self
            .tree
            .query(&query.to_array())
            .nearest_n::<SquaredEuclidean<f32>>(self.neighbours)
            .execute();
        let first = &nearest[0];
        if first.distance <= f32::MIN_POSITIVE {
            return values[first.item as usize];
        }
        // Weights ‖d‖^(−p) = (‖d‖²)^(−p/2), normalised by the nearest one to stay in range.
        let half_power = 0.5 * self.power;
        let reference = first.distance;
        let mut weight_sum = 0.0;
        let mut sum: Option<T> = None;
        for neighbour in &nearest {
            let w = (reference / neighbour.distance).powf(half_power);
            weight_sum += w;
            let term = values[neighbour.item as usize] * w;
            sum = Some(match sum {
                Some(s) => s + term,
                None => term,
            });
        }
        sum.expect("k ≥ 1") * (1.0 / weight_sum)
    }
}

/// A k-d tree over `points`, for nearest-neighbour and radius queries.
pub(crate) fn kd_tree(points: &[Vec3]) -> Result<ImmutableKdTree<f32, 3>> {
    let points: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    ImmutableKdTree::new_from_slice(&points)
        .map_err(|e| GeomError::InvalidArgument(format!("cannot build the k-d tree: {e:?}")))
}
