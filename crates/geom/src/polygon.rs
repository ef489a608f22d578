//! Polygons of more than three corners (OBJ, OFF faces) cut into triangles. A fan from the
//! first corner covers a convex polygon exactly, but folds a concave one over itself (an
//! L-shaped face gets a triangle outside it and another twice inside). Ear clipping in the
//! polygon's plane cuts any simple polygon without overlap: repeatedly cut off a corner whose
//! triangle turns the polygon's way and holds no other corner.

use glam::{Vec2, Vec3};

/// The triangles of the polygon `corners` (indices into `positions`), wound as it is: a fan
/// for a convex polygon, from the first corner whose fan has no triangle of zero area (a
/// corner on a side's line, as T-junction repairs leave, gives one from the corners beside
/// it), ear clipping in the plane of its Newell normal for a concave one, and the fan from
/// the first corner where that fails (a polygon with no area, or one that crosses itself).
pub fn triangulate(positions: &[Vec3], corners: &[u32]) -> Vec<[u32; 3]> {
    let n = corners.len();
    let fan = |apex: usize| {
        (1..n - 1)
            .map(|j| [apex, apex + j, apex + j + 1].map(|k| corners[k % n]))
            .collect()
    };
    if n <= 3 {
        return fan(0);
    }
    let points: Vec<Vec3> = corners.iter().map(|&c| positions[c as usize]).collect();
    let Some(flat) = planar(&points) else {
        return fan(0);
    };
    if convex(&flat) {
        return fan(fan_apex(&flat));
    }
    match ears(&flat) {
        Some(triangles) => triangles
            .into_iter()
            .map(|t| t.map(|k| corners[k]))
            .collect(),
        None => fan(0),
    }
}

/// The first corner of the convex, counter-clockwise polygon `points` whose fan's triangles
/// all have area; the first corner where none has (each side holding two corners or more
/// between its ends).
fn fan_apex(points: &[Vec2]) -> usize {
    let n = points.len();
    (0..n)
        .find(|&apex| {
            (1..n - 1).all(|j| {
                let [a, b, c] = [apex, apex + j, apex + j + 1].map(|k| points[k % n]);
                (b - a).perp_dot(c - a) > 0.0
            })
        })
        .unwrap_or(0)
}

/// The points in the plane of their Newell normal (Newell 1972: Σ (pᵢ − pᵢ₊₁) × (pᵢ + pᵢ₊₁)),
/// so that the polygon winds counter-clockwise there; `None` for a polygon with no area.
fn planar(points: &[Vec3]) -> Option<Vec<Vec2>> {
    let n = points.len();
    let normal: Vec3 = (0..n)
        .map(|i| {
            let (p, q) = (points[i], points[(i + 1) % n]);
            (p - q).cross(p + q)
        })
        .sum();
    let normal = normal.try_normalize()?;
    let u = normal.any_orthonormal_vector();
    let v = normal.cross(u);
    Some(
        points
            .iter()
            .map(|p| Vec2::new(p.dot(u), p.dot(v)))
            .collect(),
    )
}

/// Whether the counter-clockwise polygon `points` turns left (or goes straight) at every
/// corner.
fn convex(points: &[Vec2]) -> bool {
    let n = points.len();
    (0..n).all(|i| {
        let [a, b, c] = [points[i], points[(i + 1) % n], points[(i + 2) % n]];
        (b - a).perp_dot(c - b) >= 0.0
    })
}

/// Ear clipping of the counter-clockwise polygon `points`: triangles of positions in it, or
/// `None` when no ear is left to cut (the polygon crosses itself).
fn ears(points: &[Vec2]) -> Option<Vec<[usize; 3]>> {
    let mut left: Vec<usize> = (0..points.len()).collect();
    let mut triangles = Vec::with_capacity(points.len() - 2);
    while left.len() > 3 {
        let m = left.len();
        let ear = (0..m).find(|&i| {
            let [a, b, c] = [left[(i + m - 1) % m], left[i], left[(i + 1) % m]];
            let [pa, pb, pc] = [points[a], points[b], points[c]];
            (pb - pa).perp_dot(pc - pb) > 0.0
                && left
                    .iter()
                    .filter(|&&k| k != a && k != b && k != c)
                    .all(|&k| !inside([pa, pb, pc], points[k]))
        })?;
        triangles.push([left[(ear + m - 1) % m], left[ear], left[(ear + 1) % m]]);
        left.remove(ear);
    }
    triangles.push([left[0], left[1], left[2]]);
    Some(triangles)
}

/// Whether `p` lies in the counter-clockwise triangle `[a, b, c]` or on its edges.
fn inside([a, b, c]: [Vec2; 3], p: Vec2) -> bool {
    (b - a).perp_dot(p - a) >= 0.0
        && (c - b).perp_dot(p - b) >= 0.0
        && (a - c).perp_dot(p - c) >= 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::triangle_area;

    fn area(positions: &[Vec3], triangles: &[[u32; 3]]) -> f64 {
        triangles
            .iter()
            .map(|t| triangle_area(t.map(|v| positions[v as usize])))
            .sum()
    }

    #[test]
    fn a_concave_polygon_is_cut_without_overlap() {
        // A pentagon with a notch at corner 3: area 0.6, where the fan gives 0.9.
        let positions = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.5, 0.2, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let triangles = triangulate(&positions, &[0, 1, 2, 3, 4]);
        assert_eq!(triangles.len(), 3);
        assert!((area(&positions, &triangles) - 0.6).abs() < 1e-6);
        // Each triangle keeps the polygon's winding (normal +z).
        for t in &triangles {
            let [a, b, c] = t.map(|v| positions[v as usize]);
            assert!((b - a).cross(c - a).z > 0.0, "{t:?}");
        }
    }

    #[test]
    fn convex_and_degenerate_polygons_are_fans() {
        let square = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let triangles = triangulate(&square, &[0, 1, 2, 3]);
        assert!((area(&square, &triangles) - 1.0).abs() < 1e-6);
        // A corner on the bottom side: the fan from corner 0 would hold [0, 1, 2], of no
        // area; the fan from corner 1 covers the square with three triangles of area.
        let notched = [
            Vec3::ZERO,
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::X,
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::Y,
        ];
        let triangles = triangulate(&notched, &[0, 1, 2, 3, 4]);
        assert_eq!(triangles, vec![[1, 2, 3], [1, 3, 4], [1, 4, 0]]);
        assert!((area(&notched, &triangles) - 1.0).abs() < 1e-6);
        let line = [Vec3::ZERO, Vec3::X, 2.0 * Vec3::X, 3.0 * Vec3::X];
        assert_eq!(
            triangulate(&line, &[0, 1, 2, 3]),
            vec![[0, 1, 2], [0, 2, 3]]
        );
    }
}
