//! Welding coincident vertices. Files that store a vertex per face corner (triangle soups from
//! STL-style exporters, or a vertex per UV or normal seam) describe a surface that holds
//! together only by position: the Laplacian of Eq. 3 sees each triangle as a part of its own,
//! and a displacement along the normals tears them apart. Welding merges the vertices whose
//! positions are bitwise equal (in every frame given), keeping the first of each with its
//! colour and attributes (a per-face colour stored per corner gives way to one colour per
//! vertex: a surface torn along every colour seam would be worse), and drops the triangles
//! that merging collapses. Vertices that no triangle uses are dropped too: they are not part
//! of the surface, yet they would stretch its bounding sphere and with it every view's
//! framing.

use std::collections::HashMap;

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

impl Welding {
    /// The welding of `frames`, which share one vertex numbering: vertices merge where their
    /// positions are equal in every frame.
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
        let mut first_at: HashMap<Vec<u32>, u32> = HashMap::with_capacity(n);
        let mut kept = Vec::new();
        let merged_into = (0..n)
            .map(|v| {
                if !used[v] {
                    return UNUSED;
                }
                let next = kept.len() as u32;
                *first_at.entry(vertex_key(frames, v)).or_insert_with(|| {
                    kept.push(v as u32);
                    next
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
        let pick = |values: &[glam::Vec3]| -> Vec<glam::Vec3> {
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

/// What must agree for vertex `v` to merge with another: its position in every frame, bit for
/// bit.
fn vertex_key(frames: &[Mesh], v: usize) -> Vec<u32> {
    frames
        .iter()
        .flat_map(|frame| frame.positions[v].to_array().map(f32::to_bits))
        .collect()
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

    #[test]
    fn vertices_apart_in_any_frame_stay_apart_and_colours_do_not_split() {
        let mut a = Mesh::new(
            vec![
                glam::Vec3::ZERO,
                glam::Vec3::X,
                glam::Vec3::Y,
                glam::Vec3::ZERO,
            ],
            vec![[0, 1, 2], [3, 2, 1]],
        );
        assert_eq!(Welding::of(&a).merged_count(), 1);
        let mut b = a.clone();
        b.positions[3] = glam::Vec3::Z;
        assert_eq!(Welding::of_frames(&[a.clone(), b]).merged_count(), 0);
        a.colors = Some(vec![
            glam::Vec3::ONE,
            glam::Vec3::ONE,
            glam::Vec3::ONE,
            glam::Vec3::ZERO,
        ]);
        let welding = Welding::of(&a);
        assert_eq!(welding.merged_count(), 1);
        assert_eq!(
            welding.mesh(&a).colors,
            Some(vec![glam::Vec3::ONE; 3]),
            "the first's"
        );
    }

    #[test]
    fn vertices_no_triangle_uses_are_dropped() {
        let mut mesh = shapes::tetrahedron();
        mesh.positions.insert(0, glam::Vec3::splat(100.0));
        mesh.triangles.iter_mut().flatten().for_each(|v| *v += 1);
        let welding = Welding::of(&mesh);
        assert_eq!((welding.unused_count(), welding.merged_count()), (1, 0));
        assert_eq!(welding.mesh(&mesh), shapes::tetrahedron());
    }

    #[test]
    fn triangles_that_merging_collapses_are_dropped_and_values_follow_the_kept_vertices() {
        let mesh = Mesh::new(
            vec![
                glam::Vec3::ZERO,
                glam::Vec3::X,
                glam::Vec3::Y,
                glam::Vec3::X,
            ],
            vec![[0, 1, 2], [0, 1, 3]],
        );
        let welding = Welding::of(&mesh);
        assert_eq!(welding.mesh(&mesh).triangles, vec![[0, 1, 2]]);
        assert_eq!(welding.values(&[0.0, 1.0, 2.0, 3.0]), vec![0.0, 1.0, 2.0]);
    }
}
