//! Consistent winding. A file whose triangles wind some one way and some the other (a patch
//! flipped by an exporter or a modelling slip) has vertex normals that cancel along the
//! patches' borders: they shade as cracks, the relief moves along them the wrong way, and the
//! sharp-feature test sees a 180° fold at every border edge. [`Winding`] flips the
//! triangles needed to wind each edge-connected patch one way (across every edge that two
//! triangles share) and, on a closed patch, outwards (positive enclosed volume); an open patch
//! keeps the winding of most of its area. The flips can be undone on the result, refined or
//! not, so that the output keeps the input's winding.

use crate::mesh::Mesh;
use crate::topology::sorted_half_edges;

/// Which triangles of a mesh to flip (swap their last two corners) to wind it consistently.
#[derive(Clone, Debug, PartialEq)]
pub struct Winding {
    flipped: Vec<bool>,
}

/// Per triangle and corner k, the edge opposite it (v[k+1] → v[k+2]): the one other triangle on
/// it, if exactly two share it, and whether that one runs along it the same way.
type Across = Vec<[Option<(u32, bool)>; 3]>;

/// The corners whose opposite edges are (v0, v1), (v1, v2), (v2, v0), the order the patches
/// are searched in.
const EDGE_ORDER: [usize; 3] = [2, 0, 1];

impl Winding {
    /// The flips that wind `mesh` consistently, patch by patch.
    pub fn of(mesh: &Mesh) -> Self {
        let across = across_edges(&mesh.triangles);
        let mut flipped = vec![false; mesh.triangles.len()];
        let mut seen = vec![false; mesh.triangles.len()];
        for start in 0..mesh.triangles.len() {
            if !seen[start] {
                let patch = wind_patch(&across, start, &mut seen, &mut flipped);
                if should_turn(mesh, &across, &patch, &flipped) {
                    patch.iter().for_each(|&t| flipped[t] = !flipped[t]);
                }
            }
        }
        Self { flipped }
    }

    /// Whether triangle t is flipped.
    pub fn is_flipped(&self, t: usize) -> bool {
        self.flipped[t]
    }

    /// How many triangles are flipped.
    pub fn flipped_count(&self) -> usize {
        self.flipped.iter().filter(|&&f| f).count()
    }

    /// `triangles` with the flips applied, where they are the mesh's own or those of a
    /// refinement of it (Loop's, bisection's) that wound each as the triangle `origins[t]` of
    /// the mesh it lies in. Flipping is its own inverse: the same call undoes it.
    pub fn rewound(&self, triangles: &[[u32; 3]], origins: &[u32]) -> Vec<[u32; 3]> {
        triangles
            .iter()
            .zip(origins)
            .map(|(&[a, b, c], &origin)| {
                if self.flipped[origin as usize] {
                    [a, c, b]
                } else {
                    [a, b, c]
                }
            })
            .collect()
    }

    /// `mesh` with the flips applied.
    pub fn applied(&self, mesh: &Mesh) -> Mesh {
        let own: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
        Mesh {
            triangles: self.rewound(&mesh.triangles, &own),
            ..mesh.clone()
        }
    }
}

fn across_edges(triangles: &[[u32; 3]]) -> Across {
    // Whether triangle t runs along the edge opposite its corner k from the lower index up.
    let upwards = |t: u32, k: u8| {
        let tri = triangles[t as usize];
        tri[(k as usize + 1) % 3] < tri[(k as usize + 2) % 3]
    };
    let mut across = vec![[None; 3]; triangles.len()];
    for side in sorted_half_edges(triangles).chunk_by(|a, b| a.0 == b.0) {
        if let [(_, s, i), (_, t, j)] = *side {
            let same_way = upwards(s, i) == upwards(t, j);
            across[s as usize][i as usize] = Some((t, same_way));
            across[t as usize][j as usize] = Some((s, same_way));
        }
    }
    across
}

/// Breadth-first from `start` across the edges exactly two triangles share, flipping each
/// triangle reached so that it runs along the shared edge against its neighbour (a
/// non-orientable patch keeps the first choice made); the patch's triangles.
fn wind_patch(
    across: &Across,
    start: usize,
    seen: &mut [bool],
    flipped: &mut [bool],
) -> Vec<usize> {
    let mut patch = vec![start];
    seen[start] = true;
    let mut next = 0;
    while next < patch.len() {
        let t = patch[next];
        next += 1;
        for k in EDGE_ORDER {
            let Some((other, same_way)) = across[t][k] else {
                continue;
            };
            let other = other as usize;
            if !seen[other] {
                seen[other] = true;
                flipped[other] = flipped[t] ^ same_way;
                patch.push(other);
            }
        }
    }
    patch
}

