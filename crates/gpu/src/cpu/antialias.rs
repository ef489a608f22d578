//! Stage 4, antialias: analytic edge coverage between neighbouring pixels (DESIGN.md,
//! "Renderer" 4). This, and only this, makes the image depend continuously on where
//! silhouettes lie, and so gives the visibility gradients.
//!
//! For each horizontally or vertically adjacent pair of pixels with different triangle ids, the
//! nearer pixel's triangle T is examined (smaller depth, or the one that is not background). An
//! edge of T is a silhouette edge when it has no neighbour or the neighbour folds behind it (its
//! opposite vertex lies on the same side of the edge as T's own third vertex, in screen space).
//! A horizontal pair looks only at edges steeper than 45°, a vertical pair at the others. Where
//! such an edge crosses the segment between the two pixel centres, at fraction t from the near
//! centre: if t > ½ the near triangle covers part of the far pixel, which takes a share
//! α = t − ½ of the difference, c_far += α (c_near − c_far); if t < ½ the near pixel is only
//! partly covered, c_near += (½ − t)(c_far − c_near). All shares are computed from the
//! un-antialiased image, so the stage is a sum of independent terms.

use glam::{Vec2, Vec3};

use super::rasterize::{BACKGROUND, Raster};

/// One coverage transfer: pixel `target` moves a share `alpha` of the way towards `source`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transfer {
    pub target: usize,
    pub source: usize,
    pub alpha: f32,
    /// +1 when α = t − ½ (target is the far pixel), −1 when α = ½ − t.
    sign: f32,
    /// The silhouette edge's screen endpoints (vertex ids).
    edge: [u32; 2],
    /// The near pixel's centre, the step to the far centre (±1 along one axis), and whether
    /// the pair is horizontal.
    near: Vec2,
    step: f32,
    horizontal: bool,
}

/// Where the edge line (a, b) crosses the pixel-centre segment starting at `near` along the
/// pair's axis, as the fraction t of the unit step; `None` if the edge does not span it.
fn crossing(a: Vec2, b: Vec2, near: Vec2, step: f32, horizontal: bool) -> Option<f32> {
    // Work in (along, across) coordinates: along the pair's axis, across it.
    let ((a_along, a_across), (b_along, b_across)) =
        (along_across(a, horizontal), along_across(b, horizontal));
    let (p_along, p_across) = along_across(near, horizontal);
    let span = b_across - a_across;
    if span == 0.0 {
        return None;
    }
    let r = (p_across - a_across) / span;
    if !(0.0..=1.0).contains(&r) {
        return None;
    }
    let hit = a_along + r * (b_along - a_along);
    let t = (hit - p_along) / step;
    (0.0..=1.0).contains(&t).then_some(t)
}

fn along_across(v: Vec2, horizontal: bool) -> (f32, f32) {
    if horizontal { (v.x, v.y) } else { (v.y, v.x) }
}

/// The coverage transfers of one view: one per pair of neighbouring pixels whose triangles
/// differ, where a silhouette edge of the nearer pixel's triangle crosses between them.
pub fn transfers(
    raster: &Raster,
    screen: &[Vec3],
    triangles: &[[u32; 3]],
    opposite: &[[Option<u32>; 3]],
) -> Vec<Transfer> {
    let view = ViewEdges {
        raster,
        screen,
        triangles,
        opposite,
    };
    let n = raster.size as usize;
    let mut out = Vec::new();
    for y in 0..n {
        for x in 0..n {
            let p = y * n + x;
            let right = (x + 1 < n).then(|| (p + 1, true));
            let below = (y + 1 < n).then(|| (p + n, false));
            for (q, horizontal) in [right, below].into_iter().flatten() {
                out.extend(view.pair_transfer(p, q, horizontal));
            }
        }
    }
    out
}

/// What the transfers read of one view.
struct ViewEdges<'a> {
    raster: &'a Raster,
    screen: &'a [Vec3],
    triangles: &'a [[u32; 3]],
    opposite: &'a [[Option<u32>; 3]],
}

