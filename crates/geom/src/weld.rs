//! Welding coincident vertices. Files that store a vertex per face corner (triangle soups from
//! STL-style exporters, or a vertex per UV or normal seam) describe a surface that holds
//! together only by position: the Laplacian of Eq. 3 sees each triangle as a part of its own,
//! and a displacement along the normals tears them apart. Welding merges the vertices whose
//! positions agree to within [`TOLERANCE`] of the used vertices' bounding-box diagonal (at most
//! [`EDGE_TOLERANCE`] of the median edge) in every frame given (exporters that compute a shared vertex twice, or a UV sphere's pole written as
//! ±1.2e-16, round the copies differently), keeping the first of each with its colour and
//! attributes (a per-face colour stored per corner gives way to one colour per
//! vertex: a surface torn along every colour seam would be worse), and drops the triangles
//! that merging collapses. Vertices that no triangle uses are dropped too: they are not part
//! of the surface, yet they would stretch its bounding sphere and with it every view's
//! framing.

use std::collections::HashMap;

use glam::Vec3;

use crate::measure::surface_bounding_box;
use crate::mesh::Mesh;

/// Which input vertex each welded vertex is, and which welded vertex each input vertex became.
#[derive(Clone, Debug, PartialEq)]
pub struct Welding {
    /// The input vertex each welded vertex keeps (the first used one at its position).
    kept: Vec<u32>,
    /// The welded vertex of each input vertex ([`UNUSED`] for those no triangle uses).
    merged_into: Vec<u32>,
    /// How many input vertices no triangle uses.
    unused: usize,
}

/// `merged_into` of a vertex that no triangle uses.
const UNUSED: u32 = u32::MAX;

/// How near two vertices must be to merge, as a share of the diagonal of the first frame's
/// used vertices' bounding box: some sixteen float32 steps, a thousandth of the mean edge of a
/// million-vertex mesh.
pub const TOLERANCE: f32 = 1e-6;

/// The most the tolerance may be, as a share of the median edge: parts far apart beside their
/// size (two copies of a model 10⁵ apart) stretch the diagonal, and a tolerance from it alone
/// would weld distinct vertices of each part into one.
pub const EDGE_TOLERANCE: f32 = 1e-2;

impl Welding {
    /// The welding of `frames`, which share one vertex numbering: each used vertex, in order,
    /// merges into the first kept vertex within the tolerance of it in every frame, or is kept.
    pub fn of_frames(frames: &[Mesh]) -> Self {
        let n = frames.first().map_or(0, |f| f.positions.len());
        let mut used = vec![false; n];
        for &v in frames
            .first()
            .iter()
            .flat_map(|f| f.triangles.iter().flatten())
        {
            used[v as usize] = true;
        }
        let mut grid = Grid::of(frames);
        let mut kept = Vec::new();
        let merged_into = (0..n)
            .map(|v| {
                if !used[v] {
                    return UNUSED;
                }
                let cell = grid.cell(frames[0].positions[v]);
                grid.kept_near(frames, v, cell).unwrap_or_else(|| {
                    grid.insert(cell, v, kept.len() as u32);
                    kept.push(v as u32);
                    kept.len() as u32 - 1
                })
            })
            .collect();
        Self {
            kept,
            merged_into,
            unused: used.iter().filter(|&&u| !u).count(),
        }
    }

    /// The welding of one mesh.
    pub fn of(mesh: &Mesh) -> Self {
        Self::of_frames(std::slice::from_ref(mesh))
    }

    /// How many input vertices merge into another.
    pub fn merged_count(&self) -> usize {
        self.merged_into.len() - self.unused - self.kept.len()
    }

    /// How many input vertices no triangle uses (dropped).
    pub fn unused_count(&self) -> usize {
        self.unused
    }

    /// `mesh` (of the input's numbering) with its coincident vertices merged: the kept
    /// vertices' positions and attributes, triangles renumbered, collapsed ones dropped.
    pub fn mesh(&self, mesh: &Mesh) -> Mesh {
        let pick = |values: &[Vec3]| -> Vec<Vec3> {
            self.kept.iter().map(|&v| values[v as usize]).collect()
        };
        Mesh {
            positions: pick(&mesh.positions),
            triangles: self.triangles(&mesh.triangles),
            colors: mesh.colors.as_deref().map(pick),
            velocities: mesh.velocities.as_deref().map(pick),
            attributes: mesh
                .attributes
                .iter()
                .map(|(name, values)| (name.clone(), self.values(values)))
                .collect(),
        }
    }

