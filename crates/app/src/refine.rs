//! Mesh refinement before stylizing: relief needs vertices at about pixel scale, and users'
//! meshes often have far fewer (Spot has 2,930 for renders of 128² and more). Loop subdivision
//! ([`meshstyle_geom::subdivision::loop_subdivide_times`]) carries colours, velocities and
//! scalar attributes (user masks among them) onto the new vertices, and keeps sharp features;
//! under `auto`, the bisection of the edges it leaves long
//! ([`meshstyle_geom::bisection::Bisection`]) gives an unevenly tessellated mesh vertices
//! where its triangles are large.

use anyhow::{Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::bisection::Bisection;
use meshstyle_geom::subdivision::{SharpFeatures, loop_subdivide_times_while, mean_edge_length};
use meshstyle_geom::winding::Winding;

use crate::interrupt::NothingDone;
use crate::stylize::config::Subdivide;
use crate::words::{agreeing, bytes_said, rounded_count};

/// The most vertices `--subdivide auto` makes: each Loop step multiplies them by about four.
pub const AUTO_VERTEX_LIMIT: usize = 2_000_000;
/// The most subdivisions `--subdivide N` may ask for, whatever the mesh: a tetrahedron's 4
/// vertices times 4¹⁰ is 4M. Each mesh's own limit is [`MAX_REFINED_VERTICES`]'s (bob's 250
/// vertices were refused 7 steps, 4M vertices, under a fixed limit of 6).
pub const MAX_TIMES: u32 = 10;
/// The most vertices `--subdivide N` may make (four times `auto`'s limit): beyond it the
/// subdivision and the factorisation of I + λL outgrow a workstation's memory.
pub const MAX_REFINED_VERTICES: usize = 4 * AUTO_VERTEX_LIMIT;

/// The memory a run takes per vertex of its refined mesh (the mesh, L, the factor of
/// I + λL, the optimiser's state): bob refined 6 times, 1.02M vertices, peaked at 3.2 GB
/// (`/usr/bin/time -f %M meshstyle stylize --mesh bob.obj --subdivide 6`).
pub const BYTES_PER_REFINED_VERTEX: u64 = 3_100;

/// The most vertices a refinement may make, [`MAX_REFINED_VERTICES`] or fewer where the
/// `available` memory holds fewer ([`BYTES_PER_REFINED_VERTEX`]), and that limit in words.
fn vertex_budget(available: Option<u64>) -> (usize, String) {
    let fitting = available.map(|bytes| (bytes / BYTES_PER_REFINED_VERTEX) as usize);
    match fitting {
        Some(fitting) if fitting < MAX_REFINED_VERTICES => (
            fitting,
            format!(
                "the {fitting} vertices that the {} of memory available hold",
                bytes_said(available.unwrap_or(0))
            ),
        ),
        _ => (
            MAX_REFINED_VERTICES,
            format!(
                "the {}M vertices that fit in a workstation's memory",
                MAX_REFINED_VERTICES / 1_000_000
            ),
        ),
    }
}

/// Under `auto`, the longest edge the refinement leaves, as a multiple of the mean edge it
/// aims at: Loop subdivision halves every edge, so on an evenly tessellated mesh hardly any
/// edge is over twice the mean, while the long triangles of an uneven one are bisected to it.
pub const LONGEST_EDGE_SHARE: f32 = 2.0;

/// What a subdivision rule asks of one mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refinement {
    /// Loop steps.
    pub times: u32,
    /// After them, the edges longer than this are bisected (`auto` only).
    pub longest_edge: Option<f32>,
    /// Where `auto` stops short of the mean edge it aims at.
    pub short_of_target: Option<ShortOfTarget>,
}

/// Refuses more Loop steps than [`MAX_TIMES`].
pub fn check_times(n: u32) -> Result<()> {
    if n > MAX_TIMES {
        bail!(
            "subdivide: {n} times is more than {MAX_TIMES} (each multiplies the vertices by four)"
        );
    }
    Ok(())
}

