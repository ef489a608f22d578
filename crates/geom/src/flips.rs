//! Lawson's edge flips towards a Delaunay triangulation, within planes: where two triangles of
//! one plane form a convex quadrilateral and the angles opposite their shared edge add up to
//! more than π, the quadrilateral's other diagonal replaces that edge. The surface stays exactly
//! where it was, and the slivers of a fan (the flat faces of a CAD export, which bisection
//! shortens but cannot widen) become triangles of fair shape.

use std::collections::{HashMap, HashSet};

use glam::Vec3;

/// Two triangles lie in one plane when their normals differ by less than this (radians; 0.5°).
const PLANE_ANGLE: f32 = 0.0087;

/// The opposite angles must exceed π by this much (radians) for a flip, so that the two
/// diagonals of a square (both exactly π) do not flip back and forth.
const DELAUNAY_SLACK: f32 = 1e-4;

/// The most flips per triangle: Lawson's algorithm ends in a plane, and this bounds it on
/// surfaces that are planar only to within [`PLANE_ANGLE`].
const FLIPS_PER_TRIANGLE: usize = 20;

/// Flips the edges of `triangles` (consistently wound, over `positions`) towards Delaunay
/// within planes, between triangles i and j only where `joinable(i, j)`; a flipped pair keeps
/// its two indices. Non-manifold edges, and the quadrilaterals around them, are left. Returns
/// how many edges were flipped.
pub fn flip_within_planes(
    positions: &[Vec3],
    triangles: &mut [[u32; 3]],
    joinable: impl Fn(usize, usize) -> bool,
) -> usize {
    let mut edges = HalfEdges::of(triangles);
    // In the triangles' order, not the map's: the flips' order decides between the Delaunay
    // triangulations of cocircular points, and the result must not change from run to run.
    let mut pending: Vec<(u32, u32)> = triangles
        .iter()
        .flat_map(|tri| (0..3).map(move |k| (tri[k], tri[(k + 1) % 3])))
        .filter(|&(a, b)| a < b)
        .collect();
    let mut flips = 0;
    while let Some((a, b)) = pending.pop() {
        if flips >= FLIPS_PER_TRIANGLE * triangles.len() {
            break;
        }
        let Some(quad) = edges.quad(triangles, a, b) else {
            continue;
        };
        if joinable(quad.first, quad.second) && should_flip(positions, &quad) {
            edges.flip(triangles, &quad);
            pending.extend([(a, quad.d), (quad.d, b), (b, quad.c), (quad.c, a)]);
            flips += 1;
        }
    }
    flips
}

/// Triangles `first` = (a, b, c) and `second` = (b, a, d), in some rotation, around edge ab.
struct Quad {
    first: usize,
    second: usize,
    a: u32,
    b: u32,
    c: u32,
    d: u32,
}

/// Each directed edge's triangle, and the edges that are not manifold (on more than two
/// triangles, or twice the same way round), left alone.
struct HalfEdges {
    at: HashMap<(u32, u32), usize>,
    irregular: HashSet<(u32, u32)>,
}

impl HalfEdges {
    fn of(triangles: &[[u32; 3]]) -> Self {
        let mut at = HashMap::with_capacity(triangles.len() * 3);
        let mut uses: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 3 / 2);
        let mut irregular = HashSet::new();
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let edge = (tri[k], tri[(k + 1) % 3]);
                let count = uses.entry(undirected(edge)).or_default();
                *count += 1;
                if at.insert(edge, t).is_some() || *count > 2 {
                    irregular.insert(undirected(edge));
                }
            }
        }
        Self { at, irregular }
    }

    /// The quadrilateral around ab, if ab is shared by two triangles wound against each other,
    /// it and the four edges around it are manifold, and the diagonal cd is not an edge
    /// already.
    fn quad(&self, triangles: &[[u32; 3]], a: u32, b: u32) -> Option<Quad> {
        let (&first, &second) = (self.at.get(&(a, b))?, self.at.get(&(b, a))?);
        let third = |t: usize| {
            let tri = triangles[t];
            tri.into_iter().find(|&v| v != a && v != b)
        };
        let (c, d) = (third(first)?, third(second)?);
        let around = [(a, b), (b, c), (c, a), (a, d), (d, b)];
        let regular = around
            .iter()
            .all(|&e| !self.irregular.contains(&undirected(e)));
        let new_edge = self.at.contains_key(&(c, d)) || self.at.contains_key(&(d, c));
        (c != d && regular && !new_edge).then_some(Quad {
            first,
            second,
            a,
            b,
            c,
            d,
        })
    }

    /// Replaces ab by cd: `first` becomes (a, d, c), `second` (d, b, c), wound as before.
    fn flip(&mut self, triangles: &mut [[u32; 3]], q: &Quad) {
        triangles[q.first] = [q.a, q.d, q.c];
        triangles[q.second] = [q.d, q.b, q.c];
        self.at.remove(&(q.a, q.b));
        self.at.remove(&(q.b, q.a));
        for (edge, t) in [
            ((q.a, q.d), q.first),
            ((q.d, q.c), q.first),
            ((q.c, q.a), q.first),
            ((q.d, q.b), q.second),
            ((q.b, q.c), q.second),
            ((q.c, q.d), q.second),
        ] {
            self.at.insert(edge, t);
        }
    }
}

