//! Per-vertex sums of per-corner contributions, s_v = Σ_{(t, k): t_k = v} f(t)_k, the scatter
//! that area-weighted normals, their VJP and the volume gradient share, on two threads.

use std::ops::AddAssign;

/// Triangles below which one thread sums them all (a second thread's buffer costs more).
const SPLIT_ABOVE: usize = 32_768;

/// For each of `vertex_count` vertices, the sum of `contribution(t)[k]` over the corners k of
/// the triangles t at it. Large meshes are summed in two fixed halves on two threads, each into
/// its own buffer, then added: the result depends on the mesh alone, not on the thread count.
pub fn sum_at_corners<T, F>(vertex_count: usize, triangles: &[[u32; 3]], contribution: F) -> Vec<T>
where
    T: Copy + Default + AddAssign + Send,
    F: Fn(&[u32; 3]) -> [T; 3] + Sync,
{
    let sum_into = |sums: &mut Vec<T>, triangles: &[[u32; 3]]| {
        for tri in triangles {
            let values = contribution(tri);
            for (&v, value) in tri.iter().zip(values) {
                sums[v as usize] += value;
            }
        }
    };
    let mut sums = vec![T::default(); vertex_count];
    if triangles.len() <= SPLIT_ABOVE {
        sum_into(&mut sums, triangles);
        return sums;
    }
    let (first, second) = triangles.split_at(triangles.len() / 2);
    let mut other = vec![T::default(); vertex_count];
    rayon::join(
        || sum_into(&mut sums, first),
        || sum_into(&mut other, second),
    );
    sums.iter_mut().zip(other).for_each(|(s, o)| *s += o);
    sums
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Split or not, every corner's contribution lands on its vertex once.
    #[test]
    fn sums_match_a_plain_loop_on_both_sides_of_the_split() {
        for count in [10, SPLIT_ABOVE + 7] {
            let vertices = 1000u32;
            let triangles: Vec<[u32; 3]> = (0..count as u32)
                .map(|t| {
                    [
                        t % vertices,
                        (t * 7 + 1) % vertices,
                        (t * 13 + 5) % vertices,
                    ]
                })
                .collect();
            let weight = |tri: &[u32; 3]| tri.map(|v| (v as f64 + 1.0).sqrt());
            let mut expected = vec![0.0f64; vertices as usize];
            for tri in &triangles {
                for (&v, w) in tri.iter().zip(weight(tri)) {
                    expected[v as usize] += w;
                }
            }
            let sums = sum_at_corners(vertices as usize, &triangles, weight);
            for (s, e) in sums.iter().zip(&expected) {
                assert!(
                    (s - e).abs() <= 1e-12 * e.abs(),
                    "{s} vs {e} ({count} triangles)"
                );
            }
        }
    }
}