/// Refuses `times` Loop steps of a mesh of `vertices` vertices, asked for by `rule`, where
/// they would make more than [`vertex_budget`] allows (each step multiplies the vertices by
/// about four); none is always allowed.
fn check_refined_size(
    vertices: usize,
    times: u32,
    rule: Subdivide,
    available: Option<u64>,
) -> Result<()> {
    let (budget, limit) = vertex_budget(available);
    let refined = (vertices as u128) << (2 * times);
    if times == 0 || refined <= budget as u128 {
        return Ok(());
    }
    let fitting = (0..times)
        .rev()
        .find(|&t| ((vertices as u128) << (2 * t)) <= budget as u128)
        .unwrap_or(0);
    let times_said = |n: u32| match n {
        1 => "once".to_string(),
        n => format!("{n} times"),
    };
    let steps_said = |n: u32| format!("{n} Loop {}", agreeing(n as usize, ["step"], ["steps"])[0]);
    let (asked, fits) = match rule {
        Subdivide::Times(_) if fitting == 0 => (
            times_said(times),
            "the mesh cannot be refined within it".into(),
        ),
        Subdivide::Times(_) => (
            times_said(times),
            format!("at most {} for this mesh", times_said(fitting)),
        ),
        _ => (
            format!("auto's {}", steps_said(times)),
            format!(
                "{} fit this mesh: give auto a coarser edge (auto:PIXELS) or --subdivide \
                 {fitting}",
                match fitting {
                    0 => "no Loop step".to_string(),
                    n => format!("at most {}", steps_said(n)),
                }
            ),
        ),
    };
    bail!(
        "subdivide: {asked} would make about {refined} vertices of the mesh's {vertices}, more \
         than {limit}; {fits}",
    );
}

/// How to refine `mesh` by `rule`: N Loop steps, or (auto) the fewest steps that bring the mean
/// edge to at most `edge_pixels` times `pixel` (halving it each time) within
/// [`AUTO_VERTEX_LIMIT`] vertices, then no edge over [`LONGEST_EDGE_SHARE`] times that. The
/// plan does not depend on the machine (frames and farm chunks refine alike); Loop steps
/// that the `available` memory cannot hold are refused ([`check_refined_size`]).
pub fn refinement(
    mesh: &Mesh,
    rule: Subdivide,
    pixel: f32,
    available: Option<u64>,
) -> Result<Refinement> {
    let planned = match rule {
        Subdivide::Times(n) => {
            check_times(n)?;
            Refinement {
                times: n,
                ..UNREFINED
            }
        }
        Subdivide::AutoForStyle => {
            bail!("subdivide: auto:style is settled for the style image before refining")
        }
        Subdivide::Auto { edge_pixels } => auto_refinement(mesh, edge_pixels, pixel),
    };
    check_refined_size(mesh.positions.len(), planned.times, rule, available)?;
    Ok(planned)
}

/// `auto:edge_pixels`'s plan for `mesh` at this `pixel` size ([`refinement`]).
fn auto_refinement(mesh: &Mesh, edge_pixels: f32, pixel: f32) -> Refinement {
    let target = edge_pixels * pixel;
    let mut edge = mean_edge_length(mesh);
    let mut vertices = mesh.positions.len();
    let mut times = 0;
    while edge > target && vertices * 4 <= AUTO_VERTEX_LIMIT {
        edge *= 0.5;
        vertices *= 4;
        times += 1;
    }
    let short_of_target = (edge > target).then_some(ShortOfTarget {
        edge_pixels: edge / pixel,
        target_pixels: edge_pixels,
        vertices,
    });
    Refinement {
        times,
        longest_edge: Some(LONGEST_EDGE_SHARE * target),
        short_of_target,
    }
}

/// Where `auto` stops before its mean edge reaches the target: the mean edge it leaves and the
/// one it aims at (in pixels), and the vertices it makes, as the next step would pass
/// [`AUTO_VERTEX_LIMIT`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShortOfTarget {
    pub edge_pixels: f32,
    pub target_pixels: f32,
    pub vertices: usize,
}

impl ShortOfTarget {
    /// The warning, in words.
    pub fn warning(&self) -> String {
        format!(
            "--subdivide auto aims at a mean edge of {} px, but its Loop steps stop at about {} \
             vertices and a mean edge of {:.2} px (before the long edges are bisected), as one \
             more would pass auto's {}M vertices",
            self.target_pixels,
            rounded_count(self.vertices as u128),
            self.edge_pixels,
            AUTO_VERTEX_LIMIT / 1_000_000
        )
    }
}

/// The attribute name a user mask travels under through the subdivision.
const MASK_ATTRIBUTE: &str = "meshstyle:user-mask";

/// A mesh refined for stylizing.
pub struct Refined {
    pub mesh: Mesh,
    /// The user mask, interpolated onto the new vertices.
    pub mask: Option<Vec<f32>>,
    pub record: RefinementRecord,
    /// The input triangle each triangle lies in.
    pub origins: Vec<u32>,
}

/// What a refinement did, as report.json records it (for the mesh, or for each frame).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct RefinementRecord {
    /// How many Loop steps made the refined mesh.
    pub subdivisions: u32,
    /// The input's edges the subdivision kept sharp: boundaries, non-manifold edges and folds
    /// over 60° (0 when it was not refined).
    pub sharp_edges: usize,
    /// The vertices the bisection of long edges added after the subdivision (`auto` only).
    pub vertices_bisected: usize,
}

