//! Vertex masks, applied in the parametrised space u = M x so that transitions stay smooth.
//!
//! - Stochastic masks (Sec. 3.5): at the start of each level a seeded random subset with ratio
//!   r of the vertices is pinned, which conserves volume on thin structures.
//! - User masks (Sec. 4.3): per-vertex weights w ∈ [0, 1] (1 = keep the input) read from a
//!   vertex property, a colour channel or a text file with one number per line.
//!
//! A mask is a weight per vertex; pinning blends u ← w u₀ + (1 − w) u ([`pin`]).

use std::path::Path;

use glam::Vec3;
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_pcg::Pcg64Mcg;

use crate::error::{GeomError, Result, ordinal};
use crate::mesh::Mesh;

/// Exactly round(ratio · n) distinct vertices chosen uniformly with `seed`, as weights 0 or 1.
pub fn stochastic(vertex_count: usize, ratio: f32, seed: u64) -> Result<Vec<f32>> {
    if !(0.0..=1.0).contains(&ratio) {
        return Err(GeomError::InvalidArgument(format!(
            "mask ratio must be in [0, 1], got {ratio}"
        )));
    }
    let chosen = (ratio as f64 * vertex_count as f64).round() as usize;
    let mut weights = vec![0.0; vertex_count];
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    for v in sample(&mut rng, vertex_count, chosen) {
        weights[v] = 1.0;
    }
    Ok(weights)
}

/// A user mask from the mesh's own data: a named attribute, or a colour channel (`red`, `green`,
/// `blue`), each value in [0, 1].
pub fn from_mesh(mesh: &Mesh, field: &str) -> Result<Vec<f32>> {
    let values = mesh.scalar_field(field).ok_or_else(|| {
        let mut available: Vec<&str> = mesh.attributes.keys().map(String::as_str).collect();
        if mesh.colors.is_some() {
            available.extend(["red", "green", "blue"]);
        }
        GeomError::InvalidArgument(format!(
            "the mesh has no per-vertex field {field:?} for a mask (available: {})",
            if available.is_empty() {
                "none".to_string()
            } else {
                available.join(", ")
            }
        ))
    })?;
    match values.iter().position(|v| !(0.0..=1.0).contains(v)) {
        Some(vertex) => Err(GeomError::InvalidArgument(format!(
            "the mask field {field:?} has {} at the {} vertex, outside [0, 1] ({WEIGHTS})",
            values[vertex],
            ordinal(vertex + 1)
        ))),
        None => Ok(values),
    }
}

/// What a mask's weights mean, for errors.
const WEIGHTS: &str = "a mask weight: 0 moves freely, 1 keeps the input";

/// `text` cut to its first 40 characters, with "…" where it was cut: a line of a whole
/// mesh's comma-separated weights is not echoed in full.
fn shortened(text: &str) -> String {
    match text.char_indices().nth(40) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

/// A user mask from a text file: one weight per line in vertex order (blank lines and `#`
/// comments ignored), each in [0, 1]; it must have exactly `vertex_count` values.
pub fn from_text_file(path: &Path, vertex_count: usize) -> Result<Vec<f32>> {
    let bytes = std::fs::read(path)
        .map_err(|e| GeomError::parse(path, format!("cannot read the mask file: {e}")))?;
    let text = String::from_utf8_lossy(crate::io::without_bom(&bytes));
    let mut weights = Vec::with_capacity(vertex_count);
    for (index, line) in text.lines().enumerate() {
        let value = line.split('#').next().unwrap_or("").trim();
        if value.is_empty() {
            continue;
        }
        let w: f32 = value
            .parse()
            .ok()
            .filter(|w: &f32| (0.0..=1.0).contains(w))
            .ok_or_else(|| {
                GeomError::parse(
                    path,
                    format!(
                        "line {}: {:?} is not a weight in [0, 1] ({WEIGHTS})",
                        index + 1,
                        shortened(value)
                    ),
                )
            })?;
        weights.push(w);
    }
    if weights.len() != vertex_count {
        return Err(GeomError::LengthMismatch {
            what: format!("mask {}", path.display()),
            expected: vertex_count,
            actual: weights.len(),
        });
    }
    Ok(weights)
}

/// The union of masks: the per-vertex maximum of their weights.
pub fn union(masks: &[&[f32]]) -> Vec<f32> {
    let n = masks.iter().map(|m| m.len()).max().unwrap_or(0);
    (0..n)
        .map(|v| {
            masks
                .iter()
                .filter_map(|m| m.get(v))
                .copied()
                .fold(0.0, f32::max)
        })
        .collect()
}

/// Pins masked parameters towards their initial values: u ← w u₀ + (1 − w) u.
pub fn pin(u: &mut [Vec3], initial: &[Vec3], weights: &[f32]) {
    for ((u, &u0), &w) in u.iter_mut().zip(initial).zip(weights) {
        if w > 0.0 {
            *u = u0 * w + *u * (1.0 - w);
        }
    }
}

/// The smallest free share 1 − w whose blend [`unpin`] undoes: below it the division would
/// magnify rounding (a weight of 0.999999 turns a 10⁻⁷ error into 10% of the value), and the
/// vertex keeps its input value, as under w = 1.
pub const UNPIN_FREE_AT_LEAST: f32 = 1e-3;

/// Undoes [`pin`]: u₀ + (u − u₀)/(1 − w), the values whose pinning gives `u`; u₀ where the
/// weight keeps all or nearly all of it (1 − w below [`UNPIN_FREE_AT_LEAST`]).
pub fn unpin(u: &[Vec3], initial: &[Vec3], weights: &[f32]) -> Vec<Vec3> {
    u.iter()
        .zip(initial)
        .zip(weights)
        .map(|((&u, &u0), &w)| {
            let free = 1.0 - w;
            if free >= UNPIN_FREE_AT_LEAST {
                u0 + (u - u0) / free
            } else {
                u0
            }
        })
        .collect()
}

/// The vertices that `weights` keep entirely (weight 1) as a 0/1 mask: the ones to pin in the
/// parametrised space, where a partial weight is applied to the result instead.
pub fn fully_kept(weights: &[f32]) -> Vec<f32> {
    weights
        .iter()
        .map(|&w| if w >= 1.0 { 1.0 } else { 0.0 })
        .collect()
}