    /// Per-vertex `values` of the input's numbering averaged over each welded vertex's inputs
    /// (for values that belong to the faces around a vertex, such as an STL facet's colour,
    /// rather than to the vertex itself).
    pub fn mean(&self, values: &[Vec3]) -> Vec<Vec3> {
        let mut sums = vec![(Vec3::ZERO, 0u32); self.kept.len()];
        for (&welded, value) in self.merged_into.iter().zip(values) {
            if welded != UNUSED {
                let sum = &mut sums[welded as usize];
                *sum = (sum.0 + *value, sum.1 + 1);
            }
        }
        sums.into_iter().map(|(sum, n)| sum / n as f32).collect()
    }

    /// Per-vertex weights of the input's numbering, each welded vertex the largest of those
    /// merged into it: a user mask's protection (1 keeps the input) on any copy of a vertex
    /// protects the vertex, whichever copy comes first in the file.
    pub fn largest(&self, values: &[f32]) -> Vec<f32> {
        let mut largest = vec![f32::NEG_INFINITY; self.kept.len()];
        for (&welded, &value) in self.merged_into.iter().zip(values) {
            if welded != UNUSED {
                let slot = &mut largest[welded as usize];
                *slot = slot.max(value);
            }
        }
        largest
    }

    /// Per-vertex `values` of the input's numbering, at the kept vertices.
    pub fn values(&self, values: &[f32]) -> Vec<f32> {
        self.kept.iter().map(|&v| values[v as usize]).collect()
    }

    /// `triangles` renumbered, without those whose corners merged.
    fn triangles(&self, triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
        triangles
            .iter()
            .map(|t| t.map(|v| self.merged_into[v as usize]))
            .filter(|[a, b, c]| a != b && b != c && c != a)
            .collect()
    }
}

/// The kept vertices hashed by the first frame's cell of side ε (the tolerance times the
/// diagonal of the used vertices' bounding box, so that a stray unused vertex far away cannot
/// widen it): a vertex within ε of another lies in its cell or one of the 26 around it.
struct Grid {
    epsilon: f32,
    cells: HashMap<[i64; 3], Vec<(u32, u32)>>,
}

/// The median length of the triangles' edges (each triangle's three, shared ones counted
/// twice), 0 for a mesh without triangles.
fn median_edge(mesh: &Mesh) -> f32 {
    let p = &mesh.positions;
    let mut lengths: Vec<f32> = mesh
        .triangles
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(a, b)| p[a as usize].distance(p[b as usize]))
        .collect();
    crate::measure::median(&mut lengths).unwrap_or(0.0)
}

impl Grid {
    fn of(frames: &[Mesh]) -> Self {
        let diagonal = frames
            .first()
            .and_then(surface_bounding_box)
            .map_or(0.0, |(lo, hi)| (hi - lo).length());
        let median = frames.first().map_or(0.0, median_edge);
        let epsilon = match TOLERANCE * diagonal {
            e if median > 0.0 => e.min(EDGE_TOLERANCE * median),
            e => e,
        };
        // A mesh of no size (or not finite, which validation rejects) welds exact copies only.
        Self {
            epsilon: if epsilon.is_finite() {
                epsilon.max(f32::MIN_POSITIVE)
            } else {
                f32::MIN_POSITIVE
            },
            cells: HashMap::new(),
        }
    }

    fn cell(&self, p: Vec3) -> [i64; 3] {
        (p / self.epsilon).floor().as_i64vec3().to_array()
    }