fn undirected((a, b): (u32, u32)) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Whether the quadrilateral is planar, convex (both new triangles face as the old ones) and
/// not Delaunay across ab (its angles at c and d add up to more than π).
fn should_flip(positions: &[Vec3], q: &Quad) -> bool {
    let [a, b, c, d] = [q.a, q.b, q.c, q.d].map(|v| positions[v as usize]);
    let first = (b - a).cross(c - a);
    let second = (a - b).cross(d - b);
    if first.length_squared() == 0.0 || second.length_squared() == 0.0 {
        return false;
    }
    let planar = first.angle_between(second) < PLANE_ANGLE;
    let convex = (d - a).cross(c - a).dot(first) > 0.0 && (b - d).cross(c - d).dot(first) > 0.0;
    let opposite = (a - c).angle_between(b - c) + (a - d).angle_between(b - d);
    planar && convex && opposite > std::f32::consts::PI + DELAUNAY_SLACK
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{smallest_angle, surface_area, triangle_area};
    use crate::mesh::Mesh;
    use crate::topology::edges;

    /// A fan of `n` slivers from (0, 0) to the far side of the unit square, x = 1.
    fn fan(n: u32) -> Mesh {
        let mut positions = vec![Vec3::ZERO];
        positions.extend((0..=n).map(|k| Vec3::new(1.0, k as f32 / n as f32, 0.0)));
        let triangles = (1..=n).map(|k| [0, k, k + 1]).collect();
        Mesh::new(positions, triangles)
    }

    /// A fan bisected along its long edges (midpoints of the spokes) flips to Delaunay: the
    /// same area, every triangle still facing +z, the smallest angle no smaller (Delaunay's
    /// max–min property in a convex domain), and no edge left that a flip would improve.
    #[test]
    fn slivers_in_a_plane_flip_towards_delaunay() {
        let mut mesh = fan(8);
        let spokes = mesh.positions.len() as u32;
        for k in 1..spokes {
            let mid = mesh.positions[k as usize] * 0.5;
            mesh.positions.push(mid);
        }
        // Each sliver (0, k, k+1) split at its spokes' midpoints m_k, m_{k+1}.
        let mid = |k: u32| spokes + k - 1;
        mesh.triangles = (1..spokes - 1)
            .flat_map(|k| {
                [
                    [0, mid(k), mid(k + 1)],
                    [mid(k), k, k + 1],
                    [mid(k), k + 1, mid(k + 1)],
                ]
            })
            .collect();
        let before = smallest_angle(&mesh);
        let area = surface_area(&mesh);
        let flips = flip_within_planes(&mesh.positions, &mut mesh.triangles, |_, _| true);
        assert!(flips > 0);
        assert!(
            smallest_angle(&mesh) >= before,
            "{} vs {before}",
            smallest_angle(&mesh)
        );
        assert!((surface_area(&mesh) - area).abs() < 1e-6);
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.corners(t);
            assert!((b - a).cross(c - a).z > 0.0, "triangle {t} faces +z");
        }
        assert!(edges(&mesh.triangles).iter().all(|e| e.opposite.len() <= 2));
        let again = flip_within_planes(&mesh.positions, &mut mesh.triangles, |_, _| true);
        assert_eq!(again, 0, "Delaunay within the plane");
    }

    /// Two slivers across a fold, or where `joinable` refuses, stay; a square's two right
    /// triangles are Delaunay already.
    #[test]
    fn folds_refused_pairs_and_squares_stay() {
        let thin = |z: f32| {
            let positions = vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.5, 0.05, z),
                Vec3::new(0.5, -0.05, z),
            ];
            Mesh::new(positions, vec![[0, 1, 2], [1, 0, 3]])
        };
        let mut flat = thin(0.0);
        let mut refused = flat.triangles.clone();
        assert_eq!(
            flip_within_planes(&flat.positions, &mut refused, |_, _| false),
            0
        );
        assert_eq!(
            flip_within_planes(&flat.positions, &mut flat.triangles, |_, _| true),
            1
        );
        let area = triangle_area(flat.corners(0)) + triangle_area(flat.corners(1));
        assert!((area - 0.05).abs() < 1e-6, "{area}");
        assert_eq!(flat.triangles, vec![[0, 3, 2], [3, 1, 2]]);
        let mut folded = thin(0.01);
        assert_eq!(
            flip_within_planes(&folded.positions, &mut folded.triangles, |_, _| true),
            0
        );
        let mut square = Mesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)],
            vec![[0, 1, 3], [0, 3, 2]],
        );
        assert_eq!(
            flip_within_planes(&square.positions, &mut square.triangles, |_, _| true),
            0
        );
    }
}