impl ViewEdges<'_> {
    /// The transfer between neighbouring pixels p and q (q right of or below p), if any: the
    /// first silhouette edge of the nearer pixel's triangle, running across the pair, that
    /// crosses the segment between the pixel centres.
    fn pair_transfer(&self, p: usize, q: usize, horizontal: bool) -> Option<Transfer> {
        let raster = self.raster;
        let (tp, tq) = (raster.triangle[p], raster.triangle[q]);
        if tp == tq {
            return None;
        }
        let p_is_near =
            tq == BACKGROUND || (tp != BACKGROUND && raster.depth[p] <= raster.depth[q]);
        let (near, far) = if p_is_near { (p, q) } else { (q, p) };
        let n = raster.size as usize;
        let near_centre = Vec2::new((near % n) as f32 + 0.5, (near / n) as f32 + 0.5);
        let step = if near < far { 1.0 } else { -1.0 };
        let t_near = raster.triangle[near] as usize;
        let tri = self.triangles[t_near];
        (0..3).find_map(|k| {
            let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
            let (sa, sb) = (self.point(a), self.point(b));
            let d = sb - sa;
            if (d.y.abs() > d.x.abs()) != horizontal || !self.is_silhouette(t_near, k) {
                return None;
            }
            let t = crossing(sa, sb, near_centre, step, horizontal)?;
            let (target, source, alpha, sign) = if t > 0.5 {
                (far, near, t - 0.5, 1.0)
            } else {
                (near, far, 0.5 - t, -1.0)
            };
            Some(Transfer {
                target,
                source,
                alpha,
                sign,
                edge: [a, b],
                near: near_centre,
                step,
                horizontal,
            })
        })
    }

    fn point(&self, vertex: u32) -> Vec2 {
        self.screen[vertex as usize].truncate()
    }

    /// Whether the edge opposite corner k of triangle t is on the silhouette: a boundary edge,
    /// or one whose neighbour's far corner lies on the same side of it as corner k.
    fn is_silhouette(&self, t: usize, k: usize) -> bool {
        let tri = self.triangles[t];
        let (sa, sb, sc) = (
            self.point(tri[(k + 1) % 3]),
            self.point(tri[(k + 2) % 3]),
            self.point(tri[k]),
        );
        let d = sb - sa;
        match self.opposite[t][k] {
            None => true,
            Some(o) => d.perp_dot(self.point(o) - sa) * d.perp_dot(sc - sa) > 0.0,
        }
    }
}

/// Applies the transfers to the un-antialiased `colours`.
pub fn antialias(colours: &[Vec3], transfers: &[Transfer]) -> Vec<Vec3> {
    let mut out = colours.to_vec();
    for tr in transfers {
        out[tr.target] += tr.alpha * (colours[tr.source] - colours[tr.target]);
    }
    out
}

/// Backward of [`antialias`]: from ∂f/∂out, the gradient w.r.t. the un-antialiased colours
/// (returned) and, through α(t) and t's dependence on the edge endpoints, the gradient w.r.t.
/// the screen positions of the edge vertices (accumulated into `grad_screen`).
pub fn antialias_vjp(
    colours: &[Vec3],
    transfers: &[Transfer],
    grad: &[Vec3],
    screen: &[Vec3],
    grad_screen: &mut [Vec2],
) -> Vec<Vec3> {
    let mut grad_colours = grad.to_vec();
    for tr in transfers {
        let g = grad[tr.target];
        grad_colours[tr.source] += tr.alpha * g;
        grad_colours[tr.target] -= tr.alpha * g;
        let grad_alpha = g.dot(colours[tr.source] - colours[tr.target]);
        // α = sign·(t − ½); t = (hit − p_along)/step; hit = a_along + r (b_along − a_along),
        // r = (p_across − a_across)/(b_across − a_across).
        let grad_hit = tr.sign * grad_alpha / tr.step;
        let [a, b] = tr.edge.map(|v| screen[v as usize].truncate());
        let ((a_along, a_across), (b_along, b_across)) = (
            along_across(a, tr.horizontal),
            along_across(b, tr.horizontal),
        );
        let p_across = along_across(tr.near, tr.horizontal).1;
        let span = b_across - a_across;
        let r = (p_across - a_across) / span;
        let slope = b_along - a_along;
        let d_a_along = 1.0 - r;
        let d_b_along = r;
        let d_a_across = slope * (p_across - b_across) / (span * span);
        let d_b_across = -slope * (p_across - a_across) / (span * span);
        let to_xy = |along: f32, across: f32| {
            if tr.horizontal {
                Vec2::new(along, across)
            } else {
                Vec2::new(across, along)
            }
        };
        grad_screen[tr.edge[0] as usize] += grad_hit * to_xy(d_a_along, d_a_across);
        grad_screen[tr.edge[1] as usize] += grad_hit * to_xy(d_b_along, d_b_across);
    }
    grad_colours
}