    /// The welded index of the first kept vertex within ε of vertex `v` (first frame's cell
    /// `cell`) in every frame.
    fn kept_near(&self, frames: &[Mesh], v: usize, [x, y, z]: [i64; 3]) -> Option<u32> {
        let near = |w: u32| {
            frames
                .iter()
                .all(|f| f.positions[v].distance(f.positions[w as usize]) <= self.epsilon)
        };
        (-1..=1)
            .flat_map(|dx| {
                (-1..=1).flat_map(move |dy| {
                    (-1..=1).map(move |dz| {
                        [(x, dx), (y, dy), (z, dz)].map(|(c, d)| c.saturating_add(d))
                    })
                })
            })
            .filter_map(|cell| self.cells.get(&cell))
            .flatten()
            .filter(|&&(input, _)| near(input))
            .map(|&(_, welded)| welded)
            .min()
    }

    /// Keeps input vertex `v`, of cell `cell`, as welded vertex `welded`.
    fn insert(&mut self, cell: [i64; 3], v: usize, welded: u32) {
        self.cells.entry(cell).or_default().push((v as u32, welded));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    /// Every triangle with corners of its own, at the same positions as `mesh`'s.
    fn soup(mesh: &Mesh) -> Mesh {
        let positions = mesh
            .triangles
            .iter()
            .flat_map(|t| t.map(|v| mesh.positions[v as usize]))
            .collect();
        let triangles = (0..mesh.triangles.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        Mesh::new(positions, triangles)
    }

    /// A welded vertex takes the largest weight of its copies, in whichever order they come
    /// (a weight falling, then rising, along the file: neither the first nor the last copy).
    #[test]
    fn welded_weights_take_the_largest_copy() {
        let soup = soup(&shapes::icosphere(1));
        let welding = Welding::of(&soup);
        let n = soup.positions.len();
        let weights: Vec<f32> = (0..n).map(|i| (i as f32 - n as f32 / 2.0).abs()).collect();
        let largest = welding.largest(&weights);
        for (v, &w) in largest.iter().enumerate() {
            let copies = (0..n).filter(|&i| welding.merged_into[i] == v as u32);
            let expected = copies.map(|i| weights[i]).fold(f32::MIN, f32::max);
            assert_eq!(w, expected, "vertex {v}");
        }
        let first = welding.values(&weights);
        assert!(first.iter().zip(&largest).all(|(f, l)| f <= l));
        assert!(
            first.iter().zip(&largest).any(|(f, l)| f < l),
            "the first copy is not it"
        );
    }

    #[test]
    fn a_triangle_soup_welds_back_into_its_mesh() {
        let sphere = shapes::icosphere(2);
        let soup = soup(&sphere);
        let welding = Welding::of(&soup);
        let welded = welding.mesh(&soup);
        assert_eq!(welded.positions.len(), sphere.positions.len());
        assert_eq!(
            welding.merged_count(),
            soup.positions.len() - sphere.positions.len()
        );
        assert_eq!(welded.triangles.len(), sphere.triangles.len());
        // The same surface: each welded triangle has the input's corner positions.
        for (w, s) in welded.triangles.iter().zip(&soup.triangles) {
            for k in 0..3 {
                assert_eq!(
                    welded.positions[w[k] as usize],
                    soup.positions[s[k] as usize]
                );
            }
        }
        assert_eq!(
            Welding::of(&welded).merged_count(),
            0,
            "nothing left to weld"
        );
    }

    /// Copies rounded apart (at most a tenth of the tolerance) weld back into the mesh; copies
    /// each moved by a different multiple of ten tolerances stay apart.
    #[test]
    fn copies_within_the_tolerance_weld_and_farther_ones_stay_apart() {
        let sphere = shapes::icosphere(2);
        let epsilon = TOLERANCE * 2.0 * 3.0f32.sqrt();
        let moved = |offset: &dyn Fn(usize) -> Vec3| {
            let mut mesh = soup(&sphere);
            for (i, p) in mesh.positions.iter_mut().enumerate() {
                *p += offset(i);
            }
            mesh
        };
        let sign = |i: usize, bit: usize| if (i >> bit) & 1 == 0 { 0.5 } else { -0.5 };
        let near = moved(&|i| {
            Vec3::new(sign(i, 0), sign(i, 1), sign(i, 2)) * 0.1 * epsilon / 3.0f32.sqrt()
        });
        let welded = Welding::of(&near).mesh(&near);
        assert_eq!(welded.positions.len(), sphere.positions.len());
        assert_eq!(welded.triangles.len(), sphere.triangles.len());
        let far = moved(&|i| Vec3::X * (10 * i) as f32 * epsilon);
        assert_eq!(Welding::of(&far).merged_count(), 0);
    }

    /// Cells at the ends of the i64 range (a mesh of no size far from the origin, an infinite
    /// coordinate before validation rejects it) neither overflow nor split equal positions.
    #[test]
    fn degenerate_extents_weld_without_overflow() {
        let far = Vec3::splat(1e30);
        let point = Mesh::new(vec![far; 3], vec![[0, 1, 2]]);
        assert_eq!(Welding::of(&point).merged_count(), 2);
        let infinite = Mesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::splat(f32::INFINITY)],
            vec![[0, 1, 2]],
        );
        assert_eq!(Welding::of(&infinite).merged_count(), 0);
    }

