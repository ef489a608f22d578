//! Eight columns at a time for the Winograd transforms: [`Lanes`], eight `f32` that add,
//! subtract and scale element-wise (one AVX register where the caller is compiled for AVX2),
//! and [`map_columns`], which applies a [`ColumnMap`] to every column of a few row slices, eight
//! columns per step and the rest one by one. The arithmetic per value is the same in both, so
//! the results do not depend on the width.

use std::ops::{Add, Mul, Sub};

/// Whether the CPU has AVX2 and FMA, for which the hot loops (the Winograd transforms, the
/// nearest-neighbour search's argmax) are compiled a second time (runtime dispatch: the build
/// targets baseline x86-64).
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Values per [`Lanes`].
pub const LANES: usize = 8;

/// Eight `f32` with element-wise arithmetic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes(pub [f32; LANES]);

impl Lanes {
    /// The first eight values of `values`.
    #[inline(always)]
    pub fn load(values: &[f32]) -> Self {
        Self(values[..LANES].try_into().expect("eight values"))
    }

    /// Into the first eight values of `values`.
    #[inline(always)]
    pub fn store(self, values: &mut [f32]) {
        values[..LANES].copy_from_slice(&self.0);
    }

    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f32, f32) -> f32) -> Self {
        Self(std::array::from_fn(|l| f(self.0[l], other.0[l])))
    }
}

impl Add for Lanes {
    type Output = Self;
    #[inline(always)]
    fn add(self, other: Self) -> Self {
        self.zip(other, |a, b| a + b)
    }
}

impl Sub for Lanes {
    type Output = Self;
    #[inline(always)]
    fn sub(self, other: Self) -> Self {
        self.zip(other, |a, b| a - b)
    }
}

impl Mul<f32> for Lanes {
    type Output = Self;
    #[inline(always)]
    fn mul(self, factor: f32) -> Self {
        Self(self.0.map(|a| a * factor))
    }
}

/// What the transforms compute with: one value, or eight.
pub trait Sample: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<f32, Output = Self> {}

impl Sample for f32 {}

impl Sample for Lanes {}

/// A map from I values of a column to O values, the same for any [`Sample`].
pub trait ColumnMap<const I: usize, const O: usize> {
    fn apply<T: Sample>(&self, column: [T; I]) -> [T; O];
}

/// outputs[k][t] = map(inputs[0][t], …, inputs[I − 1][t])[k] for t < len.
#[inline(always)]
pub fn map_columns<const I: usize, const O: usize>(
    map: &impl ColumnMap<I, O>,
    inputs: [&[f32]; I],
    outputs: &mut [&mut [f32]; O],
    len: usize,
) {
    let wide = len - len % LANES;
    for t in (0..wide).step_by(LANES) {
        let values = map.apply(std::array::from_fn(|i| Lanes::load(&inputs[i][t..])));
        for (output, value) in outputs.iter_mut().zip(values) {
            value.store(&mut output[t..]);
        }
    }
    for t in wide..len {
        let values = map.apply(std::array::from_fn(|i| inputs[i][t]));
        for (output, value) in outputs.iter_mut().zip(values) {
            output[t] = value;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (a + b, a − b, 3a).
    struct SumDifferenceTriple;

    impl ColumnMap<2, 3> for SumDifferenceTriple {
        fn apply<T: Sample>(&self, [a, b]: [T; 2]) -> [T; 3] {
            [a + b, a - b, a * 3.0]
        }
    }

    #[test]
    fn every_column_is_mapped_in_the_wide_and_the_narrow_part() {
        for len in [0, 5, 8, 19] {
            let a: Vec<f32> = (0..len).map(|t| t as f32 * 0.5).collect();
            let b: Vec<f32> = (0..len).map(|t| 10.0 - t as f32).collect();
            let (mut sum, mut difference, mut triple) = (
                vec![f32::NAN; len],
                vec![f32::NAN; len],
                vec![f32::NAN; len],
            );
            map_columns(
                &SumDifferenceTriple,
                [&a, &b],
                &mut [&mut sum, &mut difference, &mut triple],
                len,
            );
            for t in 0..len {
                assert_eq!(sum[t], a[t] + b[t], "sum at {t} of {len}");
                assert_eq!(difference[t], a[t] - b[t], "difference at {t} of {len}");
                assert_eq!(triple[t], a[t] * 3.0, "triple at {t} of {len}");
            }
        }
    }
}
