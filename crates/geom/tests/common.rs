//! Shared helpers for the geometry tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// A file under the project's `assets/`.
pub fn asset(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(relative)
}

/// Deterministic pseudo-random numbers in [−1, 1) for test inputs (SplitMix64).
pub struct TestRng(pub u64);

impl TestRng {
    pub fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    pub fn vec3(&mut self) -> glam::Vec3 {
        glam::Vec3::new(self.next_f32(), self.next_f32(), self.next_f32())
    }
}

/// Every position of `mesh` moved by up to `amount` in each coordinate, so that no symmetry
/// hides an error.
pub fn jittered(
    mut mesh: meshstyle_geom::Mesh,
    rng: &mut TestRng,
    amount: f32,
) -> meshstyle_geom::Mesh {
    mesh.positions
        .iter_mut()
        .for_each(|p| *p += rng.vec3() * amount);
    mesh
}
