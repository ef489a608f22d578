//! Longest-edge bisection (Rivara 1984) of the edges longer than a bound. Loop subdivision
//! refines every triangle alike, so a mesh tessellated unevenly — a CAD part's flat faces in a
//! few long triangles beside dense fillets, a low-poly body beside a detailed head — keeps no
//! vertices for relief where its triangles are large, however often it is refined. Bisection
//! splits only the long edges, at their midpoints: the surface stays exactly where it was, and
//! no angle falls under half the smallest one it started with. Edge flips within planes
//! ([`crate::flips`]) then widen the slivers that bisection shortens but cannot widen.

use std::collections::{HashMap, HashSet};

use glam::Vec3;

use crate::flips::flip_within_planes;
use crate::mesh::Mesh;
use crate::subdivision::{extend_linear, with_new_vertices};

/// The most rounds of bisection: each halves the longest edges, so 24 rounds take an edge to
/// 2⁻²⁴ of its length (a bound that small runs into the vertex limit first).
const MAX_ROUNDS: usize = 24;

/// A conforming bisection, recorded on one mesh and applicable to any mesh of its topology (a
/// sequence's frames share the first frame's).
#[derive(Clone, Debug, PartialEq)]
pub struct Bisection {
    /// The vertex count of the mesh it was recorded on.
    input_vertices: usize,
    /// Each new vertex's edge, numbered after the input's vertices in order; an edge may join
    /// new vertices of earlier rounds.
    parents: Vec<(u32, u32)>,
    /// The bisected triangles, wound as their input triangles.
    triangles: Vec<[u32; 3]>,
    /// The input triangle each bisected triangle lies in, or after a flip one of the two
    /// joinable ones of a plane it spans.
    origins: Vec<u32>,
}

impl Bisection {
    /// Splits the edges of `mesh` longer than `longest` at their midpoints, in rounds: each marks
    /// the long edges, then (the closure that keeps the mesh conforming) the longest edge of every
    /// triangle with a marked edge, and splits each such triangle first across its longest edge,
    /// then each child across its marked outer edge. Stops when no edge is longer than
    /// `longest`, or before a round would take the mesh over `vertex_limit` vertices. Then
    /// flips edges towards Delaunay within planes, between triangles within input triangles t
    /// and u only where `joinable(t, u)` (a flipped pair keeps its two input triangles).
    pub fn of(
        mesh: &Mesh,
        longest: f32,
        vertex_limit: usize,
        joinable: impl Fn(u32, u32) -> bool,
    ) -> Self {
        let mut positions = mesh.positions.clone();
        let mut triangles = mesh.triangles.clone();
        let mut origins: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut parents = Vec::new();
        for _ in 0..MAX_ROUNDS {
            let Some(round) = Round::of(&positions, &triangles, longest) else {
                break;
            };
            if positions.len() + round.parents.len() > vertex_limit {
                break;
            }
            positions = extend_linear(&positions, &round.parents);
            parents.extend(round.parents);
            origins = round.within.iter().map(|&t| origins[t as usize]).collect();
            triangles = round.triangles;
        }
        flip_within_planes(&positions, &mut triangles, |i, j| {
            joinable(origins[i], origins[j])
        });
        Self {
            input_vertices: mesh.positions.len(),
            parents,
            triangles,
            origins,
        }
    }

    /// `mesh` bisected: positions, colours, velocities and scalar attributes of each new vertex
    /// the mean of its edge's two ends (linear along the edge, as the surface is).
    ///
    /// Panics when `mesh` has another vertex count than the mesh the bisection was recorded on.
    pub fn applied(&self, mesh: &Mesh) -> Mesh {
        assert_eq!(
            mesh.positions.len(),
            self.input_vertices,
            "a bisection applied to a mesh of another topology"
        );
        with_new_vertices(mesh, &self.parents, self.triangles.clone())
    }