    #[test]
    fn vertices_apart_in_any_frame_stay_apart_and_colours_do_not_split() {
        let mut a = Mesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ZERO],
            vec![[0, 1, 2], [3, 2, 1]],
        );
        assert_eq!(Welding::of(&a).merged_count(), 1);
        let mut b = a.clone();
        b.positions[3] = Vec3::Z;
        assert_eq!(Welding::of_frames(&[a.clone(), b]).merged_count(), 0);
        a.colors = Some(vec![Vec3::ONE, Vec3::ONE, Vec3::ONE, Vec3::ZERO]);
        let welding = Welding::of(&a);
        assert_eq!(welding.merged_count(), 1);
        assert_eq!(
            welding.mesh(&a).colors,
            Some(vec![Vec3::ONE; 3]),
            "the first's"
        );
    }

    #[test]
    fn vertices_no_triangle_uses_are_dropped() {
        let mut mesh = shapes::tetrahedron();
        mesh.positions.insert(0, Vec3::splat(100.0));
        mesh.triangles.iter_mut().flatten().for_each(|v| *v += 1);
        let welding = Welding::of(&mesh);
        assert_eq!((welding.unused_count(), welding.merged_count()), (1, 0));
        assert_eq!(welding.mesh(&mesh), shapes::tetrahedron());
    }

    #[test]
    fn an_unused_vertex_far_away_does_not_widen_the_tolerance() {
        // 1e-6 of a diagonal stretched to 1e7 would be 10 units: every vertex of the unit
        // tetrahedron would weld into one and every triangle collapse.
        let mut mesh = shapes::tetrahedron();
        mesh.positions.push(Vec3::new(1e7, 0.0, 0.0));
        let welding = Welding::of(&mesh);
        assert_eq!((welding.unused_count(), welding.merged_count()), (1, 0));
        assert_eq!(welding.mesh(&mesh), shapes::tetrahedron());
    }

    #[test]
    fn parts_far_apart_keep_their_vertices() {
        // Two cubes of edge 0.05, 10⁵ apart: 1e-6 of the diagonal is 0.1, twice their edge, so
        // without the cap each cube would weld into one vertex.
        let mut mesh = shapes::unit_cube();
        mesh.positions.iter_mut().for_each(|p| *p *= 0.05);
        let mut far = mesh.clone();
        far.positions.iter_mut().for_each(|p| p.x += 1e5);
        let n = mesh.positions.len() as u32;
        mesh.positions.extend(far.positions);
        let shifted = far.triangles.iter().map(|t| t.map(|v| v + n));
        mesh.triangles.extend(shifted.collect::<Vec<_>>());
        let welding = Welding::of(&mesh);
        assert_eq!(welding.merged_count(), 0);
        assert_eq!(welding.mesh(&mesh).triangles.len(), mesh.triangles.len());
    }

    #[test]
    fn triangles_that_merging_collapses_are_dropped_and_values_follow_the_kept_vertices() {
        let mesh = Mesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::X],
            vec![[0, 1, 2], [0, 1, 3]],
        );
        let welding = Welding::of(&mesh);
        assert_eq!(welding.mesh(&mesh).triangles, vec![[0, 1, 2]]);
        assert_eq!(welding.values(&[0.0, 1.0, 2.0, 3.0]), vec![0.0, 1.0, 2.0]);
    }
}
