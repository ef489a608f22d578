//! Colour matching of the stylized vertex colours to the style image's palette — the paper's
//! stated limitation (Sec. 5: the neural-neighbour loss does not match the colour distribution)
//! fixed after Kolkin et al.'s post-processing: an affine map in Oklab (Ottosson 2020) that
//! gives the colours the style's mean and covariance, x' = μ_s + C_s^{1/2} C_c^{-1/2} (x − μ_c).

use glam::{Mat3, Vec3};

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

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

/// Mean and covariance of points.
fn moments(points: &[Vec3]) -> (Vec3, Mat3) {
    let n = points.len().max(1) as f32;
    let mean = points.iter().copied().sum::<Vec3>() / n;
    let mut covariance = Mat3::ZERO;
    for p in points {
        let d = *p - mean;
        covariance += Mat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    (mean, covariance * (1.0 / n))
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

/// The affine map of `points` that gives them the mean and covariance of `target`.
fn match_moments(points: &[Vec3], target: &[Vec3]) -> Vec<Vec3> {
    let (mean_s, cov_s) = moments(points);
    let (mean_t, cov_t) = moments(target);
    let transform = matrix_power(cov_t, 0.5) * matrix_power(cov_s, -0.5);
    points
        .iter()
        .map(|&p| mean_t + transform * (p - mean_s))
        .collect()
}

/// Maps `colors` so that their Oklab mean and covariance become those of `palette` (up to the
/// clamp to the sRGB gamut).
pub fn match_palette(colors: &[Vec3], palette: &[Vec3]) -> Vec<Vec3> {
    let source: Vec<Vec3> = colors.iter().map(|&c| oklab(c)).collect();
    let target: Vec<Vec3> = palette.iter().map(|&c| oklab(c)).collect();
    match_moments(&source, &target)
        .into_iter()
        .map(srgb)
        .collect()
}

/// [`match_palette`] where a user mask leaves the colours free: the moments are those of the
/// vertices of weight w < 1, and each result is w · its input colour + (1 − w) · its matched
/// colour, so that a weight of 1 keeps the input colour, as in the colour stage itself (Sec. 3.5).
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
    if free.is_empty() {
        return result;
    }
    let chosen: Vec<Vec3> = free.iter().map(|&v| colors[v]).collect();
    for (&v, matched) in free.iter().zip(match_palette(&chosen, palette)) {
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
        let matched = match_moments(&lab(&colors), &lab(&palette));
        let (mean_m, cov_m) = moments(&matched);
        let (mean_p, cov_p) = moments(&lab(&palette));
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
        // Through sRGB, the gamut clamp moves the mean a little.
        let (mean_rgb, _) = moments(&lab(&match_palette(&colors, &palette)));
        assert!((mean_rgb - mean_p).abs().max_element() < 6e-3);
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