    /// The input triangle each bisected triangle lies in (or, flipped, one of the two it spans).
    pub fn origins(&self) -> &[u32] {
        &self.origins
    }

    /// How many vertices the bisection adds.
    pub fn added_vertices(&self) -> usize {
        self.parents.len()
    }
}

/// One round: the new vertices' edges, the triangles after it, and the triangle of the round's
/// input that each lies in.
struct Round {
    parents: Vec<(u32, u32)>,
    triangles: Vec<[u32; 3]>,
    within: Vec<u32>,
}

/// Edge (k, k + 1) of a triangle, smaller index first.
fn side(tri: &[u32; 3], k: usize) -> (u32, u32) {
    let (a, b) = (tri[k], tri[(k + 1) % 3]);
    (a.min(b), a.max(b))
}

/// The corner k whose edge (k, k + 1) is the triangle's longest; ties go to the smaller edge
/// key, so that two triangles sharing an edge judge it alike.
fn longest_side(positions: &[Vec3], tri: &[u32; 3]) -> usize {
    let length = |k: usize| {
        let (a, b) = side(tri, k);
        positions[a as usize].distance_squared(positions[b as usize])
    };
    (0..3)
        .max_by(|&i, &j| {
            length(i)
                .total_cmp(&length(j))
                .then_with(|| side(tri, j).cmp(&side(tri, i)))
        })
        .expect("three sides")
}

impl Round {
    /// The round that splits the edges of `triangles` longer than `longest`; `None` when there
    /// are none.
    fn of(positions: &[Vec3], triangles: &[[u32; 3]], longest: f32) -> Option<Self> {
        let bound = longest * longest;
        let mut marked: HashSet<(u32, u32)> = triangles
            .iter()
            .flat_map(|tri| (0..3).map(move |k| side(tri, k)))
            .filter(|&(a, b)| positions[a as usize].distance_squared(positions[b as usize]) > bound)
            .collect();
        if marked.is_empty() {
            return None;
        }
        let longest_sides: Vec<usize> = triangles
            .iter()
            .map(|tri| longest_side(positions, tri))
            .collect();
        close_under_longest_sides(triangles, &longest_sides, &mut marked);
        let midpoints = number_midpoints(positions.len() as u32, triangles, &marked);
        let mut round = Self {
            parents: midpoints.order,
            triangles: Vec::with_capacity(triangles.len() * 2),
            within: Vec::with_capacity(triangles.len() * 2),
        };
        for (t, tri) in triangles.iter().enumerate() {
            let children = split_triangle(tri, longest_sides[t], &midpoints.of_edge);
            round
                .within
                .extend(std::iter::repeat_n(t as u32, children.len()));
            round.triangles.extend(children);
        }
        Some(round)
    }
}

/// Marks the longest side of every triangle that has a marked side, until no triangle has a
/// marked side without its longest: then each triangle splits first across its longest side,
/// and both triangles at a marked edge split it.
fn close_under_longest_sides(
    triangles: &[[u32; 3]],
    longest_sides: &[usize],
    marked: &mut HashSet<(u32, u32)>,
) {
    let mut at_edge: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            at_edge.entry(side(tri, k)).or_default().push(t as u32);
        }
    }
    let mut pending: Vec<u32> = marked.iter().flat_map(|e| at_edge[e].clone()).collect();
    while let Some(t) = pending.pop() {
        let longest = side(&triangles[t as usize], longest_sides[t as usize]);
        if marked.insert(longest) {
            pending.extend(&at_edge[&longest]);
        }
    }
}

/// The marked edges' new vertices, numbered from `first` in the order the triangles meet them.
struct Midpoints {
    of_edge: HashMap<(u32, u32), u32>,
    order: Vec<(u32, u32)>,
}

