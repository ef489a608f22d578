//! Colour matching of the stylized vertex colours to the style image's palette — the paper's
//! stated limitation (Sec. 5: the neural-neighbour loss does not match the colour distribution)
//! fixed after Kolkin et al.'s post-processing: an affine map in Oklab (Ottosson 2020) that
//! gives the colours the style's mean and covariance, x' = μ_s + C_s^{1/2} C_c^{-1/2} (x − μ_c).

use glam::{Mat3, Vec3};
use meshstyle_geom::colour::{linear_to_srgb, srgb_to_linear};

/// Column-major matrices of Ottosson's Oklab transform, with his published digits.
#[allow(clippy::excessive_precision)]
const LMS_FROM_LINEAR: Mat3 = Mat3::from_cols_array(&[
    0.4122214708,
    0.2119034982,
    0.0883024619,
    0.5363325363,
    0.6806995451,
    0.2817188376,
    0.0514459929,
    0.1073969566,
    0.6299787005,
]);
#[allow(clippy::excessive_precision)]
const LAB_FROM_LMS: Mat3 = Mat3::from_cols_array(&[
    0.2104542553,
    1.9779984951,
    0.0259040371,
    0.7936177850,
    -2.4285922050,
    0.7827717662,
    -0.0040720468,
    0.4505937099,
    -0.8086757660,
]);

/// sRGB [0, 1] → Oklab.
pub fn oklab(rgb: Vec3) -> Vec3 {
    let lms = LMS_FROM_LINEAR * rgb.clamp(Vec3::ZERO, Vec3::ONE).map(srgb_to_linear);
    LAB_FROM_LMS * lms.map(f32::cbrt)
}

/// Oklab → sRGB [0, 1] (clamped).
pub fn srgb(lab: Vec3) -> Vec3 {
    let lms = LAB_FROM_LMS.inverse() * lab;
    let linear = LMS_FROM_LINEAR.inverse() * (lms * lms * lms);
    linear
        .map(|c| linear_to_srgb(c.max(0.0)))
        .clamp(Vec3::ZERO, Vec3::ONE)
}

/// Mean and covariance of points, each of weight `weight(i)`.
fn moments(points: &[Vec3], weight: impl Fn(usize) -> f32) -> (Vec3, Mat3) {
    let total = (0..points.len()).map(&weight).sum::<f32>();
    let total = if total > 0.0 { total } else { 1.0 };
    let mean = points
        .iter()
        .enumerate()
        .map(|(i, p)| *p * weight(i))
        .sum::<Vec3>()
        / total;
    let mut covariance = Mat3::ZERO;
    for (i, p) in points.iter().enumerate() {
        let d = *p - mean;
        covariance += Mat3::from_cols(d * d.x, d * d.y, d * d.z) * weight(i);
    }
    (mean, covariance * (1.0 / total))
}

