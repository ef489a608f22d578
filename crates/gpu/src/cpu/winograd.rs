//! 3×3 convolution (stride 1, zero padding 1) by Winograd's minimal filtering F(m×m, 3×3)
//! (Lavin & Gray, "Fast Algorithms for Convolutional Neural Networks", CVPR 2016): each m × m
//! output tile is Y = Aᵀ [(G g Gᵀ) ⊙ (Bᵀ d B)] A from its α × α input patch d (α = m + 2),
//! so a layer is α² GEMMs (one per point ξ of the transform domain, tiles × C times C × O),
//! with α²/m² multiplies per output pixel and channel pair instead of the direct form's 9.
//!
//! Data layouts, with T tiles numbered t = ty · tiles_x + tx:
//! - kernels U: [ξ][o][c], each ξ a column-major C × O matrix;
//! - transformed input V: [c][ξ][t], read as the T × C matrix V_ξ with column stride α² T;
//! - products M: [ξ][o][t], each ξ a column-major T × O matrix.
//!
//! The transforms run row of tiles by row of tiles over contiguous slices (the padded input
//! split into its m column phases), compiled a second time for AVX2 + FMA and chosen at run
//! time, as the build targets baseline x86-64.

use std::mem::MaybeUninit;

use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

use super::lanes::{ColumnMap, Sample, has_avx2, map_columns};

use crate::vgg::FeatureMap;

/// Output tile side m of F(m×m, 3×3): F(4×4, 3×3) with interpolation points 0, ±1, ±2 and ∞
/// (Lavin & Gray, Sec. 4.2), 36 products per 16 outputs, 2.25 multiplies per pixel and
/// channel pair. Its error on VGG16 is a few 1e-6 of each layer's range (the fixtures).
const M: usize = 4;
/// Input patch side α = m + 2.
const ALPHA: usize = M + 2;
/// Points of the transform domain, α².
const POINTS: usize = ALPHA * ALPHA;