/// Whether the wound `patch` should turn over: a closed patch (each of its edges shared by
/// two triangles) whose enclosed volume is negative, or an open one whose flips cover more
/// than half its area.
fn should_turn(mesh: &Mesh, across: &Across, patch: &[usize], flipped: &[bool]) -> bool {
    let closed = patch.iter().all(|&t| across[t].iter().all(Option::is_some));
    let corners = |t: usize| mesh.triangles[t].map(|v| mesh.positions[v as usize]);
    if closed {
        let volume: f64 = patch
            .iter()
            .map(|&t| {
                let [a, b, c] = corners(t).map(|p| p.as_dvec3());
                let signed = a.dot(b.cross(c));
                if flipped[t] { -signed } else { signed }
            })
            .sum();
        return volume < 0.0;
    }
    let area = |t: usize| {
        let [a, b, c] = corners(t);
        (b - a).cross(c - a).length()
    };
    let (turned, total) = patch.iter().fold((0.0, 0.0), |(turned, total), &t| {
        let area: f32 = area(t);
        (turned + if flipped[t] { area } else { 0.0 }, total + area)
    });
    turned > 0.5 * total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;
    use crate::subdivision::{SharpFeatures, loop_subdivide_times};

    /// `mesh` with the triangles `pick` chooses wound the other way.
    fn with_flipped(mesh: &Mesh, pick: impl Fn(usize, [u32; 3]) -> bool) -> Mesh {
        let mut out = mesh.clone();
        for (t, tri) in out.triangles.iter_mut().enumerate() {
            if pick(t, *tri) {
                tri.swap(1, 2);
            }
        }
        out
    }

    #[test]
    fn a_flipped_patch_is_wound_back_and_the_flips_undo() {
        let sphere = shapes::icosphere(3);
        let patched = with_flipped(&sphere, |_, t| sphere.positions[t[0] as usize].x > 0.3);
        let winding = Winding::of(&patched);
        assert!(winding.flipped_count() > 20);
        assert_eq!(winding.applied(&patched), sphere);
        assert_eq!(
            winding.applied(&sphere).triangles,
            patched.triangles,
            "the same call undoes it"
        );
        assert_eq!(Winding::of(&sphere).flipped_count(), 0);
    }

    #[test]
    fn closed_surfaces_turn_outwards_and_open_ones_keep_their_majority() {
        let sphere = shapes::icosphere(2);
        let inward = with_flipped(&sphere, |_, _| true);
        assert_eq!(Winding::of(&inward).applied(&inward), sphere);
        // A hemisphere is open: wound inwards, it stays so; a few flipped triangles return.
        let mut cap = sphere.clone();
        cap.triangles
            .retain(|t| sphere.positions[t[0] as usize].y > 0.0);
        let inward_cap = with_flipped(&cap, |_, _| true);
        assert_eq!(Winding::of(&inward_cap).flipped_count(), 0);
        let few = with_flipped(&cap, |t, _| t % 7 == 0);
        assert_eq!(Winding::of(&few).applied(&few), cap);
    }

    #[test]
    fn refined_triangles_follow_their_parents_flips() {
        let sphere = shapes::icosphere(1);
        let patched = with_flipped(&sphere, |t, _| t < 6);
        let winding = Winding::of(&patched);
        let features = SharpFeatures::of(&sphere);
        let outward = winding.applied(&patched);
        let refined = loop_subdivide_times(&outward, 2, &features);
        let origins: Vec<u32> = (0..refined.triangles.len() as u32)
            .map(|t| t >> 4)
            .collect();
        let back = winding.rewound(&refined.triangles, &origins);
        let again = Mesh {
            triangles: back,
            ..refined.clone()
        };
        let redone = Winding::of(&again);
        assert_eq!(
            redone.flipped_count(),
            6 * 16,
            "each flipped parent's 16 grandchildren"
        );
        assert_eq!(redone.applied(&again), refined);
    }
}