/// Eigenvalues and eigenvectors (columns) of a symmetric 3 × 3 matrix by cyclic Jacobi
/// rotations.
fn symmetric_eigen(matrix: Mat3) -> (Vec3, Mat3) {
    let mut a = matrix.to_cols_array_2d().map(|c| c.map(f64::from));
    let mut v = [[1.0f64, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        if off < 1e-30 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
            // A ← Jᵀ A J: columns p and q, then rows p and q.
            for row in &mut a {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * row_p[k] - s * row_q[k];
                a[q][k] = s * row_p[k] + c * row_q[k];
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let values = Vec3::new(a[0][0] as f32, a[1][1] as f32, a[2][2] as f32);
    // v's rows hold the basis; its columns are the eigenvectors.
    let columns = Mat3::from_cols_array_2d(&[0, 1, 2].map(|j| [0, 1, 2].map(|i| v[i][j] as f32)));
    (values, columns)
}

/// C^{power} of a symmetric positive semi-definite matrix (eigenvalues floored at 1e-8).
fn matrix_power(matrix: Mat3, power: f32) -> Mat3 {
    let (values, vectors) = symmetric_eigen(matrix);
    let scaled = values.map(|l| l.max(1e-8).powf(power));
    vectors * Mat3::from_diagonal(scaled) * vectors.transpose()
}

/// The affine map of `points` that gives them, weighted by `weight`, the mean and covariance
/// of `target`.
fn match_moments(points: &[Vec3], weight: impl Fn(usize) -> f32, target: &[Vec3]) -> Vec<Vec3> {
    let (mean_s, cov_s) = moments(points, weight);
    let (mean_t, cov_t) = moments(target, |_| 1.0);
    let transform = matrix_power(cov_t, 0.5) * matrix_power(cov_s, -0.5);
    points
        .iter()
        .map(|&p| mean_t + transform * (p - mean_s))
        .collect()
}

/// Maps `colors` so that their Oklab mean and covariance become those of `palette` (up to the
/// clamp to the sRGB gamut).
pub fn match_palette(colors: &[Vec3], palette: &[Vec3]) -> Vec<Vec3> {
    match_weighted_palette(colors, |_| 1.0, palette)
}

/// [`match_palette`] with the mean and covariance of `colors` weighted by `weight`.
fn match_weighted_palette(
    colors: &[Vec3],
    weight: impl Fn(usize) -> f32,
    palette: &[Vec3],
) -> Vec<Vec3> {
    let source: Vec<Vec3> = colors.iter().map(|&c| oklab(c)).collect();
    let target: Vec<Vec3> = palette.iter().map(|&c| oklab(c)).collect();
    match_moments(&source, weight, &target)
        .into_iter()
        .map(srgb)
        .collect()
}

/// [`match_palette`] where a user mask leaves the colours free. The colour stage gives
/// x = x₀ + (1 − w)(c − x₀) (Sec. 3.5); the free colours c of the vertices with w < 1 are
/// matched, their moments weighted by 1 − w, and blended back the same way, so that a weight
/// of 1 keeps the input colour and a vertex nearly pinned weighs as little as it moved.
pub fn match_palette_masked(
    colors: &[Vec3],
    original: &[Vec3],
    mask: Option<&[f32]>,
    palette: &[Vec3],
) -> Vec<Vec3> {
    let Some(mask) = mask else {
        return match_palette(colors, palette);
    };
    let free: Vec<usize> = (0..colors.len()).filter(|&v| mask[v] < 1.0).collect();
    let mut result = original.to_vec();
    let unblended: Vec<Vec3> = free
        .iter()
        .map(|&v| {
            let c = original[v] + (colors[v] - original[v]) / (1.0 - mask[v]);
            c.clamp(Vec3::ZERO, Vec3::ONE)
        })
        .collect();
    let matched = match_weighted_palette(&unblended, |i| 1.0 - mask[free[i]], palette);
    for (&v, matched) in free.iter().zip(matched) {
        result[v] = original[v].lerp(matched, 1.0 - mask[v]);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oklab_round_trips_and_matching_reaches_the_palette_moments() {
        for c in [
            Vec3::new(0.2, 0.5, 0.9),
            Vec3::new(1.0, 0.0, 0.3),
            Vec3::splat(0.5),
        ] {
            assert!((srgb(oklab(c)) - c).abs().max_element() < 1e-4, "{c}");
        }
        assert!(
            (oklab(Vec3::ONE) - Vec3::new(1.0, 0.0, 0.0))
                .abs()
                .max_element()
                < 1e-3
        );
        let colors: Vec<Vec3> = (0..200)
            .map(|i| {
                let t = i as f32 / 200.0;
                Vec3::new(
                    0.3 + 0.2 * t,
                    0.4 + 0.1 * (7.0 * t).sin(),
                    0.5 - 0.2 * t * t,
                )
            })
            .collect();
        let palette: Vec<Vec3> = (0..300)
            .map(|i| {
                let t = i as f32 / 300.0;
                Vec3::new(
                    0.1 + 0.3 * (5.0 * t).cos().abs(),
                    0.2 + 0.6 * t,
                    0.7 * (3.0 * t).sin().abs(),
                )
            })
            .collect();
        let lab = |cs: &[Vec3]| cs.iter().map(|&c| oklab(c)).collect::<Vec<_>>();
        let uniform = |_| 1.0;
        // Weighted moments match too: a ramp of weights, half of them 0.
        let ramp = |i: usize| (i as f32 / 100.0 - 1.0).max(0.0);
        for weight in [&uniform as &dyn Fn(usize) -> f32, &ramp] {
            let matched = match_moments(&lab(&colors), weight, &lab(&palette));
            let (mean_m, cov_m) = moments(&matched, weight);
            let (mean_p, cov_p) = moments(&lab(&palette), uniform);
            assert!(
                (mean_m - mean_p).abs().max_element() < 1e-5,
                "{mean_m} vs {mean_p}"
            );
            let error = (cov_m - cov_p)
                .abs()
                .to_cols_array()
                .into_iter()
                .fold(0.0, f32::max);
            let scale = cov_p.abs().to_cols_array().into_iter().fold(0.0, f32::max);
            assert!(error < 1e-3 * scale, "covariance error {error} of {scale}");
        }
        let (mean_p, _) = moments(&lab(&palette), uniform);
        // Through sRGB, the gamut clamp moves the mean a little.
        let (mean_rgb, _) = moments(&lab(&match_palette(&colors, &palette)), uniform);
        assert!((mean_rgb - mean_p).abs().max_element() < 6e-3);
    }

    /// Under a mask the free colours are matched and blended back: a uniform weight w moves
    /// each colour (1 − w) of the way the unmasked matching moves it, and 1 keeps it.
    #[test]
    fn masked_matching_blends_back_by_the_weight() {
        let original = vec![Vec3::splat(0.8); 50];
        let free: Vec<Vec3> = (0..50)
            .map(|i| Vec3::new(0.3 + 0.01 * i as f32, 0.5, 0.6 - 0.005 * i as f32))
            .collect();
        let palette: Vec<Vec3> = (0..40)
            .map(|i| Vec3::new(0.2 + 0.01 * i as f32, 0.4, 0.3))
            .collect();
        let unmasked = match_palette(&free, &palette);
        for w in [0.0f32, 0.5, 1.0] {
            let blended: Vec<Vec3> = free.iter().map(|&c| original[0].lerp(c, 1.0 - w)).collect();
            let mask = vec![w; 50];
            let result = match_palette_masked(&blended, &original, Some(&mask), &palette);
            for (r, m) in result.iter().zip(&unmasked) {
                let expected = original[0].lerp(*m, 1.0 - w);
                // The colours' spread is nearly flat in two directions, so rounding in the
                // blend is amplified by the inverse root of their covariance.
                assert!(
                    (*r - expected).abs().max_element() < 1e-3,
                    "w {w}: {r} vs {expected}"
                );
            }
        }
    }

    /// With uneven weights the free colours, unblended, take the palette's mean at the weight
    /// each moved by: a vertex nearly pinned weighs little (taking the blended colours'
    /// moments instead drew the mean towards the input's).
    #[test]
    fn masked_matching_weighs_each_colour_by_how_free_it_is() {
        let original = vec![Vec3::splat(0.8); 60];
        let mask: Vec<f32> = (0..60)
            .map(|i| if i % 2 == 0 { 0.0 } else { 0.9 })
            .collect();
        let free: Vec<Vec3> = (0..60)
            .map(|i| Vec3::new(0.3 + 0.005 * i as f32, 0.45 + 0.1 * (i as f32).sin(), 0.5))
            .collect();
        let blended: Vec<Vec3> = (0..60)
            .map(|v| original[v].lerp(free[v], 1.0 - mask[v]))
            .collect();
        let palette: Vec<Vec3> = (0..40)
            .map(|i| Vec3::new(0.3 + 0.01 * i as f32, 0.35, 0.25 + 0.1 * (i as f32).cos()))
            .collect();
        let result = match_palette_masked(&blended, &original, Some(&mask), &palette);
        let unblended: Vec<Vec3> = (0..60)
            .map(|v| oklab(original[v] + (result[v] - original[v]) / (1.0 - mask[v])))
            .collect();
        let (mean, _) = moments(&unblended, |v| 1.0 - mask[v]);
        let (target, _) = moments(
            &palette.iter().map(|&c| oklab(c)).collect::<Vec<_>>(),
            |_| 1.0,
        );
        assert!(
            (mean - target).abs().max_element() < 2e-3,
            "{mean} vs {target}"
        );
    }

    #[test]
    fn jacobi_diagonalises_a_symmetric_matrix() {
        let m = Mat3::from_cols_array(&[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let root = matrix_power(m, 0.5);
        assert!(
            (root * root - m)
                .to_cols_array()
                .iter()
                .all(|v| v.abs() < 1e-4)
        );
    }
}
