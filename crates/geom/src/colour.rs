//! The sRGB transfer function (IEC 61966-2-1): vertex colours are held as the display values
//! that OBJ, PLY, OFF and STL files and style images carry, while glTF's `COLOR_0` is linear.

/// An sRGB-encoded channel value as linear light (computed in f64, so that 0 and 1 map to
/// themselves exactly).
pub fn srgb_to_linear(c: f32) -> f32 {
    let c = f64::from(c);
    let linear = if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    };
    linear as f32
}

/// A linear channel value encoded for display, the inverse of [`srgb_to_linear`].
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = f64::from(c);
    let encoded = if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    encoded as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transfer_functions_invert_each_other_and_meet_at_the_knee() {
        for k in 0..=1000 {
            let c = k as f32 / 1000.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5, "{c}");
        }
        assert_eq!((srgb_to_linear(1.0), linear_to_srgb(1.0)), (1.0, 1.0));
        assert_eq!((srgb_to_linear(0.0), linear_to_srgb(0.0)), (0.0, 0.0));
        // Mid grey in sRGB is about a fifth of the light.
        assert!((srgb_to_linear(0.5) - 0.214).abs() < 1e-3);
        // The linear segment and the power law agree at the knee.
        let below = srgb_to_linear(0.04045);
        let above = ((0.04045f32 + 0.055) / 1.055).powf(2.4);
        assert!((below - above).abs() < 1e-6);
    }
}