/// G (α × 3).
const G: [[f64; 3]; ALPHA] = [
    [1.0 / 4.0, 0.0, 0.0],
    [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
    [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
    [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
    [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
    [0.0, 0.0, 1.0],
];

/// Bᵀ d, with Bᵀ = [[4, 0, −5, 0, 1, 0], [0, −4, −4, 1, 1, 0], [0, 4, −4, −1, 1, 0],
/// [0, −2, −1, 2, 1, 0], [0, 2, −1, −2, 1, 0], [0, 4, 0, −5, 0, 1]].
struct Bt;

impl ColumnMap<ALPHA, ALPHA> for Bt {
    #[inline(always)]
    fn apply<T: Sample>(&self, d: [T; ALPHA]) -> [T; ALPHA] {
        [
            d[0] * 4.0 - d[2] * 5.0 + d[4],
            d[3] + d[4] - (d[1] + d[2]) * 4.0,
            d[4] - d[3] + (d[1] - d[2]) * 4.0,
            d[4] - d[2] + (d[3] - d[1]) * 2.0,
            d[4] - d[2] + (d[1] - d[3]) * 2.0,
            d[1] * 4.0 - d[3] * 5.0 + d[5],
        ]
    }
}

/// Aᵀ m, with Aᵀ = [[1, 1, 1, 1, 1, 0], [0, 1, −1, 2, −2, 0], [0, 1, 1, 4, 4, 0],
/// [0, 1, −1, 8, −8, 1]].
struct At;

impl ColumnMap<ALPHA, M> for At {
    #[inline(always)]
    fn apply<T: Sample>(&self, m: [T; ALPHA]) -> [T; M] {
        let (sum12, diff12, sum34, diff34) = (m[1] + m[2], m[1] - m[2], m[3] + m[4], m[3] - m[4]);
        [
            m[0] + sum12 + sum34,
            diff12 + diff34 * 2.0,
            sum12 + sum34 * 4.0,
            diff12 + diff34 * 8.0 + m[5],
        ]
    }
}

/// A bank of 3×3 kernels (O outputs × C inputs) in the Winograd domain.
#[derive(Clone, Debug)]
pub struct WinogradKernels {
    u: Vec<f32>,
    in_channels: usize,
    out_channels: usize,
}

impl WinogradKernels {
    /// From OIHW weights: U_ξ[c, o] = (G w[o, c] Gᵀ)_ξ.
    pub fn new(weight: &[f32], in_channels: usize, out_channels: usize) -> Self {
        Self::from_kernels(in_channels, out_channels, |c, o| {
            kernel_at(weight, in_channels, o, c)
        })
    }

    /// The kernels of the input gradient of the convolution with OIHW `weight`: the adjoint of
    /// a correlation is the correlation with each kernel transposed (C ↔ O) and flipped,
    /// w′[c, o, i, j] = w[o, c, 2 − i, 2 − j].
    pub fn adjoint(weight: &[f32], in_channels: usize, out_channels: usize) -> Self {
        Self::from_kernels(out_channels, in_channels, |o, c| {
            let k = kernel_at(weight, in_channels, o, c);
            std::array::from_fn(|i| std::array::from_fn(|j| k[2 - i][2 - j]))
        })
    }

    fn from_kernels(
        in_channels: usize,
        out_channels: usize,
        kernel: impl Fn(usize, usize) -> [[f32; 3]; 3] + Sync,
    ) -> Self {
        let block = in_channels * out_channels;
        let mut u = vec![0.0f32; POINTS * block];
        let per_output: Vec<Vec<[f32; POINTS]>> = (0..out_channels)
            .into_par_iter()
            .map(|o| {
                (0..in_channels)
                    .map(|c| transform_kernel(&kernel(c, o)))
                    .collect()
            })
            .collect();
        for (o, kernels) in per_output.iter().enumerate() {
            for (c, points) in kernels.iter().enumerate() {
                for (xi, &value) in points.iter().enumerate() {
                    u[xi * block + o * in_channels + c] = value;
                }
            }
        }
        Self {
            u,
            in_channels,
            out_channels,
        }
    }

    pub fn in_channels(&self) -> usize {
        self.in_channels
    }

    pub fn out_channels(&self) -> usize {
        self.out_channels
    }
}

/// Kernel (o, c) of OIHW weights as rows.
fn kernel_at(weight: &[f32], in_channels: usize, o: usize, c: usize) -> [[f32; 3]; 3] {
    let k = &weight[(o * in_channels + c) * 9..][..9];
    std::array::from_fn(|i| std::array::from_fn(|j| k[3 * i + j]))
}

/// G g Gᵀ (α × α, row-major), in f64 before rounding once.
fn transform_kernel(g: &[[f32; 3]; 3]) -> [f32; POINTS] {
    let left: [[f64; 3]; ALPHA] = std::array::from_fn(|i| {
        std::array::from_fn(|j| (0..3).map(|k| G[i][k] * g[k][j] as f64).sum())
    });
    std::array::from_fn(|xi| {
        let (i, j) = (xi / ALPHA, xi % ALPHA);
        (0..3).map(|k| left[i][k] * G[j][k]).sum::<f64>() as f32
    })
}

/// The m × m output tiles covering an H × W map (the last row or column of tiles overhangs
/// a map whose side is not a multiple of m).
#[derive(Clone, Copy, Debug)]
struct TileGrid {
    height: usize,
    width: usize,
    rows: usize,
    columns: usize,
}

impl TileGrid {
    fn of(height: usize, width: usize) -> Self {
        Self {
            height,
            width,
            rows: height.div_ceil(M),
            columns: width.div_ceil(M),
        }
    }

    fn tiles(&self) -> usize {
        self.rows * self.columns
    }
}

/// What happens to each output value y = (w ∗ x)[o, p].
#[derive(Clone, Copy, Debug)]
pub enum Epilogue<'a> {
    /// y as it is.
    Identity,
    /// max(y + bias[o], 0).
    BiasRelu(&'a [f32]),
}

impl Epilogue<'_> {
    /// The offset added to channel o and whether the ReLU follows.
    fn of_channel(&self, o: usize) -> (f32, bool) {
        match self {
            Self::Identity => (0.0, false),
            Self::BiasRelu(bias) => (bias[o], true),
        }
    }
}

/// `epilogue(kernels ∗ x)`: the 3×3 cross-correlation with zero padding 1 of x, or of
/// x ⊙ [mask > 0] when a mask (same shape as x) is given, as the ReLU's backward needs.
pub fn convolve(
    x: &FeatureMap,
    mask: Option<&FeatureMap>,
    kernels: &WinogradKernels,
    epilogue: Epilogue,
) -> FeatureMap {
    assert_eq!(x.channels, kernels.in_channels, "input channels");
    let grid = TileGrid::of(x.height, x.width);
    let tiles = grid.tiles();
    // Taken out of the cell rather than borrowed: while the parallel loops below wait, rayon
    // may run another convolution on this thread, which then finds the cell empty and
    // allocates, instead of finding it borrowed.
    let mut scratch = SCRATCH.take();
    let (v, m) = scratch.slices(
        x.channels * POINTS * tiles,
        kernels.out_channels * POINTS * tiles,
    );
    transform_input(x, mask, grid, v);
    multiply(v, kernels, tiles, m);
    let out = transform_output(m, kernels.out_channels, grid, epilogue);
    SCRATCH.set(scratch);
    out
}

/// The transformed input and the products, kept per calling thread between convolutions:
/// every element is overwritten before it is read, and reusing the memory spares the page
/// faults of fresh allocations, which cost as much as the arithmetic at large sizes.
#[derive(Default)]
struct Scratch {
    v: Vec<f32>,
    m: Vec<f32>,
}

impl Scratch {
    fn slices(&mut self, v_len: usize, m_len: usize) -> (&mut [f32], &mut [f32]) {
        for (buffer, len) in [(&mut self.v, v_len), (&mut self.m, m_len)] {
            if buffer.len() < len {
                buffer.resize(len, 0.0);
            }
        }
        (&mut self.v[..v_len], &mut self.m[..m_len])
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

/// `count` disjoint mutable slices `dst[start + i · stride..][..len]`, i < count.
#[inline(always)]
fn strided_slices<const N: usize>(
    dst: &mut [f32],
    start: usize,
    stride: usize,
    len: usize,
) -> [&mut [f32]; N] {
    let mut chunks = dst[start..].chunks_mut(stride);
    std::array::from_fn(|_| &mut chunks.next().expect("in range")[..len])
}

/// V = Bᵀ d B for every channel and tile into `v`, layout [c][ξ][t].
fn transform_input(x: &FeatureMap, mask: Option<&FeatureMap>, grid: TileGrid, v: &mut [f32]) {
    let tiles = grid.tiles();
    let wide = has_avx2();
    v.par_chunks_mut(POINTS * tiles).enumerate().for_each_init(
        || InputBuffers::new(grid),
        |buffers, (c, out)| {
            let channel = Channel { x, mask, c };
            #[cfg(target_arch = "x86_64")]
            if wide {
                // SAFETY: the CPU has AVX2 and FMA (checked by `has_avx2`).
                return unsafe { buffers.transform_channel_avx2(channel, out) };
            }
            buffers.transform_channel(channel, out)
        },
    );
}

/// Channel c of x, masked by [mask > 0] where a mask is given.
#[derive(Clone, Copy)]
struct Channel<'a> {
    x: &'a FeatureMap,
    mask: Option<&'a FeatureMap>,
    c: usize,
}

/// One thread's buffers for the input transform: the zero-padded channel split into its m
/// column phases (padded column p in phase p mod m at index p div m), each
/// (m · rows + 2) × (columns + 1), and Bᵀ's row combinations of one row of tiles,
/// [phase][i][k].
struct InputBuffers {
    grid: TileGrid,
    phases: Vec<f32>,
    combined: Vec<f32>,
}

impl InputBuffers {
    fn new(grid: TileGrid) -> Self {
        let width = grid.columns + 1;
        Self {
            grid,
            phases: vec![0.0; M * (M * grid.rows + 2) * width],
            combined: vec![0.0; M * ALPHA * width],
        }
    }

    fn phase_len(&self) -> usize {
        (M * self.grid.rows + 2) * (self.grid.columns + 1)
    }

    /// The α² points of every tile of one channel into `out` ([ξ][t]).
    #[inline(always)]
    fn transform_channel(&mut self, channel: Channel, out: &mut [f32]) {
        self.pad_channel(channel);
        for ty in 0..self.grid.rows {
            self.combine_patch_rows(ty);
            self.combine_patch_columns(ty, out);
        }
    }

    /// [`Self::transform_channel`] compiled for AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn transform_channel_avx2(&mut self, channel: Channel, out: &mut [f32]) {
        self.transform_channel(channel, out)
    }

    /// Source pixel (y, px) goes to padded (y + 1, px + 1); the border and the overhang stay
    /// zero from the allocation, as every channel writes the same positions. Each phase takes
    /// every m-th source column, the first of them px = (phase − 1) mod m.
    #[inline(always)]
    fn pad_channel(&mut self, Channel { x, mask, c }: Channel) {
        let (h, w) = (x.height, x.width);
        let (width, phase_len) = (self.grid.columns + 1, self.phase_len());
        let plane = &x.data[c * h * w..][..h * w];
        let mask = mask.map(|m| &m.data[c * h * w..][..h * w]);
        let mut phases: [&mut [f32]; M] = strided_slices(&mut self.phases, 0, phase_len, phase_len);
        for y in 0..h {
            let source = &plane[y * w..][..w];
            for (phase, padded) in phases.iter_mut().enumerate() {
                let first = (phase + M - 1) % M;
                let dst = padded[(y + 1) * width + (first + 1) / M..].iter_mut();
                let values = source.iter().skip(first).step_by(M);
                match mask {
                    None => dst.zip(values).for_each(|(d, &v)| *d = v),
                    Some(mask) => {
                        let keep = mask[y * w..][..w].iter().skip(first).step_by(M);
                        for ((d, &v), &k) in dst.zip(values).zip(keep) {
                            *d = if k > 0.0 { v } else { 0.0 };
                        }
                    }
                }
            }
        }
    }

    /// Bᵀ over the α patch rows of tile row `ty`, for every phase and column at once.
    #[inline(always)]
    fn combine_patch_rows(&mut self, ty: usize) {
        let (width, phase_len) = (self.grid.columns + 1, self.phase_len());
        for phase in 0..M {
            let plane = &self.phases[phase * phase_len..][..phase_len];
            let rows: [&[f32]; ALPHA] =
                std::array::from_fn(|i| &plane[(M * ty + i) * width..][..width]);
            let mut dst: [&mut [f32]; ALPHA] =
                strided_slices(&mut self.combined, phase * ALPHA * width, width, width);
            map_columns(&Bt, rows, &mut dst, width);
        }
    }

    /// B over each tile's α patch columns: column j of tile tx is phase j mod m at index
    /// tx + j div m, so each point reads contiguous slices.
    #[inline(always)]
    fn combine_patch_columns(&self, ty: usize, out: &mut [f32]) {
        let (columns, tiles) = (self.grid.columns, self.grid.tiles());
        let width = columns + 1;
        for i in 0..ALPHA {
            let patch_columns: [&[f32]; ALPHA] = std::array::from_fn(|j| {
                &self.combined[((j % M) * ALPHA + i) * width + j / M..][..columns]
            });
            let mut dst: [&mut [f32]; ALPHA] =
                strided_slices(out, ALPHA * i * tiles + ty * columns, tiles, columns);
            map_columns(&Bt, patch_columns, &mut dst, columns);
        }
    }
}

/// M_ξ = V_ξ U_ξ for the α² points into `m`, in parallel over ξ; layout [ξ][o][t].
fn multiply(v: &[f32], kernels: &WinogradKernels, tiles: usize, m: &mut [f32]) {
    let (c, o) = (kernels.in_channels, kernels.out_channels);
    m.par_chunks_mut(o * tiles)
        .enumerate()
        .for_each(|(xi, out)| {
            let v_xi = MatRef::from_column_major_slice_with_stride(
                &v[xi * tiles..],
                tiles,
                c,
                POINTS * tiles,
            );
            let u_xi = MatRef::from_column_major_slice(&kernels.u[xi * c * o..][..c * o], c, o);
            let dst = MatMut::from_column_major_slice_mut(out, tiles, o);
            faer::linalg::matmul::matmul(dst, Accum::Replace, v_xi, u_xi, 1.0, Par::Seq);
        });
}

/// Y = Aᵀ m A per output channel and tile, cropped to the map, through the epilogue.
fn transform_output(
    m: &[f32],
    out_channels: usize,
    grid: TileGrid,
    epilogue: Epilogue,
) -> FeatureMap {
    let (h, w) = (grid.height, grid.width);
    let len = out_channels * h * w;
    let mut data = Vec::with_capacity(len);
    let wide = has_avx2();
    data.spare_capacity_mut()[..len]
        .par_chunks_mut((h * w).max(1))
        .enumerate()
        .for_each_init(
            || vec![0.0f32; M * ALPHA * grid.columns],
            |buffer, (o, plane)| {
                let channel = OutputChannel {
                    products: m,
                    out_channels,
                    o,
                    grid,
                    epilogue: epilogue.of_channel(o),
                };
                #[cfg(target_arch = "x86_64")]
                if wide {
                    // SAFETY: the CPU has AVX2 and FMA (checked by `has_avx2`).
                    return unsafe { channel.write_avx2(buffer, plane) };
                }
                channel.write(buffer, plane)
            },
        );
    // SAFETY: `OutputChannel::write` writes every value of its plane (its doc), so all `len`
    // values of the capacity are initialised.
    unsafe { data.set_len(len) };
    FeatureMap {
        channels: out_channels,
        height: h,
        width: w,
        data,
    }
}

/// Output channel o of the products M ([ξ][o][t]), with its epilogue (offset, ReLU).
struct OutputChannel<'a> {
    products: &'a [f32],
    out_channels: usize,
    o: usize,
    grid: TileGrid,
    epilogue: (f32, bool),
}

impl OutputChannel<'_> {
    /// The products of point ξ for this channel, all tiles.
    #[inline(always)]
    fn point(&self, xi: usize) -> &[f32] {
        let tiles = self.grid.tiles();
        &self.products[(xi * self.out_channels + self.o) * tiles..][..tiles]
    }

    /// The channel's output plane, tile row by tile row: Aᵀ over the point rows into
    /// s[a][j][tx], then A over each tile's point columns, through the epilogue into the
    /// plane. `sums` holds m · α · columns values. Every value of the plane is written: the
    /// tile rows ty < ⌈H/m⌉ cover the map's rows m · ty + a < H, and each row's tiles cover it.
    #[inline(always)]
    fn write(&self, sums: &mut [f32], plane: &mut [MaybeUninit<f32>]) {
        let grid = self.grid;
        let columns = grid.columns;
        for ty in 0..grid.rows {
            let start = ty * columns;
            for j in 0..ALPHA {
                let points: [&[f32]; ALPHA] =
                    std::array::from_fn(|i| &self.point(ALPHA * i + j)[start..][..columns]);
                let mut dst: [&mut [f32]; M] =
                    strided_slices(sums, j * columns, ALPHA * columns, columns);
                map_columns(&At, points, &mut dst, columns);
            }
            for a in 0..M.min(grid.height - M * ty) {
                let s = &sums[a * ALPHA * columns..][..ALPHA * columns];
                let row = &mut plane[(M * ty + a) * grid.width..][..grid.width];
                self.write_row(s, row);
            }
        }
    }

    /// row[m · tx + b] = epilogue((A over s[j][tx])[b]), cropped to the row.
    #[inline(always)]
    fn write_row(&self, s: &[f32], row: &mut [MaybeUninit<f32>]) {
        let (offset, relu) = self.epilogue;
        let columns = self.grid.columns;
        let sums: [&[f32]; ALPHA] = std::array::from_fn(|j| &s[j * columns..][..columns]);
        for (tx, tile) in row.chunks_mut(M).enumerate() {
            let values = At.apply(std::array::from_fn(|j| sums[j][tx]));
            for (out, value) in tile.iter_mut().zip(values) {
                let y = value + offset;
                out.write(if relu { y.max(0.0) } else { y });
            }
        }
    }

    /// [`Self::write`] compiled for AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn write_avx2(&self, buffer: &mut [f32], plane: &mut [MaybeUninit<f32>]) {
        self.write(buffer, plane)
    }
}
