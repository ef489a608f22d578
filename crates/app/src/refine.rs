//! Mesh refinement before stylizing: relief needs vertices at about pixel scale, and users'
//! meshes often have far fewer (Spot has 2,930 for renders of 128² and more). Loop subdivision
//! ([`meshstyle_geom::subdivision::loop_subdivide_times`]) carries colours, velocities and
//! scalar attributes (user masks among them) onto the new vertices, and keeps sharp features.

use anyhow::{Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::subdivision::{SharpFeatures, loop_subdivide_times, mean_edge_length};

use crate::stylize::config::Subdivide;

/// The most vertices `--subdivide auto` makes: each Loop step multiplies them by about four.
pub const AUTO_VERTEX_LIMIT: usize = 2_000_000;
/// The most subdivisions `--subdivide N` may ask for.
pub const MAX_TIMES: u32 = 6;

/// How many times to subdivide `mesh` by `rule`: N, or (auto) the fewest steps that bring the
/// mean edge to at most `edge_pixels` times `pixel` (halving it each time) within
/// [`AUTO_VERTEX_LIMIT`] vertices.
pub fn subdivisions(mesh: &Mesh, rule: Subdivide, pixel: f32) -> Result<u32> {
    match rule {
        Subdivide::Times(n) if n > MAX_TIMES => {
            bail!(
                "subdivide: {n} times is more than {MAX_TIMES} (each multiplies the vertices by four)"
            )
        }
        Subdivide::Times(n) => Ok(n),
        Subdivide::AutoForStyle => {
            bail!("subdivide: auto:style is settled for the style image before refining")
        }
        Subdivide::Auto { edge_pixels } => {
            let target = edge_pixels * pixel;
            let mut edge = mean_edge_length(mesh);
            let mut vertices = mesh.positions.len();
            let mut times = 0;
            while edge > target && vertices * 4 <= AUTO_VERTEX_LIMIT {
                edge *= 0.5;
                vertices *= 4;
                times += 1;
            }
            Ok(times)
        }
    }
}

/// The attribute name a user mask travels under through the subdivision.
const MASK_ATTRIBUTE: &str = "meshstyle:user-mask";

/// A mesh refined for stylizing.
pub struct Refined {
    pub mesh: Mesh,
    /// The user mask, interpolated onto the new vertices.
    pub mask: Option<Vec<f32>>,
    /// How many Loop steps made it.
    pub subdivisions: u32,
    /// The input's edges the subdivision kept sharp (0 when it was not refined).
    pub sharp_edges: usize,
}

/// `mesh` Loop-subdivided `times` times keeping `features` (tagged on a mesh of its topology,
/// such as a shot's first frame) or, when `None`, `mesh`'s own, tagged only when there is
/// something to refine; and the per-vertex `mask` interpolated onto the new vertices as the
/// mesh's own attributes are.
pub fn refined_with_mask(
    mesh: &Mesh,
    times: u32,
    features: Option<&SharpFeatures>,
    mask: Option<Vec<f32>>,
) -> Refined {
    if times == 0 {
        return Refined {
            mesh: mesh.clone(),
            mask,
            subdivisions: 0,
            sharp_edges: 0,
        };
    }
    let own;
    let features = match features {
        Some(features) => features,
        None => {
            own = SharpFeatures::of(mesh);
            &own
        }
    };
    let mut carrying = mesh.clone();
    if let Some(mask) = mask {
        carrying.attributes.insert(MASK_ATTRIBUTE.into(), mask);
    }
    let mut refined = loop_subdivide_times(&carrying, times, features);
    let mask = refined.attributes.remove(MASK_ATTRIBUTE);
    Refined {
        mesh: refined,
        mask,
        subdivisions: times,
        sharp_edges: features.crease_count(),
    }
}