fn number_midpoints(first: u32, triangles: &[[u32; 3]], marked: &HashSet<(u32, u32)>) -> Midpoints {
    let mut midpoints = Midpoints {
        of_edge: HashMap::with_capacity(marked.len()),
        order: Vec::with_capacity(marked.len()),
    };
    for tri in triangles {
        for k in 0..3 {
            let edge = side(tri, k);
            if marked.contains(&edge) && !midpoints.of_edge.contains_key(&edge) {
                midpoints
                    .of_edge
                    .insert(edge, first + midpoints.order.len() as u32);
                midpoints.order.push(edge);
            }
        }
    }
    midpoints
}

/// Triangle abc, whose longest side is (a, b) after rotating by `longest`, split at the midpoint
/// m of ab into amc and mbc if ab is marked, and each of those again at the midpoint of its
/// outer side (ca, bc) if that is marked; wound as abc. Unsplit when ab is not marked (then, by
/// the closure, no side is).
fn split_triangle(
    tri: &[u32; 3],
    longest: usize,
    midpoint: &HashMap<(u32, u32), u32>,
) -> Vec<[u32; 3]> {
    let [a, b, c] = [0, 1, 2].map(|k| tri[(longest + k) % 3]);
    let mid = |i: u32, j: u32| midpoint.get(&(i.min(j), i.max(j))).copied();
    let Some(m) = mid(a, b) else {
        return vec![*tri];
    };
    let mut children = Vec::with_capacity(4);
    match mid(c, a) {
        Some(n) => children.extend([[c, n, m], [n, a, m]]),
        None => children.push([a, m, c]),
    }
    match mid(b, c) {
        Some(q) => children.extend([[b, q, m], [q, c, m]]),
        None => children.push([m, b, c]),
    }
    children
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{signed_volume, smallest_angle, surface_area, triangle_area};
    use crate::shapes::{self, icosphere};
    use crate::subdivision::longest_edge_length as longest_edge;
    use crate::topology::edges;

    fn uneven_cube() -> Mesh {
        shapes::uneven_cube(12)
    }

    #[test]
    fn the_uneven_cube_is_closed_and_outward() {
        let cube = uneven_cube();
        assert!(edges(&cube.triangles).iter().all(|e| e.opposite.len() == 2));
        assert!((signed_volume(&cube.positions, &cube.triangles) - 1.0).abs() < 1e-5);
    }

    /// Every edge ends at most `longest` long; the surface (area, enclosed volume, orientation)
    /// is where it was; the mesh stays closed and conforming (each edge between two
    /// triangles); no angle is under half the smallest input angle (Rivara's bound).
    #[test]
    fn long_edges_split_and_the_surface_stays() {
        let cube = uneven_cube();
        let longest = 0.15;
        let bisection = Bisection::of(&cube, longest, usize::MAX, |_, _| true);
        let split = bisection.applied(&cube);
        assert!(longest_edge(&split) <= longest, "{}", longest_edge(&split));
        assert!(
            edges(&split.triangles)
                .iter()
                .all(|e| e.opposite.len() == 2)
        );
        assert!((surface_area(&split) - 6.0).abs() < 1e-4);
        assert!((signed_volume(&split.positions, &split.triangles) - 1.0).abs() < 1e-5);
        assert!(smallest_angle(&split) >= 0.5 * smallest_angle(&cube) - 1e-4);
        assert_eq!(
            split.positions.len(),
            cube.positions.len() + bisection.added_vertices()
        );
        // The grid's triangles (sides 1/12, diagonals 0.118) are left whole: the slivers split
        // their own long edges, and the closure never reaches the grid's short ones.
        let mut children = vec![0; cube.triangles.len()];
        bisection
            .origins()
            .iter()
            .for_each(|&t| children[t as usize] += 1);
        let grid = 2..2 + 2 * 12 * 12;
        assert!(grid.clone().all(|t| children[t] == 1));
        assert!(children.iter().skip(grid.end).all(|&c| c > 1));
    }

    #[test]
    fn a_mesh_finer_than_the_bound_is_unchanged() {
        let sphere = icosphere(2);
        let bisection = Bisection::of(&sphere, 1.01 * longest_edge(&sphere), usize::MAX, |_, _| {
            true
        });
        assert_eq!(bisection.added_vertices(), 0);
        assert_eq!(bisection.applied(&sphere), sphere);
        let identity: Vec<u32> = (0..sphere.triangles.len() as u32).collect();
        assert_eq!(bisection.origins(), &identity[..]);
    }

    /// Without flips, each bisected triangle lies inside its input triangle: its corners'
    /// barycentric coordinates in it are all in [0, 1], and their areas add up to the input's.
    #[test]
    fn origins_name_the_input_triangle() {
        let cube = uneven_cube();
        let bisection = Bisection::of(&cube, 0.2, usize::MAX, |_, _| false);
        let split = bisection.applied(&cube);
        let mut area = vec![0.0f64; cube.triangles.len()];
        for (t, &origin) in bisection.origins().iter().enumerate() {
            let [a, b, c] = cube.corners(origin as usize);
            let whole = triangle_area([a, b, c]);
            for p in split.corners(t) {
                let weights = [
                    triangle_area([p, b, c]),
                    triangle_area([a, p, c]),
                    triangle_area([a, b, p]),
                ];
                assert!((weights.iter().sum::<f64>() - whole).abs() < 1e-5 * whole);
            }
            area[origin as usize] += triangle_area(split.corners(t));
        }
        for (t, area) in area.iter().enumerate() {
            let whole = triangle_area(cube.corners(t));
            assert!((area - whole).abs() < 1e-5 * whole, "triangle {t}");
        }
    }

    /// Recorded on one frame, the same splits apply to another of its topology, each new
    /// vertex at the middle of its edge there, and every per-vertex quantity linear along it.
    #[test]
    fn applied_to_another_frame_and_its_attributes() {
        let cube = uneven_cube();
        let bisection = Bisection::of(&cube, 0.25, usize::MAX, |_, _| true);
        let mut frame = cube.clone();
        let skew = |p: Vec3| Vec3::new(p.x + 0.5 * p.z, 2.0 * p.y, p.z);
        frame.positions.iter_mut().for_each(|p| *p = skew(*p));
        frame.colors = Some(cube.positions.iter().map(|&p| p * 0.5).collect());
        frame
            .attributes
            .insert("mask".into(), cube.positions.iter().map(|p| p.x).collect());
        let split = bisection.applied(&frame);
        let reference = bisection.applied(&cube);
        assert_eq!(split.triangles, reference.triangles);
        let colors = split.colors.as_ref().unwrap();
        let mask = &split.attributes["mask"];
        for (v, &p) in reference.positions.iter().enumerate() {
            assert!(split.positions[v].distance(skew(p)) < 1e-5);
            assert!(colors[v].distance(p * 0.5) < 1e-6);
            assert!((mask[v] - p.x).abs() < 1e-6);
        }
    }

    /// Hash maps iterate in another order in every run; the bisection and its flips do not
    /// depend on it.
    #[test]
    fn the_same_mesh_bisects_alike_every_time() {
        let cube = shapes::uneven_cube(24);
        let first = Bisection::of(&cube, 0.1, usize::MAX, |_, _| true);
        for _ in 0..3 {
            assert_eq!(Bisection::of(&cube, 0.1, usize::MAX, |_, _| true), first);
        }
    }

    #[test]
    fn the_vertex_limit_stops_the_rounds() {
        let cube = uneven_cube();
        let limit = cube.positions.len() + 60;
        let bisection = Bisection::of(&cube, 0.01, limit, |_, _| true);
        let split = bisection.applied(&cube);
        assert!(split.positions.len() <= limit);
        assert!(
            edges(&split.triangles)
                .iter()
                .all(|e| e.opposite.len() == 2)
        );
    }
}
