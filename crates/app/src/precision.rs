//! How finely 32-bit floats hold a mesh's coordinates: far from the origin they lie far apart
//! (8 apart at 10⁸), so a mesh there loses its fine detail or collapses. The checks and the
//! warnings that `info`, `render` and `stylize` share.

use anyhow::{Result, bail};
use meshstyle_geom::Mesh;
use meshstyle_geom::measure::{coordinate_spacing_share, surface_area};

/// The share of a mesh's size (the spacing of its 32-bit coordinates,
/// [`coordinate_spacing_share`]) over which a mesh is warned about: a ten-thousandth is about
/// a hundredth of a pixel at 128 px, a tenth at 1,500 px.
const COORDINATE_SPACING_WARNING: f64 = 1e-4;

/// The share of a mesh's size over which its 32-bit coordinate grid refuses a run: a
/// hundredth is over a pixel at 128 px, coarser than draft's relief bound.
pub(crate) const COORDINATE_SPACING_REFUSAL: f64 = 1e-2;

/// Coordinates from which a surface without area is said to have perhaps collapsed in 32-bit
/// floats (spaced 0.0078 apart at 10⁵).
const FAR_COORDINATE: f32 = 1e5;

/// The spacing of `mesh`'s 32-bit coordinate grid as a share of its size, where it is over
/// [`COORDINATE_SPACING_WARNING`]: the mesh lies so far from the origin that its positions
/// cannot hold fine relief.
pub(crate) fn coarse_coordinate_grid(mesh: &Mesh) -> Option<f64> {
    coordinate_spacing_share(mesh).filter(|&s| s > COORDINATE_SPACING_WARNING)
}

/// What a coarse grid of `share` of the mesh's size means, the start of each command's
/// warning ([`coarse_coordinate_grid`]).
pub(crate) fn coarse_grid_said(share: f64) -> String {
    format!(
        "its coordinates are large beside its size: as 32-bit floats its vertices lie on a grid \
         of {:.2}% of its size",
        100.0 * share
    )
}

/// Where `mesh` has no area and lies at least [`FAR_COORDINATE`] out: the spacing of its
/// floats there, which a smaller mesh collapses to.
pub(crate) fn collapsed_far_away(mesh: &Mesh) -> Option<String> {
    let reach = (mesh.positions.iter()).fold(0.0f32, |m, p| m.max(p.abs().max_element()));
    (reach >= FAR_COORDINATE && !has_area(mesh)).then(|| {
        format!(
            "its coordinates reach {reach:e}, where 32-bit floats lie {} apart, so a mesh \
             smaller than that collapses there: move it near the origin",
            reach.next_up() - reach
        )
    })
}

/// Whether `mesh`'s surface has an area (a NaN has none).
fn has_area(mesh: &Mesh) -> bool {
    surface_area(mesh) > 0.0
}

/// Refuses `mesh` (read from `name`) where its surface has no area: there is nothing to `what`.
pub(crate) fn check_has_area(mesh: &Mesh, name: &str, what: &str) -> Result<()> {
    if !has_area(mesh) {
        let far = collapsed_far_away(mesh).map_or(String::new(), |said| format!("; {said}"));
        bail!(
            "{name}: the surface has no area (in every triangle the corners coincide or lie on \
             a line), so there is nothing to {what}{far}"
        );
    }
    Ok(())
}