/// What the frames of one topology share so that they refine alike (one vertex numbering):
/// the sharp features and the bisection, both recorded on one of them (a shot's first frame).
#[derive(Debug, PartialEq)]
pub struct SharedRefinement {
    features: SharpFeatures,
    bisection: Option<Bisection>,
}

impl SharedRefinement {
    /// `mesh`'s features, and its bisection after `refinement`'s Loop steps
    /// ([`bisection_of`]); [`NothingDone`] where a stop is asked for between the steps or
    /// before the bisection.
    pub fn of(mesh: &Mesh, refinement: Refinement, winding: &Winding) -> Result<Self, NothingDone> {
        let features = SharpFeatures::of(mesh);
        let bisection = match refinement.longest_edge {
            None => None,
            Some(longest) => {
                let go_on = || !crate::interrupt::stop_here();
                let smooth = loop_subdivide_times_while(mesh, refinement.times, &features, go_on)
                    .ok_or(NothingDone)?;
                crate::interrupt::check_before_work()?;
                Some(bisection_of(&smooth, longest, refinement.times, winding))
            }
        };
        Ok(Self {
            features,
            bisection,
        })
    }
}

/// The bisection of `smooth` (the input Loop-subdivided `times` times) to edges of at most
/// `longest`, whose flips join only triangles that `winding` (the input's) flips alike, so
/// that each refined triangle can be wound back as the input was.
fn bisection_of(smooth: &Mesh, longest: f32, times: u32, winding: &Winding) -> Bisection {
    let flipped = |t: u32| winding.is_flipped((t >> (2 * times)) as usize);
    Bisection::of(smooth, longest, AUTO_VERTEX_LIMIT, |t, u| {
        flipped(t) == flipped(u)
    })
}

/// `mesh` refined by `refinement` — Loop steps keeping the sharp features, then the bisection
/// of the long edges — with `shared`'s features and bisection where given (frames of one
/// topology), else its own under the input's `winding` ([`bisection_of`]); and the per-vertex
/// `mask` interpolated onto the new vertices as the mesh's own attributes are; [`NothingDone`]
/// where a stop is asked for between two Loop steps or before or after the bisection.
pub fn refined_with_mask(
    mesh: &Mesh,
    refinement: Refinement,
    shared: Option<&SharedRefinement>,
    winding: &Winding,
    mask: Option<Vec<f32>>,
) -> Result<Refined, NothingDone> {
    if refinement == UNREFINED {
        return Ok(Refined {
            origins: (0..mesh.triangles.len() as u32).collect(),
            mesh: mesh.clone(),
            mask,
            record: RefinementRecord::default(),
        });
    }
    let mut carrying = mesh.clone();
    if let Some(mask) = mask {
        carrying.attributes.insert(MASK_ATTRIBUTE.into(), mask);
    }
    let own_features;
    let features = match shared {
        Some(shared) => &shared.features,
        None => {
            own_features = SharpFeatures::of(mesh);
            &own_features
        }
    };
    let go_on = || !crate::interrupt::stop_here();
    let smooth = loop_subdivide_times_while(&carrying, refinement.times, features, go_on)
        .ok_or(NothingDone)?;
    // The bisection of a large mesh takes seconds too.
    crate::interrupt::check_before_work()?;
    let own_bisection;
    let bisection = match shared {
        Some(shared) => shared.bisection.as_ref(),
        None => {
            own_bisection = refinement
                .longest_edge
                .map(|longest| bisection_of(&smooth, longest, refinement.times, winding));
            own_bisection.as_ref()
        }
    };
    crate::interrupt::check_before_work()?;
    let (mut refined, origins) = bisected(smooth, bisection, refinement.times);
    Ok(Refined {
        mask: refined.attributes.remove(MASK_ATTRIBUTE),
        record: RefinementRecord {
            subdivisions: refinement.times,
            sharp_edges: if refinement.times > 0 {
                features.crease_count()
            } else {
                0
            },
            vertices_bisected: bisection.map_or(0, Bisection::added_vertices),
        },
        origins,
        mesh: refined,
    })
}

/// `smooth` (the input Loop-subdivided `times` times, four children per triangle each time)
/// after `bisection`, and the input triangle each of its triangles lies in.
fn bisected(smooth: Mesh, bisection: Option<&Bisection>, times: u32) -> (Mesh, Vec<u32>) {
    let from_loop = |t: u32| t >> (2 * times);
    match bisection {
        Some(bisection) => (
            bisection.applied(&smooth),
            bisection.origins().iter().map(|&t| from_loop(t)).collect(),
        ),
        None => {
            let origins = (0..smooth.triangles.len() as u32).map(from_loop).collect();
            (smooth, origins)
        }
    }
}

/// No Loop step and no bisection.
pub const UNREFINED: Refinement = Refinement {
    times: 0,
    longest_edge: None,
    short_of_target: None,
};
