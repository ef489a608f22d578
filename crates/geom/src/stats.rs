//! The summary `meshstyle info` prints: counts, defects and measures of one mesh.

use crate::measure::{bounding_box, enclosed_volume, surface_area};
use crate::mesh::Mesh;
use crate::topology::{connected_components, degenerate_triangles, duplicate_vertex_count, edges};
use crate::weld::Welding;
use crate::winding::Winding;

/// Counts, defects and integral measures of a mesh.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MeshStats {
    pub vertices: usize,
    pub triangles: usize,
    /// Connected components of the triangles (unused vertices are not counted).
    pub components: usize,
    /// Edges with exactly one incident triangle.
    pub boundary_edges: usize,
    /// Edges with more than two incident triangles.
    pub non_manifold_edges: usize,
    /// Triangles with a repeated index or (numerically) zero area.
    pub degenerate_triangles: usize,
    /// Vertices at exactly the same position as an earlier one.
    pub duplicate_vertices: usize,
    /// Vertices no triangle uses.
    pub unreferenced_vertices: usize,
    /// Triangles wound against their neighbours, or in a closed part wound inwards, once the
    /// vertices at one place are welded: those `stylize` turns over before optimising
    /// ([`Welding`], then [`Winding::of`]).
    pub misoriented_triangles: usize,
    pub bbox_min: [f32; 3],
    pub bbox_max: [f32; 3],
    pub area: f64,
    /// Signed enclosed volume (divergence theorem); `None` for an open surface, as
    /// [`crate::measure::closed_volume`] gives it.
    pub volume: Option<f64>,
}

impl MeshStats {
    /// Computes every statistic of `mesh`.
    pub fn of(mesh: &Mesh) -> Self {
        let edges = edges(&mesh.triangles);
        let (labels, components) = connected_components(mesh.vertex_count(), &mesh.triangles);
        let (lo, hi) = bounding_box(&mesh.positions).unwrap_or_default();
        let boundary_edges = edges.iter().filter(|e| e.is_boundary()).count();
        Self {
            vertices: mesh.vertex_count(),
            triangles: mesh.triangles.len(),
            components,
            boundary_edges,
            non_manifold_edges: edges.iter().filter(|e| e.is_non_manifold()).count(),
            degenerate_triangles: degenerate_triangles(mesh).len(),
            duplicate_vertices: duplicate_vertex_count(&mesh.positions),
            unreferenced_vertices: labels.iter().filter(|l| l.is_none()).count(),
            misoriented_triangles: Winding::of(&Welding::of(mesh).mesh(mesh)).flipped_count(),
            bbox_min: lo.to_array(),
            bbox_max: hi.to_array(),
            area: surface_area(mesh),
            // The edges are counted above: `closed_volume` would list them again.
            volume: (boundary_edges == 0).then(|| enclosed_volume(mesh)),
        }
    }
}
